"""circmesh against CGAL Advancing Front, Open3D ball pivoting, alpha shapes and Poisson, in one run.

Makes the clouds (bench/clouds.py, under bench/work/bench), runs every method on every cloud as a
separate process under /usr/bin/time (wall seconds, peak RSS; circmesh's own per-stage seconds from
its summary line), evaluates every mesh with `circmesh eval` against the source mesh
(bench/evaluation.py), appends one JSON row per (kind, mesh, method) to bench/results/rows.jsonl
(kept in git: the tables are regenerated from it) and then writes bench/RESULTS.md and the plots
under bench/results/ (bench/report.py) from the newest row of each (kind, mesh, method). Speed
ratios are taken against the CGAL AFSR row of the same cloud in the same invocation ("batch").
`python bench/readme_table.py` then rewrites the README's results region from the same rows.

    python bench/run.py                                   # everything (more than an hour on 2 cores)
    python bench/run.py --quick                           # clean + noise0.2 on two meshes
    python bench/run.py --kinds uniform,ramp,range,indoor # the scanner-like kinds of issue 11
    python bench/run.py --kinds clean,1m --methods circmesh,afsr
    python bench/run.py --report-only

Setup is done here: Debian libusb-1.0-0 (needed by Open3D), libcgal-dev, libgmp-dev, libmpfr-dev
(apt-get), open3d-cpu in the venv if `import open3d` fails, the CGAL driver (g++), and circmesh
(cargo build --release) only when --build is given (target/ may be shared: use --binary).
"""

import argparse
import datetime as dt
import hashlib
import importlib.util
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from evaluation import EvalError, evaluate

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "bench"
WORK = BENCH / "work" / "bench"
ROWS = BENCH / "results" / "rows.jsonl"
CIRCMESH = ROOT / "target" / "release" / "circmesh"
AFSR = BENCH / "peers" / "build" / "afsr"
O3D_PEER = BENCH / "peers" / "o3d_peer.py"
# the embedded default model: the circmesh rows of RESULTS.md and the README are of this file
SHIPPED_MODEL = ROOT / "models" / "circmesh-v2.onnx"

METHODS = ["circmesh", "afsr", "bpa", "alpha3", "alpha5", "poisson9"]
ALL_KINDS = ["clean", "noise0.1", "noise0.2", "noise0.3", "nonuniform", "uniform", "ramp", "range", "indoor",
             "100k", "1m", "building"]
EXTRA_KINDS = ["uniform100k", "1m-pd"]  # diagnostics, run only when named
MESHES_100K = "fandisk,armadillo,bunny00"
MESH_1M = "bunny00"
# noise, non-uniform and scanner-like kinds: CAD, organic and an open terrain (6 of the 12, for time)
MESHES_NOISE = "fandisk,anchor,blade,bunny00,armadillo,three_peaks"


def die(msg: str) -> None:
    sys.exit(f"bench/run.py: {msg}")


def sh(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, check=False, capture_output=True, text=True, **kw)
    if res.returncode != 0:
        die(f"`{' '.join(cmd)}` failed ({res.returncode}):\n{res.stderr[-2000:]}")
    return res


def dpkg_installed(pkg: str) -> bool:
    res = subprocess.run(["dpkg-query", "-W", "-f=${Status}", pkg], check=False, capture_output=True, text=True)
    return res.returncode == 0 and "install ok installed" in res.stdout


def setup(build: bool) -> None:
    missing = [p for p in ("libusb-1.0-0", "libcgal-dev", "libgmp-dev", "libmpfr-dev", "time")
               if not dpkg_installed(p)]
    if missing:
        print(f"setup: apt-get install {' '.join(missing)}", file=sys.stderr)
        sudo = [] if os.geteuid() == 0 else ["sudo"]
        sh([*sudo, "apt-get", "install", "-y", *missing])
    if importlib.util.find_spec("open3d") is None:
        print("setup: pip install open3d-cpu", file=sys.stderr)
        sh([sys.executable, "-m", "pip", "install", "open3d-cpu"])
    probe = subprocess.run([sys.executable, "-c", "import open3d"], check=False, capture_output=True, text=True)
    if probe.returncode != 0:
        die(f"`import open3d` fails (is libusb-1.0-0 installed?):\n{probe.stderr[-1500:]}")
    src = BENCH / "peers" / "afsr.cpp"
    if not AFSR.exists() or AFSR.stat().st_mtime < src.stat().st_mtime:
        AFSR.parent.mkdir(parents=True, exist_ok=True)
        print("setup: compiling the CGAL AFSR driver", file=sys.stderr)
        sh(["g++", "-O2", "-DNDEBUG", "-o", str(AFSR), str(src), "-lgmp", "-lmpfr"])
    if build:
        print("setup: cargo build --release", file=sys.stderr)
        sh(["cargo", "build", "--release", "--quiet"], cwd=ROOT)
    if not CIRCMESH.exists():
        die(f"no circmesh binary at {CIRCMESH}: give --binary, or --build to run cargo build --release")


