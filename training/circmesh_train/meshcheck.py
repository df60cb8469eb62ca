"""Mesh-level comparison of two models through the circmesh CLI (issue 11).

python -m circmesh_train.meshcheck --binary target/release/circmesh \
    --models models/circmesh-v1.onnx training/runs/v2/last.pt [--points 10000] [--out DIR]

Clouds: the remeshed evaluation meshes' own vertices ("remeshed", against the remeshed mesh),
and `--points` samples of the evaluation meshes (normalised CGAL meshes, against them) for each
of `--kinds` (uniform, ramp 1:8, range: 6 views, noise 0.1). Each cloud is meshed with each model
(`circmesh mesh --model`, a .pt checkpoint is exported to ONNX first) and scored with
`circmesh eval --json`; prints F1, CD1 and boundary/non-manifold edges per cloud and the means
per kind.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from . import samplers
from .config import load_splits, repo_path
from .data import load_meshes
from .geometry import normalise_shape
from .meshio import load_cgal_mesh, write_ply_points


def write_off(path, v, f):
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(v)} {len(f)} 0\n")
        fh.write("".join(f"{a!r} {b!r} {c!r}\n" for a, b, c in np.asarray(v, float).tolist()))
        fh.write("".join(f"3 {a} {b} {c}\n" for a, b, c in np.asarray(f, int).tolist()))


def clouds(kinds, n_points: int, eval_dir: Path, work: Path, seed: int = 7):
    """[(mesh, kind, cloud path, reference path)] for the evaluation meshes."""
    rng = np.random.default_rng(seed)
    out = []
    if "remeshed" in kinds:
        for m in load_meshes(eval_dir):
            nm = m["meta"]["name"]
            ref, cloud = work / f"{nm}-remesh.off", work / f"{nm}-remeshed.ply"
            write_off(ref, m["vertices"], m["faces"])
            write_ply_points(cloud, m["vertices"])
            out.append((nm, "remeshed", cloud, ref))
    for nm in load_splits()["evaluation"]["meshes"]:
        v, f = load_cgal_mesh(nm)
        v = normalise_shape(v)
        ref = work / f"{nm}.off"
        write_off(ref, v, f)
        for kd in kinds:
            if kd == "remeshed":
                continue
            if kd == "uniform":
                c = samplers.uniform(v, f, n_points, rng)
            elif kd == "ramp":
                c = samplers.density_ramp(v, f, n_points, rng, 8.0)
            elif kd == "range":
                c = samplers.range_scan(v, f, rng, n_points, 6, 0.1)
            else:
                raise ValueError(f"unknown kind {kd!r}")
            cloud = work / f"{nm}-{kd}.ply"
            write_ply_points(cloud, c.points)
            out.append((nm, kd, cloud, ref))
    return out


def as_onnx(model: str, work: Path) -> str:
    if model.endswith(".onnx"):
        return model
    from .export import export, model_metadata
    from .validate import load_any
    net = load_any(model)
    path = work / (Path(model).stem + ".onnx")
    export(net, str(path), model_metadata(net.cfg))
    return str(path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--binary", default="target/release/circmesh")
    ap.add_argument("--models", nargs="+", required=True, help=".onnx or .pt")
    ap.add_argument("--kinds", nargs="+", default=["remeshed", "uniform", "ramp", "range"])
    ap.add_argument("--points", type=int, default=10000)
    ap.add_argument("--samples", type=int, default=30000, help="eval surface samples")
    ap.add_argument("--out", help="work folder (default: a temporary one); results.json goes there")
    a = ap.parse_args(argv)
    work = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="circmesh-meshcheck-"))
    work.mkdir(parents=True, exist_ok=True)
    binary = str(repo_path(a.binary))
    models = {Path(m).name: as_onnx(str(repo_path(m)), work) for m in a.models}
    rows = []
    for nm, kd, cloud, ref in clouds(a.kinds, a.points, repo_path("training/data/v1/eval"), work):
        for tag, model in models.items():
            mesh = work / f"{nm}-{kd}-{Path(model).stem}.ply"
            subprocess.run([binary, "mesh", str(cloud), "-o", str(mesh), "--model", model, "-q", "--threads", "1"],
                           check=True)
            r = json.loads(subprocess.run([binary, "eval", str(mesh), "--reference", str(ref), "--json",
                                           "--samples", str(a.samples)], check=True, capture_output=True,
                                          text=True).stdout)
            row = {"mesh": nm, "kind": kd, "model": tag, "f1": r["f1"], "cd1": r["cd1"],
                   "boundary_pct": r["mesh"]["boundary_edges_pct"], "non_manifold": r["mesh"]["non_manifold_edges"]}
            rows.append(row)
            print(f"{nm:20s} {kd:9s} {tag:22s} F1 {row['f1']:.3f} CD1 {row['cd1']:.3f} "
                  f"boundary {row['boundary_pct']:5.1f}% non-manifold {row['non_manifold']}", flush=True)
    print(f"\n{'kind':9s} {'model':22s} {'mean F1':>8s} {'mean CD1':>9s} {'boundary %':>10s} {'non-manifold':>12s}")
    for kd in a.kinds:
        for tag in models:
            rs = [r for r in rows if r["kind"] == kd and r["model"] == tag]
            if rs:
                print(f"{kd:9s} {tag:22s} {np.mean([r['f1'] for r in rs]):8.4f} {np.mean([r['cd1'] for r in rs]):9.4f} "
                      f"{np.mean([r['boundary_pct'] for r in rs]):10.2f} {sum(r['non_manifold'] for r in rs):12d}")
    with open(work / "results.json", "w") as fh:
        json.dump(rows, fh, indent=1)
    print(f"results: {work / 'results.json'}")


if __name__ == "__main__":
    main()
