"""Rewrites the README's results region from the benchmark rows (never hand-copied numbers).

The region is everything between `<!-- results:begin -->` and `<!-- results:end -->` in
README.md; it is generated from bench/results/rows.jsonl (what bench/run.py appends), with the
same selection as bench/RESULTS.md (bench/report.py: the newest row per kind, mesh and method,
circmesh rows of the shipped model). One table, one row per cloud kind; the weak spots are
derived from the same numbers, so they cannot disagree with the table.

    python bench/readme_table.py            # rewrite the region in README.md
    python bench/readme_table.py --check    # exit 1 if README.md is not what the rows give
"""

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import report
import speed as speed_bench

ROOT = Path(__file__).resolve().parent.parent
ROWS = ROOT / "bench" / "results" / "rows.jsonl"
README = ROOT / "README.md"
SHIPPED_MODEL = report.SHIPPED_MODEL  # bench/run.py's
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"

# (kind, what the cloud is); the table keeps this order and shows the kinds that were measured
KIND_LABEL = [
    ("clean", "Poisson disk 10k (blue noise)"),
    ("noise0.1", "Poisson disk + noise 0.1 × spacing"),
    ("noise0.2", "Poisson disk + noise 0.2 × spacing"),
    ("noise0.3", "Poisson disk + noise 0.3 × spacing"),
    ("nonuniform", "Poisson disk thinned 1:8 along x"),
    ("uniform", "white noise 10k (uniform by area)"),
    ("ramp", "density ramp 1:8, white noise 10k"),
    ("range", "range scanner, 6 views, ~10k"),
    ("indoor", "indoor laser scan of a generated room, 2 stations"),
    ("100k", "Poisson disk 100k"),
    ("1m", "1M points uniform by area"),
    ("building", "building scan 100k (real, no ground truth)"),
]
# stages of `circmesh mesh` that come after detection (the mesh assembly, crack stages included)
ASSEMBLY = "assemble"
TILED_ABOVE = 200_000  # `circmesh mesh` default: larger clouds are meshed in 200k-point tiles


def replace_region(text: str, body: str) -> str:
    """text with the lines between the markers replaced by body; the rest byte-identical."""
    if text.count(BEGIN) != 1 or text.count(END) != 1 or text.index(BEGIN) > text.index(END):
        raise ValueError(f"README needs exactly one {BEGIN} ... {END} region")
    head, rest = text.split(BEGIN, 1)
    _old, tail = rest.split(END, 1)
    return head + BEGIN + "\n" + body.rstrip("\n") + "\n" + END + tail


def ok_rows(latest: dict, kind: str, method: str) -> dict:
    return {r["mesh"]: r for (k, _m, m), r in latest.items() if k == kind and m == method and r["status"] == "ok"}


def med(vals) -> float | None:
    vals = [v for v in vals if v is not None]
    return float(np.median(vals)) if vals else None


def avg(vals) -> float | None:
    vals = [v for v in vals if v is not None]
    return float(np.mean(vals)) if vals else None


def ratio_median(ours: dict, afsr: dict, key: str) -> float | None:
    return med([r[key] / afsr[m][key] for m, r in ours.items()
                if m in afsr and r.get(key) is not None and afsr[m].get(key)])


def decided_by_one(ours: dict, afsr: dict, key: str) -> tuple | None:
    """(cloud, ours, AFSR's, relative difference without it) when the cloud with the largest
    difference (at least 5 % on that cloud) alone decides which side of AFSR circmesh's mean of key
    is on; else None."""
    both = [m for m in ours if m in afsr and ours[m].get(key) is not None and afsr[m].get(key) is not None]
    if len(both) < 3:
        return None
    worst = max(both, key=lambda m: abs(ours[m][key] - afsr[m][key]))
    rest = [m for m in both if m != worst]
    mo, ma = np.mean([ours[m][key] for m in both]), np.mean([afsr[m][key] for m in both])
    ro, ra = np.mean([ours[m][key] for m in rest]), np.mean([afsr[m][key] for m in rest])
    if np.sign(mo - ma) == np.sign(ro - ra) or ra == 0 or not afsr[worst][key]:
        return None
    if abs(ours[worst][key] - afsr[worst][key]) / abs(afsr[worst][key]) < 0.05:  # not one outlier cloud
        return None
    return worst, ours[worst][key], afsr[worst][key], float((ro - ra) / abs(ra))


