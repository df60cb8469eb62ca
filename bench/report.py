"""Tables and plots of the circmesh benchmark from the rows that bench/run.py appended.

Uses the newest row of each (kind, mesh, method); circmesh rows only from the shipped model
(models/circmesh-v2.onnx, matched by SHA-256) unless none exist, in which case RESULTS.md says
that a development model was used. Writes bench/RESULTS.md and bench/results/{quality,scaling,
renders}.png from bench/results/rows.jsonl; appends bench/results/notes.md (hand-written analysis), dask.md and assembly.md (other benchmarks' hand-written sections)
when present.

    python bench/report.py        # same as python bench/run.py --report-only
"""

import hashlib
import json
import platform
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import SHIPPED_MODEL

ROOT = Path(__file__).resolve().parent.parent
WORK = ROOT / "bench" / "work" / "bench"
METHODS = ["circmesh", "afsr", "bpa", "alpha3", "alpha5", "poisson9"]
LABEL = {"circmesh": "circmesh", "afsr": "CGAL AFSR", "bpa": "Open3D BPA", "alpha3": "alpha 3%",
         "alpha5": "alpha 5%", "poisson9": "Poisson d9"}
KINDS = ["clean", "noise0.1", "noise0.2", "noise0.3", "nonuniform", "uniform", "ramp", "range", "indoor",
         "100k", "1m", "building", "uniform100k", "1m-pd"]
SCAN_KINDS = ["uniform", "ramp", "range", "indoor"]
KIND_TITLE = {
    "clean": "Clean 10k Poisson-disk clouds",
    "noise0.1": "Gaussian noise, sigma = 0.1 x mean spacing (10k)",
    "noise0.2": "Gaussian noise, sigma = 0.2 x mean spacing (10k)",
    "noise0.3": "Gaussian noise, sigma = 0.3 x mean spacing (10k)",
    "nonuniform": "Non-uniform density 1:8 along x (~10k)",
    "uniform": "White noise: 10k points i.i.d. uniform by area",
    "ramp": "Density ramp 1:8 along a random direction (10k, white noise)",
    "range": "Simulated range scanner: 6 views, first hits, range noise 0.1 x beam spacing (~10k)",
    "indoor": "Indoor laser scan: generated rooms with evaluation meshes as furniture, 2 panoramic stations",
    "100k": "100k Poisson-disk clouds",
    "1m": "1,000,000 points (uniform area sampling)",
    "uniform100k": "Diagnostic: 100k points sampled uniformly by area (random spacing, vs Poisson disk above)",
    "1m-pd": "Diagnostic: 1,000,000-point Poisson-disk sample of the same mesh",
    "building": "building.ply (100k points, CGAL data, no ground truth: mesh checks only)",
}
# (key, header, digits); lower is better unless marked
COLS = [("cd1", "CD1↓", 3), ("cd2", "CD2↓", 3), ("f1", "F1↑", 3), ("nc", "NC↑", 3), ("nr", "NR↓", 2),
        ("ecd1", "ECD1↓", 3), ("ef1", "EF1↑", 3), ("non_manifold_edges_pct", "NM edges %", 3),
        ("boundary_edges_pct", "bnd edges %", 2), ("input_used_pct", "pts used %", 2),
        ("wall_s", "wall s", 2), ("wall_x", "wall ×AFSR", 2), ("peak_rss_mib", "RSS MiB", 0),
        ("rss_x", "RSS ×AFSR", 2)]
BAR_KINDS = ["clean", "noise0.1", "noise0.2", "noise0.3", "nonuniform", "uniform", "ramp", "range", "indoor",
             "100k", "1m"]
CHECK_COLS = [c for c in COLS if c[0] in ("non_manifold_edges_pct", "boundary_edges_pct",
                                           "input_used_pct", "wall_s", "wall_x", "peak_rss_mib", "rss_x")]


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:12]


