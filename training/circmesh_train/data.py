"""Training/evaluation mesh generation.

python -m circmesh_train.data --config training/configs/v1.toml

Shapes (CAD solids, organic blobs, open surfaces, the CGAL training-split meshes) are normalised
into the unit sphere and remeshed with gpytoolbox.remesh_botsch at several target edge lengths,
plus non-uniform variants (uniform remeshing in a radially warped space, mapped back). The CGAL
evaluation-split meshes are remeshed once into <out>/eval. Every shape runs in its own forked
process with a timeout, so a crash or a stall in the remesher skips that shape with a warning.
"""
from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import queue
import sys
import time
import warnings
from pathlib import Path

import gpytoolbox as gpy
import numpy as np
from tqdm import tqdm

from .config import load_config, load_splits, repo_path
from .geometry import normalise_shape
from .meshio import load_cgal_mesh
from .shapes import cad_shape, open_shape, organic_shape


def mesh_area(v, f):
    return 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum()


def h_for_vertices(v, f, n):
    return math.sqrt(2.0 * mesh_area(v, f) / (math.sqrt(3.0) * n))


def clean(v, f):
    """Merge duplicate vertices, drop zero-area/duplicate faces and unreferenced vertices."""
    f = np.asarray(f, np.int64)
    _, first, inv = np.unique(v, axis=0, return_index=True, return_inverse=True)
    if first.shape[0] != v.shape[0]:
        f = first[inv.reshape(-1)][f]
        f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
        _, keep = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
        f = f[np.sort(keep)]
    a = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    f = f[a > 1e-14]
    used = np.unique(f)
    remap = -np.ones(v.shape[0], np.int64)
    remap[used] = np.arange(used.shape[0])
    return v[used], remap[f]


def remesh(v, f, h, iters, features):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        u, g = gpy.remesh_botsch(np.ascontiguousarray(v, np.float64), np.ascontiguousarray(f, np.int32),
                                 iters, float(h), True, detect_feature_edges=features,
                                 feature_dihedral_threshold=40.0)
    return clean(np.asarray(u, np.float64), np.asarray(g, np.int64))


class RadialWarp:
    """x' = c + (x - c) * s(r), s(r) = ((r + r0) / (rmax + r0))^(gamma - 1): edge lengths vary ~2-3x."""

    def __init__(self, v, rng):
        self.c = v[rng.integers(v.shape[0])] + rng.normal(scale=0.1, size=3)
        r = np.linalg.norm(v - self.c, axis=1)
        self.rmax = r.max() * 1.5
        self.r0 = 0.3 * self.rmax
        self.gamma = rng.uniform(1.5, 2.0)
        self.tab_r = np.linspace(0, self.rmax * 2, 20001)
        self.tab_rw = self.tab_r * self._s(self.tab_r)

    def _s(self, r):
        return ((r + self.r0) / (self.rmax + self.r0)) ** (self.gamma - 1)

    def forward(self, v):
        d = v - self.c
        r = np.linalg.norm(d, axis=1)
        return self.c + d * self._s(r)[:, None]

    def inverse(self, w):
        d = w - self.c
        rw = np.linalg.norm(d, axis=1)
        r = np.interp(rw, self.tab_rw, self.tab_r)
        with np.errstate(invalid="ignore", divide="ignore"):
            fac = np.where(rw > 0, r / rw, 1.0)
        return self.c + d * fac[:, None]


def _save(path: Path, v, f, meta):
    np.savez_compressed(path, vertices=v.astype(np.float64), faces=f.astype(np.int32),
                        meta=json.dumps(meta))


def make_variants(v, f, rng, levels, n_uniform, n_nonuniform, iters, features, vmin, vmax):
    """Remeshed variants: list of (V, F, info)."""
    out = []
    lv = list(rng.permutation(levels))
    plan = [(lv[i % len(lv)], False) for i in range(n_uniform)] + \
        [(lv[(n_uniform + i) % len(lv)], True) for i in range(n_nonuniform)]
    for n_target, nonuni in plan:
        n_target = int(n_target * rng.uniform(0.85, 1.15))
        if nonuni:
            w = RadialWarp(v, rng)
            vw = w.forward(v)
            u, g = remesh(vw, f, h_for_vertices(vw, f, n_target), iters, features)
            u = w.inverse(u)
            u, g = clean(u, g)
        else:
            u, g = remesh(v, f, h_for_vertices(v, f, n_target), iters, features)
        if not (vmin <= u.shape[0] <= vmax):
            print(f"warning: variant with {u.shape[0]} vertices outside [{vmin}, {vmax}], skipped",
                  file=sys.stderr)
            continue
        out.append((u, g, {"target_vertices": n_target, "nonuniform": bool(nonuni)}))
    return out


