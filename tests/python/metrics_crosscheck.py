#!/usr/bin/env python3
"""Independent recomputation of circmesh's surface metrics from dumped samples.

Usage: metrics_crosscheck.py PRED.npy REF.npy
Each file is an (N, 6) float64 array: x y z nx ny nz, already in the evaluation frame
(reference bbox centred, diagonal 1). Prints the metrics as one JSON object.
Definitions follow DESIGN.md; this file deliberately shares no code with the Rust side.
"""
import json
import sys

import numpy as np
from scipy.spatial import cKDTree

F_THRESHOLD = 0.003
EDGE_RADIUS = 0.004
EDGE_MAX_DOT = 0.2
EF_THRESHOLD = 0.005


def one_way(src, dst):
    """Nearest-neighbour distances src -> dst and |n.n'| of the matched normals."""
    dist, idx = cKDTree(dst[:, :3]).query(src[:, :3], k=1)
    dots = np.abs(np.einsum("ij,ij->i", src[:, 3:], dst[idx, 3:])).clip(0.0, 1.0)
    return dist, dots


def f_score(p, r):
    return 2 * p * r / (p + r) if p + r > 0 else 0.0


def edge_samples(s):
    """Samples with another sample within EDGE_RADIUS whose normal has |n.n'| < EDGE_MAX_DOT."""
    pairs = cKDTree(s[:, :3]).query_pairs(EDGE_RADIUS, output_type="ndarray")
    mask = np.zeros(len(s), dtype=bool)
    if len(pairs):
        dots = np.abs(np.einsum("ij,ij->i", s[pairs[:, 0], 3:], s[pairs[:, 1], 3:]))
        sharp = pairs[dots < EDGE_MAX_DOT]
        mask[sharp[:, 0]] = True
        mask[sharp[:, 1]] = True
    return s[mask]


def metrics(pred, ref):
    d_pr, n_pr = one_way(pred, ref)
    d_rp, n_rp = one_way(ref, pred)
    precision = float(np.mean(d_pr < F_THRESHOLD))
    recall = float(np.mean(d_rp < F_THRESHOLD))
    deg = lambda d: np.degrees(np.arccos(d))
    out = {
        "cd1": (d_pr.mean() + d_rp.mean()) * 100,
        "cd2": (np.mean(d_pr**2) + np.mean(d_rp**2)) * 1e5,
        "f1": f_score(precision, recall),
        "precision": precision,
        "recall": recall,
        "nc": 0.5 * (n_pr.mean() + n_rp.mean()),
        "nr": 0.5 * (deg(n_pr).mean() + deg(n_rp).mean()),
    }
    pe, re = edge_samples(pred), edge_samples(ref)
    out["edge_samples_pred"] = len(pe)
    out["edge_samples_ref"] = len(re)
    if len(pe) and len(re):
        e_pr, _ = one_way(pe, re)
        e_rp, _ = one_way(re, pe)
        out["ecd1"] = (e_pr.mean() + e_rp.mean()) * 100
        out["ef1"] = f_score(float(np.mean(e_pr < EF_THRESHOLD)), float(np.mean(e_rp < EF_THRESHOLD)))
    else:
        out["ecd1"] = None
        out["ef1"] = None
    return {k: (float(v) if v is not None else None) for k, v in out.items()}


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    pred, ref = (np.load(p) for p in sys.argv[1:3])
    for a in (pred, ref):
        if a.ndim != 2 or a.shape[1] != 6:
            sys.exit(f"expected an (N, 6) array, got {a.shape}")
    print(json.dumps(metrics(pred, ref)))


if __name__ == "__main__":
    main()
