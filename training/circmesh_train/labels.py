"""Ground-truth triangles for samples that are not mesh vertices (issue 11), and their quality.

`restricted_delaunay`: the 3D Delaunay triangulation of the clean samples (scipy/Qhull), keeping
each triangle whose dual Voronoi edge (the segment between the circumcentres of its two
tetrahedra, or the outward ray of a hull triangle) crosses the ground-truth surface, found by
ray casting against the mesh (Embree through gpytoolbox). The samples are perturbed by 1e-4 of
their spacing first: planar regions (CAD faces, floors, walls) are otherwise exactly coplanar
and their tetrahedra flat. The result indexes the samples, so it plugs into gt.py as the faces of
a MeshItem whose vertices are the (possibly noisy) points the network sees.

`label_quality`: share of labelled points whose fan of triangles is one closed disk, share of
edges with at most two triangles, boundary-edge share, and the Chamfer distance between the
label triangulation and the mesh.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay, QhullError

from .samplers import first_hits, mean_spacing, sample_on_faces

_OPPOSITE = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])


def tet_circumcentres(p: np.ndarray, simp: np.ndarray) -> np.ndarray:
    """Circumcentres of tetrahedra [T, 3] (non-finite for flat ones)."""
    a = p[simp[:, 0]]
    u, v, w = p[simp[:, 1]] - a, p[simp[:, 2]] - a, p[simp[:, 3]] - a
    vw, wu, uv = np.cross(v, w), np.cross(w, u), np.cross(u, v)
    den = 2.0 * np.einsum("tc,tc->t", u, vw)
    num = (u * u).sum(1)[:, None] * vw + (v * v).sum(1)[:, None] * wu + (w * w).sum(1)[:, None] * uv
    with np.errstate(divide="ignore", invalid="ignore"):
        return a + num / den[:, None]


def clip_to_box(o: np.ndarray, d: np.ndarray, length: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Clip rays o + s d, s in [0, length] (d unit, length may be inf) to the box [lo, hi].
    Returns (new origins, new lengths, inside mask)."""
    smin = np.zeros(o.shape[0])
    smax = np.asarray(length, np.float64).copy()
    ok = np.all(np.isfinite(o), 1) & np.all(np.isfinite(d), 1)
    o = np.where(ok[:, None], o, 0.0)
    d = np.where(ok[:, None], d, 0.0)
    for i in range(3):
        di = d[:, i]
        par = np.abs(di) < 1e-300
        ok &= ~par | ((o[:, i] >= lo[i]) & (o[:, i] <= hi[i]))
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo[i] - o[:, i]) / di
            t2 = (hi[i] - o[:, i]) / di
        smin = np.where(par, smin, np.maximum(smin, np.minimum(t1, t2)))
        smax = np.where(par, smax, np.minimum(smax, np.maximum(t1, t2)))
    ok &= smin <= smax
    return o + smin[:, None] * d, np.where(ok, smax - smin, 0.0), ok