def run_task(task: dict, out_dir: str, dcfg: dict):
    """Generate one shape and its variants; writes npz files. Runs in a child process."""
    rng = np.random.default_rng(task["seed"])
    levels = dcfg["vertex_levels"]
    iters = int(dcfg.get("remesh_iters", 8))
    nu, nn = int(dcfg.get("n_uniform", 2)), int(dcfg.get("n_nonuniform", 1))
    vmin, vmax = int(dcfg.get("min_vertices", 800)), int(dcfg.get("max_vertices", 9000))
    kind = task["kind"]
    variants = []
    if kind == "open":
        # open surfaces keep their boundary vertices: generate one grid per resolution
        for i, n_target in enumerate(rng.permutation(levels)[: nu + nn]):
            sub = np.random.default_rng([task["seed"], 7])  # same shape family parameters
            v0, f0, _, name = open_shape(sub, 1.0)
            r = np.linalg.norm(v0 - (v0.min(0) + v0.max(0)) / 2, axis=1).max()
            h = h_for_vertices(v0 / r, f0, int(n_target)) * r
            sub = np.random.default_rng([task["seed"], 7])
            v0, f0, _, name = open_shape(sub, h)
            v0 = normalise_shape(v0)
            nonuni = i >= nu
            if nonuni:
                w = RadialWarp(v0, rng)
                vw = w.forward(v0)
                u, g = remesh(vw, f0, h_for_vertices(vw, f0, int(n_target)), iters, True)
                u, g = clean(w.inverse(u), g)
            else:
                u, g = remesh(v0, f0, h / r, iters, True)
            if vmin <= u.shape[0] <= vmax:
                variants.append((u, g, {"target_vertices": int(n_target), "nonuniform": bool(nonuni)}))
        task["name"] = name
    else:
        if kind == "cad":
            v0, f0, _, name = cad_shape(rng)
            feats = True
        elif kind == "organic":
            v0, f0, _, name = organic_shape(rng)
            feats = False
        elif kind in ("cgal", "eval"):
            v0, f0 = load_cgal_mesh(task["name"])
            name = task["name"]
            feats = True
        else:
            raise ValueError(kind)
        task["name"] = name
        v0 = normalise_shape(v0)
        if kind == "eval":
            lv = dcfg.get("eval_vertices", 4000)
            u, g = remesh(v0, f0, h_for_vertices(v0, f0, lv), iters, True)
            variants = [(u, g, {"target_vertices": lv, "nonuniform": False})]
        else:
            variants = make_variants(v0, f0, rng, levels, nu, nn, iters, feats, vmin, vmax)
    for j, (u, g, info) in enumerate(variants):
        meta = dict(task, **info, n_vertices=int(u.shape[0]), n_faces=int(g.shape[0]))
        _save(Path(out_dir) / f"{task['id']}_{j}.npz", u, g, meta)
    return len(variants)


def _child(fn, task, out_dir, dcfg, q):
    try:
        n = fn(task, out_dir, dcfg)
        q.put((task["id"], n, None))
    except Exception as e:  # noqa: BLE001 - any failure is reported to the parent, which skips the shape
        q.put((task["id"], 0, f"{type(e).__name__}: {e}"))


