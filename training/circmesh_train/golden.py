"""Golden vectors for the Rust parity tests, produced through onnxruntime from an exported ONNX.

python -m circmesh_train.golden --model models/circmesh-v1.onnx --out tests/data/golden-v1.json
python -m circmesh_train.golden --model tests/data/random-model.onnx --out tests/data/golden-random.json \
    --threshold 0.5

The cloud is the vertex set of the CGAL evaluation mesh `fandisk`, centred and scaled into the unit
sphere, stored as float32 in tests/data/golden-cloud.ply; patches are computed from the f32 values
read back as f64, exactly as the Rust reader sees them.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import onnxruntime as ort

from .anchors import AnchorGrid
from .decode import decode_patches, decode_rule
from .export import read_metadata
from .geometry import normalise_shape
from .meshio import load_cgal_mesh, read_ply_points, write_ply_points
from .patches import build_patches


def f32list(a) -> list:
    a = np.asarray(a, dtype=np.float32)
    return [float(str(v)) for v in a.reshape(-1)]


def make_cloud(path: Path, mesh: str = "fandisk") -> np.ndarray:
    v, _ = load_cgal_mesh(mesh)
    v = normalise_shape(v).astype(np.float32)
    _, keep = np.unique(v, axis=0, return_index=True)
    v = v[np.sort(keep)]
    write_ply_points(path, v)
    return read_ply_points(path)


def run_model(model_path: str, patches: np.ndarray):
    sess = ort.InferenceSession(model_path, providers=["CPUExecutionProvider"])
    logits, offsets = sess.run(["logits", "offsets"], {"patch": patches.astype(np.float32)})
    return logits, offsets


def golden(model_path: str, out: str, cloud_path: str, n_patches: int = 64, threshold: float | None = None,
           seed: int = 0, mesh: str = "fandisk") -> dict:
    meta = read_metadata(model_path)
    grid = AnchorGrid.from_metadata(meta["anchors"])
    thr = float(meta["threshold"] if threshold is None else threshold)
    rule = decode_rule(meta)
    pts = make_cloud(Path(cloud_path), mesh)
    rng = np.random.default_rng(seed)
    query = np.sort(rng.choice(pts.shape[0], size=n_patches, replace=False))
    x, idx, scale, query = build_patches(pts, query, k=int(meta["k"]), eta0=float(meta["eta0"]))
    x32 = x.astype(np.float32)
    logits, offsets = run_model(model_path, x32)
    tris, conf, rows, cells, ss = decode_patches(x, idx, query, logits, offsets, thr, rule, grid)
    thr_logit = float(np.log(thr / (1 - thr)))
    recs = []
    for r in range(n_patches):
        sel = np.flatnonzero(logits[r] > thr_logit)
        m = rows == r
        recs.append({
            "index": int(query[r]),
            "p": [float(c) for c in pts[query[r]]],
            "neighbour_indices": [int(i) for i in idx[r]],
            "neighbours": [[float(c) for c in pts[j]] for j in idx[r]],
            "scale": float(scale[r]),
            "patch": [f32list(row) for row in x32[r]],
            "logits": f32list(logits[r]),
            "selected_cells": [int(t) for t in sel],
            "selected_offsets": [[f32list(o) for o in offsets[r, t]] for t in sel],
            "triangles": [[int(a) for a in tri] for tri in tris[m]],
            "triangle_confidence": [float(c) for c in conf[m]],
            "triangle_cell": [int(t) for t in cells[m]],
            "triangle_s": [int(s) for s in ss[m]],
        })
    doc = {
        "model": Path(model_path).name, "cloud": Path(cloud_path).name, "source_mesh": mesh,
        "n_points": int(pts.shape[0]), "k": int(meta["k"]), "eta0": float(meta["eta0"]),
        "threshold": thr, "decode": rule, "n_cells": grid.n_cells, "s": int(meta["s"]),
        "notes": "neighbours/p: f64 read back from the f32 PLY; patch: f32 network input (x_k = (q_k - p) * "
                 "(eta0/d0) in f64 then cast); logits/offsets from onnxruntime (f32); triangles decoded in f64 "
                 "from the f64 patch rows, ordered by (patch, cell, s); selected_offsets[i] are the S x 3 "
                 "offsets of selected_cells[i] (rho, theta, phi).",
        "patches": recs,
    }
    with open(out, "w") as fh:
        json.dump(doc, fh, separators=(",", ":"))
    return doc


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--cloud", default=None, help="PLY to write (default: golden-cloud.ply next to --out)")
    ap.add_argument("--patches", type=int, default=64)
    ap.add_argument("--threshold", type=float, default=None, help="override the model's threshold")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    cloud = a.cloud or str(Path(a.out).with_name("golden-cloud.ply"))
    doc = golden(a.model, a.out, cloud, a.patches, a.threshold, a.seed)
    n_sel = sum(len(p["selected_cells"]) for p in doc["patches"])
    n_tri = sum(len(p["triangles"]) for p in doc["patches"])
    print(f"wrote {a.out}: {len(doc['patches'])} patches, {n_sel} selected cells, {n_tri} triangles; cloud {cloud}")


if __name__ == "__main__":
    main()
