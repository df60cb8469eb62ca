"""circmesh parameter sweep on the benchmark clouds: threshold and hole size against CD1/F1/boundary.

Runs `bench/run.py --methods circmesh --tag sweep-...` once per setting (rows go to
bench/work/bench/rows-sweep-*.jsonl, never into RESULTS.md) and prints one markdown row per setting
with the mean metrics over the chosen meshes and kinds.

    python bench/sweep.py --kinds clean --meshes fandisk,bunny00 --thresholds 0.5,0.65,0.8 --holes 20,60
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
WORK = ROOT / "bench" / "work" / "bench"
KEYS = ["cd1", "f1", "nc", "ef1", "boundary_edges_pct", "non_manifold_edges_pct", "input_used_pct", "wall_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kinds", default="clean")
    ap.add_argument("--meshes", default="fandisk,bunny00,rotor,armadillo")
    ap.add_argument("--thresholds", default="", help="comma-separated; empty = the model's default")
    ap.add_argument("--holes", default="20", help="comma-separated --max-hole values")
    ap.add_argument("--model", default=None)
    args = ap.parse_args()
    thresholds = args.thresholds.split(",") if args.thresholds else [None]
    print("| threshold | max-hole | " + " | ".join(KEYS) + " |")
    print("|---|---|" + "---:|" * len(KEYS))
    for t in thresholds:
        for h in args.holes.split(","):
            extra = ["--max-hole", h] + (["--threshold", t] if t else []) + (["--model", args.model] if args.model else [])
            tag = f"sweep-t{t or 'default'}-h{h}"
            (WORK / f"rows-{tag}.jsonl").unlink(missing_ok=True)
            res = subprocess.run([sys.executable, str(ROOT / "bench" / "run.py"), "--kinds", args.kinds,
                                  "--meshes", args.meshes, "--meshes-noise", args.meshes, "--methods", "circmesh",
                                  "--tag", tag, "--circmesh-args", " ".join(extra)], check=False)
            if res.returncode != 0:
                sys.exit(f"sweep: run.py failed for {tag}")
            rows = [json.loads(x) for x in (WORK / f"rows-{tag}.jsonl").read_text().splitlines()]
            ok = [r for r in rows if r["status"] == "ok"]
            cells = []
            for k in KEYS:
                vals = [r[k] for r in ok if r.get(k) is not None]
                cells.append(f"{np.mean(vals):.4f}" if vals else "–")
            print(f"| {t or 'default'} | {h} | " + " | ".join(cells) + f" |  ({len(ok)}/{len(rows)} ok)", flush=True)


if __name__ == "__main__":
    main()
