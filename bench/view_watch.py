#!/usr/bin/env python3
"""Watch a streamed run live in `circmesh view` (issue 19): screenshots while it runs.

Meshes a synthetic indoor scene (bench/tiling_bench.py's rooms of CGAL evaluation meshes) with
`circmesh mesh --stream DIR`, serves DIR with `circmesh view`, and every --every seconds takes
a headless Chromium screenshot and reads the page's numbers (tiles shown, tiles final in the
manifest). After the run: the final view and the frame time the page measured (frames drawn
and read back, timed against the server clock). Prints a table; pictures go to --out.

    python3 bench/view_watch.py --points 2000000 --tile-points 100000 --every 30

Options: --bin (default target/release/circmesh), --work (default bench/work/view),
--out (default bench/work/view/shots), --meshes (default /tmp/cgal/data/meshes),
--faces (page face budget, default the page's).
"""

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tiling_bench import ROOT, sample, scene

CHROMIUM = ["chromium", "--headless", "--no-sandbox", "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader", "--window-size=1200,800", "--virtual-time-budget=20000"]


def shown(dom, key):
    m = re.search(rf'id="{key}">([^<]*)<', dom)
    return m.group(1) if m else "?"


def look(url, png):
    subprocess.run(CHROMIUM + [f"--screenshot={png}", url], check=True, capture_output=True, timeout=300)
    dom = subprocess.run(CHROMIUM + ["--dump-dom", url], check=True, capture_output=True, text=True,
                         timeout=300).stdout
    return {k: shown(dom, k) for k in ["tiles-shown", "tiles-final", "tiles-total", "faces-drawn",
                                       "boundary", "frame-ms", "status"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=2_000_000)
    ap.add_argument("--tile-points", type=int, default=100_000)
    ap.add_argument("--every", type=float, default=30.0)
    ap.add_argument("--bin", default=str(ROOT / "target/release/circmesh"))
    ap.add_argument("--work", default=str(ROOT / "bench/work/view"))
    ap.add_argument("--out", default=None)
    ap.add_argument("--meshes", default="/tmp/cgal/data/meshes")
    ap.add_argument("--faces", type=int, default=None)
    a = ap.parse_args()
    work = Path(a.work)
    out = Path(a.out) if a.out else work / "shots"
    out.mkdir(parents=True, exist_ok=True)
    cloud = work / f"scene-{a.points}.ply"
    if not cloud.exists():
        sample(scene(a.meshes, max(1, round(a.points / 500_000))), a.points, cloud)
    stream = work / f"stream-{a.points}"
    env = dict(os.environ, XDG_RUNTIME_DIR=os.environ.get("XDG_RUNTIME_DIR", "/tmp"))
    t0 = time.time()
    run = subprocess.Popen([a.bin, "mesh", str(cloud), "-o", str(work / "mesh.ply"), "--backend", "cpu",
                            "-q", "--tile-points", str(a.tile_points), "--stream", str(stream)], env=env)
    while not (stream / "manifest.json").exists() and run.poll() is None:
        time.sleep(0.5)
    view = subprocess.Popen([a.bin, "view", str(stream), "--port", "0"], stdout=subprocess.PIPE, text=True,
                            env=env)
    # one poll per look: the page loads what is final, draws once, and is photographed
    url = re.search(r"http://\S+", view.stdout.readline()).group(0) + "?poll=60000"
    if a.faces:
        url += f"&faces={a.faces}"
    rows = []
    k = 0
    try:
        while True:
            finished = run.poll() is not None
            png = out / (f"live-{k:02d}.png" if not finished else "final.png")
            t = time.time() - t0
            seen = look(url, png)
            manifest = json.loads((stream / "manifest.json").read_text())
            rows.append((t, manifest["final_tiles"], seen, png.name))
            print(f"{t:7.1f} s  manifest {manifest['final_tiles']}/{manifest['total_tiles']}  page "
                  f"{seen['tiles-shown']} shown  {png.name}", flush=True)
            if finished:
                break
            k += 1
            deadline = time.time() + a.every
            while time.time() < deadline and run.poll() is None:
                time.sleep(0.5)
    finally:
        view.terminate()
    if run.returncode != 0:
        sys.exit(f"the meshing run failed ({run.returncode})")
    last = rows[-1][2]
    print(f"\nload average {os.getloadavg()[0]:.1f}; {a.points:,} points, tiles of <= {a.tile_points:,}\n")
    print("| time (s) | final tiles (manifest) | tiles on the page | faces drawn | picture |")
    print("|---:|---:|---:|---:|---|")
    for t, fin, seen, name in rows:
        print(f"| {t:.0f} | {fin} / {seen['tiles-total']} | {seen['tiles-shown']} | {seen['faces-drawn']} | {name} |")
    print(f"\nfinal: {last['status']}, boundary edges {last['boundary']}, frame time {last['frame-ms']} ms "
          f"(1200x800, SwiftShader software WebGL, {last['faces-drawn']} faces drawn)")


if __name__ == "__main__":
    main()
