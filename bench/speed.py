"""Speed of the CPU backend (issue 13): circmesh runs against CGAL AFSR on the same cloud in one
invocation, with circmesh's stage seconds, peak RSS, F1 and the 1-minute load average, plus the
detector's per-stage throughput (examples/bench_detect.rs).

Each `--run LABEL=BINARY [ARGS...]` is one `circmesh mesh --backend cpu -v` run; AFSR runs once
per invocation (`--no-afsr` skips it). Rows go to bench/results/speed.jsonl (kept in git), the
table of the newest batch per label to bench/results/speed.md, which bench/report.py appends to
bench/RESULTS.md and bench/readme_table.py summarises in the README.

    python bench/speed.py --cloud bench/work/bench/1m/bunny00.ply \\
        --reference bench/work/bench/ref/bunny00.off \\
        --run "before=bench/work/circmesh-base" --run "after=target/release/circmesh" \\
        --run "after, --detect needed=target/release/circmesh --detect needed" \\
        --detector-bench target/release/examples/bench_detect
    python bench/speed.py --table       # rewrite speed.md from the rows

`--compare A.jsonl B.jsonl` writes bench/results/detect-needed.md: per kind, the mean F1,
boundary and non-manifold edges and detection seconds of two `bench/run.py --tag` row files
(e.g. `--circmesh-args "--detect all"` against `"--detect needed"`, same binary), and whether
B's F1 is within 0.5 % of A's on every kind (the bar of issue 13 for making B the default).
"""

import argparse
import datetime as dt
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import report
import run as bench_run
from evaluation import EvalError, evaluate

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"
ROWS = RESULTS / "speed.jsonl"
TABLE = RESULTS / "speed.md"
# stages shown in the table, in pipeline order ("halo" is the tiled runs' halo planning)
STAGES = ["read", "validate", "plan", "halo", "spill", "index", "knn", "detect", "assemble", "check", "write"]


def stage_seconds(stderr: str) -> dict[str, float]:
    """Stage seconds of circmesh's summary line; unlike bench/run.py's reader this also takes
    the tiled runs' line, which ends in "(total ...s); N tiles, peak memory ...".
    """
    line = next((ln for ln in reversed(stderr.splitlines()) if ln.startswith("circmesh: ")), "")
    if " (total" not in line:
        return {}
    stages = line.split(" (total")[0].rsplit("; ", 1)[-1]
    return {m.group(1): float(m.group(2)) for m in re.finditer(r"([\w-]+) ([0-9.]+)s", stages)}


def load_rows() -> list[dict]:
    if not ROWS.exists():
        return []
    return [json.loads(line) for line in ROWS.read_text().splitlines() if line.strip()]


def newest_batch(rows: list[dict]) -> list[dict]:
    """The rows of the newest batch (what speed.md and the README show)."""
    if not rows:
        return []
    batch = max(r["batch"] for r in rows)
    return [r for r in rows if r["batch"] == batch]


def summary_line(rows: list[dict]) -> str | None:
    """One README line: each circmesh run of the newest batch as wall s and ×AFSR."""
    rows = newest_batch(rows)
    afsr = next((r for r in rows if r["label"] == "afsr" and r["status"] == "ok"), None)
    runs = [r for r in rows if r["label"] != "afsr" and r["status"] == "ok"]
    if afsr is None or not runs:
        return None
    parts = [f"{r['label']} {r['wall_s']:.1f} s ({r['wall_s'] / afsr['wall_s']:.2f}×"
             + (f", F1 {r['f1']:.4f}" if "f1" in r else "") + ")" for r in runs]
    load = max(r["loadavg_1min"] for r in rows)
    return (f"Speed at {rows[0]['points']:,} points (`bench/speed.py`, batch {rows[0]['batch']}, CPU backend): "
            f"{'; '.join(parts)}; CGAL AFSR {afsr['wall_s']:.1f} s in the same batch; 1-minute load average up to "
            f"{load:.1f} on 2 cores. Stage seconds and detector throughput: `bench/results/speed.md`.")


