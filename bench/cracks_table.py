"""Before/after table of issue 12 (meshes without cracks) from two bench/run.py batches.

    python bench/run.py --kinds clean,noise0.2,nonuniform,uniform100k,building \
        --methods circmesh,afsr --binary BEFORE --tag before
    python bench/run.py --kinds clean,noise0.2,nonuniform,uniform100k,building \
        --methods circmesh --binary AFTER --tag after
    python bench/cracks_table.py            # prints the markdown tables

Rows are bench/work/bench/rows-{before,after}.jsonl; AFSR comes from the "before" batch.
"""

import json
import sys
from collections import defaultdict
from pathlib import Path

WORK = Path(__file__).resolve().parent / "work" / "bench"


def rows(tag: str) -> dict:
    out = {}
    for line in (WORK / f"rows-{tag}.jsonl").read_text().splitlines():
        r = json.loads(line)
        if r.get("status") == "ok":
            out[(r["kind"], r["mesh"], r["method"])] = r
    return out


def main() -> None:
    before, after = rows("before"), rows("after")
    cols = [("before", before, "circmesh"), ("after", after, "circmesh"), ("AFSR", before, "afsr")]
    kinds = []
    for k, _, _ in after:
        if k not in kinds:
            kinds.append(k)
    metrics = [("boundary_edges_pct", "boundary %", 3), ("f1", "F1", 4), ("cd1", "CD1", 4),
               ("non_manifold_edges_pct", "non-manifold %", 3), ("wall_s", "wall s", 2)]
    print("| kind | meshes | method | " + " | ".join(m[1] for m in metrics) + " |")
    print("|---|---:|---|" + "---:|" * len(metrics))
    for kind in kinds:
        meshes = sorted({m for k, m, _ in after if k == kind})
        meshes = [m for m in meshes if all((kind, m, meth) in src for _, src, meth in cols)]
        for name, src, meth in cols:
            vals = defaultdict(list)
            for m in meshes:
                r = src[(kind, m, meth)]
                for key, _, _ in metrics:
                    v = r.get(key)
                    if v is not None:
                        vals[key].append(float(v))
            cells = []
            for key, _, nd in metrics:
                v = vals[key]
                cells.append(f"{sum(v) / len(v):.{nd}f}" if v else "-")
            print(f"| {kind} | {len(meshes)} | {name} | " + " | ".join(cells) + " |")
    if "--per-mesh" in sys.argv:
        print()
        print("| kind | mesh | boundary % before / after / AFSR | F1 before / after / AFSR | CD1 before / after / AFSR |")
        print("|---|---|---|---|---|")
        for (kind, mesh, meth), a in after.items():
            b, f = before.get((kind, mesh, "circmesh")), before.get((kind, mesh, "afsr"))
            if not (b and f):
                continue

            def trio(key, nd, rs=(b, a, f)):
                return " / ".join("-" if r.get(key) is None else f"{r[key]:.{nd}f}" for r in rs)
            print(f"| {kind} | {mesh} | {trio('boundary_edges_pct', 3)} | {trio('f1', 4)} | {trio('cd1', 4)} |")


if __name__ == "__main__":
    main()
