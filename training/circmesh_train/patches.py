"""K-nearest-neighbour patches (docs/model-contract.md, "Patches" and "Canonical frame").

K other points (never p itself), sorted by squared distance then by index; rows scaled by eta0 / d0,
then rotated into the patch's canonical frame (normal = smallest principal axis, x towards the
nearest neighbour), so the network never has to learn rotation equivariance.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

K_DEFAULT = 50
ETA0_DEFAULT = 0.01


def check_cloud(points: np.ndarray) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"cloud must be [N, 3], got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("cloud contains NaN or Inf coordinates")
    return pts


def knn(points: np.ndarray, query: np.ndarray | None = None, k: int = K_DEFAULT,
        tree: cKDTree | None = None, extra: int = 6):
    """Exact contract KNN for points[query]. Returns (idx int64 [n, k], d2 f64 [n, k])."""
    pts = check_cloud(points)
    n = pts.shape[0]
    if n < k + 1:
        raise ValueError(f"cloud has {n} points, need at least k + 1 = {k + 1}")
    if query is None:
        query = np.arange(n)
    query = np.asarray(query, dtype=np.int64)
    tree = tree if tree is not None else cKDTree(pts)
    m = min(k + 1 + extra, n)
    _, cand = tree.query(pts[query], k=m)
    cand = np.asarray(cand, dtype=np.int64)
    diff = pts[cand] - pts[query][:, None, :]
    d2 = np.einsum("nkc,nkc->nk", diff, diff)
    d2 = np.where(cand == query[:, None], np.inf, d2)  # never p itself
    order = np.lexsort((cand, d2), axis=-1)
    cand = np.take_along_axis(cand, order, -1)
    d2 = np.take_along_axis(d2, order, -1)
    idx, dd = cand[:, :k].copy(), d2[:, :k].copy()
    if np.any(dd[:, 0] == 0):
        bad = query[np.flatnonzero(dd[:, 0] == 0)[0]]
        raise ValueError(f"cloud has exact duplicate points (point {bad}); remove them first")
    # A tie at the cut (k-th distance equals the farthest retrieved finite one) may hide a
    # smaller-index point outside the retrieved set: redo those rows exactly.
    if m < n:
        last_finite = np.where(np.isfinite(d2[:, -1]), d2[:, -1], d2[:, -2])
        suspect = np.flatnonzero(dd[:, -1] >= last_finite)
        for r in suspect:
            q = query[r]
            rad = np.sqrt(dd[r, -1]) * (1 + 1e-9) + 1e-300
            ball = np.asarray(tree.query_ball_point(pts[q], rad), dtype=np.int64)
            ball = ball[ball != q]
            dv = pts[ball] - pts[q]
            bd2 = np.einsum("nc,nc->n", dv, dv)
            o = np.lexsort((ball, bd2))[:k]
            idx[r], dd[r] = ball[o], bd2[o]
    return idx, dd


def normalise(points: np.ndarray, query: np.ndarray, idx: np.ndarray, d2: np.ndarray,
              eta0: float = ETA0_DEFAULT):
    """Rows x_k = (q_k - p) * (eta0 / d0), f64 [n, k, 3]; also returns the scale eta0 / d0 [n]."""
    pts = np.asarray(points, dtype=np.float64)
    d0 = np.sqrt(d2[:, 0])
    scale = eta0 / d0
    x = (pts[idx] - pts[query][:, None, :]) * scale[:, None, None]
    return x, scale


def canonical_frames(x: np.ndarray) -> np.ndarray:
    """Per-patch rotation R [n, 3, 3] with rows (e1, e2, nrm), docs/model-contract.md:
    nrm = unit eigenvector of the smallest eigenvalue of the rows' covariance (about their mean),
    signed so that its first component with |value| > 0.5 is positive; e1 = the in-plane part of
    the first row whose in-plane part is at least half its length, normalised; e2 = nrm x e1."""
    m = x.mean(axis=1, keepdims=True)
    d = x - m
    cov = np.einsum("nki,nkj->nij", d, d) / x.shape[1]
    _, vec = np.linalg.eigh(cov)
    nrm = vec[:, :, 0]
    first = np.argmax(np.abs(nrm) > 0.5, axis=1)
    nrm = nrm * np.sign(nrm[np.arange(len(nrm)), first])[:, None]
    inpl = x - np.einsum("nk,ni->nki", np.einsum("nki,ni->nk", x, nrm), nrm)
    ok = np.linalg.norm(inpl, axis=2) >= 0.5 * np.linalg.norm(x, axis=2)
    k0 = np.argmax(ok, axis=1)
    e1 = inpl[np.arange(len(x)), k0]
    e1 = e1 / np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(nrm, e1)
    return np.stack([e1, e2, nrm], axis=1)


def rotate_rows(frames: np.ndarray, x: np.ndarray) -> np.ndarray:
    """x'_k = R x_k for every row of every patch."""
    return np.einsum("nij,nkj->nki", frames, x)


def build_patches(points: np.ndarray, query: np.ndarray | None = None, k: int = K_DEFAULT,
                  eta0: float = ETA0_DEFAULT, tree: cKDTree | None = None, return_frames: bool = False):
    """Returns (x f64 [n, k, 3] in the canonical frame, idx int64 [n, k], scale f64 [n],
    query int64 [n]), plus the frames R [n, 3, 3] when return_frames is set."""
    pts = check_cloud(points)
    if query is None:
        query = np.arange(pts.shape[0])
    query = np.asarray(query, dtype=np.int64)
    idx, d2 = knn(pts, query, k, tree)
    x, scale = normalise(pts, query, idx, d2, eta0)
    frames = canonical_frames(x)
    x = rotate_rows(frames, x)
    return (x, idx, scale, query, frames) if return_frames else (x, idx, scale, query)
