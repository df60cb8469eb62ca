"""Train CircNet.

python -m circmesh_train.train --config training/configs/v1.toml [--fresh]

Resumes from training/runs/<name>/last.pt when it exists (unless --fresh). Stops at
train.max_steps or after train.time_budget_min minutes of training (summed over resumes), then
runs the final validation, writes final.json and exports the ONNX model (train.export_path).
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import random
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from .anchors import DEFAULT_GRID
from .config import load_config, repo_path
from .data import load_meshes
from .dataset import MeshItem, make_patch_batch, to_torch
from .export import export, load_onnx, model_metadata
from .loss import circnet_loss
from .model import CircNet, ModelConfig, macs_per_patch, widen
from .validate import ValSet, kind_valsets


def seed_all(seed: int):
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def model_config(cfg: dict) -> ModelConfig:
    m = cfg.get("model", {})
    return ModelConfig(point=list(m.get("point", [32, 32, 32])), star_beta=int(m.get("star_beta", 16)),
                       global_=list(m.get("global", [512, 512])))


def load_items(folder) -> list[MeshItem]:
    return [MeshItem(m["vertices"], m["faces"], m["meta"]) for m in load_meshes(folder)
            if m["vertices"].shape[0] > 60]


def mixed_pools(cfg: dict, remeshed: list[MeshItem]) -> tuple[dict, np.ndarray | None]:
    """[mix] config: {kind: items} and the normalised shares ("remeshed": the vertex sets of the
    remeshed training meshes; other kinds: the clouds of <samples.out>/train/<kind>). Kinds
    without clouds yet are left out with a warning. ({}, None) without a [mix] section."""
    mix = cfg.get("mix")
    if not mix:
        return {}, None
    from .samples import load_sample_items
    root = repo_path(cfg["samples"]["out"]) / "train"
    pools = {}
    for kind, share in mix.items():
        if float(share) <= 0:
            continue
        its = remeshed if kind == "remeshed" else load_sample_items(root, kind)
        if its:
            pools[kind] = its
        else:
            print(f"warning: no training clouds of kind {kind!r} in {root}; left out of the mix", file=sys.stderr)
    if not pools:
        raise FileNotFoundError(f"no training items for any kind of [mix] under {root}")
    sh = np.array([float(mix[k]) for k in pools])
    print("mix: " + ", ".join(f"{k} {len(v)} items ({s:.2f})" for (k, v), s in zip(pools.items(), sh / sh.sum())),
          file=sys.stderr)
    return pools, sh / sh.sum()


def _append_csv(path: Path, row: dict):
    """Append a row; when the row brings new columns, rewrite the file with the wider header."""
    if path.exists():
        with open(path, newline="") as fh:
            r = csv.DictReader(fh)
            header = list(r.fieldnames or [])
            if any(k not in header for k in row):
                rows = list(r)
                header += [k for k in row if k not in header]
                with open(path, "w", newline="") as out:
                    w = csv.DictWriter(out, fieldnames=header)
                    w.writeheader()
                    w.writerows(rows)
        with open(path, "a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=header).writerow(row)
        return
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(row.keys()))
        w.writeheader()
        w.writerow(row)


def train(cfg: dict, fresh: bool = False, quiet: bool = False, data_dir=None, val_items=None) -> dict:
    tcfg, acfg, gcfg, vcfg = cfg["train"], cfg.get("augment", {}), cfg.get("gt", {}), cfg.get("val", {})
    name = cfg.get("name", "run")
    run_dir = repo_path(cfg.get("run_dir", f"training/runs/{name}"))
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(int(tcfg.get("threads", 2)))
    seed = int(cfg.get("seed", 0))
    seed_all(seed)
    data_root = Path(data_dir) if data_dir else repo_path(cfg["data"]["out"])
    items = load_items(data_root / "train")
    if not items:
        raise FileNotFoundError(f"no training meshes in {data_root / 'train'}: run circmesh_train.data first")
    pools, shares = mixed_pools(cfg, items)
    min_a, max_a = float(gcfg.get("min_angle", 15.0)), float(gcfg.get("max_angle", 150.0))
    if val_items is None:
        val_items = load_items(data_root / "eval")
    valset = ValSet(val_items, int(vcfg.get("n_points", 2000)), min_angle=min_a, max_angle=max_a) \
        if val_items else None
    kind_sets = kind_valsets(cfg, int(vcfg.get("n_points_per_kind", 600)), remeshed_points=0) \
        if pools and vcfg.get("kinds") else {}
    threshold = float(vcfg.get("threshold", 0.8))

    mcfg = model_config(cfg)
    model = CircNet(mcfg)
    opt = torch.optim.Adam(model.parameters(), lr=float(tcfg.get("lr", 1e-3)))
    every, gamma = int(tcfg.get("lr_decay_every", 3000)), float(tcfg.get("lr_decay", 0.5))
    warmup = int(tcfg.get("lr_warmup_steps", 0))
    floor = float(tcfg.get("lr_min", 0.0)) / float(tcfg.get("lr", 1e-3))
    if warmup > 0:  # linear warm-up, then the step decay down to lr_min (a warm start with fresh
        # Adam moments otherwise moves every weight by ~lr per step at first and wipes out what
        # it starts from)
        sched = torch.optim.lr_scheduler.LambdaLR(
            opt, lambda s: min(1.0, (s + 1) / warmup) * max(floor, gamma ** (s // every)))
    else:
        sched = torch.optim.lr_scheduler.StepLR(opt, step_size=every, gamma=gamma)
    rng = np.random.default_rng(seed)
    step, elapsed = 0, 0.0
    ck_path = run_dir / "last.pt"
    if fresh:
        for f in ("train.csv", "val.csv", "last.pt", "final.json"):
            (run_dir / f).unlink(missing_ok=True)
    if ck_path.exists():
        ck = torch.load(ck_path, map_location="cpu", weights_only=False)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        sched.load_state_dict(ck["sched"])
        step, elapsed = int(ck["step"]), float(ck["elapsed"])
        rng = np.random.default_rng()
        rng.bit_generator.state = ck["rng"]
        torch.set_rng_state(ck["torch_rng"])
        print(f"resumed {ck_path} at step {step} ({elapsed / 60:.1f} min)", file=sys.stderr)
    elif tcfg.get("init_onnx"):
        warm, _ = load_onnx(str(repo_path(tcfg["init_onnx"])))
        if warm.cfg.widths() != mcfg.widths():  # a wider config: start from the same function
            model.load_state_dict(widen(warm, mcfg, seed).state_dict())
            print(f"warm start from {tcfg['init_onnx']}, widened {warm.cfg.widths()} -> {mcfg.widths()} "
                  f"({macs_per_patch(mcfg) / macs_per_patch(warm.cfg):.2f} x the multiply-adds per patch)",
                  file=sys.stderr)
        else:
            model.load_state_dict(warm.state_dict())
            print(f"warm start from {tcfg['init_onnx']}", file=sys.stderr)

    def save(path=ck_path):
        tmp = str(path) + ".tmp"
        torch.save({"model": model.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(),
                    "step": step, "elapsed": elapsed, "rng": rng.bit_generator.state,
                    "torch_rng": torch.get_rng_state(), "model_config": mcfg.to_dict(),
                    "config": {k: v for k, v in cfg.items() if not k.startswith("_")}}, tmp)
        os.replace(tmp, path)

    def validate():
        if valset is None:
            return {}
        t = time.time()
        m = valset.evaluate(model, threshold)
        for kind, vs in kind_sets.items():
            km = vs.evaluate(model, threshold)
            m.update({f"{kind}.{k}": km[k] for k in ("tri_recall", "tri_precision", "cell_recall", "cell_precision")})
        m = {"step": step, "minutes": round(elapsed / 60, 2), **{k: round(v, 5) if isinstance(v, float) else v
                                                                  for k, v in m.items()}}
        if kind_sets:
            tqdm.write("  per kind (recall/precision): " + ", ".join(
                f"{kd} {m[kd + '.tri_recall']:.3f}/{m[kd + '.tri_precision']:.3f}" for kd in kind_sets))
        _append_csv(run_dir / "val.csv", m)
        tqdm.write(f"val step {step}: cell P {m['cell_precision']:.3f} R {m['cell_recall']:.3f} | tri R "
                   f"{m['tri_recall']:.3f} (non-degenerate {m['tri_recall_nondegenerate']:.3f}) P "
                   f"{m['tri_precision']:.3f} | upper bound {m['upper_bound']:.3f} ({time.time() - t:.0f} s)")
        return m

    budget = float(tcfg.get("time_budget_min", 45.0)) * 60
    max_steps = int(tcfg.get("max_steps", 10 ** 9))
    batch_size = int(tcfg.get("batch", 256))
    per_mesh = int(tcfg.get("patches_per_mesh", 128))
    n_mesh = max(1, batch_size // per_mesh)
    val_every = int(tcfg.get("val_every_steps", 600))
    ck_every = int(tcfg.get("checkpoint_every_steps", 300))
    neg_ratio = float(tcfg.get("neg_ratio", 20))
    bar = tqdm(total=max_steps if max_steps < 10 ** 8 else None, initial=step, desc=name, disable=quiet,
               mininterval=2.0)
    ema = None
    first_losses = []
    t_last = time.time()
    while step < max_steps and elapsed < budget:
        if pools:
            kinds = [list(pools)[i] for i in rng.choice(len(pools), size=n_mesh, p=shares)]
            chosen = [pools[kd][int(rng.integers(len(pools[kd])))] for kd in kinds]
            ac = [{**acfg, **cfg.get("augment_kind", {}).get(kd, {})} for kd in kinds]
        else:
            chosen = [items[i] for i in rng.choice(len(items), size=n_mesh, replace=False)]
            ac = acfg
        b = to_torch(make_patch_batch(chosen, rng, ac, per_mesh, min_angle=min_a, max_angle=max_a))
        logits, offsets = model.forward_train(b["patch"], b["pos_row"], b["pos_cell"])
        late = elapsed >= float(tcfg.get("late_after_min", 1e9)) * 60
        w_off = float(tcfg.get("w_off_late", 1.0) if late else tcfg.get("w_off", 1.0))
        loss, parts = circnet_loss(logits, offsets, b, neg_ratio, w_off=w_off, offsets_are_positive=True)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), float(tcfg.get("clip_grad", 5.0)))
        opt.step()
        sched.step()
        step += 1
        now = time.time()
        elapsed += now - t_last
        t_last = now
        ema = parts["loss"] if ema is None else 0.98 * ema + 0.02 * parts["loss"]
        if len(first_losses) < 20:
            first_losses.append(parts["loss"])
        bar.update(1)
        if step % int(tcfg.get("log_every_steps", 10)) == 0:
            bar.set_postfix(loss=f"{ema:.4f}", lr=f"{sched.get_last_lr()[0]:.1e}")
            _append_csv(run_dir / "train.csv", {"step": step, "minutes": round(elapsed / 60, 3),
                                                "lr": sched.get_last_lr()[0], "w_off": w_off,
                                                "loss_ema": round(ema, 5),
                                                **{k: (round(v, 5) if isinstance(v, float) else v)
                                                   for k, v in parts.items()}})
        if step % ck_every == 0:
            save()
        if step % val_every == 0:
            validate()
            t_last = time.time()  # validation time does not count against the training budget
    bar.close()
    save()
    final = validate()
    summary = {"steps": step, "train_minutes": round(elapsed / 60, 2), "final_loss_ema": ema,
               "first_losses_mean": float(np.mean(first_losses)) if first_losses else None,
               "n_train_meshes": len(items), "n_val_meshes": len(val_items or []),
               "validation": final, "threshold": threshold}
    with open(run_dir / "final.json", "w") as fh:
        json.dump(summary, fh, indent=1)
    if tcfg.get("export", False):
        out = repo_path(tcfg.get("export_path", f"models/circmesh-{name}.onnx"))
        out.parent.mkdir(parents=True, exist_ok=True)
        meta = model_metadata(mcfg, DEFAULT_GRID, threshold, training={
            "config": name, "seed": seed, "steps": step, "train_minutes": summary["train_minutes"],
            "n_train_meshes": len(items), "validation": final})
        export(model.eval(), str(out), meta)
        torch.save({"model": model.state_dict(), "model_config": mcfg.to_dict(), "metadata": meta},
                   run_dir / "final.pt")
        print(f"exported {out}", file=sys.stderr)
    summary["model"] = model  # not serialised; for callers and tests
    return summary


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", required=True)
    ap.add_argument("--fresh", action="store_true", help="ignore and remove an existing checkpoint")
    a = ap.parse_args(argv)
    s = train(load_config(a.config), fresh=a.fresh)
    print(json.dumps(s["validation"], indent=1))


if __name__ == "__main__":
    main()