def table(rows: list[dict]) -> str:
    """Markdown: the newest batch's rows, ratios against that batch's AFSR row."""
    if not rows:
        return "No speed rows yet: run `python bench/speed.py`.\n"
    rows = newest_batch(rows)
    batch = rows[0]["batch"]
    afsr = next((r for r in rows if r["label"] == "afsr" and r["status"] == "ok"), None)
    stages = [s for s in STAGES if any(s in r.get("stages_s", {}) for r in rows)]
    r0 = rows[0]
    out = [f"## Speed of the CPU backend (issue 13), batch {batch}", "",
           (f"Machine: {r0['machine']}. Cloud: `{r0['cloud']}` ({r0['points']:,} points). "
           "Every row is one process under `/usr/bin/time` in the same invocation of "
           "`bench/speed.py`; ×AFSR is the wall-time ratio to the CGAL AFSR row of this batch. "
           "Load = 1-minute load average when the row started (2 cores; other work was running "
           "unless it is below ~1). circmesh runs `--backend cpu -v`, default options plus the "
           "arguments shown."), "",
           ("| run | args | wall s | ×AFSR | peak MiB | F1 | boundary edges | "
            + " | ".join(f"{s} s" for s in stages) + " | load |"),
           "|---|---|---:|---:|---:|---:|---:|" + "---:|" * len(stages) + "---:|"]
    for r in rows:
        if r["status"] != "ok":
            out.append(f"| {r['label']} | `{r.get('args', '')}` | {r['status']} | | | | |"
                       + " |" * len(stages) + f" {r['loadavg_1min']:.1f} |")
            continue
        ratio = f"{r['wall_s'] / afsr['wall_s']:.2f}" if afsr else "–"
        f1 = f"{r['f1']:.4f}" if "f1" in r else "–"
        be = f"{r['boundary_edges']:,}" if "boundary_edges" in r else "–"
        st = r.get("stages_s", {})
        cells = " | ".join(f"{st[s]:.1f}" if s in st else "–" for s in stages)
        out.append(f"| {r['label']} | `{r.get('args', '')}` | {r['wall_s']:.1f} | {ratio} | "
                   f"{r.get('peak_rss_mib') or 0:.0f} | {f1} | {be} | {cells} | {r['loadavg_1min']:.1f} |")
    bench = next((r["detector_bench"] for r in rows if r.get("detector_bench")), None)
    if bench:
        out += ["", "Detector throughput (`examples/bench_detect.rs`, same batch):", "", "```", bench.strip(), "```"]
    return "\n".join(out) + "\n"


def compare(path_a: Path, path_b: Path) -> str:
    """Markdown: per kind, run A against run B on the clouds both completed."""
    def load(p: Path) -> dict:
        rows = [json.loads(line) for line in p.read_text().splitlines() if line.strip()]
        return {(r["kind"], r["mesh"]): r for r in rows if r["status"] == "ok" and "f1" in r}

    a, b = load(path_a), load(path_b)
    args_a = next(iter(a.values()))["circmesh_args"]
    args_b = next(iter(b.values()))["circmesh_args"]
    kinds = sorted({k for k, _ in a})
    out = [f"## `{args_a}` against `{args_b}` (issue 13)", "",
           (f"Rows: `{path_a.name}`, `{path_b.name}` (`bench/run.py --tag`, same binary {next(iter(a.values()))['circmesh_sha']}), "
            "clouds of bench/run.py; means over the clouds both runs completed. ΔF1 = relative change "
            "of the mean F1; detect = circmesh's detection seconds (summed over the clouds; the machine "
            "was shared, so compare within a row). Written by `python bench/speed.py --compare A B`."), "",
           "| kind | clouds | F1 A | F1 B | ΔF1 | boundary edges A | B | non-manifold B | detect s A | B |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    worst = 0.0
    for kind in kinds:
        keys = [k for k in a if k[0] == kind and k in b]
        if not keys:
            continue
        f1a = sum(a[k]["f1"] for k in keys) / len(keys)
        f1b = sum(b[k]["f1"] for k in keys) / len(keys)
        d = (f1b - f1a) / f1a
        worst = min(worst, d)
        ba, bb = (sum(x[k]["boundary_edges"] for k in keys) for x in (a, b))
        nm = sum(b[k]["non_manifold_edges"] for k in keys)
        da, db = (sum(x[k].get("stages_s", {}).get("detect", 0.0) for k in keys) for x in (a, b))
        out.append(f"| {kind} | {len(keys)} | {f1a:.4f} | {f1b:.4f} | {100 * d:+.2f} % | {ba:,} | {bb:,} | {nm} | "
                   f"{da:.1f} | {db:.1f} |")
    verdict = "holds" if worst >= -0.005 else "does not hold"
    out += ["", f"Worst ΔF1 {100 * worst:+.2f} %: the bar (F1 within 0.5 % on every kind) {verdict}."]
    return "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cloud", type=Path, help="binary PLY cloud; AFSR reads the .xyz next to it")
    ap.add_argument("--reference", type=Path, help="ground-truth mesh for F1 (circmesh eval)")
    ap.add_argument("--run", action="append", default=[], metavar="LABEL=BINARY [ARGS]")
    ap.add_argument("--no-afsr", action="store_true")
    ap.add_argument("--detector-bench", type=Path, help="the built examples/bench_detect binary")
    ap.add_argument("--timeout", type=float, default=900.0)
    ap.add_argument("--table", action="store_true", help="only rewrite speed.md from the rows")
    ap.add_argument("--compare", nargs=2, type=Path, metavar=("A", "B"), help="two bench/run.py row files")
    args = ap.parse_args()
    if args.compare:
        out = RESULTS / "detect-needed.md"
        out.write_text(compare(*args.compare))
        print(out.read_text())
        return
    if not args.table:
        if args.cloud is None or not args.run:
            bench_run.die("--cloud and at least one --run are needed (or --table)")
        measure(args)
    TABLE.write_text(table(load_rows()))
    print(TABLE.read_text())


