"""On-the-fly batches: augment a mesh's vertex cloud, build contract patches, compute the truth."""
from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from .anchors import DEFAULT_GRID, AnchorGrid
from .geometry import vertex_face_csr
from .gt import adjacent_pairs, cell_targets
from .patches import build_patches
from .samplers import add_noise, outlier_points


def weld_close(verts: np.ndarray, faces: np.ndarray, rel: float = 0.25):
    """Merge vertices closer than rel x the median nearest-neighbour distance (remeshing at sharp
    features leaves near-coincident vertices, whose patches would explode under eta0 / d0).
    Faces that collapse are dropped, as are duplicate faces and unreferenced vertices."""
    v = np.asarray(verts, np.float64)
    f = np.asarray(faces, np.int64)
    tree = cKDTree(v)
    d, _ = tree.query(v, k=2)
    pairs = tree.query_pairs(rel * float(np.median(d[:, 1])), output_type="ndarray")
    if pairs.shape[0]:
        parent = np.arange(v.shape[0])

        def find(a):
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a
        for a, b in pairs.tolist():
            ra, rb = find(a), find(b)
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
        root = np.array([find(a) for a in range(v.shape[0])])
        f = root[f]
        f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
        _, keep = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
        f = f[np.sort(keep)]
    used = np.unique(f)
    remap = -np.ones(v.shape[0], np.int64)
    remap[used] = np.arange(used.shape[0])
    return v[used], remap[f]


class MeshItem:
    def __init__(self, verts: np.ndarray, faces: np.ndarray, meta: dict | None = None, weld: bool = True):
        self.verts = np.asarray(verts, np.float64)
        self.faces = np.asarray(faces, np.int64)
        if weld:
            self.verts, self.faces = weld_close(self.verts, self.faces)
        self.meta = meta or {}
        self.csr = vertex_face_csr(self.faces, self.verts.shape[0])
        # vertices with at least one adjacent face (isolated vertices have no truth)
        self.has_faces = np.flatnonzero(np.diff(self.csr[0]) > 0)


def augment(verts: np.ndarray, rng: np.random.Generator, acfg: dict) -> np.ndarray:
    v = np.asarray(verts, np.float64)
    v = v - v.mean(0)
    if acfg.get("rotate", True):
        v = v @ Rotation.random(random_state=rng).as_matrix().T
    if rng.random() < float(acfg.get("scale_prob", 0.0)):
        v = v * rng.uniform(float(acfg.get("scale_min", 0.8)), float(acfg.get("scale_max", 1.2)), 3)
    if rng.random() < float(acfg.get("jitter_prob", 0.0)):
        v, _ = add_noise(v, rng, rng.uniform(0.0, float(acfg.get("jitter_max", 0.0))))
    return v


def with_outliers(v: np.ndarray, csr, rng: np.random.Generator, acfg: dict):
    """With probability acfg.outlier_prob, append U[0, outlier_max] of outliers (points without
    triangles). Returns (points, csr extended to them, outlier indices)."""
    none = np.zeros(0, np.int64)
    if rng.random() >= float(acfg.get("outlier_prob", 0.0)):
        return v, csr, none
    out = outlier_points(v, rng, rng.uniform(0.0, float(acfg.get("outlier_max", 0.0))))
    if out.shape[0] == 0:
        return v, csr, none
    ptr, fids = csr
    ptr = np.concatenate([ptr, np.full(out.shape[0], ptr[-1])])
    return np.concatenate([v, out]), (ptr, fids), np.arange(v.shape[0], v.shape[0] + out.shape[0])


def make_patch_batch(items: list[MeshItem], rng: np.random.Generator, acfg: dict | list | None,
                     per_mesh: int, k: int = 50, eta0: float = 0.01, grid: AnchorGrid = DEFAULT_GRID,
                     min_angle: float = 15.0, max_angle: float = 150.0, query=None,
                     max_extent: float = 1.0) -> dict:
    """Patches + truth from each item (augmented when acfg is given: one dict for all items or a
    list with one per item). Returns numpy arrays."""
    xs, occs, igns, prs, pcs, pgs, pns = [], [], [], [], [], [], []
    pairs_all = []
    base = 0
    for j, it in enumerate(items):
        ac = acfg[j] if isinstance(acfg, list) else acfg
        v = augment(it.verts, rng, ac) if ac is not None else it.verts
        csr, extra = it.csr, np.zeros(0, np.int64)
        if ac is not None and float(ac.get("outlier_prob", 0.0)) > 0:
            v, csr, extra = with_outliers(v, csr, rng, ac)
        if query is not None:
            q = np.asarray(query[j], np.int64)
        else:
            pool = np.concatenate([it.has_faces, extra]) if extra.shape[0] else it.has_faces
            q = rng.choice(pool, size=min(per_mesh, pool.shape[0]), replace=False)
        x, idx, scale, q, frames = build_patches(v, q, k, eta0, tree=cKDTree(v), return_frames=True)
        if query is None:  # training: drop the rare exploded patches (d0 far below the spacing)
            ok = np.abs(x).max(axis=(1, 2)) < max_extent
            x, idx, scale, q, frames = x[ok], idx[ok], scale[ok], q[ok], frames[ok]
        pairs = adjacent_pairs(v, it.faces, csr, q, idx, scale, frames, grid, min_angle, max_angle)
        occ, ign, pr, pc, pg, pn = cell_targets(pairs, q.shape[0], grid.n_cells)
        xs.append(x)
        occs.append(occ)
        igns.append(ign)
        prs.append(pr + base)
        pcs.append(pc)
        pgs.append(pg)
        pns.append(pn)
        pairs_all.append({"query": q, "idx": idx, "pairs": pairs, "x": x})
        base += q.shape[0]
    return {"x": np.concatenate(xs), "occ": np.concatenate(occs), "ignore": np.concatenate(igns),
            "pos_row": np.concatenate(prs), "pos_cell": np.concatenate(pcs),
            "pos_g": np.concatenate(pgs), "pos_n": np.concatenate(pns), "detail": pairs_all}


def to_torch(batch: dict) -> dict:
    return {
        "patch": torch.from_numpy(batch["x"].astype(np.float32)),
        "occ": torch.from_numpy(batch["occ"]),
        "ignore": torch.from_numpy(batch["ignore"]),
        "pos_row": torch.from_numpy(batch["pos_row"].astype(np.int64)),
        "pos_cell": torch.from_numpy(batch["pos_cell"].astype(np.int64)),
        "pos_g": torch.from_numpy(batch["pos_g"]),
        "pos_n": torch.from_numpy(batch["pos_n"].astype(np.int64)),
    }
