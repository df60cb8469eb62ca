"""Validation on patches of the remeshed evaluation meshes (fixed subset of points)."""
from __future__ import annotations

import numpy as np
import torch

from .anchors import DEFAULT_GRID, AnchorGrid
from .config import repo_path
from .dataset import MeshItem, make_patch_batch
from .decode import decode_patches, logit_threshold
from .export import load_onnx
from .model import CircNet, ModelConfig
from .samplers import add_noise, outlier_points


class ValSet:
    """Fixed validation patches: n_points spread over the meshes (proportional to size, seeded)."""

    def __init__(self, items: list[MeshItem], n_points: int, seed: int = 1234, k: int = 50,
                 eta0: float = 0.01, grid: AnchorGrid = DEFAULT_GRID, min_angle=15.0, max_angle=150.0):
        if not items:
            raise ValueError("validation needs at least one evaluation mesh")
        rng = np.random.default_rng(seed)
        sizes = np.array([getattr(it, "query_pool", it.has_faces).shape[0] for it in items], float)
        per = np.maximum(1, np.round(n_points * sizes / sizes.sum())).astype(int)
        pools = [getattr(it, "query_pool", it.has_faces) for it in items]
        query = [np.sort(rng.choice(p, size=min(int(n), p.shape[0]), replace=False)) for p, n in zip(pools, per)]
        self.items = items
        self.grid = grid
        self.batch = make_patch_batch(items, rng, None, 0, k, eta0, grid, min_angle, max_angle, query=query)
        self.n = self.batch["x"].shape[0]

    def predict(self, model: torch.nn.Module, chunk: int = 500):
        """(logits [n, T], offsets [n, T, S, 3]) of the model on the fixed patches."""
        model.eval()
        logits, offsets = [], []
        with torch.no_grad():
            for s in range(0, self.n, chunk):
                lg, of = model(torch.from_numpy(self.batch["x"][s:s + chunk].astype(np.float32)))
                logits.append(lg.numpy())
                offsets.append(of.numpy())
        model.train()
        return np.concatenate(logits), np.concatenate(offsets)

    def evaluate(self, model: torch.nn.Module, threshold: float = 0.8, rule: dict | None = None,
                 chunk: int = 500) -> dict:
        return self.metrics(*self.predict(model, chunk), threshold, rule)

    def metrics(self, logits, offsets, threshold=0.8, rule=None) -> dict:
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
                                                 offsets[rows], threshold, rule, self.grid)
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


# ---------------------------------------------------------------- per sampling kind (issue 11)
DERIVED_KINDS = {"noise": 0.2, "outliers": 0.02}  # from the uniform clouds: noise sigma / outlier share


def derived_items(uniform_items: list[MeshItem], kind: str, seed: int = 4321) -> list[MeshItem]:
    """Fixed variants of the uniform evaluation clouds: 'noise' (isotropic, sigma 0.2 x spacing;
    labels of the clean points) and 'outliers' (2 % outliers, which are queries too)."""
    rng = np.random.default_rng(seed)
    out = []
    for it in uniform_items:
        if kind == "noise":
            v, _ = add_noise(it.verts, rng, DERIVED_KINDS["noise"])
            out.append(MeshItem(v, it.faces, dict(it.meta, kind=kind), weld=False))
        elif kind == "outliers":
            extra = outlier_points(it.verts, rng, DERIVED_KINDS["outliers"])
            m = MeshItem(np.concatenate([it.verts, extra]), it.faces, dict(it.meta, kind=kind), weld=False)
            m.query_pool = np.concatenate([m.has_faces, np.arange(it.verts.shape[0], m.verts.shape[0])])
            out.append(m)
        else:
            raise ValueError(kind)
    return out


def kind_valsets(cfg: dict, n_points: int, kinds=None, remeshed_points: int | None = None) -> dict:
    """{kind: ValSet} on the evaluation meshes only: 'remeshed' (v1's validation patches of the
    remeshed evaluation meshes) and each sampled kind of val.kinds (clouds of samples.out/eval)."""
    from .samples import load_sample_items
    from .train import load_items
    gcfg, vcfg = cfg.get("gt", {}), cfg.get("val", {})
    ga = {"min_angle": float(gcfg.get("min_angle", 15.0)), "max_angle": float(gcfg.get("max_angle", 150.0))}
    kinds = list(vcfg.get("kinds", [])) if kinds is None else list(kinds)
    out = {}
    if remeshed_points is None or remeshed_points > 0:
        ev = load_items(repo_path(cfg["data"]["out"]) / "eval")
        out["remeshed"] = ValSet(ev, remeshed_points or int(vcfg.get("n_points", 2000)), **ga)
    root = repo_path(cfg["samples"]["out"]) / "eval"
    for kind in kinds:
        if kind in DERIVED_KINDS:
            items = derived_items(load_sample_items(root, "uniform"), kind)
        else:
            items = load_sample_items(root, kind)
        if items:
            out[kind] = ValSet(items, n_points, **ga)
    return out