def load(rows_path: Path, shipped: Path) -> tuple[dict, bool, dict]:
    if not rows_path.exists():
        sys.exit(f"report: {rows_path} does not exist; run bench/run.py first")
    rows = [json.loads(line) for line in rows_path.read_text().splitlines() if line.strip()]
    shipped_sha = sha(shipped) if shipped.exists() else None
    dev = not any(r["method"] == "circmesh" and r.get("model_sha") == shipped_sha for r in rows)
    latest: dict = {}
    for r in rows:
        if r["method"] == "circmesh" and not dev and r.get("model_sha") != shipped_sha:
            continue
        latest[(r["kind"], r["mesh"], r["method"])] = r
    afsr_by_batch = {(r["kind"], r["mesh"], r["batch"]): r for r in rows
                     if r["method"] == "afsr" and r["status"] == "ok"}
    for r in latest.values():
        a = afsr_by_batch.get((r["kind"], r["mesh"], r["batch"]))
        if a and r["status"] == "ok":
            r["wall_x"] = r["wall_s"] / a["wall_s"]
            if r.get("peak_rss_mib") and a.get("peak_rss_mib"):
                r["rss_x"] = r["peak_rss_mib"] / a["peak_rss_mib"]
    model_rows = [r for r in latest.values() if r["method"] == "circmesh"]
    info = {"shipped_sha": shipped_sha, "model": model_rows[-1].get("model") if model_rows else None,
            "model_sha": model_rows[-1].get("model_sha") if model_rows else None,
            "circmesh_args": model_rows[-1].get("circmesh_args") if model_rows else None,
            "binaries": sorted({r.get("circmesh_sha") for r in model_rows if r.get("circmesh_sha")})}
    return latest, dev, info


def mean(vals: list) -> float | None:
    vals = [v for v in vals if v is not None]
    return float(np.mean(vals)) if vals else None


def fmt(v, digits: int) -> str:
    if v is None:
        return "–"
    return f"{v:.{digits}f}" if abs(v) < 1e5 else f"{v:.3g}"


def by_kind(latest: dict, kind: str) -> dict[str, list[dict]]:
    out = defaultdict(list)
    for (k, _m, method), r in sorted(latest.items()):
        if k == kind:
            out[method].append(r)
    return out


def kind_table(latest: dict, kind: str) -> list[str]:
    rows = by_kind(latest, kind)
    if not rows:
        return []
    cols = CHECK_COLS if kind == "building" else COLS
    lines = [f"### {KIND_TITLE[kind]}", "",
             "| method | meshes | " + " | ".join(h for _, h, _ in cols) + " |",
             "|---|---|" + "---:|" * len(cols)]
    for method in METHODS:
        rs = rows.get(method)
        if not rs:
            continue
        ok = [r for r in rs if r["status"] == "ok"]
        bad = [f"{r['mesh']}: {r['status']}" for r in rs if r["status"] != "ok"]
        n = f"{len(ok)}/{len(rs)}"
        if not ok:
            lines.append(f"| {LABEL[method]} | {n} ({'; '.join(bad)}) |" + " – |" * len(cols))
            continue
        cells = []
        for key, _h, d in cols:
            if key == "input_used_pct" and method == "poisson9":
                cells.append("n/a")
            else:
                cells.append(fmt(mean([r.get(key) for r in ok]), d))
        note = f" ({'; '.join(bad)})" if bad else ""
        lines.append(f"| {LABEL[method]} | {n}{note} | " + " | ".join(cells) + " |")
    return lines + [""]