def restricted_delaunay(clean: np.ndarray, v: np.ndarray, f: np.ndarray, rng: np.random.Generator | None = None,
                        perturb: float = 1e-4) -> np.ndarray:
    """Triangles (int64 [m, 3], sorted rows, indices into clean) of the Delaunay triangulation
    of `clean` restricted to the mesh (v, f)."""
    rng = rng or np.random.default_rng(0)
    x = np.asarray(clean, np.float64)
    x = x + rng.normal(size=x.shape) * perturb * mean_spacing(x)
    tri = Delaunay(x)
    simp, nb = tri.simplices.astype(np.int64), tri.neighbors.astype(np.int64)
    cc = tet_circumcentres(x, simp)
    t = np.repeat(np.arange(simp.shape[0]), 4)
    j = np.tile(np.arange(4), simp.shape[0])
    n = nb.reshape(-1)
    keep = (n < 0) | (t < n)
    t, j, n = t[keep], j[keep], n[keep]
    faces = simp[t[:, None], _OPPOSITE[j]]                     # [F, 3]
    o = cc[t]
    hull = n < 0
    e = np.where(hull[:, None], 0.0, cc[np.maximum(n, 0)])
    d = e - o
    length = np.linalg.norm(d, axis=1)
    # hull triangles: the Voronoi edge is the ray from cc[t] away from the opposite vertex
    p0, p1, p2 = x[faces[:, 0]], x[faces[:, 1]], x[faces[:, 2]]
    nrm = np.cross(p1 - p0, p2 - p0)
    away = np.einsum("fc,fc->f", nrm, x[simp[t, j]] - p0) > 0
    nrm = np.where(away[:, None], -nrm, nrm)
    d = np.where(hull[:, None], nrm, d)
    length = np.where(hull, np.inf, length)
    dn = np.linalg.norm(d, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = d / dn[:, None]
    lo, hi = v.min(0), v.max(0)
    g = 0.05 * float(np.linalg.norm(hi - lo))
    oc, lc, inside = clip_to_box(o, d, length, lo - g, hi + g)
    inside &= (dn > 0) & np.all(np.isfinite(d), 1)
    hit = np.zeros(faces.shape[0], bool)
    idx = np.flatnonzero(inside)
    if idx.shape[0]:
        th, _ = first_hits(v, f, oc[idx], d[idx])
        hit[idx] = th <= lc[idx]
    out = np.sort(faces[hit], axis=1)
    return np.unique(out, axis=0)


def tangent_delaunay(clean: np.ndarray, normals: np.ndarray, k: int = 16, min_votes: int = 2) -> np.ndarray:
    """The alternative labelling: per point, the 2D Delaunay triangulation of itself and its k
    nearest neighbours projected on the true tangent plane (normal of the face under the sample);
    the point's fan is the triangles at it; a triangle is kept when the fans of at least
    `min_votes` of its vertices hold it. Returns sorted rows int64 [m, 3]."""
    from scipy.spatial import cKDTree
    x = np.asarray(clean, np.float64)
    _, nb = cKDTree(x).query(x, k=k + 1)
    tris = []
    for i in range(x.shape[0]):
        ids = nb[i]
        n = normals[i]
        e1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        d = x[ids] - x[i]
        uv = np.stack([d @ e1, d @ e2], 1)
        try:
            t = Delaunay(uv).simplices
        except QhullError:  # a degenerate (collinear) neighbourhood: no fan
            t = np.zeros((0, 3), np.int64)
        t = t[np.any(t == 0, axis=1)]
        tris.append(ids[t])
    if not tris:
        return np.zeros((0, 3), np.int64)
    allt = np.sort(np.concatenate(tris), axis=1)
    u, cnt = np.unique(allt, axis=0, return_counts=True)
    return u[cnt >= min_votes].astype(np.int64)


def edge_counts(faces: np.ndarray):
    """Unique undirected edges [E, 2] and how many faces use each [E]."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    ue, cnt = np.unique(e, axis=0, return_counts=True)
    return ue, cnt


def closed_fans(faces: np.ndarray, n_points: int) -> np.ndarray:
    """bool [n_points]: the point's triangles form one closed fan (its link is a single cycle
    and every edge at the point has exactly two triangles)."""
    faces = np.asarray(faces, np.int64)
    if faces.shape[0] == 0:
        return np.zeros(n_points, bool)
    # link edges (p; a, b) for every corner p of every face
    p = faces.reshape(-1)
    a = np.roll(faces, -1, axis=1).reshape(-1)
    b = np.roll(faces, -2, axis=1).reshape(-1)
    # nodes of the link graphs: (p, q) pairs
    pq = np.concatenate([np.stack([p, a], 1), np.stack([p, b], 1)])
    keys, inv = np.unique(pq, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    m = p.shape[0]
    deg = np.bincount(inv, minlength=keys.shape[0])            # = triangles on edge (p, q)
    g = coo_matrix((np.ones(m), (inv[:m], inv[m:])), shape=(keys.shape[0],) * 2)
    _, comp = connected_components(g, directed=False)
    owner = keys[:, 0]
    bad_deg = np.zeros(n_points, bool)
    bad_deg[owner[deg != 2]] = True
    pc = np.unique(np.stack([owner, comp], 1), axis=0)
    n_comp = np.bincount(pc[:, 0], minlength=n_points)
    return (n_comp == 1) & ~bad_deg


def _surface_distance(p: np.ndarray, v: np.ndarray, f: np.ndarray) -> np.ndarray:
    import gpytoolbox as gpy
    sq, _, _ = gpy.squared_distance(p, v, f.astype(np.int32), use_cpp=True)
    return np.sqrt(np.asarray(sq, np.float64))


def label_quality(points: np.ndarray, faces: np.ndarray, v: np.ndarray, f: np.ndarray,
                  labelled: np.ndarray | None = None, n_chamfer: int = 20000, seed: int = 0) -> dict:
    """Quality of a label triangulation `faces` of `points` against the mesh (v, f).

    closed_fan: share of the labelled points (default: all) with one closed fan; edge_manifold:
    share of label edges with at most 2 triangles; boundary_edges: share with exactly 1;
    chamfer_x100: 0.5 (mean distance label -> mesh + mean distance mesh -> label) over
    n_chamfer area-uniform samples each, / the mesh's bounding-box diagonal, x 100."""
    rng = np.random.default_rng(seed)
    n = points.shape[0]
    labelled = np.arange(n) if labelled is None else np.asarray(labelled)
    fans = closed_fans(faces, n)
    used = np.zeros(n, bool)
    used[np.unique(faces)] = True
    _, cnt = edge_counts(faces)
    diag = float(np.linalg.norm(v.max(0) - v.min(0)))
    a, _ = sample_on_faces(points, faces, n_chamfer, rng)
    b, _ = sample_on_faces(v, f, n_chamfer, rng)
    d_ab = _surface_distance(a, v, f).mean()
    d_ba = _surface_distance(b, points, faces).mean()
    return {"closed_fan": float(fans[labelled].mean()), "has_triangle": float(used[labelled].mean()),
            "edge_manifold": float((cnt <= 2).mean()), "boundary_edges": float((cnt == 1).mean()),
            "chamfer_x100": float(50.0 * (d_ab + d_ba) / diag), "n_faces": int(faces.shape[0])}


