#!/usr/bin/env python3
"""Tiled out-of-core meshing benchmark (issue 6): peak RSS and time per point.

Generates a synthetic indoor scene (pure Python, no dependencies): a row of rooms (floor and
four walls, with a door gap) each holding a few evaluation meshes (CGAL sample data), scaled and
rotated, the whole surface sampled uniformly by area with a fixed seed. Then runs
`circmesh mesh --tile-points N` on it under /usr/bin/time -v and prints points, tiles, seconds,
microseconds per point and peak RSS, with the resident size sampled every 2 s (the highest
sample and when; the samples in WORK/rss-N.tsv) and -v's counters of fixed faces and seam batches.

    python3 bench/tiling_bench.py --points 2000000 20000000   # the issue-6 table (~40 min)
    python3 bench/tiling_bench.py --points 200000 --compare   # also in memory: face identity

With several sizes, a table compares time per point with the first size (same run, same
machine load).

Options: --bin (default target/release/circmesh), --model, --tile-points (default 200000),
--work DIR (default bench/work/tiling), --meshes DIR (default /tmp/cgal/data/meshes).
"""

import argparse
import math
import random
import re
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MESHES = ["bunny00.off", "armadillo.off", "elephant.off", "fandisk.off", "rotor.off", "anchor.off",
          "man.off", "blade.off"]


def read_off(path):
    toks = []
    with open(path) as f:
        for line in f:
            line = line.split("#")[0].strip()
            if line:
                toks.extend(line.split())
    assert toks[0].endswith("OFF"), path
    nv, nf = int(toks[1]), int(toks[2])
    i = 4
    verts = []
    for _ in range(nv):
        verts.append((float(toks[i]), float(toks[i + 1]), float(toks[i + 2])))
        i += 3
    tris = []
    for _ in range(nf):
        n = int(toks[i])
        idx = [int(t) for t in toks[i + 1:i + 1 + n]]
        i += 1 + n
        for k in range(1, n - 1):
            tris.append((idx[0], idx[k], idx[k + 1]))
    return verts, tris


def normalise(verts, size):
    lo = [min(v[k] for v in verts) for k in range(3)]
    hi = [max(v[k] for v in verts) for k in range(3)]
    s = size / max(hi[k] - lo[k] for k in range(3))
    c = [(lo[k] + hi[k]) / 2 for k in range(3)]
    return [tuple((v[k] - c[k]) * s for k in range(3)) for v in verts], [(hi[k] - lo[k]) * s for k in range(3)]


def area(a, b, c):
    u = [b[k] - a[k] for k in range(3)]
    v = [c[k] - a[k] for k in range(3)]
    x = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
    return 0.5 * math.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2)