def per_mesh_table(latest: dict, kind: str) -> list[str]:
    rows = by_kind(latest, kind)
    methods = [m for m in METHODS if m in rows]
    meshes = sorted({r["mesh"] for rs in rows.values() for r in rs})
    if not meshes:
        return []
    lines = [f"### Per mesh, {kind}: CD1 / F1 / NC (boundary edges %)", "",
             "| mesh | " + " | ".join(LABEL[m] for m in methods) + " |",
             "|---|" + "---:|" * len(methods)]
    for mesh in meshes:
        cells = []
        for m in methods:
            r = latest.get((kind, mesh, m))
            if r is None:
                cells.append("")
            elif r["status"] != "ok" or r.get("cd1") is None:
                cells.append(r["status"] if r["status"] != "ok" else "eval failed")
            else:
                cells.append(f"{r['cd1']:.3f} / {r['f1']:.3f} / {r['nc']:.3f} ({r['boundary_edges_pct']:.1f})")
        lines.append(f"| {mesh} | " + " | ".join(cells) + " |")
    return lines + [""]


def paired_values(latest: dict, kind: str, a: str, b: str, key: str) -> list[tuple[str, float, float]]:
    out = []
    for (k, mesh, m), r in sorted(latest.items()):
        if k != kind or m != a or r["status"] != "ok":
            continue
        o = latest.get((kind, mesh, b))
        if o and o["status"] == "ok" and r.get(key) is not None and o.get(key) is not None:
            out.append((mesh, r[key], o[key]))
    return out


def paired(latest: dict, kind: str, a: str, b: str, key: str) -> tuple[float, float, int] | None:
    """Means of key over the meshes where both methods have a value."""
    va, vb = [], []
    for (k, mesh, m), r in latest.items():
        if k != kind or m != a or r["status"] != "ok":
            continue
        o = latest.get((kind, mesh, b))
        if o and o["status"] == "ok" and r.get(key) is not None and o.get(key) is not None:
            va.append(r[key])
            vb.append(o[key])
    return (float(np.mean(va)), float(np.mean(vb)), len(va)) if va else None


def bar(latest: dict, kind: str, key: str, peer: str, higher_better: bool) -> str:
    p = paired(latest, kind, "circmesh", peer, key)
    if p is None:
        return f"- {kind}: {key.upper()} vs {LABEL[peer]}: **not measured**"
    ours, theirs, n = p
    met = ours >= theirs if higher_better else ours <= theirs
    rel = (ours - theirs) / abs(theirs) * 100 if theirs else float("inf")
    verdict = "**met**" if met else "**missed**"
    sign = "≥" if higher_better else "≤"
    pv = paired_values(latest, kind, "circmesh", peer, key)
    wins = sum((o >= t) if higher_better else (o <= t) for _m, o, t in pv)
    robust = ""
    if len(pv) > 2:
        worst = max(pv, key=lambda x: abs(x[1] - x[2]))
        rest = [x for x in pv if x is not worst]
        mo, mt = np.mean([x[1] for x in rest]), np.mean([x[2] for x in rest])
        robust = (f"; without {worst[0]} (largest difference): {mo:.4f} vs {mt:.4f}, "
                  f"{(mo - mt) / abs(mt) * 100:+.1f}%")
    return (f"- {kind}: {key.upper()} circmesh {ours:.4f} {sign} {LABEL[peer]} {theirs:.4f}? {verdict} "
            f"({rel:+.1f}% relative, {ours - theirs:+.4f} absolute, {n} meshes; circmesh at least as good on "
            f"{wins}/{len(pv)} meshes{robust})")


