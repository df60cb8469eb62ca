"""Seams of tiled runs (issue 12, item 4): boundary, non-manifold and inconsistently wound edges
of the same cloud meshed in memory and in tiles, with the wall time and the `assemble` seconds
of the summary line.

Clouds: examples/kitten.ply, the 100k white-noise sample of fandisk (bench/clouds.py kind
uniform100k) and the building scan (kind building); `--with-1m` adds the 1M-point cloud of
the benchmark (kind 1m: bunny00 sampled uniformly by area, i.e. white noise), meshed by the
default route only (tiled in memory with the default tile size).

    python bench/seams.py --binary target/release/circmesh [--tiles 10000,20000] [--stream]

Edges are counted from the written PLY (numpy), not taken from the summary, so a wrong
summary cannot hide a defect: boundary = undirected edges with one face, non-manifold = more
than two, inconsistent = a directed edge used by two faces. Percentages are of all edges.
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from clouds import DEFAULT_OUT, make
from make_clouds import ROOT


def read_faces(path: Path) -> np.ndarray:
    """Faces of a binary PLY written by circmesh (float xyz, uchar-count int faces)."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode()
    nv = int(re.search(r"element vertex (\d+)", header).group(1))
    nf = int(re.search(r"element face (\d+)", header).group(1))
    props = len(re.findall(r"^property (float|double) ", header, re.MULTILINE))
    width = 4 if "property float x" in header else 8
    rec = np.dtype([("n", "u1"), ("v", "<i4", 3)])
    faces = np.frombuffer(data, dtype=rec, count=nf, offset=end + nv * props * width)
    if nf and not (faces["n"] == 3).all():
        raise SystemExit(f"seams: {path}: not a triangle mesh")
    return faces["v"].astype(np.int64)


def edge_counts(faces: np.ndarray) -> dict:
    """Edges, boundary, non-manifold and inconsistently wound edges of a face list."""
    if len(faces) == 0:
        return {"edges": 0, "boundary": 0, "non_manifold": 0, "inconsistent": 0}
    a = faces.reshape(-1)
    b = np.roll(faces, -1, axis=1).reshape(-1)
    directed = a * (1 << 32) + b
    _, dcount = np.unique(directed, return_counts=True)
    und = np.minimum(a, b) * (1 << 32) + np.maximum(a, b)
    _, ucount = np.unique(und, return_counts=True)
    return {
        "edges": len(ucount),
        "boundary": int((ucount == 1).sum()),
        "non_manifold": int((ucount > 2).sum()),
        "inconsistent": int((dcount > 1).sum()),
    }


def run(binary: Path, cloud: Path, out: Path, args: list[str]) -> dict:
    out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    proc = subprocess.run([str(binary), "mesh", str(cloud), "-o", str(out), *args],
                          check=False, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"seams: {cloud.name} {' '.join(args)} failed: {proc.stderr.strip()[-500:]}")
    m = re.search(r"assemble ([0-9.]+)s", proc.stderr)
    row = edge_counts(read_faces(out))
    row.update(wall=wall, assemble=float(m.group(1)) if m else float("nan"))
    row["tiles"] = (re.search(r"; (\d+) tiles", proc.stderr) or [None, "1"])[1]
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--binary", type=Path, default=ROOT / "target" / "release" / "circmesh")
    ap.add_argument("--tiles", default="10000,20000", help="--tile-points values")
    ap.add_argument("--clouds", default="kitten,uniform100k,building")
    ap.add_argument("--stream", action="store_true", help="also stream the smallest tiling")
    ap.add_argument("--with-1m", action="store_true", help="also the 1M white-noise bunny00")
    ap.add_argument("--skip-memory", action="store_true",
                    help="tiled runs only (the in-memory path is the same in both binaries)")
    ap.add_argument("--work", type=Path, default=ROOT / "bench" / "work" / "seams",
                    help="outputs go to WORK/<binary's file name>/")
    args = ap.parse_args()
    args.work = args.work / args.binary.name
    clouds = {
        "kitten": ROOT / "examples" / "kitten.ply",
        "uniform100k": lambda: make("uniform100k", "fandisk", DEFAULT_OUT),
        "building": lambda: make("building", "building", DEFAULT_OUT),
        "1m": lambda: make("1m", "bunny00", DEFAULT_OUT),
    }
    names = args.clouds.split(",") + (["1m"] if args.with_1m else [])
    tiles = [int(t) for t in args.tiles.split(",") if t]
    print(f"binary {args.binary}, load average {os.getloadavg()[0]:.1f} at start")
    print("| cloud | run | tiles | edges | boundary | boundary % | non-manifold | inconsistent "
          "| assemble s | wall s |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name in names:
        src = clouds[name]
        cloud = src if isinstance(src, Path) else src()
        if name == "kitten":
            configs = [("in memory", ["--tile-points", "0"]), ("tiled 1000", ["--tile-points", "1000"])]
        elif name == "1m":
            configs = [("default route", [])]
        else:
            configs = [("in memory", ["--tile-points", "0"])]
            configs += [(f"tiled {t}", ["--tile-points", str(t)]) for t in tiles]
        if args.skip_memory:
            configs = [c for c in configs if c[0] != "in memory"]
        if args.stream and name != "1m":
            t = str(tiles[0]) if name != "kitten" else "1000"
            sdir = args.work / f"{name}-stream"
            shutil.rmtree(sdir, ignore_errors=True)
            configs.append((f"stream {t}", ["--tile-points", t, "--stream", str(sdir)]))
        for label, extra in configs:
            out = args.work / f"{name}-{label.replace(' ', '-')}.ply"
            r = run(args.binary, cloud, out, extra)
            pct = 100.0 * r["boundary"] / max(r["edges"], 1)
            print(f"| {name} | {label} | {r['tiles']} | {r['edges']} | {r['boundary']} | {pct:.3f} "
                  f"| {r['non_manifold']} | {r['inconsistent']} | {r['assemble']:.2f} | {r['wall']:.1f} |",
                  flush=True)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
