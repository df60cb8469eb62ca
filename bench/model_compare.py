"""Mesh-level comparison of detector models on the benchmark clouds, from bench/run.py rows.

Each model other than the shipped one is run as a tagged circmesh-only batch (its rows go to
bench/work/bench/rows-TAG.jsonl, never into RESULTS.md); the shipped model's rows and AFSR's are
those of bench/results/rows.jsonl. Prints one markdown row per kind and model: clouds, mean F1,
mean CD1, mean boundary edges %, non-manifold edges, median F1 ÷ AFSR on the same cloud.

    python bench/run.py --binary BIN --methods circmesh --kinds clean,uniform,ramp,range,indoor \\
        --circmesh-args "--model training/checkpoints/v2-wip.onnx" --tag v2-wip
    python bench/model_compare.py --tags v2-wip
"""

import argparse
import hashlib
import json
from pathlib import Path

import numpy as np

BENCH = Path(__file__).resolve().parent
MAIN_ROWS = BENCH / "results" / "rows.jsonl"
WORK = BENCH / "work" / "bench"


def newest(path: Path, model_sha: str | None = None) -> dict:
    """{(kind, mesh, method): row}, the newest ok row of each (circmesh rows of model_sha only,
    when given)."""
    out = {}
    for line in path.read_text().splitlines():
        if line.strip():
            r = json.loads(line)
            if r.get("status") != "ok":
                continue
            if model_sha and r["method"] == "circmesh" and r.get("model_sha") != model_sha:
                continue
            out[(r["kind"], r["mesh"], r["method"])] = r
    return out


def summary(rows: dict, afsr: dict, kind: str) -> dict | None:
    ours = {m: r for (k, m, meth), r in rows.items() if k == kind and meth == "circmesh" and r.get("f1") is not None}
    if not ours:
        return None
    ratio = [r["f1"] / afsr[(kind, m, "afsr")]["f1"] for m, r in ours.items() if (kind, m, "afsr") in afsr]
    return {"clouds": len(ours), "f1": float(np.mean([r["f1"] for r in ours.values()])),
            "cd1": float(np.mean([r["cd1"] for r in ours.values()])),
            "bnd": float(np.mean([r["boundary_edges_pct"] for r in ours.values()])),
            "nm": sum(int(r.get("non_manifold_edges") or 0) for r in ours.values()),
            "f1_x": float(np.median(ratio)) if ratio else None}


def table(main: dict, tagged: dict[str, dict], kinds: list[str]) -> list[str]:
    lines = ["| kind | model | clouds | F1 | CD1 | boundary edges % | non-manifold edges | F1 ÷ AFSR |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for kind in kinds:
        for name, rows in [("v1 (shipped)", main), *tagged.items()]:
            s = summary(rows, main, kind)
            if s is None:
                continue
            fx = "–" if s["f1_x"] is None else f"{s['f1_x']:.3f}"
            lines.append(f"| {kind} | {name} | {s['clouds']} | {s['f1']:.4f} | {s['cd1']:.3f} | {s['bnd']:.2f} | "
                         f"{s['nm']} | {fx} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tags", required=True, help="comma-separated run.py tags (rows-TAG.jsonl)")
    ap.add_argument("--kinds", default="clean,uniform,ramp,range,indoor")
    args = ap.parse_args()
    shipped = hashlib.sha256((BENCH.parent / "models" / "circmesh-v1.onnx").read_bytes()).hexdigest()[:12]
    main_rows = newest(MAIN_ROWS, shipped)
    tagged = {t: newest(WORK / f"rows-{t}.jsonl") for t in args.tags.split(",")}
    print("\n".join(table(main_rows, tagged, args.kinds.split(","))))


if __name__ == "__main__":
    main()