def bars(latest: dict) -> list[str]:
    lines = ["## The bars of issue 4", ""]
    lines += ["**Clean clouds** (mean CD1 <= AFSR, F1 >= AFSR, NC >= BPA, 0 non-manifold edges):", ""]
    lines.append(bar(latest, "clean", "cd1", "afsr", False))
    lines.append(bar(latest, "clean", "f1", "afsr", True))
    lines.append(bar(latest, "clean", "nc", "bpa", True))
    nm = [r for (k, _m, m), r in latest.items() if k == "clean" and m == "circmesh" and r["status"] == "ok"]
    if nm:
        total = sum(r.get("non_manifold_edges", 0) or 0 for r in nm)
        lines.append(f"- clean: non-manifold edges, circmesh total over {len(nm)} meshes: {total} "
                     f"{'**met**' if total == 0 else '**missed**'}")
    lines += ["", "**Noisy and non-uniform clouds** (CD1 and F1 better than both AFSR and BPA):", ""]
    for kind in ("noise0.1", "noise0.2", "noise0.3", "nonuniform"):
        for key, hb in (("cd1", False), ("f1", True)):
            for peer in ("afsr", "bpa"):
                lines.append(bar(latest, kind, key, peer, hb))
    lines += ["", "**1,000,000 points** (wall <= AFSR's, peak RSS <= AFSR's, same run):", ""]
    ours = next((r for (k, _m, m), r in latest.items() if k == "1m" and m == "circmesh"), None)
    if ours is None or ours["status"] != "ok" or "wall_x" not in ours:
        lines.append(f"- 1m: **not measured** ({ours['status'] if ours else 'no circmesh row'})")
    else:
        for key, ratio, unit in (("wall_s", "wall_x", "s"), ("peak_rss_mib", "rss_x", "MiB")):
            x = ours.get(ratio)
            if x is None:
                lines.append(f"- 1m: {key}: **not measured**")
                continue
            lines.append(f"- 1m: {key} circmesh {ours[key]:.1f} {unit} = {x:.2f} × AFSR "
                         f"{'**met**' if x <= 1 else f'**missed** by {(x - 1) * 100:.0f}%'}")
        a = latest.get(("1m", ours["mesh"], "afsr"))
        if a and a.get("batch") == ours["batch"]:
            lines.append(f"- 1m: same batch {ours['batch']}; AFSR {a['wall_s']:.1f} s, {a['peak_rss_mib']:.0f} MiB; "
                         f"1-min load average at start: circmesh {ours.get('loadavg_1min', float('nan')):.1f}, "
                         f"AFSR {a.get('loadavg_1min', float('nan')):.1f} (2 cores)")
    return lines + [""]


def ratios(latest: dict, kind: str, method: str, key: str, peer: str = "afsr") -> list[float]:
    """Per-cloud ratios method / peer of key (clouds where both have a value)."""
    return [o / t for _m, o, t in paired_values(latest, kind, method, peer, key) if t]


def median(vals: list[float]) -> float | None:
    return float(np.median(vals)) if vals else None


def ratio_table(latest: dict, kinds: list[str]) -> list[str]:
    """Medians of per-cloud ratios against AFSR, per kind and method (issue 11's measure)."""
    lines = [("| kind | method | clouds | F1 ÷ AFSR | CD1 ÷ AFSR | boundary edges % (AFSR) | "
              "non-manifold edges | wall ÷ AFSR |"), "|---|---|---:|---:|---:|---:|---:|---:|"]
    for kind in kinds:
        rows = by_kind(latest, kind)
        afsr = {r["mesh"]: r for r in rows.get("afsr", []) if r["status"] == "ok"}
        for method in METHODS:
            if method == "afsr" or not rows.get(method):
                continue
            ok = [r for r in rows[method] if r["status"] == "ok"]
            bnd, bnd_a = mean([r.get("boundary_edges_pct") for r in ok]), \
                mean([afsr[r["mesh"]].get("boundary_edges_pct") for r in ok if r["mesh"] in afsr])
            nm = sum(int(r.get("non_manifold_edges") or 0) for r in ok)
            wall = median([r["wall_x"] for r in ok if r.get("wall_x") is not None])
            cells = [fmt(median(ratios(latest, kind, method, "f1")), 3), fmt(median(ratios(latest, kind, method, "cd1")), 3),
                     f"{fmt(bnd, 2)} ({fmt(bnd_a, 2)})", str(nm), fmt(wall, 2)]
            lines.append(f"| {kind} | {LABEL[method]} | {len(ok)}/{len(rows[method])} | " + " | ".join(cells) + " |")
    return lines + [""]


