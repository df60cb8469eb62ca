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
    encodings = {"ascii": {"write_ascii": True}, "binary": {},
                 "compressed": {"compressed": True}}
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
    # LAS and PCD inside gzip too
    for name in ("v4_f6.laz", "v2_f1.las", "pcd_binary.pcd"):
        gz = out / (name + ".gz")
        with open(out / name, "rb") as src, gzip.open(gz, "wb") as dst:
            shutil.copyfileobj(src, dst)
        shutil.copy(str(out / name) + ".f64", str(gz) + ".f64")


if __name__ == "__main__":
    main(sys.argv[1])
