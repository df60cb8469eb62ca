"""Validation on patches of the remeshed evaluation meshes (fixed subset of points)."""
from __future__ import annotations

import numpy as np
import torch

from .anchors import DEFAULT_GRID, AnchorGrid
from .dataset import MeshItem, make_patch_batch
from .decode import decode_patches, logit_threshold


class ValSet:
    """Fixed validation patches: n_points spread over the meshes (proportional to size, seeded)."""

    def __init__(self, items: list[MeshItem], n_points: int, seed: int = 1234, k: int = 50,
                 eta0: float = 0.01, grid: AnchorGrid = DEFAULT_GRID, min_angle=15.0, max_angle=150.0):
        if not items:
            raise ValueError("validation needs at least one evaluation mesh")
        rng = np.random.default_rng(seed)
        sizes = np.array([it.has_faces.shape[0] for it in items], float)
        per = np.maximum(1, np.round(n_points * sizes / sizes.sum())).astype(int)
        query = [np.sort(rng.choice(it.has_faces, size=min(int(n), it.has_faces.shape[0]), replace=False))
                 for it, n in zip(items, per)]
        self.items = items
        self.grid = grid
        self.batch = make_patch_batch(items, rng, None, 0, k, eta0, grid, min_angle, max_angle, query=query)
        self.n = self.batch["x"].shape[0]

    def evaluate(self, model: torch.nn.Module, threshold: float = 0.8, fit_tol: float = 0.2,
                 chunk: int = 500) -> dict:
        model.eval()
        logits, offsets = [], []
        with torch.no_grad():
            for s in range(0, self.n, chunk):
                lg, of = model(torch.from_numpy(self.batch["x"][s:s + chunk].astype(np.float32)))
                logits.append(lg.numpy())
                offsets.append(of.numpy())
        model.train()
        return self.metrics(np.concatenate(logits), np.concatenate(offsets), threshold, fit_tol)

    def metrics(self, logits, offsets, threshold=0.8, fit_tol=0.2) -> dict:
        b = self.batch
        sel = logits > logit_threshold(threshold)
        pos = b["occ"] > 0.5
        tp = int((sel & pos).sum())
        n_sel = int((sel & ~b["ignore"]).sum())
        out = {"cell_precision": tp / max(n_sel, 1), "cell_recall": tp / max(int(pos.sum()), 1)}
        base = 0
        gt_all = gt_nd = hit_all = hit_nd = 0
        ub_all = ub_nd = 0
        n_dec = n_dec_true = 0
        for it, det in zip(self.items, b["detail"]):
            n = det["query"].shape[0]
            rows = slice(base, base + n)
            tris, _, prow, _, _ = decode_patches(det["x"], det["idx"], det["query"], logits[rows],
                                                 offsets[rows], threshold, fit_tol, self.grid)
            base += n
            gt_faces = {tuple(f) for f in np.sort(it.faces, axis=1).tolist()}
            dec_sorted = np.sort(tris, axis=1)
            distinct = {tuple(t) for t in dec_sorted.tolist()}
            n_dec += len(distinct)
            n_dec_true += sum(1 for t in distinct if t in gt_faces)
            per_row = {}
            for r, t in zip(prow.tolist(), dec_sorted.tolist()):
                per_row.setdefault(r, set()).add(tuple(t))
            pr = det["pairs"]
            fsorted = np.sort(it.faces[pr["face"]], axis=1).tolist()
            reach = pr["in_range"] & pr["in_patch"]
            for r, f, deg, ok in zip(pr["row"].tolist(), fsorted, pr["degenerate"].tolist(), reach.tolist()):
                hit = tuple(f) in per_row.get(r, ())
                gt_all += 1
                hit_all += hit
                ub_all += ok
                if not deg:
                    gt_nd += 1
                    hit_nd += hit
                    ub_nd += ok
        out.update({
            "tri_recall": hit_all / max(gt_all, 1), "tri_recall_nondegenerate": hit_nd / max(gt_nd, 1),
            "tri_precision": n_dec_true / max(n_dec, 1),
            "upper_bound": ub_all / max(gt_all, 1), "upper_bound_nondegenerate": ub_nd / max(gt_nd, 1),
            "degenerate_share": 1 - gt_nd / max(gt_all, 1), "n_points": self.n, "n_gt_triangles": gt_all,
            "n_decoded_triangles": n_dec,
        })
        return out