def file_sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:12]


def timed(cmd: list[str], timeout: float) -> dict:
    """Runs cmd under GNU time in its own process group; kills the group on timeout."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(["/usr/bin/time", "-f", "%M", *cmd], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        return {"status": "timeout", "wall_s": time.perf_counter() - t0, "timeout_s": timeout}
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        return {"status": "failed", "wall_s": wall, "error": err.strip()[-600:]}
    try:
        rss = float(err.strip().splitlines()[-1]) / 1024.0
    except (ValueError, IndexError):
        rss = None
    return {"status": "ok", "wall_s": wall, "peak_rss_mib": rss, "stdout": out.strip()[-400:],
            "stderr": err.strip()[-1500:]}


def stage_seconds(summary: str) -> dict[str, float]:
    """Per-stage seconds from circmesh's summary line ("...; index 0.01s, knn 0.20s, ... (total
    1.23s)"), {} when there is none."""
    line = next((ln for ln in reversed(summary.splitlines()) if ln.startswith("circmesh: ")), "")
    if "; " not in line:
        return {}
    stages = line.rsplit("; ", 1)[1].split(" (total")[0]
    return {m.group(1): float(m.group(2)) for m in re.finditer(r"([\w-]+) ([0-9.]+)s", stages)}


def command(method: str, cloud: Path, out: Path, circmesh_args: list[str]) -> list[str]:
    py = [sys.executable, str(O3D_PEER)]
    if method == "circmesh":
        # no -q: the summary line on stderr carries the per-stage seconds
        return [str(CIRCMESH), "mesh", str(cloud), "-o", str(out), *circmesh_args]
    if method == "afsr":
        return [str(AFSR), str(cloud.with_suffix(".xyz")), str(out)]
    if method == "bpa":
        return [*py, "bpa", str(cloud), str(out)]
    if method in ("alpha3", "alpha5"):
        return [*py, "alpha", str(cloud), str(out), "--alpha-frac", f"0.0{method[-1]}"]
    if method == "poisson9":
        return [*py, "poisson", str(cloud), str(out), "--depth", "9"]
    die(f"unknown method {method!r}; methods are {', '.join(METHODS)}")
    return []


def input_points_used(mesh: Path, cloud: Path) -> float | None:
    """% of input points that are vertices of at least one face of the mesh (position match)."""
    import numpy as np
    import open3d as o3d
    from scipy.spatial import cKDTree

    m = o3d.io.read_triangle_mesh(str(mesh))
    tris = np.asarray(m.triangles)
    pts = np.asarray(o3d.io.read_point_cloud(str(cloud)).points)
    if len(pts) == 0:
        return None
    if len(tris) == 0:
        return 0.0
    verts = np.asarray(m.vertices)[np.unique(tris)]
    diag = float(np.linalg.norm(pts.max(0) - pts.min(0)))
    d, idx = cKDTree(pts).query(verts, distance_upper_bound=1e-6 * diag)
    return 100.0 * len(np.unique(idx[np.isfinite(d)])) / len(pts)


def mesh_names(kind: str, args) -> list[str]:
    if kind == "building":
        return ["building"]
    if kind == "indoor":
        return [f"room{i}" for i in range(args.rooms)]
    if kind in ("100k", "uniform100k"):
        return args.meshes_100k.split(",")
    if kind in ("1m", "1m-pd"):
        return [args.mesh_1m]
    if kind.startswith("noise") or kind in ("nonuniform", "uniform", "ramp", "range"):
        return (args.meshes_noise or args.meshes).split(",")
    return args.meshes.split(",")