def evaluate_kinds(model, valsets: dict, threshold: float = 0.8, sweep=()) -> dict:
    """{kind: metrics at threshold}; with `sweep`, each kind also gets {"sweep": {t: (recall,
    precision)}} for those thresholds (one forward pass per kind)."""
    out = {}
    for kind, vs in valsets.items():
        lg, of = vs.predict(model)
        out[kind] = vs.metrics(lg, of, threshold)
        if sweep:
            out[kind]["sweep"] = {}
            for t in sweep:
                m = vs.metrics(lg, of, t)
                out[kind]["sweep"][str(t)] = (round(m["tri_recall"], 4), round(m["tri_precision"], 4))
    return out


def load_any(path: str):
    """A CircNet from an exported .onnx or a training checkpoint (.pt)."""
    if str(path).endswith(".onnx"):
        return load_onnx(path)[0]
    ck = torch.load(path, map_location="cpu", weights_only=False)
    model = CircNet(ModelConfig.from_dict(ck["model_config"]))
    model.load_state_dict(ck["model"])
    return model.eval()


def beats(new: dict, ref: dict, keep: str = "remeshed", tol: float = 0.01) -> tuple[bool, list]:
    """new beats ref: better triangle recall and precision on every kind but `keep`, and on
    `keep` neither is below (1 - tol) x ref's. Returns (verdict, reasons against)."""
    why = []
    for kind in ref:
        if kind not in new:
            why.append(f"{kind}: not measured")
            continue
        for m in ("tri_recall", "tri_precision"):
            a, b = new[kind][m], ref[kind][m]
            if kind == keep and a < b * (1 - tol):
                why.append(f"{kind} {m} {a:.4f} < {1 - tol:g} x {b:.4f}")
            elif kind != keep and a <= b:
                why.append(f"{kind} {m} {a:.4f} <= {b:.4f}")
    return not why, why


def improves(new: dict, prev: dict, tol: float = 0.01) -> tuple[bool, list]:
    """A training piece's checkpoint improves on the previous resume point: the sum of triangle
    recall + precision over the kinds is higher, and no kind's recall or precision is more than
    `tol` (absolute) below the previous one's. Returns (verdict, reasons against)."""
    kinds = [k for k in prev if k in new]
    why = [f"{k}: not measured" for k in prev if k not in new]
    for k in kinds:
        for m in ("tri_recall", "tri_precision"):
            if new[k][m] < prev[k][m] - tol:
                why.append(f"{k} {m} {new[k][m]:.4f} < {prev[k][m]:.4f} - {tol:g}")
    total_new = sum(new[k]["tri_recall"] + new[k]["tri_precision"] for k in kinds)
    total_prev = sum(prev[k]["tri_recall"] + prev[k]["tri_precision"] for k in kinds)
    if total_new <= total_prev:
        why.append(f"sum of recall + precision {total_new:.4f} <= {total_prev:.4f}")
    return not why, why


def export_checkpoint(checkpoint: str, cfg: dict, results: dict, threshold: float, out: str,
                      max_bytes: int = 16 * 2 ** 20):
    """Export a training checkpoint with the exporter of export.py; its per-kind validation goes
    into the metadata (training.validation). Refuses a file over max_bytes. Returns the path."""
    from pathlib import Path

    from .export import export, model_metadata
    ck = torch.load(checkpoint, map_location="cpu", weights_only=False)
    model = CircNet(ModelConfig.from_dict(ck["model_config"]))
    model.load_state_dict(ck["model"])
    meta = model_metadata(model.cfg, DEFAULT_GRID, threshold, training={
        "config": cfg.get("name"), "seed": int(cfg.get("seed", 0)), "steps": int(ck["step"]),
        "train_minutes": round(float(ck["elapsed"]) / 60, 2), "warm_start": cfg["train"].get("init_onnx"),
        "validation": {k: {m: round(float(v[m]), 5) for m in ("tri_recall", "tri_precision", "cell_recall",
                                                               "cell_precision")} for k, v in results.items()}})
    tmp = Path(out + ".tmp")
    export(model.eval(), str(tmp), meta)
    if tmp.stat().st_size > max_bytes:
        tmp.unlink()
        raise ValueError(f"{out}: the model is over {max_bytes} bytes")
    tmp.replace(out)
    return Path(out)


