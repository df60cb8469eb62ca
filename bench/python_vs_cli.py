"""The Python package against the CLI on the same 1M-point cloud (issue 15's acceptance):
wall time of `circmesh.mesh(points)` against the whole `circmesh mesh` process, peak RSS of
both processes, and whether the faces are identical. Prints a table.

The cloud: N points sampled uniformly by area (numpy, seeded) on a CGAL demo mesh, kept as a
float64 .npy for Python and as a binary PLY of doubles for the CLI, so both mesh exactly the
same values. Each repeat runs the CLI and Python in fresh processes, alternately; peak RSS is
each child's ru_maxrss. "python base" is a Python process that imports circmesh and loads the
array but does not mesh: what Python holds before the library starts; its peak less the
array is the interpreter's own. The last column is what the Python process holds beyond the
CLI and the interpreter, in copies of the points: at most 1 (the caller's array) is the
target; below 0 means the CLI's own fixed overhead is the larger.

Run with a Python that has the circmesh package (release build) installed, e.g.

    CIRCMESH_PY_PROFILE=release scripts/python-tests   # or: pip install ./python
    ~/.cache/circmesh-py-venv/bin/python bench/python_vs_cli.py --repeats 3
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import resource, sys, time, numpy as np
import circmesh
pts = np.load(sys.argv[1])
mesh = sys.argv[2] == "mesh"
t = time.perf_counter()
if mesh:
    faces = circmesh.mesh(pts, backend="cpu")
    np.save(sys.argv[3], faces)
print(f"{time.perf_counter() - t:.3f}")
"""


def read_off(path: Path) -> tuple[np.ndarray, np.ndarray]:
    toks = [t for line in path.read_text().splitlines() for t in line.split("#")[0].split()]
    nv, nf = int(toks[1]), int(toks[2])
    verts = np.array(toks[4 : 4 + 3 * nv], dtype=np.float64).reshape(nv, 3)
    tris, i = [], 4 + 3 * nv
    for _ in range(nf):
        n = int(toks[i])
        idx = [int(t) for t in toks[i + 1 : i + 1 + n]]
        tris += [(idx[0], idx[k], idx[k + 1]) for k in range(1, n - 1)]
        i += 1 + n
    return verts, np.array(tris)


def sample(verts: np.ndarray, tris: np.ndarray, n: int, seed: int) -> np.ndarray:
    a, b, c = (verts[tris[:, k]] for k in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    rng = np.random.default_rng(seed)
    t = rng.choice(len(tris), size=n, p=area / area.sum())
    u, v = rng.random((2, n))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    return a[t] + u[:, None] * (b[t] - a[t]) + v[:, None] * (c[t] - a[t])


def write_ply_double(path: Path, pts: np.ndarray) -> None:
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(pts)}\nproperty double x\nproperty double y\nproperty double z\n"
        "end_header\n"
    )
    path.write_bytes(header.encode() + pts.astype("<f8").tobytes())


def read_ply_faces(path: Path) -> np.ndarray:
    """Faces of a binary PLY circmesh wrote (`property list uchar int vertex_indices`)."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode()
    nv = int(header.split("element vertex ")[1].split()[0])
    nf = int(header.split("element face ")[1].split()[0])
    coord = 8 if "property double x" in header else 4
    body = np.frombuffer(data, dtype=np.uint8, offset=end + nv * 3 * coord)
    rows = body[: nf * 13].reshape(nf, 13)
    assert (rows[:, 0] == 3).all()
    return rows[:, 1:].copy().view("<i4").astype(np.uint32)


def run_child(cmd: list[str]) -> tuple[float, int, str]:
    """Wall seconds, peak RSS (bytes) and stdout of one child process."""
    t = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t
    out, err = p.stdout.read().decode(), p.stderr.read().decode()
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        sys.exit(f"{cmd[0]} failed: {err}")
    return wall, usage.ru_maxrss * 1024, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--mesh", default="armadillo", help="CGAL demo mesh to sample")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cli", type=Path, default=ROOT / "target" / "release" / "circmesh")
    ap.add_argument("--work", type=Path, default=ROOT / "bench" / "work" / "python")
    args = ap.parse_args()
    import circmesh

    args.work.mkdir(parents=True, exist_ok=True)
    data = Path(subprocess.run([str(ROOT / "scripts" / "cgal-data")], check=True,
                               capture_output=True, text=True).stdout.strip())
    npy, ply = args.work / "cloud.npy", args.work / "cloud.ply"
    pts = sample(*read_off(data / "meshes" / f"{args.mesh}.off"), args.points, seed=15)
    np.save(npy, pts)
    write_ply_double(ply, pts)
    out_ply, out_npy = args.work / "cli.ply", args.work / "py-faces.npy"
    cli_cmd = [str(args.cli), "mesh", str(ply), "-o", str(out_ply), "--backend", "cpu", "-q"]
    py_cmd = [sys.executable, "-c", CHILD, str(npy)]
    load = [os.getloadavg()[0]]
    _, base_rss, _ = run_child([*py_cmd, "load", ""])
    rows = []
    for r in range(args.repeats):
        cli_s, cli_rss, _ = run_child(cli_cmd)
        py_wall, py_rss, py_out = run_child([*py_cmd, "mesh", str(out_npy)])
        rows.append((r, cli_s, float(py_out.strip()), py_wall, cli_rss, py_rss))
        load.append(os.getloadavg()[0])
    same = np.array_equal(read_ply_faces(out_ply), np.load(out_npy))
    points_mb = pts.nbytes / 2**20
    mb = 2**20
    print(f"circmesh {circmesh.__version__}: {args.points} points on {args.mesh}, CPU backend, "
          f"{os.cpu_count()} cores, load average {min(load):.1f}..{max(load):.1f}")
    print(f"points array: {points_mb:.1f} MB; python base (import + array, no mesh): "
          f"{base_rss / mb:.0f} MB peak RSS; faces identical: {same}")
    print()
    print("| run | CLI s | mesh() s | python process s | ratio mesh()/CLI | CLI peak MB "
          "| python peak MB | python - CLI MB | (python - CLI - interpreter) / points |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r, cli_s, py_s, py_wall, cli_rss, py_rss in rows:
        extra = py_rss - cli_rss
        beyond = (py_rss - base_rss + pts.nbytes - cli_rss) / pts.nbytes
        print(f"| {r} | {cli_s:.1f} | {py_s:.1f} | {py_wall:.1f} | {py_s / cli_s:.3f} | "
              f"{cli_rss / mb:.0f} | {py_rss / mb:.0f} | {extra / mb:+.0f} | {beyond:+.2f} |")
    med = lambda k: float(np.median([row[k] for row in rows]))
    print()
    print(f"median: CLI {med(1):.1f} s, mesh() {med(2):.1f} s, ratio {med(2) / med(1):.3f}; "
          f"peak RSS CLI {med(4) / mb:.0f} MB, python {med(5) / mb:.0f} MB")


if __name__ == "__main__":
    main()
