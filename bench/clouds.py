"""Benchmark clouds of every data kind, made reproducibly from the evaluation split of training/.

Kinds (per evaluation mesh unless said otherwise):
  clean       10k Poisson-disk sample (Open3D sample elimination, seeded)
  noise0.1/0.2/0.3   the clean cloud plus isotropic Gaussian noise, sigma = f x its mean
              nearest-neighbour spacing
  nonuniform  density varying 1:8 along x: a 17,778-point Poisson-disk sample thinned with keep
              probability ramping linearly from 1/8 (min x) to 1 (max x), about 10k points left
  100k        100k Poisson-disk sample (a few meshes)
  1m          1,000,000 points sampled uniformly by area (Open3D sample_points_uniformly; Poisson
              disk is too slow at that size) on one mesh
  uniform100k 100k points sampled uniformly by area (diagnostic: random vs blue-noise spacing)
  1m-pd       1,000,000-point Poisson-disk sample (init_factor 3, ~2.5 min; diagnostic)
  building    building.ply of the CGAL points data (100k points, no ground truth)

Each cloud is written as binary PLY (circmesh, Open3D peers) and XYZ (CGAL driver) under
OUT/KIND/MESH.{ply,xyz}; the reference mesh goes to OUT/ref/MESH.off.

    python bench/clouds.py --kinds clean,noise0.2 --meshes fandisk,anchor
"""

import argparse
import sys
import tomllib
from pathlib import Path

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_clouds import ROOT, cgal_data, write_ply, write_xyz

KINDS = ["clean", "noise0.1", "noise0.2", "noise0.3", "nonuniform", "100k", "1m", "building", "uniform100k", "1m-pd"]
DEFAULT_OUT = ROOT / "bench" / "work" / "bench"


def eval_split() -> dict:
    return tomllib.loads((ROOT / "training" / "splits.toml").read_text())["evaluation"]


def mean_spacing(pts: np.ndarray) -> float:
    d, _ = cKDTree(pts).query(pts, k=2)
    return float(d[:, 1].mean())


def poisson_disk(mesh: o3d.geometry.TriangleMesh, n: int, seed: int) -> np.ndarray:
    o3d.utility.random.seed(seed)
    return np.asarray(mesh.sample_points_poisson_disk(number_of_points=n, init_factor=5).points)


def seed_of(name: str, kind: str) -> int:
    return sum(map(ord, name)) * 31 + KINDS.index(kind)


def make(kind: str, name: str, out: Path) -> Path:
    """Writes OUT/KIND/NAME.{ply,xyz} (and the reference) unless present; returns the PLY path."""
    dest = out / kind / f"{name}.ply"
    if dest.exists() and dest.with_suffix(".xyz").exists():
        return dest
    dest.parent.mkdir(parents=True, exist_ok=True)
    data = cgal_data()
    if kind == "building":
        pts = np.asarray(o3d.io.read_point_cloud(str(data / "points_3" / "building.ply")).points)
    else:
        src = data / "meshes" / f"{name}.off"
        ref = out / "ref" / f"{name}.off"
        ref.parent.mkdir(parents=True, exist_ok=True)
        if not ref.exists():
            ref.write_bytes(src.read_bytes())
        mesh = o3d.io.read_triangle_mesh(str(src))
        if len(mesh.triangles) == 0:
            raise SystemExit(f"clouds: {src} has no triangles")
        rng = np.random.default_rng(seed_of(name, kind))
        if kind == "clean" or kind.startswith("noise"):
            pts = np.asarray(o3d.io.read_point_cloud(str(make("clean", name, out))).points) \
                if kind != "clean" else poisson_disk(mesh, 10_000, seed_of(name, "clean"))
            if kind != "clean":
                sigma = float(kind.removeprefix("noise")) * mean_spacing(pts)
                pts = pts + rng.normal(0.0, sigma, pts.shape)
        elif kind == "nonuniform":
            dense = poisson_disk(mesh, 17_778, seed_of(name, kind))
            x = dense[:, 0]
            t = (x - x.min()) / max(x.max() - x.min(), 1e-30)
            keep = rng.random(len(dense)) < (1 / 8 + 7 / 8 * t)
            pts = dense[keep]
        elif kind == "100k":
            pts = poisson_disk(mesh, 100_000, seed_of(name, kind))
        elif kind in ("1m", "uniform100k"):
            o3d.utility.random.seed(seed_of(name, kind))
            n = 1_000_000 if kind == "1m" else 100_000
            pts = np.asarray(mesh.sample_points_uniformly(number_of_points=n).points)
        elif kind == "1m-pd":
            o3d.utility.random.seed(7)
            pts = np.asarray(mesh.sample_points_poisson_disk(number_of_points=1_000_000, init_factor=3).points)
        else:
            raise SystemExit(f"clouds: unknown kind {kind!r}; kinds are {', '.join(KINDS)}")
    # float32 storage must not merge points: drop exact duplicates after rounding
    pts32 = np.unique(pts.astype(np.float32), axis=0) if kind in ("1m", "uniform100k") else pts.astype(np.float32)
    write_ply(dest, pts32)
    write_xyz(dest.with_suffix(".xyz"), pts32)
    print(f"clouds: {kind}/{name}: {len(pts32)} points", file=sys.stderr)
    return dest


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--kinds", default="clean")
    ap.add_argument("--meshes", default=None, help="comma-separated subset of evaluation meshes")
    args = ap.parse_args()
    names = args.meshes.split(",") if args.meshes else eval_split()["meshes"]
    for kind in args.kinds.split(","):
        for name in (["building"] if kind == "building" else names):
            make(kind, name, args.out)


if __name__ == "__main__":
    main()
