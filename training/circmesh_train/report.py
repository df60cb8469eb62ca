"""Plot loss and validation curves of a run.

python -m circmesh_train.report --run training/runs/v1 --out training/report/curves.png
python -m circmesh_train.report --run training/runs/v2 --table      # per-kind validation rows
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def _read(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path) as fh:
        return [{k: float(v) for k, v in r.items() if v not in (None, "")} for r in csv.DictReader(fh)]


def plot(run: Path, out: Path):
    tr, va = _read(run / "train.csv"), _read(run / "val.csv")
    if not tr:
        raise FileNotFoundError(f"{run / 'train.csv'} is missing or empty")
    kinds = sorted({k.split(".")[0] for r in va for k in r if k.endswith(".tri_recall")})
    fig, ax = plt.subplots(1, 3 if kinds else 2, figsize=(15 if kinds else 10, 3.6), dpi=90)
    s = [r["step"] for r in tr]
    ax[0].plot(s, [r["loss_ema"] for r in tr], label="total (EMA)")
    ax[0].plot(s, [r["bce_pos"] for r in tr], alpha=0.4, lw=0.7, label="BCE positives")
    ax[0].plot(s, [r["bce_neg"] for r in tr], alpha=0.4, lw=0.7, label="BCE hard negatives")
    ax[0].plot(s, [r["offset"] for r in tr], alpha=0.4, lw=0.7, label="offset smooth-L1")
    ax[0].set_yscale("log")
    ax[0].set_xlabel("step")
    ax[0].set_title("training loss")
    ax[0].legend(fontsize=7)
    if va:
        vs = [r["step"] for r in va]
        for key, lab in (("tri_recall", "triangle recall"), ("tri_precision", "triangle precision"),
                         ("cell_recall", "cell recall"), ("cell_precision", "cell precision"),
                         ("upper_bound", "upper bound")):
            ax[1].plot(vs, [r[key] for r in va], marker="o", ms=3, label=lab,
                       ls="--" if key == "upper_bound" else "-")
        ax[1].set_ylim(0, 1.01)
        ax[1].set_xlabel("step")
        ax[1].set_title("validation (evaluation meshes, threshold 0.8)")
        ax[1].legend(fontsize=7)
    if kinds:  # per sampling kind (v2): recall solid, precision dashed, one colour per kind
        vs = [r["step"] for r in va]
        for i, kd in enumerate(["remeshed", *kinds]):
            pre = "" if kd == "remeshed" else kd + "."
            col = f"C{i % 10}"
            ax[2].plot(vs, [r.get(pre + "tri_recall", float("nan")) for r in va], color=col, marker="o", ms=2,
                       label=kd)
            ax[2].plot(vs, [r.get(pre + "tri_precision", float("nan")) for r in va], color=col, ls="--", lw=0.8)
        ax[2].set_ylim(0, 1.01)
        ax[2].set_xlabel("step")
        ax[2].set_title("per kind: triangle recall (solid), precision (dashed)")
        ax[2].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)


def table(run: Path) -> str:
    """The validation rows as text: step, training minutes, then recall/precision per kind."""
    va = _read(run / "val.csv")
    kinds = sorted({k.split(".")[0] for r in va for k in r if k.endswith(".tri_recall")})
    head = f"{'step':>7s} {'min':>6s} " + " ".join(f"{kd[:9]:>13s}" for kd in ["remeshed", *kinds])
    lines = [head, f"{'':>14s} " + " ".join(f"{'R':>6s} {'P':>6s}" for _ in ["remeshed", *kinds])]
    for r in va:
        cells = [(r.get("tri_recall"), r.get("tri_precision"))] + \
            [(r.get(kd + ".tri_recall"), r.get(kd + ".tri_precision")) for kd in kinds]
        lines.append(f"{int(r['step']):7d} {r['minutes']:6.1f} " + " ".join(
            f"{a if a is not None else float('nan'):6.3f} {b if b is not None else float('nan'):6.3f}"
            for a, b in cells))
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", required=True)
    ap.add_argument("--out", help="write the curves here (PNG)")
    ap.add_argument("--table", action="store_true", help="print the validation rows per kind")
    a = ap.parse_args(argv)
    if a.table:
        print(table(Path(a.run)))
    if a.out:
        plot(Path(a.run), Path(a.out))
        print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