def measure(args) -> None:
    batch = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    host = report.machine()
    npts = int(args.cloud.read_bytes()[:400].split(b"element vertex ")[1].split(b"\n")[0])
    work = ROOT / "bench" / "work" / "speed"
    work.mkdir(parents=True, exist_ok=True)
    base = {"batch": batch, "cloud": str(args.cloud), "points": npts, "machine": host}
    jobs = [("afsr", None, [])] if not args.no_afsr else []
    for spec in args.run:
        label, cmd = spec.split("=", 1)
        binary, *extra = shlex.split(cmd)
        jobs.append((label, Path(binary).resolve(), extra))
    if not args.no_afsr:
        bench_run.setup(False)
    rows = []
    for label, binary, extra in jobs:
        out = work / f"{label.replace(' ', '_').replace(',', '')}.{'off' if binary is None else 'ply'}"
        out.unlink(missing_ok=True)
        row = {**base, "label": label, "args": " ".join(extra), "loadavg_1min": os.getloadavg()[0]}
        if binary is None:
            cmd = [str(bench_run.AFSR), str(args.cloud.with_suffix(".xyz")), str(out)]
        else:
            row["binary_sha"] = bench_run.file_sha(binary)
            cmd = [str(binary), "mesh", str(args.cloud), "-o", str(out), "--backend", "cpu", "-v", *extra]
        res = bench_run.timed(cmd, args.timeout)
        stderr = res.pop("stderr", "")
        row.update(res)
        if binary is not None and row["status"] == "ok":
            row["stages_s"] = stage_seconds(stderr)
            row["summary"] = next((ln for ln in reversed(stderr.splitlines()) if ln.startswith("circmesh: ")), "")
            row["detail"] = [ln.strip() for ln in stderr.splitlines() if ln.strip().startswith(("detection:", "tiling:"))]
        if row["status"] == "ok" and args.reference:
            evaluator = binary if binary is not None else next(b for _, b, _ in jobs if b is not None)
            try:
                ev = evaluate(evaluator, out, args.reference)
                row.update({k: ev[k] for k in ("f1", "cd1", "boundary_edges", "non_manifold_edges", "faces") if k in ev})
            except EvalError as e:
                row["eval_error"] = str(e)
        row.pop("stdout", None)
        print(f"{label}: {row['status']} {row.get('wall_s', 0):.1f}s load {row['loadavg_1min']:.1f} "
              f"stages {row.get('stages_s', {})}", file=sys.stderr, flush=True)
        rows.append(row)
    if args.detector_bench:
        res = subprocess.run([str(args.detector_bench), str(bench_run.SHIPPED_MODEL), "20000"],
                             check=False, capture_output=True, text=True, cwd=ROOT)
        rows[-1]["detector_bench"] = res.stdout if res.returncode == 0 else res.stderr[-800:]
    with ROWS.open("a") as f:
        for r in rows:
            f.write(json.dumps(r) + "\n")


if __name__ == "__main__":
    main()
