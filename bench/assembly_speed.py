"""Assembly time of two circmesh binaries on the same clouds, run alternately (shared machine).

For each cloud, in memory and tiled (`--tile-points`), the base and the new binary mesh it in
turn, `--repeats` times each (base, new, base, new, ...), on the CPU backend with one thread.
Prints a Markdown table: the `assemble` stage time of each run (from `-v`), whether the new
output is byte-identical to the base output, and the 1-minute load average before each run.

    python bench/assembly_speed.py --base /tmp/circmesh-base --new target/release/circmesh \\
        CLOUD.ply [CLOUD.ply ...]
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ASSEMBLE = re.compile(r"assemble ([0-9.]+)s")


def run(binary: str, cloud: Path, out: Path, tile_points: int | None) -> float:
    """Meshes `cloud` into `out`; returns the assemble stage's seconds."""
    cmd = [binary, "mesh", str(cloud), "-o", str(out), "--backend", "cpu", "--threads", "1", "-v"]
    if tile_points:
        cmd += ["--tile-points", str(tile_points)]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if res.returncode != 0:
        sys.exit(f"assembly_speed: {' '.join(cmd)} failed:\n{res.stderr}")
    m = ASSEMBLE.search(res.stderr)
    if not m:
        sys.exit(f"assembly_speed: no assemble time in the output of {' '.join(cmd)}")
    return float(m.group(1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the binary before the change")
    ap.add_argument("--new", required=True, help="the binary after the change")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--tile-points", type=int, default=40_000)
    ap.add_argument("clouds", nargs="+", type=Path)
    args = ap.parse_args()
    print("| cloud | route | base assemble s | new assemble s | new ÷ base | byte-identical | load (1 min) |")
    print("|---|---|---|---|---:|---|---|")
    with tempfile.TemporaryDirectory(prefix="assembly-speed-") as tmp:
        for cloud in args.clouds:
            for route, tiles in (("in memory", None), (f"tiled {args.tile_points}", args.tile_points)):
                base_s, new_s, loads, same = [], [], [], True
                for _ in range(args.repeats):
                    for name, binary, times in (("base", args.base, base_s), ("new", args.new, new_s)):
                        loads.append(os.getloadavg()[0])
                        times.append(run(binary, cloud, Path(tmp) / f"{name}.ply", tiles))
                    same &= (Path(tmp) / "base.ply").read_bytes() == (Path(tmp) / "new.ply").read_bytes()
                ratio = min(new_s) / min(base_s)
                fmt = " / ".join
                print(f"| {cloud.name} | {route} | {fmt(f'{t:.2f}' for t in base_s)} | "
                      f"{fmt(f'{t:.2f}' for t in new_s)} | {ratio:.2f} | {'yes' if same else 'NO'} | "
                      f"{fmt(f'{x:.1f}' for x in loads)} |")


if __name__ == "__main__":
    main()