def scene(meshes_dir, rooms):
    """Triangles (world coordinates) of `rooms` rooms in a row, 6 x 6 x 3 m each."""
    objs = []
    for name in MESHES:
        p = Path(meshes_dir) / name
        if p.exists():
            objs.append(read_off(p))
    if not objs:
        sys.exit(f"no evaluation meshes in {meshes_dir} (extract /usr/share/doc/libcgal-dev/data.tar.gz)")
    rng = random.Random(1)
    tris = []
    W, H = 6.0, 3.0
    for r in range(rooms):
        x0 = r * W
        quads = [
            ((x0, 0, 0), (x0 + W, 0, 0), (x0 + W, W, 0), (x0, W, 0)),  # floor
            ((x0, 0, 0), (x0 + W, 0, 0), (x0 + W, 0, H), (x0, 0, H)),  # walls
            ((x0, W, 0), (x0 + W, W, 0), (x0 + W, W, H), (x0, W, H)),
            ((x0, 0, 0), (x0, W, 0), (x0, W, H), (x0, 0, H)),
        ]
        for q in quads:
            tris.append((q[0], q[1], q[2]))
            tris.append((q[0], q[2], q[3]))
        for j in range(4):
            verts, ft = objs[(r * 4 + j) % len(objs)]
            size = rng.uniform(0.8, 1.6)
            v, ext = normalise(verts, size)
            th = rng.uniform(0, 2 * math.pi)
            cx, cy = x0 + 1.5 + 3.0 * (j % 2), 1.5 + 3.0 * (j // 2)
            cz = ext[2] / 2 + 0.05
            ct, st = math.cos(th), math.sin(th)
            w = [(cx + ct * p[0] - st * p[1], cy + st * p[0] + ct * p[1], cz + p[2]) for p in v]
            for a, b, c in ft:
                tris.append((w[a], w[b], w[c]))
    return tris


def sample(tris, n, path):
    areas = [area(*t) for t in tris]
    total = sum(areas)
    rng = random.Random(7)
    with open(path, "wb") as f:
        f.write(f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\n"
                "property float x\nproperty float y\nproperty float z\nend_header\n".encode())
        # stratified by triangle: expected count area/total*n, remainder by chance
        written = 0
        buf = bytearray()
        for t, a in zip(tris, areas):
            m = a / total * n
            k = int(m) + (1 if rng.random() < m - int(m) else 0)
            k = min(k, n - written)
            for _ in range(k):
                u, v = rng.random(), rng.random()
                if u + v > 1:
                    u, v = 1 - u, 1 - v
                p = [t[0][i] + u * (t[1][i] - t[0][i]) + v * (t[2][i] - t[0][i]) for i in range(3)]
                buf += struct.pack("<fff", *p)
            written += k
            if len(buf) > 1 << 20:
                f.write(buf)
                buf.clear()
        while written < n:  # top up on the floor
            buf += struct.pack("<fff", rng.uniform(0, 6), rng.uniform(0, 6), 0.0)
            written += 1
        f.write(buf)


def resident_kb(pid):
    """The resident size of the process /usr/bin/time `pid` runs (0 while it has none)."""
    try:
        kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
        for line in Path(f"/proc/{kids[0]}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, IndexError):
        pass
    return 0


def run(cmd, timeline=None):
    """Runs `cmd` under /usr/bin/time -v; with `timeline` (a path), samples the resident size
    every 2 s into it (seconds, MB) so that a peak can be placed among the stages."""
    t = time.time()
    with tempfile.TemporaryFile("w+") as err:
        p = subprocess.Popen(["/usr/bin/time", "-v"] + cmd, stdout=subprocess.DEVNULL, stderr=err,
                             text=True)
        samples = []
        while p.poll() is None:
            if timeline:
                samples.append((time.time() - t, resident_kb(p.pid) / 1024))
            time.sleep(2)
        err.seek(0)
        stderr = err.read()
    dt = time.time() - t
    if p.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{stderr[-2000:]}")
    if timeline:
        Path(timeline).write_text("".join(f"{s:.0f}\t{m:.0f}\n" for s, m in samples))
        top = max(samples, key=lambda x: x[1], default=(0, 0))
        print(f"  resident size every 2 s -> {timeline}; highest {top[1]:.0f} MB at {top[0]:.0f} s "
              f"of {dt:.0f} s", flush=True)
    rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", stderr).group(1)) * 1024
    lines = stderr.splitlines()
    summary = [l for l in lines if l.startswith("circmesh:")]
    # -v's counters that place the memory: fixed faces held, the seam pass's batches
    counters = re.findall(r"(max_fixed_faces|batches|max_batch_points|max_batch_faces|seam_seconds)"
                          r": ([0-9.]+)", stderr)
    if counters:
        print("  " + ", ".join(f"{k} {v}" for k, v in counters), flush=True)
    return dt, rss, summary[-1] if summary else ""


def faces_of(path):
    with open(path, "rb") as fh:
        d = fh.read()
    h = d.index(b"end_header\n") + 11
    hdr = d[:h].decode()
    nv = int(hdr.split("element vertex ")[1].split()[0])
    nf = int(hdr.split("element face ")[1].split()[0])
    off = h + nv * (12 if "float x" in hdr else 24)
    return {tuple(sorted(struct.unpack_from("<iii", d, off + 13 * i + 1))) for i in range(nf)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, nargs="+", default=[2_000_000])
    ap.add_argument("--tile-points", type=int, default=200_000)
    ap.add_argument("--bin", default=str(ROOT / "target/release/circmesh"))
    ap.add_argument("--model", default=None)
    ap.add_argument("--work", default=str(ROOT / "bench/work/tiling"))
    ap.add_argument("--meshes", default="/tmp/cgal/data/meshes")
    ap.add_argument("--compare", action="store_true", help="also mesh in memory; face identity")
    a = ap.parse_args()
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    rows = [bench_size(a, work, n) for n in a.points]
    print("\n| points | tiles | seconds | us/point | ratio to first | peak RSS MB |")
    print("|---:|---:|---:|---:|---:|---:|")
    for n, tiles, dt, rss in rows:
        per = 1e6 * dt / n
        first = 1e6 * rows[0][2] / rows[0][0]
        print(f"| {n} | {tiles} | {dt:.1f} | {per:.1f} | {per / first:.2f} | {rss / 1e6:.0f} |")


def bench_size(a, work, points):
    rooms = max(1, round(points / 500_000))
    cloud = work / f"scene-{points}.ply"
    if not cloud.exists():
        t = time.time()
        sample(scene(a.meshes, rooms), points, cloud)
        print(f"scene: {rooms} rooms, {points} points -> {cloud} ({time.time() - t:.1f}s)")
    model = ["--model", a.model] if a.model else []
    out = work / f"scene-{points}-tiled.ply"
    dt, rss, summary = run([a.bin, "mesh", str(cloud), "-o", str(out), "--tile-points",
                            str(a.tile_points), "--backend", "cpu", "-v"] + model,
                           timeline=work / f"rss-{points}.tsv")
    tiles = re.search(r"(\d+) tiles", summary)
    print(f"tiled: {points} points, {tiles.group(1) if tiles else '?'} tiles of <= {a.tile_points}, "
          f"{dt:.1f} s, {1e6 * dt / points:.1f} us/point, peak RSS {rss / 1e6:.0f} MB", flush=True)
    print(f"  {summary}", flush=True)
    if a.compare:
        mem = work / f"scene-{points}-memory.ply"
        dt2, rss2, s2 = run([a.bin, "mesh", str(cloud), "-o", str(mem), "--backend", "cpu"] + model)
        A, B = faces_of(mem), faces_of(out)
        common = len(A & B)
        print(f"in memory: {dt2:.1f} s, peak RSS {rss2 / 1e6:.0f} MB; faces {len(A)} vs tiled {len(B)}, "
              f"identical {100 * common / max(1, len(A | B)):.3f}%")
        print(f"  {s2}")
    out.unlink(missing_ok=True)
    return points, tiles.group(1) if tiles else "?", dt, rss


if __name__ == "__main__":
    main()
