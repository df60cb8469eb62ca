"""Writes scanner-format fixtures with independent tools (laspy + lazrs, Open3D) into OUT_DIR
and, beside each FILE, FILE.f64: the x/y/z the writing tool reads back, as little-endian f64
rows. Used by tests/it/io_scanners.rs."""

import gzip
import shutil
import sys
from pathlib import Path

import laspy
import numpy as np
import open3d as o3d
import pye57


def sheet(n_side, seed):
    """A wavy sheet of about 0.5 m spacing at UTM-like coordinates, jittered."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.arange(n_side) * 0.5, np.arange(n_side) * 0.5, indexing="ij")
    u = u.ravel() + rng.uniform(0, 0.137, u.size)
    v = v.ravel() + rng.uniform(0, 0.113, v.size)
    z = 100.0 + 1.3 * np.sin(u * 0.31) * np.cos(v * 0.27)
    return np.column_stack([512_345.0 + u, 4_123_456.0 + v, z])


def save_truth(path, xyz):
    np.ascontiguousarray(xyz, dtype="<f8").tofile(str(path) + ".f64")


def write_las(path, pts, version, fmt):
    header = laspy.LasHeader(point_format=fmt, version=version)
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.array([500_000.0, 4_100_000.0, 0.0])
    las = laspy.LasData(header)
    las.x, las.y, las.z = pts[:, 0], pts[:, 1], pts[:, 2]
    las.intensity = np.arange(len(pts)) % 65535
    las.write(str(path))
    back = laspy.read(str(path))
    save_truth(path, np.column_stack([back.x, back.y, back.z]))


def quat_matrix(q):
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def write_e57(path, pts, structured_invalid):
    """Two scans of `pts` (halves), each stored in its own frame with a pose (rotation and
    UTM-like translation) that maps it back; the second scan is structured (row/column
    indices), with every `structured_invalid`-th record marked invalid when given.
    The truth is what pye57 reads back posed, invalid records left out."""
    half = len(pts) // 2
    poses = [
        (
            np.array([0.9238795325112867, 0.0, 0.0, 0.3826834323650898]),
            np.array([512_345.25, 4_123_456.5, 100.125]),
        ),
        (
            np.array([0.7071067811865476, 0.0, 0.7071067811865476, 0.0]),
            np.array([512_360.0, 4_123_470.0, 99.5]),
        ),
    ]
    e = pye57.E57(str(path), mode="w")
    keep = []
    for k, (part, (q, t)) in enumerate(zip((pts[:half], pts[half:]), poses)):
        local = (part - t) @ quat_matrix(q)  # R^T (p - t), row-wise
        data = {
            "cartesianX": local[:, 0],
            "cartesianY": local[:, 1],
            "cartesianZ": local[:, 2],
        }
        valid = np.ones(len(part), dtype=bool)
        if k == 1:
            n = len(part)
            data["rowIndex"] = (np.arange(n) // 20).astype(np.int32)
            data["columnIndex"] = (np.arange(n) % 20).astype(np.int32)
            if structured_invalid:
                state = np.zeros(n, dtype=np.int8)
                state[::structured_invalid] = 2
                data["cartesianInvalidState"] = state
                valid = state != 2
        e.write_scan_raw(data, rotation=q, translation=t)
        keep.append(valid)
    e.close()
    back = pye57.E57(str(path))
    posed = []
    for k in range(back.scan_count):
        d = back.read_scan(k, transform=True, ignore_missing_fields=True)
        xyz = np.column_stack([d["cartesianX"], d["cartesianY"], d["cartesianZ"]])
        # pye57 leaves the invalid records out itself
        assert len(xyz) == keep[k].sum(), (len(xyz), keep[k].sum())
        posed.append(xyz)
    save_truth(path, np.vstack(posed))


def write_text_clouds(out):
    """Leica PTS written by Open3D (two scans, each with its count line: two files
    concatenated), CloudCompare-style CSV (`//X,Y,Z,R,G,B`, NumPy's savetxt) and a TXT with a
    title line and named columns in another order. The truth of the PTS is its text parsed by
    Python's float (Open3D writes 10 decimals), of the others the exact values written."""
    scans = []
    for k, part in enumerate(np.array_split(sheet(30, 7), 2)):
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(part))
        cloud.colors = o3d.utility.Vector3dVector(
            np.full((len(part), 3), 0.25 * (k + 1))
        )
        path = out / f"scan{k}.pts"
        assert o3d.io.write_point_cloud(str(path), cloud), path
        scans.append(path.read_text())
    text = "".join(scans)
    (out / "scans.pts").write_text(text)
    rows = [ln.split() for ln in text.splitlines()]
    save_truth(
        out / "scans.pts",
        np.array([[float(v) for v in r[:3]] for r in rows if len(r) > 1]),
    )

    cc = sheet(40, 8)
    rgb = np.arange(len(cc) * 3).reshape(-1, 3) % 256
    np.savetxt(
        out / "cc.csv",
        np.hstack([cc, rgb]),
        delimiter=",",
        header="X,Y,Z,R,G,B",
        comments="//",
        fmt=["%.17g"] * 3 + ["%d"] * 3,
    )
    save_truth(out / "cc.csv", cc)

    named = sheet(20, 9)
    intensity = np.linspace(0, 1, len(named))
    cols = np.column_stack([intensity, named[:, 2], named[:, 0], named[:, 1]])
    np.savetxt(
        out / "named.txt",
        cols,
        header="scan export\nintensity z x y",
        comments="",
        fmt="%.17g",
    )
    save_truth(out / "named.txt", named)


