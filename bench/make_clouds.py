"""Evaluation clouds for circmesh benchmarks, made reproducibly from the evaluation split.

For each evaluation mesh of training/splits.toml: a Poisson-disk sample of N points (Open3D's
sample elimination, seeded), written as binary PLY (for circmesh) and XYZ (for the CGAL peer),
next to the source mesh as OFF. building.ply (no ground truth) is converted too.

    python bench/make_clouds.py --out bench/work/clouds --points 10000
"""

import argparse
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import open3d as o3d

ROOT = Path(__file__).resolve().parent.parent


def cgal_data() -> Path:
    out = subprocess.run([str(ROOT / "scripts" / "cgal-data")], check=True, capture_output=True, text=True)
    return Path(out.stdout.strip())


def write_ply(path: Path, pts: np.ndarray) -> None:
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(pts)}\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode())
        f.write(pts.astype("<f4").tobytes())


def write_xyz(path: Path, pts: np.ndarray) -> None:
    np.savetxt(path, pts.astype(np.float32), fmt="%.9g")


def poisson_disk(mesh_path: Path, n: int, seed: int) -> np.ndarray:
    mesh = o3d.io.read_triangle_mesh(str(mesh_path))
    if len(mesh.triangles) == 0:
        raise SystemExit(f"make_clouds: {mesh_path} has no triangles")
    o3d.utility.random.seed(seed)
    pcd = mesh.sample_points_poisson_disk(number_of_points=n, init_factor=5)
    pts = np.asarray(pcd.points, dtype=np.float64)
    # Float32 storage must not create duplicates; Poisson-disk spacing makes this hold.
    return pts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "work" / "clouds")
    ap.add_argument("--points", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--meshes", nargs="*", help="subset of evaluation meshes")
    args = ap.parse_args()
    split = tomllib.loads((ROOT / "training" / "splits.toml").read_text())
    data = cgal_data()
    args.out.mkdir(parents=True, exist_ok=True)
    names = args.meshes or split["evaluation"]["meshes"]
    for i, name in enumerate(names):
        src = data / "meshes" / f"{name}.off"
        pts = poisson_disk(src, args.points, args.seed + i)
        stem = f"{name}-{args.points // 1000}k"
        write_ply(args.out / f"{stem}.ply", pts)
        write_xyz(args.out / f"{stem}.xyz", pts)
        (args.out / f"{name}.off").write_bytes(src.read_bytes())
        print(f"{stem}: {len(pts)} points", file=sys.stderr)
    for cloud in split["evaluation"]["clouds"]:
        pcd = o3d.io.read_point_cloud(str(data / "points_3" / cloud))
        pts = np.asarray(pcd.points)
        stem = Path(cloud).stem
        write_ply(args.out / f"{stem}.ply", pts)
        write_xyz(args.out / f"{stem}.xyz", pts)
        print(f"{stem}: {len(pts)} points", file=sys.stderr)


if __name__ == "__main__":
    main()
