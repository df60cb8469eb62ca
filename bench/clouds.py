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

Scanner-like kinds (issue 11), drawn with the training samplers (training/circmesh_train/
samplers.py, rooms.py) from the evaluation meshes only:
  uniform     10k points i.i.d. uniform by area (white noise: clumps and gaps, no minimum distance)
  ramp        10k points, density growing geometrically 1:8 along a random direction (white noise)
  range       simulated range scanner: 6 perspective views around the object, first hits,
              grazing returns dropped, range noise 0.1 x beam spacing along the ray, ~10k points
  indoor      a generated room (floor, walls, ceiling, 3-6 evaluation meshes as furniture), 2
              panoramic laser stations at 1.5 deg steps, range noise 0.1 x beam spacing
              (~40-50k points per room); meshes are named room0, room1, ...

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

# new kinds go at the end: the index is part of every cloud's seed
KINDS = ["clean", "noise0.1", "noise0.2", "noise0.3", "nonuniform", "100k", "1m", "building", "uniform100k", "1m-pd",
         "uniform", "ramp", "range", "indoor"]
SCAN_KINDS = ["uniform", "ramp", "range", "indoor"]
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


def training_package():
    """circmesh_train (training/) on sys.path: the samplers the scanner kinds share with training."""
    path = str(ROOT / "training")
    if path not in sys.path:
        sys.path.insert(0, path)
    from circmesh_train import rooms, samplers
    return rooms, samplers


def mesh_arrays(mesh: o3d.geometry.TriangleMesh) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.triangles, np.int64)


def write_off(path: Path, v: np.ndarray, f: np.ndarray) -> None:
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(v)} {len(f)} 0\n")
        np.savetxt(fh, v, fmt="%.9g")
        np.savetxt(fh, np.c_[np.full(len(f), 3), f], fmt="%d")


def scanner_cloud(kind: str, mesh: o3d.geometry.TriangleMesh, rng: np.random.Generator) -> np.ndarray:
    """Points of a uniform / ramp / range cloud of the mesh (what a scanner would deliver)."""
    _, samplers = training_package()
    v, f = mesh_arrays(mesh)
    if kind == "uniform":
        return samplers.uniform(v, f, 10_000, rng).points
    if kind == "ramp":
        return samplers.density_ramp(v, f, 10_000, rng, ratio=8.0).points
    if kind == "range":
        return samplers.range_scan(v, f, rng, n=10_000, n_views=6, noise_rel=0.1).points
    raise SystemExit(f"clouds: {kind!r} is not a scanner kind")


def room_cloud(name: str, out: Path, data: Path) -> np.ndarray:
    """A generated room with evaluation meshes as furniture, scanned from 2 panoramic stations;
    writes the room mesh to OUT/ref/NAME.off (the reference) and returns the points."""
    rooms, samplers = training_package()
    rng = np.random.default_rng(seed_of(name, "indoor"))
    pool = []
    for m in eval_split()["meshes"]:
        v, f = mesh_arrays(o3d.io.read_triangle_mesh(str(data / "meshes" / f"{m}.off")))
        pool.append((v, f, m))
    V, F, stations, info = rooms.room_scene(rng, pool, n_stations=(2, 2))
    ref = out / "ref" / f"{name}.off"
    ref.parent.mkdir(parents=True, exist_ok=True)
    write_off(ref, V, F)
    cloud = samplers.panoramic_scan(V, F, rng, stations, step_deg=1.5, noise_rel=0.1)
    print(f"clouds: indoor/{name}: room {info['size']}, furniture {', '.join(info['objects'])}", file=sys.stderr)
    return cloud.points


def make(kind: str, name: str, out: Path) -> Path:
    """Writes OUT/KIND/NAME.{ply,xyz} (and the reference) unless present; returns the PLY path."""
    dest = out / kind / f"{name}.ply"
    if dest.exists() and dest.with_suffix(".xyz").exists():
        return dest
    dest.parent.mkdir(parents=True, exist_ok=True)
    data = cgal_data()
    if kind == "building":
        pts = np.asarray(o3d.io.read_point_cloud(str(data / "points_3" / "building.ply")).points)
    elif kind == "indoor":
        pts = room_cloud(name, out, data)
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
        elif kind in ("uniform", "ramp", "range"):
            pts = scanner_cloud(kind, mesh, rng)
        elif kind == "1m-pd":
            o3d.utility.random.seed(7)
            pts = np.asarray(mesh.sample_points_poisson_disk(number_of_points=1_000_000, init_factor=3).points)
        else:
            raise SystemExit(f"clouds: unknown kind {kind!r}; kinds are {', '.join(KINDS)}")
    # float32 storage must not merge points: drop exact duplicates after rounding
    # (random samples can coincide after rounding; Poisson-disk ones cannot)
    random_kinds = ("1m", "uniform100k", *SCAN_KINDS)
    pts32 = np.unique(pts.astype(np.float32), axis=0) if kind in random_kinds else pts.astype(np.float32)
    write_ply(dest, pts32)
    write_xyz(dest.with_suffix(".xyz"), pts32)
    print(f"clouds: {kind}/{name}: {len(pts32)} points", file=sys.stderr)
    return dest


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--kinds", default="clean")
    ap.add_argument("--meshes", default=None, help="comma-separated subset of evaluation meshes")
    ap.add_argument("--rooms", type=int, default=2, help="rooms of the indoor kind")
    args = ap.parse_args()
    names = args.meshes.split(",") if args.meshes else eval_split()["meshes"]
    for kind in args.kinds.split(","):
        for name in names_of(kind, names, args.rooms):
            make(kind, name, args.out)


def names_of(kind: str, meshes: list[str], rooms: int) -> list[str]:
    """The clouds of a kind: building, room0..room{rooms-1} for indoor, else the given meshes."""
    if kind == "building":
        return ["building"]
    if kind == "indoor":
        return [f"room{i}" for i in range(rooms)]
    return meshes


if __name__ == "__main__":
    main()