def build_tasks(cfg: dict) -> tuple[list, list]:
    d = cfg["data"]
    seed = int(cfg.get("seed", 0))
    splits = load_splits(repo_path(d.get("splits", "training/splits.toml")))
    tasks = []
    for kind, key in (("cad", "n_cad"), ("organic", "n_organic"), ("open", "n_open")):
        for i in range(int(d.get(key, 0))):
            tasks.append({"id": f"{kind}{i:03d}", "kind": kind, "seed": [seed, hash_kind(kind), i]})
    if d.get("cgal", True):
        for i, name in enumerate(splits["training"]["meshes"]):
            tasks.append({"id": f"cgal_{name}", "kind": "cgal", "name": name, "seed": [seed, 99, i]})
    ev = []
    if d.get("eval", True):
        for i, name in enumerate(splits["evaluation"]["meshes"]):
            ev.append({"id": f"eval_{name}", "kind": "eval", "name": name, "seed": [seed, 98, i]})
    return tasks, ev


def hash_kind(kind: str) -> int:
    return {"cad": 1, "organic": 2, "open": 3}[kind]


def run_jobs(jobs: list, fn, dcfg: dict, workers: int = 2, timeout: float = 60.0, quiet: bool = False,
             desc: str = "shapes") -> dict:
    """Run fn(task, out_dir, dcfg) -> count for each (task, out_dir) in its own forked process,
    `workers` at a time; a task that raises, dies or runs past `timeout` seconds is skipped
    with a warning. Returns {task id: (count, error or None)}."""
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    running = {}
    results = {}
    bar = tqdm(total=len(jobs), desc=desc, disable=quiet)
    pending = list(jobs)
    while pending or running:
        while pending and len(running) < workers:
            task, od = pending.pop(0)
            p = ctx.Process(target=_child, args=(fn, task, od, dcfg, q), daemon=True)
            p.start()
            running[task["id"]] = (p, time.time())
        try:
            tid, n, err = q.get(timeout=0.2)
            results[tid] = (n, err)
        except queue.Empty:
            pass
        for tid, (p, ts) in list(running.items()):
            if tid in results:
                p.join(timeout=5)
                del running[tid]
                bar.update(1)
                if results[tid][1]:
                    tqdm.write(f"warning: {tid} skipped: {results[tid][1]}")
            elif not p.is_alive():
                p.join()
                results[tid] = (0, f"process died (exit code {p.exitcode})")
                tqdm.write(f"warning: {tid} skipped: {results[tid][1]}")
                del running[tid]
                bar.update(1)
            elif time.time() - ts > timeout:
                p.kill()
                p.join()
                results[tid] = (0, f"timeout after {timeout:.0f} s")
                tqdm.write(f"warning: {tid} skipped: {results[tid][1]}")
                del running[tid]
                bar.update(1)
    bar.close()
    return results


def generate(cfg: dict, workers: int = 2, timeout: float = 60.0, quiet: bool = False) -> dict:
    d = cfg["data"]
    out = repo_path(d["out"])
    (out / "train").mkdir(parents=True, exist_ok=True)
    (out / "eval").mkdir(parents=True, exist_ok=True)
    tasks, ev = build_tasks(cfg)
    jobs = [(t, str(out / "train")) for t in tasks] + [(t, str(out / "eval")) for t in ev]
    t0 = time.time()
    results = run_jobs(jobs, run_task, d, workers, timeout, quiet)
    summary = {"seconds": round(time.time() - t0, 1), "tasks": {k: {"variants": v[0], "error": v[1]}
                                                                 for k, v in sorted(results.items())}}
    with open(out / "summary.json", "w") as fh:
        json.dump(summary, fh, indent=1)
    return summary


def load_meshes(folder) -> list[dict]:
    """All npz meshes of a folder: dicts with vertices, faces, meta."""
    out = []
    for p in sorted(Path(folder).glob("*.npz")):
        z = np.load(p)
        out.append({"path": str(p), "vertices": z["vertices"], "faces": z["faces"].astype(np.int64),
                    "meta": json.loads(str(z["meta"]))})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", required=True)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds per shape before it is skipped")
    a = ap.parse_args(argv)
    cfg = load_config(a.config)
    s = generate(cfg, a.workers, a.timeout)
    ok = [k for k, v in s["tasks"].items() if v["variants"] > 0]
    nv = sum(v["variants"] for v in s["tasks"].values())
    print(f"{len(ok)}/{len(s['tasks'])} shapes, {nv} meshes in {s['seconds']} s -> {repo_path(cfg['data']['out'])}")


if __name__ == "__main__":
    main()