def run(args) -> None:
    sys.path.insert(0, str(BENCH))
    import clouds
    import report

    host = report.machine()

    if not args.meshes:
        args.meshes = ",".join(clouds.eval_split()["meshes"])
    circmesh_args = args.circmesh_args.split()
    model = next((circmesh_args[i + 1] for i, a in enumerate(circmesh_args[:-1]) if a == "--model"), None)
    model_path = Path(model) if model else SHIPPED_MODEL
    model_sha = file_sha(model_path)
    batch = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    # snapshot the binary: target/ is shared and may be rebuilt by others during a long run
    global CIRCMESH
    snap = WORK / "bin" / f"circmesh-{file_sha(CIRCMESH)}"
    if not snap.exists():
        snap.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(CIRCMESH, snap)
    CIRCMESH = snap
    methods = args.methods.split(",")
    for m in methods:
        if m not in METHODS:
            die(f"unknown method {m!r}; methods are {', '.join(METHODS)}")
    rows_path = WORK / f"rows-{args.tag}.jsonl" if args.tag else ROWS
    meshes_dir = WORK / (f"meshes-{args.tag}" if args.tag else "meshes")
    rows_path.parent.mkdir(parents=True, exist_ok=True)
    for kind in args.kinds.split(","):
        if kind not in ALL_KINDS + EXTRA_KINDS:
            die(f"unknown kind {kind!r}; kinds are {', '.join(ALL_KINDS + EXTRA_KINDS)}")
        for name in mesh_names(kind, args):
            cloud = clouds.make(kind, name, WORK)
            reference = None if kind == "building" else WORK / "ref" / f"{name}.off"
            npts = int(cloud.read_bytes()[:400].split(b"element vertex ")[1].split(b"\n")[0])
            timed_out_alpha3 = False
            for method in methods:
                out = meshes_dir / kind / f"{name}.{method}.{'off' if method == 'afsr' else 'ply'}"
                out.parent.mkdir(parents=True, exist_ok=True)
                out.unlink(missing_ok=True)
                timeout = args.timeout_1m if kind.startswith("1m") else args.timeout
                row = {"kind": kind, "mesh": name, "method": method, "points": npts, "batch": batch,
                       "machine": host, "loadavg_1min": os.getloadavg()[0]}
                if method == "alpha5" and timed_out_alpha3:
                    # the same Delaunay tetrahedralisation dominates both alpha values
                    row.update(status="timeout", wall_s=timeout, timeout_s=timeout,
                               error="skipped: alpha3 timed out on this cloud")
                else:
                    row.update(timed(command(method, cloud, out, circmesh_args), timeout))
                stderr = row.pop("stderr", "")
                if method == "circmesh" and row["status"] == "ok":
                    row["stages_s"] = stage_seconds(stderr)
                if method == "alpha3":
                    timed_out_alpha3 = row["status"] == "timeout"
                if method == "circmesh":
                    row.update(model=str(model_path), model_sha=model_sha,
                               circmesh_sha=CIRCMESH.name.removeprefix("circmesh-"), circmesh_args=args.circmesh_args)
                if row["status"] == "ok" and not out.exists():
                    row.update(status="failed", error="no output mesh written")
                if row["status"] == "ok":
                    try:
                        row.update(evaluate(CIRCMESH, out, reference))
                    except EvalError as e:
                        row["eval_error"] = str(e)
                    if method != "poisson9":
                        row["input_used_pct"] = input_points_used(out, cloud)
                with rows_path.open("a") as f:
                    f.write(json.dumps(row) + "\n")
                print(f"{kind:10s} {name:20s} {method:9s} {row['status']:7s} {row['wall_s']:7.2f}s "
                      f"rss={row.get('peak_rss_mib') or 0:7.1f}MiB cd1={row.get('cd1', '-')} "
                      f"f1={row.get('f1', '-')}", file=sys.stderr, flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kinds", default=",".join(ALL_KINDS))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--meshes", default=None, help="evaluation meshes (default: all of the split)")
    ap.add_argument("--meshes-noise", default=MESHES_NOISE,
                    help="meshes for the noise, non-uniform and scanner-like kinds")
    ap.add_argument("--rooms", type=int, default=2, help="generated rooms of the indoor kind")
    ap.add_argument("--meshes-100k", default=MESHES_100K)
    ap.add_argument("--mesh-1m", default=MESH_1M)
    ap.add_argument("--circmesh-args", default="", help="extra arguments for `circmesh mesh`")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per method and cloud")
    ap.add_argument("--timeout-1m", type=float, default=300.0, help="seconds per method at 1M points")
    ap.add_argument("--quick", action="store_true", help="clean + noise0.2 on fandisk and anchor")
    ap.add_argument("--build", action="store_true", help="cargo build --release first")
    ap.add_argument("--binary", type=Path, default=None,
                    help="circmesh binary to use (default target/release/circmesh, snapshotted per batch)")
    ap.add_argument("--tag", default=None,
                    help="write rows to rows-TAG.jsonl (sweeps; not used by RESULTS.md), implies --no-report")
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--no-report", action="store_true")
    args = ap.parse_args()
    if shutil.which("g++") is None:
        die("g++ not found (apt-get install g++)")
    if not args.report_only:
        if args.quick:
            args.kinds, args.meshes = "clean,noise0.2", "fandisk,anchor"
        global CIRCMESH
        if args.binary:
            CIRCMESH = args.binary.resolve()
        setup(args.build)
        run(args)
    if not args.no_report and not args.tag:
        sys.path.insert(0, str(BENCH))
        import report

        report.write(ROWS, BENCH / "RESULTS.md", BENCH / "results", SHIPPED_MODEL)
        print("run `python bench/readme_table.py` to update the README's results region", file=sys.stderr)


if __name__ == "__main__":
    main()
