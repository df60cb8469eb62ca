"""circmesh against CGAL Advancing Front on the evaluation clouds, in one run.

Meshes every cloud made by bench/make_clouds.py with circmesh (CPU backend) and with the CGAL
AFSR driver (bench/peers/afsr.cpp), evaluates both with `circmesh eval` against the source
mesh, and prints a markdown table plus the mean CD1/F1 ratios and the wall-time ratio.

    python bench/make_clouds.py && python bench/quality.py
"""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from evaluation import evaluate

ROOT = Path(__file__).resolve().parent.parent
CIRCMESH = ROOT / "target" / "release" / "circmesh"
AFSR = ROOT / "bench" / "peers" / "build" / "afsr"
METRICS = ["cd1", "cd2", "f1", "nc", "nr", "ecd1", "ef1"]
CHECKS = ["non_manifold_edges_pct", "boundary_edges_pct", "non_manifold_vertices", "vertices_used_pct"]


def build_tools(build: bool) -> None:
    """The AFSR driver when missing or older than its source; circmesh only when asked."""
    if build:
        subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=ROOT, check=True)
    if not CIRCMESH.exists():
        sys.exit(f"quality.py: no circmesh binary at {CIRCMESH}: give --binary, or --build")
    if not AFSR.exists() or AFSR.stat().st_mtime < (ROOT / "bench/peers/afsr.cpp").stat().st_mtime:
        AFSR.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(
            ["g++", "-O2", "-DNDEBUG", "-o", str(AFSR), str(ROOT / "bench/peers/afsr.cpp"), "-lgmp", "-lmpfr"],
            check=True,
        )


def timed(cmd: list[str]) -> tuple[float, float]:
    """Runs cmd; returns (wall seconds, peak RSS MiB) from GNU time."""
    t0 = time.perf_counter()
    res = subprocess.run(["/usr/bin/time", "-f", "%M", *cmd], check=False, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{res.stderr}")
    rss_kb = float(res.stderr.strip().splitlines()[-1])
    return wall, rss_kb / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clouds", type=Path, default=ROOT / "bench" / "work" / "clouds")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "work" / "quality")
    ap.add_argument("--circmesh-args", default="", help="extra arguments for circmesh mesh")
    ap.add_argument("--binary", type=Path, default=None, help="circmesh binary (default target/release/circmesh)")
    ap.add_argument("--build", action="store_true", help="cargo build --release first")
    args = ap.parse_args()
    global CIRCMESH
    if args.binary:
        CIRCMESH = args.binary.resolve()
    build_tools(args.build)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for cloud in sorted(args.clouds.glob("*.ply")):
        stem = cloud.stem
        name = stem.rsplit("-", 1)[0] if stem.endswith("k") and "-" in stem else stem
        reference = args.clouds / f"{name}.off"
        reference = reference if reference.exists() else None
        ours = args.out / f"{stem}.circmesh.ply"
        peer = args.out / f"{stem}.afsr.off"
        t_ours, m_ours = timed([str(CIRCMESH), "mesh", str(cloud), "-o", str(ours), "-q", *args.circmesh_args.split()])
        t_peer, m_peer = timed([str(AFSR), str(cloud.with_suffix(".xyz")), str(peer)])
        for method, mesh, wall, rss in (("circmesh", ours, t_ours, m_ours), ("afsr", peer, t_peer, m_peer)):
            ev = evaluate(CIRCMESH, mesh, reference)
            ev.update(cloud=stem, method=method, wall_s=wall, peak_rss_mib=rss)
            rows.append(ev)
            print(f"{stem:28s} {method:9s} {wall:7.2f}s " + " ".join(
                f"{k}={ev.get(k) if ev.get(k) is None else round(ev[k], 4)}" for k in METRICS + CHECKS[:2]
            ), file=sys.stderr)
    (args.out / "quality.json").write_text(json.dumps(rows, indent=1))
    print_table(rows)


def fmt(v) -> str:
    return "-" if v is None else f"{v:.4g}"


def print_table(rows: list[dict]) -> None:
    cols = ["cloud", "method"] + METRICS + CHECKS + ["wall_s", "peak_rss_mib"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(str(r[c]) if c in ("cloud", "method") else fmt(r.get(c)) for c in cols) + " |")
    with_ref = [r for r in rows if r.get("cd1") is not None]
    for key in ("cd1", "f1"):
        ours = [r[key] for r in with_ref if r["method"] == "circmesh"]
        peer = [r[key] for r in with_ref if r["method"] == "afsr"]
        if ours and peer:
            mo, mp = sum(ours) / len(ours), sum(peer) / len(peer)
            print(f"\nmean {key}: circmesh {mo:.4f}, afsr {mp:.4f}, ratio circmesh/afsr {mo / mp:.3f}")
    big = [r for r in rows if r["cloud"] == "building"]
    if len(big) == 2:
        ours, peer = (next(r for r in big if r["method"] == m) for m in ("circmesh", "afsr"))
        print(f"building (100k points): circmesh {ours['wall_s']:.2f} s, afsr {peer['wall_s']:.2f} s, "
              f"speed ratio afsr/circmesh {peer['wall_s'] / ours['wall_s']:.2f}x; "
              f"threads={os.cpu_count()}")


if __name__ == "__main__":
    main()
