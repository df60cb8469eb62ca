"""Mesh-level comparison of detector models on the benchmark clouds, from bench/run.py rows.

Each model other than the shipped one is run as a tagged circmesh-only batch (its rows go to
bench/work/bench/rows-TAG.jsonl, never into RESULTS.md); the shipped model's rows and AFSR's are
those of bench/results/rows.jsonl. Prints one markdown row per kind and model: clouds, mean F1,
mean CD1, mean boundary edges %, non-manifold edges, median F1 ÷ AFSR on the same cloud.

    python bench/run.py --binary BIN --methods circmesh --kinds clean,uniform,ramp,range,indoor \\
        --circmesh-args "--model training/checkpoints/v2-wip.onnx" --tag v2-wip
    python bench/model_compare.py --tags v2-wip
    python bench/model_compare.py --tags A,B --kinds uniform,range --closed   # closed meshes only

Tags need not be models: any tagged batch (another binary, other arguments) compares the same way.
`--closed` keeps the clouds whose reference mesh (bench/work/bench/ref/MESH.off) has no boundary
edge, and adds the largest boundary-edge share among them (the bar of issue 12).
"""

import argparse
import hashlib
import json
from pathlib import Path

import numpy as np
from run import SHIPPED_MODEL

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


def is_closed(mesh: str) -> bool:
    """Whether the reference mesh of `mesh` has no boundary edge (every edge on two faces)."""
    path = WORK / "ref" / f"{mesh}.off"
    if not path.exists():
        return False
    lines = [x for x in path.read_text().split("\n") if x.strip() and not x.startswith("#")]
    nv, nf = (int(t) for t in lines[1].split()[:2])
    faces = [[int(t) for t in x.split()[1:]] for x in lines[2 + nv:2 + nv + nf]]
    edges = np.sort(np.array([(f[i], f[(i + 1) % len(f)]) for f in faces for i in range(len(f))]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return bool((counts != 1).all())


def summary(rows: dict, afsr: dict, kind: str, meshes: set | None = None) -> dict | None:
    ours = {m: r for (k, m, meth), r in rows.items() if k == kind and meth == "circmesh" and r.get("f1") is not None
            and (meshes is None or m in meshes)}
    if not ours:
        return None
    ratio = [r["f1"] / afsr[(kind, m, "afsr")]["f1"] for m, r in ours.items() if (kind, m, "afsr") in afsr]
    return {"clouds": len(ours), "f1": float(np.mean([r["f1"] for r in ours.values()])),
            "cd1": float(np.mean([r["cd1"] for r in ours.values()])),
            "bnd": float(np.mean([r["boundary_edges_pct"] for r in ours.values()])),
            "nm": sum(int(r.get("non_manifold_edges") or 0) for r in ours.values()),
            "bnd_max": max((r["boundary_edges_pct"], m) for m, r in ours.items()),
            "f1_x": float(np.median(ratio)) if ratio else None}


def table(main: dict, tagged: dict[str, dict], kinds: list[str], closed: bool = False) -> list[str]:
    extra = " largest boundary % |" if closed else ""
    lines = ["| kind | model | clouds | F1 | CD1 | boundary edges % | non-manifold edges | F1 ÷ AFSR |" + extra,
             "|---|---|---:|---:|---:|---:|---:|---:|" + ("---:|" if closed else "")]
    for kind in kinds:
        meshes = None
        if closed:
            meshes = {m for (k, m, meth) in main if k == kind and is_closed(m)}
        for name, rows in [("shipped", main), *tagged.items()]:
            s = summary(rows, main, kind, meshes)
            if s is None:
                continue
            fx = "–" if s["f1_x"] is None else f"{s['f1_x']:.3f}"
            big = f" {s['bnd_max'][0]:.2f} ({s['bnd_max'][1]}) |" if closed else ""
            lines.append(f"| {kind} | {name} | {s['clouds']} | {s['f1']:.4f} | {s['cd1']:.3f} | {s['bnd']:.2f} | "
                         f"{s['nm']} | {fx} |" + big)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tags", required=True, help="comma-separated run.py tags (rows-TAG.jsonl)")
    ap.add_argument("--kinds", default="clean,uniform,ramp,range,indoor")
    ap.add_argument("--closed", action="store_true", help="closed reference meshes only")
    args = ap.parse_args()
    shipped = hashlib.sha256(SHIPPED_MODEL.read_bytes()).hexdigest()[:12]
    main_rows = newest(MAIN_ROWS, shipped)
    tagged = {t: newest(WORK / f"rows-{t}.jsonl") for t in args.tags.split(",")}
    print("\n".join(table(main_rows, tagged, args.kinds.split(","), args.closed)))


if __name__ == "__main__":
    main()