def scan_bars(latest: dict) -> list[str]:
    """Issue 11's mesh-level acceptance per scanner-like kind: F1 >= AFSR's (median of per-cloud
    ratios), boundary edges <= 2 x AFSR's, 0 non-manifold edges."""
    lines = ["## Scanner-like kinds (issue 11)", "",
             ("Issue 11's mesh-level bar per kind: F1 ≥ AFSR's (median of per-cloud ratios), boundary "
              "edges ≤ 2 × AFSR's (means over the clouds), 0 non-manifold edges. Medians of per-cloud "
              "ratios against the CGAL AFSR run on the same cloud, every method:"), ""]
    kinds = [k for k in SCAN_KINDS if by_kind(latest, k)]
    if not kinds:
        return lines + ["Not measured yet (`python bench/run.py --kinds uniform,ramp,range,indoor`).", ""]
    for kind in kinds:
        rows = by_kind(latest, kind)
        ok = [r for r in rows.get("circmesh", []) if r["status"] == "ok"]
        afsr = {r["mesh"]: r for r in rows.get("afsr", []) if r["status"] == "ok"}
        f1 = median(ratios(latest, kind, "circmesh", "f1"))
        bnd = mean([r.get("boundary_edges_pct") for r in ok if r["mesh"] in afsr])
        bnd_a = mean([afsr[r["mesh"]].get("boundary_edges_pct") for r in ok if r["mesh"] in afsr])
        nm = sum(int(r.get("non_manifold_edges") or 0) for r in ok)
        if f1 is None or bnd is None or bnd_a is None:
            lines.append(f"- {kind}: **not measured** (no circmesh and AFSR rows on the same clouds)")
            continue
        verdict = ["**met**" if f1 >= 1 else "**missed**", "**met**" if bnd <= 2 * bnd_a else "**missed**",
                   "**met**" if nm == 0 else "**missed**"]
        lines.append(f"- {kind} ({len(ok)} clouds): F1 ÷ AFSR {f1:.3f} {verdict[0]}; boundary edges "
                     f"{bnd:.2f}% vs 2 × {bnd_a:.2f}% {verdict[1]}; non-manifold edges {nm} {verdict[2]}")
    return lines + [""] + ratio_table(latest, kinds)


def git_head() -> str:
    res = subprocess.run(["git", "log", "-1", "--format=%h %ci"], cwd=ROOT, check=False, capture_output=True,
                         text=True)
    return res.stdout.strip() or "?"


def machine() -> str:
    model = next((ln.split(":", 1)[1].strip() for ln in subprocess.run(
        ["lscpu"], check=False, capture_output=True, text=True).stdout.splitlines() if ln.startswith("Model name")), "?")
    nproc = subprocess.run(["nproc"], check=False, capture_output=True, text=True).stdout.strip()
    return f"{model}, nproc = {nproc}, {platform.system()} {platform.release()}"