def main(argv=None):
    """Label quality per kind on the evaluation clouds: the restricted Delaunay labels (stored
    with the clouds) against the tangent-plane alternative, and the remeshed meshes themselves."""
    import argparse
    import json
    from pathlib import Path

    from .config import load_config, repo_path
    from .data import load_meshes
    from .samplers import face_normals
    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--config", default="training/configs/v2.toml")
    ap.add_argument("--split", default="eval", choices=["eval", "train"])
    ap.add_argument("--no-tangent", action="store_true", help="skip the tangent-plane comparison")
    a = ap.parse_args(argv)
    cfg = load_config(repo_path(a.config))
    meshes = {Path(m["path"]).stem: m for m in load_meshes(repo_path(cfg["data"]["out"]) / a.split)}
    keys = ("closed_fan", "edge_manifold", "boundary_edges", "chamfer_x100")
    print(f"{'kind':10s} {'labels':10s} {'clouds':>6s} " + " ".join(f"{k:>14s}" for k in keys))
    ref = [label_quality(m["vertices"], m["faces"], m["vertices"], m["faces"], n_chamfer=2000)
           for m in meshes.values()]
    print(f"{'remeshed':10s} {'mesh':10s} {len(ref):6d} " + " ".join(f"{np.mean([q[k] for q in ref]):14.4f}" for k in keys))
    for kd in sorted(d for d in (repo_path(cfg["samples"]["out"]) / a.split).glob("*") if d.is_dir()):
        rows = {"restricted": [], "tangent": []}
        for p in sorted(kd.glob("*.npz")):
            z = np.load(p)
            meta = json.loads(str(z["meta"]))
            rows["restricted"].append(meta["quality"])
            if not a.no_tangent and meta["source"] in meshes:
                m = meshes[meta["source"]]
                nrm = face_normals(m["vertices"], m["faces"])[z["fid"]]
                t = tangent_delaunay(z["clean"], nrm)
                rows["tangent"].append(label_quality(z["clean"], t, m["vertices"], m["faces"], n_chamfer=5000))
        for name, qs in rows.items():
            if qs:
                print(f"{kd.name:10s} {name:10s} {len(qs):6d} " + " ".join(f"{np.mean([q[k] for q in qs]):14.4f}"
                                                                         for k in keys))


if __name__ == "__main__":
    main()