def main(out):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pts = sheet(40, 1)
    for version, fmts in (("1.2", (0, 1, 2, 3)), ("1.4", (6, 7, 8))):
        for fmt in fmts:
            write_las(out / f"v{version[2]}_f{fmt}.las", pts, version, fmt)
            write_las(out / f"v{version[2]}_f{fmt}.laz", pts, version, fmt)
    # the end-to-end cloud: 60 x 60 points, LAZ
    write_las(out / "mesh.laz", sheet(60, 2), "1.4", 6)

    small = sheet(30, 3)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(small))
    encodings = {
        "ascii": {"write_ascii": True},
        "binary": {},
        "compressed": {"compressed": True},
    }
    for name, kw in encodings.items():
        path = out / f"pcd_{name}.pcd"
        assert o3d.io.write_point_cloud(str(path), cloud, **kw), path
        back = o3d.io.read_point_cloud(str(path))
        save_truth(path, np.asarray(back.points, dtype=np.float64))

    for name in ("cloud.ply", "cloud.xyz"):
        path = out / name
        assert o3d.io.write_point_cloud(str(path), cloud), path
        back = o3d.io.read_point_cloud(str(path))
        gz = out / (name + ".gz")
        with open(path, "rb") as src, gzip.open(gz, "wb") as dst:
            shutil.copyfileobj(src, dst)
        save_truth(gz, np.asarray(back.points, dtype=np.float64))
    write_e57(out / "scans.e57", sheet(30, 5), 37)
    write_e57(out / "mesh.e57", sheet(50, 6), None)
    write_text_clouds(out)
    # LAS, PCD, E57 and the text clouds inside gzip too
    gz_too = (
        "v4_f6.laz",
        "v2_f1.las",
        "pcd_binary.pcd",
        "scans.e57",
        "scans.pts",
        "cc.csv",
    )
    for name in gz_too:
        gz = out / (name + ".gz")
        with open(out / name, "rb") as src, gzip.open(gz, "wb") as dst:
            shutil.copyfileobj(src, dst)
        shutil.copy(str(out / name) + ".f64", str(gz) + ".f64")


if __name__ == "__main__":
    main(sys.argv[1])
