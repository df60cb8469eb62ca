"""Small mesh/cloud I/O: OFF reader, binary PLY point writer/reader, CGAL demo data location."""
from __future__ import annotations

import os
import tarfile
from pathlib import Path

import numpy as np

CGAL_TARBALL = Path("/usr/share/doc/libcgal-dev/data.tar.gz")


def read_off(path) -> tuple[np.ndarray, np.ndarray]:
    """OFF reader (vertices f64 [n, 3], triangles int64 [m, 3]; polygons fan-triangulated)."""
    with open(path, "r", errors="replace") as fh:
        lines = [ln.split("#", 1)[0].strip() for ln in fh]
    lines = [ln for ln in lines if ln]
    if not lines or not lines[0].split()[0].endswith("OFF"):
        raise ValueError(f"{path}: not an OFF file")
    if len(lines[0].split()) > 1:  # "OFF nv nf ne" on the same line
        hdr = lines[0].split()[1:]
        li = 1
    else:
        hdr = lines[1].split()
        li = 2
    nv, nf = int(hdr[0]), int(hdr[1])
    verts = np.empty((nv, 3))
    for i in range(nv):
        vals = lines[li + i].split()
        verts[i] = [float(vals[0]), float(vals[1]), float(vals[2])]
    tris = []
    for j in range(nf):
        vals = lines[li + nv + j].split()
        c = int(vals[0])
        ids = [int(v) for v in vals[1:1 + c]]
        for q in range(1, c - 1):
            tris.append((ids[0], ids[q], ids[q + 1]))
    return verts, np.asarray(tris, dtype=np.int64).reshape(-1, 3)


def cgal_mesh_dir() -> Path:
    """Directory holding the CGAL demo meshes (*.off).

    Order: $CIRCMESH_CGAL_DATA (a folder containing data/meshes or meshes), /tmp/cgal, then the
    cache ~/.cache/circmesh/cgal (extracted from the libcgal-dev data tarball when missing).
    """
    cands = []
    env = os.environ.get("CIRCMESH_CGAL_DATA")
    if env:
        cands.append(Path(env))
    cands += [Path("/tmp/cgal"), Path.home() / ".cache" / "circmesh" / "cgal"]
    for c in cands:
        for sub in (c / "data" / "meshes", c / "meshes", c):
            if (sub / "fandisk.off").exists():
                return sub
    if not CGAL_TARBALL.exists():
        raise FileNotFoundError(
            f"CGAL demo meshes not found (looked in {', '.join(map(str, cands))}) and {CGAL_TARBALL} "
            "is missing: install the Debian package libcgal-dev or set CIRCMESH_CGAL_DATA")
    dest = Path.home() / ".cache" / "circmesh" / "cgal"
    dest.mkdir(parents=True, exist_ok=True)
    with tarfile.open(CGAL_TARBALL) as tf:
        members = [m for m in tf.getmembers() if m.name.startswith("data/meshes/") and m.isfile()]
        tf.extractall(dest, members=members, filter="data")
    return dest / "data" / "meshes"


def load_cgal_mesh(name: str) -> tuple[np.ndarray, np.ndarray]:
    path = cgal_mesh_dir() / f"{name}.off"
    if not path.exists():
        raise FileNotFoundError(f"CGAL mesh {name!r} not found at {path}")
    return read_off(path)


def write_ply_points(path, pts: np.ndarray) -> None:
    """Binary little-endian PLY with float x, y, z."""
    pts = np.ascontiguousarray(pts, dtype="<f4")
    hdr = ("ply\nformat binary_little_endian 1.0\ncomment circmesh golden cloud\n"
           f"element vertex {pts.shape[0]}\nproperty float x\nproperty float y\nproperty float z\n"
           "end_header\n")
    with open(path, "wb") as fh:
        fh.write(hdr.encode("ascii"))
        fh.write(pts.tobytes())


def read_ply_points(path) -> np.ndarray:
    with open(path, "rb") as fh:
        data = fh.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    hdr = data[:end].decode("ascii").splitlines()
    if "format binary_little_endian 1.0" not in hdr:
        raise ValueError("only binary little-endian PLY with float x,y,z is supported here")
    n = int(next(h.split()[2] for h in hdr if h.startswith("element vertex")))
    return np.frombuffer(data[end:end + 12 * n], dtype="<f4").reshape(n, 3).astype(np.float64)
