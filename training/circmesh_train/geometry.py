"""Triangle geometry helpers (f64, vectorised)."""
from __future__ import annotations

import numpy as np


def circumcentres(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Circumcentre of triangles (a, b, c) in 3D (in their plane). [..., 3] f64.

    Degenerate (collinear) triangles give non-finite values.
    """
    a = np.asarray(a, np.float64)
    u = np.asarray(b, np.float64) - a
    v = np.asarray(c, np.float64) - a
    w = np.cross(u, v)
    ww = np.einsum("...c,...c->...", w, w)
    uu = np.einsum("...c,...c->...", u, u)
    vv = np.einsum("...c,...c->...", v, v)
    num = np.cross(uu[..., None] * v - vv[..., None] * u, w)
    with np.errstate(divide="ignore", invalid="ignore"):
        return a + num / (2.0 * ww[..., None])


def triangle_angles(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Interior angles in degrees [..., 3] at a, b, c."""
    def ang(p, q, r):
        u, v = q - p, r - p
        nu = np.linalg.norm(u, axis=-1)
        nv = np.linalg.norm(v, axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            cs = np.einsum("...c,...c->...", u, v) / (nu * nv)
        return np.degrees(np.arccos(np.clip(np.nan_to_num(cs, nan=1.0), -1, 1)))
    return np.stack([ang(a, b, c), ang(b, c, a), ang(c, a, b)], axis=-1)


def is_degenerate(a, b, c, min_angle: float = 15.0, max_angle: float = 150.0) -> np.ndarray:
    ang = triangle_angles(a, b, c)
    return (ang.min(-1) < min_angle) | (ang.max(-1) > max_angle)


def vertex_face_csr(faces: np.ndarray, n_vertices: int):
    """CSR (ptr, face ids) of the faces adjacent to each vertex."""
    f = np.asarray(faces, np.int64)
    vid = f.reshape(-1)
    fid = np.repeat(np.arange(f.shape[0]), 3)
    order = np.argsort(vid, kind="stable")
    counts = np.bincount(vid, minlength=n_vertices)
    ptr = np.concatenate([[0], np.cumsum(counts)])
    return ptr, fid[order]


def normalise_shape(v: np.ndarray) -> np.ndarray:
    """Centre on the bounding box, scale into the unit sphere."""
    v = np.asarray(v, np.float64)
    c = (v.min(0) + v.max(0)) / 2
    v = v - c
    r = np.linalg.norm(v, axis=1).max()
    return v / r
