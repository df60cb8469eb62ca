#!/usr/bin/env python3
"""Converts a float PLY point cloud (e.g. bench/tiling_bench.py's or bench/view_watch.py's
`scene-N.ply`) to a georeferenced LAZ the way scanners write one (issue 14's 20M-point LAZ
run): UTM-like offsets, millimetre scale, LAS 1.4 point format 3 with intensity and
classification set, compressed by laspy with lazrs.

    python3 bench/scene_to_laz.py bench/work/view/scene-20000000.ply /tmp/scene-20m.laz
    /usr/bin/time -v target/release/circmesh mesh /tmp/scene-20m.laz -o out.ply --backend cpu --json
"""

import sys

import laspy
import numpy as np


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    src, dst = sys.argv[1], sys.argv[2]
    with open(src, "rb") as f:
        raw = f.read()
    end = raw.index(b"end_header\n") + 11
    if b"property float x" not in raw[:end]:
        sys.exit(f"{src}: expected a PLY of float x, y, z only")
    p = np.frombuffer(raw, dtype="<f4", offset=end).reshape(-1, 3).astype(np.float64)
    p = p + np.array([512000.0, 4123000.0, 100.0])
    header = laspy.LasHeader(point_format=3, version="1.4")
    header.offsets = np.floor(p.min(axis=0))
    header.scales = [0.001, 0.001, 0.001]
    las = laspy.LasData(header)
    las.x, las.y, las.z = p[:, 0], p[:, 1], p[:, 2]
    las.intensity = (np.arange(len(p)) % 4096).astype(np.uint16)
    las.classification = np.full(len(p), 2, np.uint8)
    las.write(dst, laz_backend=laspy.LazBackend.LazrsParallel)
    print(f"{len(p):,} points -> {dst}")


if __name__ == "__main__":
    main()