def kind_stats(latest: dict, kind: str) -> dict | None:
    """The numbers of one table row (None when circmesh and AFSR share no cloud of the kind)."""
    ours, afsr, bpa = (ok_rows(latest, kind, m) for m in ("circmesh", "afsr", "bpa"))
    both = sorted(set(ours) & set(afsr))
    if not both:
        return None
    o = {m: ours[m] for m in both}
    a = {m: afsr[m] for m in both}
    total = [sum(r["stages_s"].values()) for r in o.values() if r.get("stages_s")]
    asm = [r["stages_s"].get(ASSEMBLY, 0.0) for r in o.values() if r.get("stages_s")]
    return {
        "kind": kind, "clouds": len(both), "points": int(med([r["points"] for r in o.values()])),
        "f1": avg([r.get("f1") for r in o.values()]), "f1_afsr": avg([r.get("f1") for r in a.values()]),
        "f1_x": ratio_median(o, a, "f1"), "f1_x_bpa": ratio_median(bpa, afsr, "f1"),
        "cd1": avg([r.get("cd1") for r in o.values()]), "cd1_afsr": avg([r.get("cd1") for r in a.values()]),
        "bnd": avg([r.get("boundary_edges_pct") for r in o.values()]),
        "bnd_afsr": avg([r.get("boundary_edges_pct") for r in a.values()]),
        "nm": sum(int(r.get("non_manifold_edges") or 0) for r in o.values()),
        "wall_x": med([o[m]["wall_s"] / a[m]["wall_s"] for m in both if o[m]["batch"] == a[m]["batch"]]),
        "wall": avg([r["wall_s"] for r in o.values()]), "wall_afsr": avg([r["wall_s"] for r in a.values()]),
        "rss": avg([r.get("peak_rss_mib") for r in o.values()]),
        "rss_afsr": avg([r.get("peak_rss_mib") for r in a.values()]),
        "assembly_share": (sum(asm) / sum(total)) if total and sum(total) > 0 else None,
        "assembly_s": avg(asm),
        "one_cloud": {key: decided_by_one(o, a, key) for key in ("cd1", "f1")},
        "load": avg([r.get("loadavg_1min") for r in o.values()]),
        "load_afsr": avg([r.get("loadavg_1min") for r in a.values()]),
    }


def f(v, digits: int = 3, suffix: str = "") -> str:
    return "–" if v is None else f"{v:.{digits}f}{suffix}"


def weak_spots(stats: list[dict]) -> list[str]:
    """Statements that follow from the table (thresholds: issue 11's bars)."""
    out = []
    gap = [s for s in stats if s["bnd"] is not None and s["bnd_afsr"] is not None and s["bnd"] > 2 * s["bnd_afsr"]
           and s["bnd"] - s["bnd_afsr"] > 0.1]
    whole = [s for s in gap if s["points"] <= TILED_ABOVE]
    tiled = [s for s in gap if s["points"] > TILED_ABOVE]
    if whole:
        out.append("**Boundary edges** (holes left open) above 2 × AFSR's on "
                   + ", ".join(f"{s['kind']} ({s['bnd']:.2f} % vs {s['bnd_afsr']:.2f} %)" for s in whole)
                   + ": where the detector's triangles disagree between neighbouring points the "
                   "manifold selection leaves holes that the completion stages close only in part "
                   "(detector training: issue 11, training/REPORT.md).")
    if tiled:
        out.append("**Boundary edges of large clouds**: "
                   + ", ".join(f"{s['kind']} {s['bnd']:.2f} % vs AFSR {s['bnd_afsr']:.2f} %" for s in tiled)
                   + f". Clouds over {TILED_ABOVE:,} points are meshed in tiles by default; tiled runs "
                   "run the completion stages too but still leave more boundary edges than in memory "
                   "(bench/results/cracks.md, \"Tiled runs\"; these rows may predate that).")
    low = [s for s in stats if s["f1_x"] is not None and round(s["f1_x"], 3) < 0.99]
    if low:
        out.append("**F1 below AFSR's** (median per-cloud ratio < 0.99) on "
                   + ", ".join(f"{s['kind']} ({s['f1_x']:.3f})" for s in low) + ".")
    for s in stats:
        for key, name in (("cd1", "CD1"), ("f1", "F1")):
            one = s["one_cloud"].get(key)
            if one:
                m, ov, av, rel = one
                out.append(f"**{s['kind']}: mean {name} decided by one cloud**: {m} ({ov:.3f} vs AFSR {av:.3f}); "
                           f"without it circmesh's mean {name} is {rel * 100:+.1f} % relative to AFSR's.")
    nm = [s for s in stats if s["nm"]]
    out.append("**Non-manifold edges**: " + ("0 on every cloud of every kind." if not nm else
               ", ".join(f"{s['kind']} {s['nm']}" for s in nm) + " (should be 0)."))
    slow = [s for s in stats if s["wall_x"] is not None and s["wall_x"] > 1]
    if slow:
        worst = max((s for s in stats if s["assembly_share"] is not None), key=lambda s: s["assembly_share"],
                    default=None)
        line = ("**Slower than AFSR on this CPU** (wall ÷ AFSR > 1) on "
                + ", ".join(f"{s['kind']} ({s['wall_x']:.2f}×)" for s in slow) + ".")
        if worst is not None:
            shares = ", ".join(f"{s['kind']} {s['assembly_share'] * 100:.0f} %" for s in stats
                               if s["assembly_share"] is not None)
            line += (" Since the crack and completion stages, assembly is a large part of circmesh's time "
                     f"(share of its stage seconds: {shares}), most on {worst['kind']} "
                     f"({worst['assembly_s']:.2f} s per cloud); detection and KNN are most of the rest on "
                     "the CPU backend (no GPU here). The 10k clouds also pay the model load and start-up "
                     "against AFSR's ~0.3 s.")
        out.append(line)
    fast = [s for s in stats if s["wall_x"] is not None and s["wall_x"] <= 1]
    if fast:
        out.append("At most AFSR's wall time on " + ", ".join(f"{s['kind']} ({s['wall_x']:.2f}×)" for s in fast)
                   + ".")
    return out


