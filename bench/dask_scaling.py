"""circmesh.dask on 1 and 2 local worker processes (one thread each) against the CLI on the
same cloud: wall time, time per point, the serial part (plan, spill, the finalisation chain,
write), the sum of the per-tile detections, each worker's peak RSS and whether the output is
the CLI's, byte for byte. Prints a table, the load average, and the model for N machines:

    T(N) = io + max(chain, (chain + detect) / N)

io: plan, spill, write (one process each); chain: the finalisations, one after another;
detect: the detections, independent; a finalisation runs while other workers detect.

The cloud (`--cloud`): `torus`, N points uniformly by area on a torus (numpy, seeded), a
binary PLY of doubles; or `scene`, the indoor scene of bench/tiling_bench.py (rooms holding
evaluation meshes, needs /tmp/cgal/data/meshes: scripts/cgal-data), the benchmark's 20M
cloud. `--no-cli` skips the CLI run (the 20M one takes long): the outputs of 1 and 2 workers
are then compared with each other. Run with a Python that has circmesh (release build),
dask and distributed, e.g.

    CIRCMESH_PY_PROFILE=release scripts/python-tests   # (a later plain run reinstalls dev)
    ~/.cache/circmesh-py-venv/bin/python bench/dask_scaling.py --points 2000000
    ~/.cache/circmesh-py-venv/bin/python bench/dask_scaling.py --cloud scene --points 20000000 --no-cli
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def torus(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = np.empty((0, 3))
    while len(out) < n:
        u, v, w = rng.random((3, 2 * n))
        theta, phi = 2 * np.pi * u, 2 * np.pi * v
        keep = w < (1 + 0.35 * np.cos(phi)) / 1.35
        theta, phi = theta[keep], phi[keep]
        ring = 1 + 0.35 * np.cos(phi)
        pts = np.stack([ring * np.cos(theta), ring * np.sin(theta), 0.35 * np.sin(phi)], axis=1)
        out = np.concatenate([out, pts])
    return out[:n]


def write_ply(path: Path, points: np.ndarray) -> None:
    header = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(points)}\n"
        "property double x\nproperty double y\nproperty double z\nend_header\n"
    )
    path.write_bytes(header.encode() + np.ascontiguousarray(points, dtype="<f8").tobytes())


def peak_rss_kib() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=2_000_000)
    ap.add_argument("--tile-points", type=int, default=200_000)
    ap.add_argument("--cli", default=str(ROOT / "target" / "release" / "circmesh"))
    ap.add_argument("--scratch", default="/tmp/dask-bench")
    ap.add_argument("--cloud", choices=["torus", "scene"], default="torus")
    ap.add_argument("--meshes", default="/tmp/cgal/data/meshes")
    ap.add_argument("--no-cli", action="store_true", help="compare 2 workers with 1 instead")
    ap.add_argument("--workers", default="1,2",
                    help="worker counts to run, e.g. 2 alone (the 20M pair takes over an hour)")
    ap.add_argument("--cloud-file", type=Path,
                    help="an existing cloud instead of sampling one (e.g. tiling_bench's scene)")
    args = ap.parse_args()
    counts = [int(w) for w in args.workers.split(",")]
    import circmesh.dask
    from distributed import Client, LocalCluster

    scratch = Path(args.scratch)
    shutil.rmtree(scratch, ignore_errors=True)
    scratch.mkdir(parents=True)
    cloud = scratch / "cloud.ply"
    if args.cloud_file:
        cloud = args.cloud_file
    elif args.cloud == "torus":
        write_ply(cloud, torus(args.points, seed=11))
    else:
        sys.path.insert(0, str(ROOT / "bench"))
        import tiling_bench

        rooms = max(1, round(args.points / 500_000))
        tiling_bench.sample(tiling_bench.scene(args.meshes, rooms), args.points, cloud)
    opts = {"backend": "cpu", "tile_points": args.tile_points, "threads": 1}
    rows = []
    reference = None
    if not args.no_cli:
        t = time.perf_counter()
        cli_out = scratch / "cli.ply"
        subprocess.run(
            [args.cli, "mesh", cloud, "-o", cli_out, "--backend", "cpu", "-q", "--threads", "1",
             "--tile-points", str(args.tile_points)],
            check=True,
        )
        rows.append(("CLI, 1 thread", time.perf_counter() - t, None, None, None, True))
        reference = cli_out.read_bytes()
    models = {}
    for workers in counts:
        run = Path(tempfile.mkdtemp(dir=scratch, prefix=f"run{workers}-"))
        out = scratch / f"dask{workers}.ply"
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as c, Client(c) as client:
            t = time.perf_counter()
            s = circmesh.dask.mesh_file(cloud, out, client, run, **opts)
            wall = time.perf_counter() - t
            rss = max(client.run(peak_rss_kib).values()) * 1024
        st = s["step_seconds"]
        serial = st["plan"] + st["spill"] + st["finalise"] + st["write"]
        io_s = st["plan"] + st["spill"] + st["write"]
        models[workers] = (serial, st["detect"], s["tiles"], io_s, st["finalise"])
        steps = ", ".join(f"{k} {v:.1f}" for k, v in st.items())
        print(f"{workers} worker(s), seconds per step kind: {steps}", flush=True)
        if reference is None:
            reference = out.read_bytes()
        rows.append((f"dask, {workers} worker(s)", wall, serial, st["detect"], rss,
                     out.read_bytes() == reference))
        shutil.rmtree(run)
        out.unlink()
    same = f"{counts[0]} worker(s)' output" if args.no_cli else "the CLI's output"
    print(f"{args.cloud}: {args.points} points, tiles of {args.tile_points}; '= ref': {same}; "
          "load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}, {os.cpu_count()} cores")
    print("| run | wall s | us/point | serial s | detect s (sum) | peak RSS/worker | = ref |")
    print("|---|---|---|---|---|---|---|")
    for name, wall, serial, det, rss, same in rows:
        f = (lambda x, fmt: "" if x is None else fmt.format(x))
        print(f"| {name} | {wall:.1f} | {1e6 * wall / args.points:.2f} | {f(serial, '{:.1f}')} "
              f"| {f(det, '{:.1f}')} | {f(rss and rss / 2**20, '{:.0f} MiB')} | {same} |")
    if 1 in models and 2 in models:
        one, two = rows[-2][1], rows[-1][1]
        print(f"throughput 2 workers / 1 worker: {one / two:.2f}x")
    # the model from the fewest workers' steps (with more, side by side, each step runs slower)
    serial, det, tiles, io_s, chain = models[min(models)]
    print(f"one worker's time estimated as the sum of the step seconds: {serial + det:.1f} s")
    print(f"serial share ({min(models)} worker(s)): {serial / (serial + det):.2f}; per tile: chain "
          f"{chain / tiles:.2f} s, detect {det / tiles:.2f} s; io {io_s:.1f} s")
    scale = 1e9 / args.points
    for n in (2, 64):
        t_n = io_s + max(chain, (chain + det) / n)
        print(f"model, {n} workers: {t_n:.0f} s here; 1e9 points: {t_n * scale / 3600:.1f} h "
              "(per-tile costs scaled linearly with the points)")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