def main(argv=None):
    import argparse
    import json
    import sys
    import time

    from .config import load_config
    ap = argparse.ArgumentParser(description="Per-kind triangle recall/precision of v1 and a checkpoint on "
                                 "the same evaluation patches; --export writes the checkpoint as ONNX "
                                 "when it beats the reference.")
    ap.add_argument("--config", default="training/configs/v2.toml")
    ap.add_argument("--reference", default="models/circmesh-v1.onnx")
    ap.add_argument("--checkpoint", help=".pt or .onnx to compare with the reference")
    ap.add_argument("--previous", help="the previous resume point (.onnx/.pt): is the checkpoint better?")
    ap.add_argument("--export-resume", help="write the checkpoint here (ONNX) if it improves on --previous")
    ap.add_argument("--n-points", type=int, default=None, help="points per kind (default: val.n_points)")
    ap.add_argument("--export", help="write the checkpoint here (ONNX) if it beats the reference")
    ap.add_argument("--json", help="write the numbers here")
    ap.add_argument("--sweep", type=float, nargs="*", default=(),
                    help="also print recall/precision at these thresholds")
    a = ap.parse_args(argv)
    cfg = load_config(repo_path(a.config))
    thr = float(cfg.get("val", {}).get("threshold", 0.8))
    torch.set_num_threads(1)
    n = a.n_points or int(cfg.get("val", {}).get("n_points", 2000))
    t0 = time.time()
    vs = kind_valsets(cfg, n, remeshed_points=n)
    models = {"reference": load_any(str(repo_path(a.reference)))}
    if a.checkpoint:
        models["checkpoint"] = load_any(str(repo_path(a.checkpoint)))
    if a.previous:
        models["previous"] = load_any(str(repo_path(a.previous)))
    res = {name: evaluate_kinds(m, vs, thr, a.sweep) for name, m in models.items()}
    print(f"{'kind':10s} {'points':>6s} | " + " | ".join(f"{name:>22s}" for name in res), file=sys.stderr)
    print(f"{'':10s} {'':>6s} | " + " | ".join(f"{'recall':>10s} {'precision':>11s}" for _ in res))
    for kind in vs:
        row = " | ".join(f"{r[kind]['tri_recall']:10.4f} {r[kind]['tri_precision']:11.4f}" for r in res.values())
        print(f"{kind:10s} {vs[kind].n:6d} | {row}")
    print(f"({time.time() - t0:.0f} s, threshold {thr})")
    for t in a.sweep:
        print(f"threshold {t}: " + " | ".join(
            f"{name} " + ", ".join(f"{kd} {r[kd]['sweep'][str(t)][0]:.3f}/{r[kd]['sweep'][str(t)][1]:.3f}" for kd in vs)
            for name, r in res.items()))
    out = {"threshold": thr, "n_points": n, "models": {k: str(v) for k, v in
                                                       (("reference", a.reference), ("checkpoint", a.checkpoint),
                                                        ("previous", a.previous)) if v},
           "results": res}
    if a.checkpoint:
        ok, why = beats(res["checkpoint"], res["reference"])
        out["beats_reference"], out["against"] = ok, why
        print("checkpoint beats the reference" if ok else "checkpoint does not beat the reference: " + "; ".join(why))
        if a.export and ok:
            if not str(a.checkpoint).endswith(".pt"):
                sys.exit("--export needs a .pt checkpoint")
            path = export_checkpoint(str(repo_path(a.checkpoint)), cfg, res["checkpoint"], thr,
                                     str(repo_path(a.export)))
            print(f"exported {a.export} ({path.stat().st_size / 2 ** 20:.1f} MiB)")
    if a.checkpoint and a.previous:
        ok, why = improves(res["checkpoint"], res["previous"])
        out["improves_previous"], out["against_previous"] = ok, why
        print("checkpoint improves on the previous resume point" if ok else
              "checkpoint does not improve on the previous resume point: " + "; ".join(why))
        if a.export_resume and ok:
            if not str(a.checkpoint).endswith(".pt"):
                sys.exit("--export-resume needs a .pt checkpoint")
            path = export_checkpoint(str(repo_path(a.checkpoint)), cfg, res["checkpoint"], thr,
                                     str(repo_path(a.export_resume)))
            print(f"exported {a.export_resume} ({path.stat().st_size / 2 ** 20:.1f} MiB)")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
