"""Reads meshes back with independent readers for tests/it/io_writers.rs. For each FILE given:
FILE.o3d.json (Open3D's vertex and triangle counts), FILE.o3d.corners (Open3D's triangle
corners, vertices[triangles], as little-endian f64 rows of 9) and, for the text formats and
binary STL, FILE.py.corners: the corners parsed from the file by plain Python / NumPy from the
format's definition (Open3D reads OBJ and OFF coordinates as float32, so bit-exactness of
those is checked on this parse)."""

import json
import sys
from pathlib import Path

import numpy as np
import open3d as o3d


def text_corners(path):
    """OBJ `v`/`f`, OFF and ASCII PLY vertex and triangle lines, parsed with float()."""
    lines = [ln.split() for ln in Path(path).read_text().splitlines()]
    lines = [t for t in lines if t and not t[0].startswith("#")]
    suffix = Path(path).suffix.lower()
    if suffix == ".obj":
        verts = [[float(x) for x in t[1:4]] for t in lines if t[0] == "v"]
        faces = [
            [int(i.split("/")[0]) - 1 for i in t[1:4]] for t in lines if t[0] == "f"
        ]
    else:
        if suffix == ".off":
            nv, nf = int(lines[1][0]), int(lines[1][1])
            body = lines[2:]
        else:
            head = [t[0] for t in lines].index("end_header")
            counts = [int(t[2]) for t in lines[:head] if t[0] == "element"]
            nv, nf = counts[0], counts[1]
            body = lines[head + 1 :]
        verts = [[float(x) for x in t[:3]] for t in body[:nv]]
        faces = [[int(i) for i in t[1:4]] for t in body[nv : nv + nf]]
    v = np.array(verts, dtype=np.float64).reshape(-1, 3)
    return v[np.array(faces, dtype=np.int64).reshape(-1, 3)]


def stl_corners(path):
    raw = Path(path).read_bytes()
    if raw.startswith(b"solid"):
        rows = [
            ln.split()[1:4]
            for ln in raw.decode().splitlines()
            if ln.split()[:1] == ["vertex"]
        ]
        return np.array(rows, dtype=np.float32).astype(np.float64).reshape(-1, 3, 3)
    n = int(np.frombuffer(raw, dtype="<u4", count=1, offset=80)[0])
    rec = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    facets = np.frombuffer(raw, dtype=rec, count=n, offset=84)
    assert len(raw) == 84 + 50 * n, "binary STL size"
    return facets["v"].astype(np.float64)


def main(paths):
    for path in paths:
        mesh = o3d.io.read_triangle_mesh(path)
        v = np.asarray(mesh.vertices, dtype=np.float64)
        t = np.asarray(mesh.triangles, dtype=np.int64)
        counts = {"vertices": len(v), "triangles": len(t)}
        Path(path + ".o3d.json").write_text(json.dumps(counts))
        np.ascontiguousarray(v[t], dtype="<f8").tofile(path + ".o3d.corners")
        suffix = Path(path).suffix.lower()
        text = suffix in (".obj", ".off") or (
            suffix == ".ply" and Path(path).read_bytes()[:40].find(b"ascii") >= 0
        )
        if text:
            corners = text_corners(path)
        elif suffix == ".stl":
            corners = stl_corners(path)
        else:
            continue
        np.ascontiguousarray(corners, dtype="<f8").tofile(path + ".py.corners")


if __name__ == "__main__":
    main(sys.argv[1:])
