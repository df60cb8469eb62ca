"""Sampled clouds with restricted-Delaunay labels (issue 11), generated once and reused.

python -m circmesh_train.samples --config training/configs/v2.toml [--workers 1] [--only eval]

For every remeshed mesh of `data.out` (train: the `[training]` split of splits.toml plus the
generated shapes; eval: the `[evaluation]` split) and every kind of `samples.kinds`, draws
`samples.per_mesh` clouds (training: random parameters within the ranges below; evaluation: one
cloud per mesh at the fixed, hardest parameters), labels them with `labels.restricted_delaunay`
on the clean positions and measures the labels (`labels.label_quality`). Rooms for the indoor
kind are built from the training meshes (training rooms) or the evaluation meshes (evaluation
rooms). Output: `<samples.out>/{train,eval}/<kind>/<id>.npz` (points, clean, faces, fid, meta)
and `<samples.out>/quality.json` (label quality per split and kind).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from . import labels, rooms, samplers
from .config import load_config, repo_path
from .data import load_meshes, run_jobs
from .dataset import MeshItem

KINDS = ("uniform", "ramp", "blobs", "scanline", "range")
# evaluation parameters: the hardest end of each training range
EVAL_PARAMS = {"uniform": {}, "ramp": {"ratio": 8.0}, "blobs": {"ratio": 8.0}, "scanline": {"aniso": 4.0},
               "range": {"n_views": 6, "noise_rel": 0.1}, "indoor": {"step_deg": 1.5, "noise_rel": 0.1}}


def draw_params(kind: str, rng: np.random.Generator, scfg: dict) -> dict:
    """Random training parameters of a kind (ranges from the [samples] config)."""
    def u(key, lo, hi):
        return float(rng.uniform(*scfg.get(key, (lo, hi))))
    if kind == "uniform":
        return {}
    if kind in ("ramp", "blobs"):
        return {"ratio": u("ratio", 2.0, 8.0)}
    if kind == "scanline":
        return {"aniso": u("aniso", 2.5, 4.0)}
    if kind == "range":
        v = scfg.get("views", (3, 8))
        return {"n_views": int(rng.integers(v[0], v[1] + 1)), "noise_rel": u("range_noise", 0.0, 0.3)}
    if kind == "indoor":
        return {"step_deg": u("indoor_step_deg", 1.5, 2.5), "noise_rel": u("range_noise", 0.0, 0.3)}
    raise ValueError(f"unknown sampling kind {kind!r}")


def sample_cloud(kind: str, v, f, n: int, rng: np.random.Generator, params: dict) -> samplers.Cloud:
    if kind == "uniform":
        return samplers.uniform(v, f, n, rng)
    if kind == "ramp":
        return samplers.density_ramp(v, f, n, rng, params["ratio"])
    if kind == "blobs":
        return samplers.density_blobs(v, f, n, rng, params["ratio"])
    if kind == "scanline":
        return samplers.scan_lines(v, f, n, rng, params["aniso"])
    if kind == "range":
        return samplers.range_scan(v, f, rng, n, params["n_views"], params["noise_rel"])
    raise ValueError(f"unknown sampling kind {kind!r}")


def save_cloud(path: Path, cloud: samplers.Cloud, faces: np.ndarray, meta: dict):
    np.savez_compressed(path, points=cloud.points, clean=cloud.clean, faces=faces.astype(np.int32),
                        fid=cloud.fid.astype(np.int32), meta=json.dumps(meta))


def label_and_save(path: Path, cloud, v, f, meta: dict, rng, n_chamfer: int = 5000) -> dict:
    faces = labels.restricted_delaunay(cloud.clean, v, f, rng)
    q = labels.label_quality(cloud.clean, faces, v, f, n_chamfer=n_chamfer)
    meta = dict(meta, n_points=cloud.n, quality=q,
                **{k: x for k, x in cloud.meta.items() if isinstance(x, (int, float, str))})
    save_cloud(path, cloud, faces, meta)
    return q


def mesh_task(task: dict, out_dir: str, scfg: dict) -> int:
    """All kinds for one remeshed mesh (runs in a child process)."""
    z = np.load(task["path"])
    v, f = z["vertices"], z["faces"].astype(np.int64)
    n_done = 0
    for kind in task["kinds"]:
        (Path(out_dir) / kind).mkdir(parents=True, exist_ok=True)
        for j in range(task["per_mesh"]):
            rng = np.random.default_rng([*task["seed"], KINDS.index(kind), j])
            if task["eval"]:
                params, n = dict(EVAL_PARAMS[kind]), int(scfg.get("eval_n_points", 5000))
            else:
                params = draw_params(kind, rng, scfg)
                lo, hi = scfg.get("n_points", (2000, 8000))
                n = int(rng.integers(lo, hi + 1))
            cloud = sample_cloud(kind, v, f, n, rng, params)
            if cloud.n < 200:
                continue
            label_and_save(Path(out_dir) / kind / f"{task['id']}_{j}.npz", cloud, v, f,
                           {"kind": kind, "source": task["id"], "params": params}, rng)
            n_done += 1
    return n_done


def room_task(task: dict, out_dir: str, scfg: dict) -> int:
    rng = np.random.default_rng(task["seed"])
    pool = [(m["vertices"], m["faces"], Path(m["path"]).stem) for m in load_meshes(task["pool_dir"])]
    V, F, stations, info = rooms.room_scene(rng, pool)
    params = dict(EVAL_PARAMS["indoor"]) if task["eval"] else draw_params("indoor", rng, scfg)
    cloud = samplers.panoramic_scan(V, F, rng, stations, params["step_deg"], noise_rel=params["noise_rel"])
    (Path(out_dir) / "indoor").mkdir(parents=True, exist_ok=True)
    label_and_save(Path(out_dir) / "indoor" / f"{task['id']}.npz", cloud, V, F,
                   {"kind": "indoor", "source": task["id"], "params": params, "room": info,
                    "stations": stations.tolist()}, rng)
    return 1


def build_jobs(cfg: dict, only: str | None = None):
    scfg = cfg["samples"]
    seed = int(cfg.get("seed", 0))
    data = repo_path(cfg["data"]["out"])
    out = repo_path(scfg["out"])
    kinds = [k for k in scfg.get("kinds", KINDS) if k != "indoor"]
    mesh_jobs, room_jobs = [], []
    for split in ("train", "eval"):
        if only and split != only:
            continue
        od = out / split
        for i, p in enumerate(sorted((data / split).glob("*.npz"))):
            mesh_jobs.append(({"id": p.stem, "path": str(p), "kinds": kinds, "eval": split == "eval",
                               "per_mesh": 1 if split == "eval" else int(scfg.get("per_mesh", 1)),
                               "seed": [seed, 11 if split == "train" else 12, i]}, str(od)))
        n_rooms = int(scfg.get("n_rooms" if split == "train" else "n_eval_rooms", 0))
        for i in range(n_rooms):
            room_jobs.append(({"id": f"room{'' if split == 'train' else '_eval'}{i:03d}", "pool_dir": str(data / split), "eval": split == "eval",
                               "seed": [seed, 21 if split == "train" else 22, i]}, str(od)))
    return mesh_jobs, room_jobs


def quality_summary(out: Path) -> dict:
    """Mean label quality per split and kind over the stored clouds."""
    res = {}
    for split in ("train", "eval"):
        for kd in sorted((out / split).glob("*")) if (out / split).exists() else []:
            qs = [json.loads(str(np.load(p)["meta"]))["quality"] for p in sorted(kd.glob("*.npz"))]
            if qs:
                res.setdefault(split, {})[kd.name] = {
                    "clouds": len(qs), **{k: round(float(np.mean([q[k] for q in qs])), 5)
                                          for k in ("closed_fan", "has_triangle", "edge_manifold",
                                                    "boundary_edges", "chamfer_x100")}}
    return res


def load_sample_items(folder, kind: str | None = None) -> list[MeshItem]:
    """MeshItems (vertices: the points the network sees, faces: the labels) of <folder>/<kind>,
    or of every kind folder when kind is None; item.meta["kind"] names the kind."""
    folder = Path(folder)
    dirs = [folder / kind] if kind else sorted(d for d in folder.glob("*") if d.is_dir())
    items = []
    for d in dirs:
        for p in sorted(d.glob("*.npz")):
            z = np.load(p)
            meta = json.loads(str(z["meta"]))
            if z["faces"].shape[0]:
                items.append(MeshItem(z["points"], z["faces"].astype(np.int64), meta, weld=False))
    return items


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", required=True)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=180.0)
    ap.add_argument("--only", choices=["train", "eval"], help="generate one split only")
    a = ap.parse_args(argv)
    cfg = load_config(a.config)
    out = repo_path(cfg["samples"]["out"])
    t0 = time.time()
    mesh_jobs, room_jobs = build_jobs(cfg, a.only)
    # evaluation first (small), then training meshes with the rooms spread among them, so that
    # a pool still being written already holds every kind
    ev = [j for j in mesh_jobs + room_jobs if j[0]["eval"]]
    tr_m = [j for j in mesh_jobs if not j[0]["eval"]]
    tr_r = [j for j in room_jobs if not j[0]["eval"]]
    step = max(1, len(tr_m) // max(1, len(tr_r)))
    tr = []
    for i, j in enumerate(tr_m):
        tr.append(j)
        if i % step == 0 and tr_r:
            tr.append(tr_r.pop(0))
    tr += tr_r
    res = {}
    for jobs in (ev, tr):
        res.update(run_jobs(jobs, _dispatch, cfg["samples"], a.workers, a.timeout, desc="clouds"))
    summary = {"seconds": round(time.time() - t0, 1), "quality": quality_summary(out),
               "failed": {k: v[1] for k, v in res.items() if v[1]}}
    with open(out / "quality.json", "w") as fh:
        json.dump(summary, fh, indent=1)
    print(json.dumps(summary, indent=1))


def _dispatch(task: dict, out_dir: str, scfg: dict) -> int:
    return room_task(task, out_dir, scfg) if "pool_dir" in task else mesh_task(task, out_dir, scfg)


if __name__ == "__main__":
    main()
