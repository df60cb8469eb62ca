#!/usr/bin/env python3
"""Reading speed per input format (issue 14): circmesh's readers beside the Python reader a
user would pick for the same file, in the same run.

Writes one cloud of --points points (a scanned-looking surface at UTM-like coordinates) in every
format circmesh reads, each with the tool users have (Open3D: PLY, XYZ, PCD, PTS; laspy: LAS,
LAZ; pye57: E57; NumPy: CSV with a CloudCompare `//X,Y,Z` header; gzip: PLY.gz), then times
  - circmesh whole (`io::read_points`) and streamed (`io::stream_points`), best of three, by
    `examples/read_speed.rs` (release build);
  - the peer reader (Open3D `read_point_cloud`, `laspy.read`, `pye57.E57.read_scan`,
    `numpy.loadtxt`, gzip + Open3D), best of three, in this process.
Coordinate sums are compared so neither side can skip work. Prints a Markdown table with the
load average; ratios are circmesh points/s over the peer's.

    python3 bench/read_speed.py --points 1000000 [--formats e57,las] [--work /tmp/read-speed] [--keep]
"""

import argparse
import gzip
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def cloud(n, seed=7):
    """A wavy terrain with a wall, at easting/northing-like offsets (double precision matters)."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(0, 200, n)
    v = rng.uniform(0, 200, n)
    z = 5 * np.sin(u / 17) * np.cos(v / 23) + 0.02 * rng.standard_normal(n)
    wall = rng.random(n) < 0.2
    z[wall] = rng.uniform(0, 30, wall.sum())
    v[wall] = 100.0
    return np.column_stack([512000 + u, 4123000 + v, 100 + z])


def best(f, tries=3):
    out, t_best = None, float("inf")
    for _ in range(tries):
        t = time.perf_counter()
        out = f()
        t_best = min(t_best, time.perf_counter() - t)
    return out, t_best


FORMATS = ["ply", "xyz", "pts", "pcd-binary", "pcd-ascii", "pcd-compressed", "las", "laz", "e57", "csv",
           "ply.gz"]


def write_all(p, work, only):
    """The cloud in each format of `only` (ply.gz needs the PLY, which is then written too)."""
    import laspy
    import open3d as o3d
    import pye57

    files = {}
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    for name, kw in [("ply", {}), ("xyz", {}), ("pts", {})]:
        if name not in only and not (name == "ply" and "ply.gz" in only):
            continue
        path = work / f"cloud.{name}"
        assert o3d.io.write_point_cloud(str(path), pcd, **kw)
        files[name] = path
    for name, kw in [("pcd-binary", {}), ("pcd-ascii", {"write_ascii": True}),
                     ("pcd-compressed", {"compressed": True})]:
        if name not in only:
            continue
        path = work / f"{name}.pcd"
        assert o3d.io.write_point_cloud(str(path), pcd, **kw)
        files[name] = path
    for name in ["las", "laz"]:
        if name not in only:
            continue
        header = laspy.LasHeader(point_format=3, version="1.4")
        header.offsets = p.min(axis=0)
        header.scales = [0.001, 0.001, 0.001]
        las = laspy.LasData(header)
        las.x, las.y, las.z = p[:, 0], p[:, 1], p[:, 2]
        path = work / f"cloud.{name}"
        las.write(str(path))
        files[name] = path
    if "e57" in only:
        path = work / "cloud.e57"
        with pye57.E57(str(path), mode="w") as e:
            e.write_scan_raw({"cartesianX": p[:, 0], "cartesianY": p[:, 1], "cartesianZ": p[:, 2]})
        files["e57"] = path
    if "csv" in only:
        path = work / "cloud.csv"
        np.savetxt(path, p, fmt="%.3f", delimiter=",", header="X,Y,Z", comments="//")
        files["csv"] = path
    if "ply.gz" in only:
        path = work / "cloud.ply.gz"
        with open(files["ply"], "rb") as src, gzip.open(path, "wb", compresslevel=6) as dst:
            shutil.copyfileobj(src, dst)
        files["ply.gz"] = path
    return {k: v for k, v in files.items() if k in only}


def peer_read(kind, path):
    """(peer name, points as an (N, 3) float64 array)."""
    import open3d as o3d

    if kind in ("ply", "xyz", "pts") or kind.startswith("pcd"):
        return "Open3D", np.asarray(o3d.io.read_point_cloud(str(path)).points)
    if kind in ("las", "laz"):
        import laspy

        las = laspy.read(str(path))
        return "laspy", np.column_stack([las.x, las.y, las.z])
    if kind == "e57":
        import pye57

        s = pye57.E57(str(path)).read_scan(0, ignore_missing_fields=True)
        return "pye57", np.column_stack([s["cartesianX"], s["cartesianY"], s["cartesianZ"]])
    if kind == "csv":
        return "numpy.loadtxt", np.loadtxt(path, delimiter=",", comments="//")
    if kind == "ply.gz":
        # Open3D cannot read gzip: decompress to a temporary file, then Open3D
        with tempfile.NamedTemporaryFile(suffix=".ply") as tmp:
            with gzip.open(path, "rb") as src:
                shutil.copyfileobj(src, tmp)
            tmp.flush()
            return "gzip + Open3D", np.asarray(o3d.io.read_point_cloud(tmp.name).points)
    raise ValueError(kind)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--work", default=None, help="folder for the files (default: a temporary one)")
    ap.add_argument("--keep", action="store_true", help="keep the files")
    ap.add_argument("--formats", default=",".join(FORMATS),
                    help=f"formats to time, separated by commas (default: all of {','.join(FORMATS)})")
    a = ap.parse_args()
    only = a.formats.split(",")
    unknown = [f for f in only if f not in FORMATS]
    if unknown:
        ap.error(f"unknown format(s) {', '.join(unknown)}; known: {', '.join(FORMATS)}")
    work = Path(a.work) if a.work else Path(tempfile.mkdtemp(prefix="circmesh-read-speed-"))
    work.mkdir(parents=True, exist_ok=True)
    subprocess.run(["cargo", "build", "--release", "--quiet", "--example", "read_speed"], cwd=ROOT, check=True)
    exe = ROOT / "target/release/examples/read_speed"
    try:
        p = cloud(a.points)
        files = write_all(p, work, only)
        rows = []
        for kind, path in files.items():
            load = os.getloadavg()[0]
            out = subprocess.run([str(exe), str(path)], check=True, capture_output=True, text=True).stdout
            ours = json.loads(out)
            (peer, q), t_peer = best(lambda k=kind, f=path: peer_read(k, f))
            agree = (ours["points"] == len(q) and ours["streamed_points"] == len(q)
                     and abs(ours["checksum"] - q.sum()) <= 1e-9 * abs(q.sum())
                     and abs(ours["streamed_checksum"] - q.sum()) <= 1e-9 * abs(q.sum()))
            rows.append((kind, path.stat().st_size / 2**20, ours, peer, len(q) / t_peer, agree, load))
        print(f"\n{a.points:,} points per file; best of three each; load average at each row; "
              f"2 cores ({os.cpu_count()} CPUs seen)\n")
        print("| format | file MiB | circmesh whole (M pts/s) | streamed (M pts/s) | peer | peer (M pts/s) "
              "| whole / peer | same points | load |")
        print("|---|---:|---:|---:|---|---:|---:|---|---:|")
        for kind, mib, o, peer, peer_rate, agree, load in rows:
            whole = o["points"] / o["whole_s"] / 1e6
            streamed = o["streamed_points"] / o["streamed_s"] / 1e6
            print(f"| {kind} | {mib:.1f} | {whole:.2f} | {streamed:.2f} | {peer} | {peer_rate / 1e6:.2f} "
                  f"| {whole / (peer_rate / 1e6):.2f} | {'yes' if agree else 'NO'} | {load:.1f} |")
        if not all(r[5] for r in rows):
            sys.exit("some reader disagrees with its peer on the points")
    finally:
        if not a.keep:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