def plot_quality(latest: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = [k for k in KINDS if k in BAR_KINDS and by_kind(latest, k)]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), dpi=90)
    width = 0.8 / len(METHODS)
    for ax, key, title in ((axes[0], "cd1", "mean CD1 (×100, lower is better, log)"),
                           (axes[1], "f1", "mean F1 (higher is better)")):
        for i, m in enumerate(METHODS):
            vals = [mean([r.get(key) for r in by_kind(latest, k).get(m, []) if r["status"] == "ok"])
                    for k in kinds]
            xs = np.arange(len(kinds)) + (i - len(METHODS) / 2 + 0.5) * width
            ax.bar(xs, [v if v is not None else 0 for v in vals], width, label=LABEL[m])
        ax.set_xticks(np.arange(len(kinds)), kinds, fontsize=8)
        ax.set_title(title, fontsize=9)
        if key == "cd1":
            ax.set_yscale("log")
        else:
            ax.set_ylim(0, 1)
    axes[1].legend(fontsize=7, ncol=2, loc="lower left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_scaling(latest: dict, path: Path) -> str | None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    big = next((mesh for (k, mesh, _m) in latest if k == "1m"), None)
    if big is None:
        return None
    fig, ax = plt.subplots(figsize=(5.5, 4), dpi=90)
    for m in METHODS:
        pts = []
        for k in ("clean", "100k", "1m"):
            r = latest.get((k, big, m))
            if r and r["status"] == "ok":
                pts.append((r["points"], r["wall_s"]))
        if pts:
            ax.loglog(*zip(*pts), "o-", label=LABEL[m])
        r = latest.get(("1m", big, m))
        if r and r["status"] == "timeout":
            ax.loglog([r["points"]], [r["wall_s"]], "x", color="k")
            ax.annotate(f"{LABEL[m]} timeout", (r["points"], r["wall_s"]), fontsize=7)
    ax.set_xlabel("points")
    ax.set_ylabel("wall seconds (process, incl. I/O)")
    ax.set_title(f"wall time vs point count ({big})", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return big


def draw_mesh(ax, v: np.ndarray, t: np.ndarray, linewidth: float) -> np.ndarray:
    """Draws a mesh on a 3D axis (faces shaded by one light, boundary edges in red, a cube of
    view around it); returns the boundary edges."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    light = np.array([0.4, 0.3, 0.85]) / np.linalg.norm([0.4, 0.3, 0.85])
    tri = v[t]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    shade = 0.25 + 0.75 * np.abs(n @ light)
    ax.add_collection3d(Poly3DCollection(tri, facecolors=np.c_[shade, shade, shade], edgecolor="none"))
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    uniq, cnt = np.unique(e, axis=0, return_counts=True)
    bnd = uniq[cnt == 1]
    if len(bnd):
        ax.add_collection3d(Line3DCollection(v[bnd], colors="red", linewidths=linewidth))
    lo, hi = v.min(0), v.max(0)
    c, r = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    return bnd


def plot_renders(path: Path, mesh: str = "fandisk", methods=("circmesh", "afsr", "bpa")) -> bool:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import open3d as o3d

    files = [WORK / "meshes" / "clean" / f"{mesh}.{m}.{'off' if m == 'afsr' else 'ply'}" for m in methods]
    if not all(f.exists() for f in files):
        return False
    fig = plt.figure(figsize=(3.6 * len(methods), 3.8), dpi=80)
    for i, (m, f) in enumerate(zip(methods, files)):
        tm = o3d.io.read_triangle_mesh(str(f))
        v, t = np.asarray(tm.vertices), np.asarray(tm.triangles)
        ax = fig.add_subplot(1, len(methods), i + 1, projection="3d")
        bnd = draw_mesh(ax, v, t, linewidth=0.8)
        ax.view_init(elev=25, azim=35)
        ax.set_box_aspect(None, zoom=1.15)
        ax.set_axis_off()
        ax.set_title(f"{LABEL[m]}: {len(t)} faces, {len(bnd)} boundary edges (red)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return True


def write(rows_path: Path, md_path: Path, plots: Path, shipped: Path) -> None:
    import datetime as dt

    latest, dev, info = load(rows_path, shipped)
    plots.mkdir(parents=True, exist_ok=True)
    batches = sorted({r["batch"] for r in latest.values()})
    out = ["# circmesh benchmark results", "",
           ("Generated by `python bench/run.py` (tables: `python bench/run.py --report-only`). "
           f"Report written {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC; runs (batches, UTC): "
           f"{', '.join(batches)}."), "",
           f"Machine: {machine()}.", ""]
    if dev:
        out += [("> **Development numbers:** no circmesh row with the shipped model "
                f"(sha {info['shipped_sha']}) exists; circmesh rows use {info['model']} "
                f"(sha {info['model_sha']})."), ""]
    else:
        out += [(f"circmesh model: `models/{SHIPPED_MODEL.name}` (sha256 {info['shipped_sha']}…), "
                f"extra arguments: `{info['circmesh_args'] or 'none'}`, CPU backend (no GPU here), "
                f"all cores; circmesh binary sha256 {', '.join(info['binaries'])} (the rows do not record the "
                f"commit it was built from: see the notes; this report was written at main {git_head()})."), ""]
    out += [
        ("Method settings: circmesh defaults (threshold from the model, --max-hole 20); CGAL AFSR "
        "`advancing_front_surface_reconstruction` defaults (bench/peers/afsr.cpp, CGAL 5.5, single "
        "thread); Open3D 0.20 ball pivoting with radii 1, 2, 4 × mean NN spacing; Open3D alpha shapes "
        "with alpha = 3% and 5% of the bounding-box diagonal; Open3D screened Poisson depth 9, no "
        "density trimming. BPA and Poisson normals: `estimate_normals` (30 NN) + "
        "`orient_normals_consistent_tangent_plane(15)`, included in their time."), "",
        ("Metrics (`circmesh eval`, README \"CLI\"): both meshes normalised to bbox diagonal 1, 100k samples; "
        "CD1 ×100, CD2 ×1e5, F1 at 0.003, NC, NR in degrees, ECD1 ×100 and EF1 at 0.005 on edge "
        "samples (– where a mesh has no sharp-edge samples). *pts used %* = input points that are a "
        "vertex of some face (matched by position; n/a for Poisson, which makes new vertices). Wall = "
        "whole process (read, reconstruct, write) under `/usr/bin/time`; the Open3D peers include "
        "Python start-up and `import open3d` (~1–2 s, ~130 MiB of their RSS). ×AFSR = ratio to the "
        "CGAL AFSR run on the same cloud in the same batch; peers and circmesh were run in separate "
        "batches when the 2-core machine was shared, so compare absolute seconds only within a "
        "batch and use the ratios. Means are over the meshes each method completed "
        "(*meshes* column)."), ""]
    out += bars(latest)
    out += scan_bars(latest)
    out += ["## Tables (mean over meshes)", ""]
    for kind in KINDS:
        out += kind_table(latest, kind)
    out += per_mesh_table(latest, "clean")
    for kind in SCAN_KINDS:
        out += per_mesh_table(latest, kind)
    out += ["## Plots", ""]
    plot_quality(latest, plots / "quality.png")
    out += ["![quality per method](results/quality.png)", ""]
    big = plot_scaling(latest, plots / "scaling.png")
    if big:
        out += [(f"![wall time vs points](results/scaling.png) — {big} at 10k (Poisson disk), "
                "100k (Poisson disk) and 1M (uniform) points; each method's newest run, so peers and circmesh come "
                 "from different batches (absolute seconds depend on the load; see ×AFSR in the tables)."), ""]
    if plot_renders(plots / "renders.png"):
        out += [("![fandisk meshes](results/renders.png) — fandisk, clean 10k cloud; boundary edges "
                "in red."), ""]
    for name in ("speed.md", "speed-notes.md", "detect-needed.md"):  # bench/speed.py and notes
        if (plots / name).exists():
            out += [(plots / name).read_text()]
    # hand-written sections of other benchmarks: the run's notes, then one file per benchmark
    for name in ("notes.md", "dask.md", "assembly.md"):
        if (plots / name).exists():
            out += [(plots / name).read_text()]
    md_path.write_text("\n".join(out) + "\n")
    print(f"report: wrote {md_path} and plots under {plots}", file=sys.stderr)


if __name__ == "__main__":
    write(ROOT / "bench" / "results" / "rows.jsonl", ROOT / "bench" / "RESULTS.md", ROOT / "bench" / "results",
          SHIPPED_MODEL)