def region(latest: dict, info: dict) -> str:
    stats = [s for k, _ in KIND_LABEL if (s := kind_stats(latest, k)) is not None]
    label = dict(KIND_LABEL)
    if not stats:
        return "## Results\n\nNo benchmark rows yet: `python bench/run.py`, then `python bench/readme_table.py`.\n"
    rows = [r for r in latest.values() if r["method"] == "circmesh" and r["status"] == "ok"]
    batches = sorted({r["batch"] for r in latest.values() if r["kind"] in {s["kind"] for s in stats}})
    machines = sorted({r.get("machine", "?") for r in rows})
    model = f"the shipped model `models/{SHIPPED_MODEL.name}`" if info["model_sha"] == info["shipped_sha"] else \
        f"the development model {info['model']} (sha {info['model_sha']})"
    binaries = ", ".join(info["binaries"])
    lines = [
        "## Results", "",
        "<!-- generated by `python bench/readme_table.py` from bench/results/rows.jsonl; do not edit by hand -->", "",
        (f"circmesh with {model} (binary sha256 {binaries}…, CPU backend, default options) against "
         "CGAL Advancing Front Surface "
         "Reconstruction (AFSR, `bench/peers/afsr.cpp`) and the Open3D peers on the same clouds, "
         f"measured by `python bench/run.py` on {'; '.join(machines)}; batches {batches[0]} to "
         f"{batches[-1]} (UTC). Clouds are drawn from the 12 evaluation meshes of `training/splits.toml` "
         "(never trained on; noise, non-uniform and scanner kinds on 6 of them, rooms furnished with "
         "them) and scored against the source mesh with `circmesh eval` (bbox diagonal 1, F1 at "
         "0.003). Ratios are medians over the clouds of circmesh ÷ AFSR on the same cloud; wall times "
         "in the same batch. Every peer, every mesh: `bench/RESULTS.md`."), "",
        ("| clouds | n | points | F1 circmesh / AFSR | F1 ÷ AFSR | ball pivoting F1 ÷ AFSR | "
         "CD1 circmesh / AFSR | boundary edges circmesh / AFSR | non-manifold edges | wall ÷ AFSR (median) |"),
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for s in stats:
        lines.append(
            f"| {label[s['kind']]} (`{s['kind']}`) | {s['clouds']} | {s['points']:,} | {f(s['f1'])} / {f(s['f1_afsr'])} | "
            f"{f(s['f1_x'])} | {f(s['f1_x_bpa'])} | {f(s['cd1'])} / {f(s['cd1_afsr'])} | "
            f"{f(s['bnd'], 2, ' %')} / {f(s['bnd_afsr'], 2, ' %')} | {s['nm']} | {f(s['wall_x'], 2, '×')} |")
    lines += ["", "Weak spots (from the table):", ""]
    lines += [f"- {w}" for w in weak_spots(stats)]
    big = next((s for s in stats if s["kind"] == "1m"), None)
    if big and big["wall_x"] is not None:
        lines.append(f"- At 1M points: {big['wall']:.1f} s vs AFSR {big['wall_afsr']:.1f} s "
                     f"({big['wall_x']:.2f}×), peak memory {big['rss']:.0f} vs {big['rss_afsr']:.0f} MiB; "
                     f"1-minute load average at the start {big['load']:.1f} / {big['load_afsr']:.1f} on 2 cores "
                     "(the machine was shared), so the time ratio is only as good as that.")
    speed = speed_bench.summary_line(speed_bench.load_rows())
    if speed:
        lines += ["", speed]
    lines += ["",
              ("Per-patch detector quality of the shipped model and of the training in progress: "
              "`training/REPORT.md`. Rerun: `python bench/run.py` (or `--kinds ...`), then "
              "`python bench/readme_table.py`."), "",
              "![fandisk: circmesh, AFSR, ball pivoting; boundary edges in red](bench/results/renders.png)"]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=Path, default=ROWS)
    ap.add_argument("--readme", type=Path, default=README)
    ap.add_argument("--check", action="store_true", help="only compare; exit 1 when the region differs")
    args = ap.parse_args()
    latest, _dev, info = report.load(args.rows, SHIPPED_MODEL)
    for r in latest.values():  # report.load adds wall_x per row; kind_stats recomputes it per batch
        r.pop("wall_x", None)
    text = args.readme.read_text()
    new = replace_region(text, region(latest, info))
    if args.check:
        sys.exit(0 if new == text else f"{args.readme}: results region differs from {args.rows}")
    args.readme.write_text(new)
    print(f"readme_table: rewrote the results region of {args.readme}", file=sys.stderr)


if __name__ == "__main__":
    main()
