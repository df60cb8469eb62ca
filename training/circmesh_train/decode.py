"""Circumcentre -> triangle decoding (docs/model-contract.md, "Decoding"), numpy f64."""
from __future__ import annotations

import math

import numpy as np

from .anchors import DEFAULT_GRID, AnchorGrid


def decode_centres(x: np.ndarray, c: np.ndarray, fit_tol: float = 0.2):
    """Decode centres c [n, 3] against their patch rows x [n, K, 3] (both f64, same patch frame).

    Returns (u, v, ok): row indices [n] of the two fitted neighbours and the acceptance mask.
    """
    x = np.asarray(x, np.float64)
    c = np.asarray(c, np.float64)
    n = c.shape[0]
    if n == 0:
        z = np.zeros(0, np.int64)
        return z, z, np.zeros(0, bool)
    r = np.linalg.norm(c, axis=-1)
    safe_r = np.where(r > 0, r, 1.0)
    e = np.abs(np.linalg.norm(x - c[:, None, :], axis=-1) - r[:, None]) / safe_r[:, None]
    order = np.argsort(e, axis=-1, kind="stable")  # ties: smaller row index first
    u, v = order[:, 0], order[:, 1]
    rows = np.arange(n)
    e_v = e[rows, v]
    xu, xv = x[rows, u], x[rows, v]
    cr = np.cross(xu, xv)
    cr2 = np.einsum("nc,nc->n", cr, cr)
    nu2 = np.einsum("nc,nc->n", xu, xu)
    nv2 = np.einsum("nc,nc->n", xv, xv)
    ok = (r > 0) & ~(e_v > fit_tol) & ~(cr2 <= 1e-12 * nu2 * nv2) & (u != v)
    return u, v, ok


def logit_threshold(threshold: float) -> float:
    return math.log(threshold / (1.0 - threshold))


def decode_patches(x: np.ndarray, idx: np.ndarray, query: np.ndarray, logits: np.ndarray,
                   offsets: np.ndarray, threshold: float = 0.8, fit_tol: float = 0.2,
                   grid: AnchorGrid = DEFAULT_GRID):
    """Full detection + decoding for a batch of patches.

    x [n, K, 3] f64 rows, idx [n, K] neighbour point indices, query [n] point indices,
    logits [n, T], offsets [n, T, S, 3]. Returns (triangles int64 [m, 3] as (i, idx[u], idx[v]),
    confidence f64 [m], patch row int64 [m], cell int64 [m], s int64 [m]) in (patch, cell, s) order.
    """
    logits = np.asarray(logits)
    sel_b, sel_t = np.nonzero(logits > logit_threshold(threshold))
    s_count = offsets.shape[2]
    b = np.repeat(sel_b, s_count)
    t = np.repeat(sel_t, s_count)
    s = np.tile(np.arange(s_count), sel_b.shape[0])
    g = np.asarray(offsets[b, t, s], np.float64)
    c = grid.decode(t, g)
    u, v, ok = decode_centres(x[b], c, fit_tol)
    conf = 1.0 / (1.0 + np.exp(-np.asarray(logits[b, t], np.float64)))
    tris = np.stack([np.asarray(query)[b], idx[b, u], idx[b, v]], axis=-1)
    return tris[ok], conf[ok], b[ok], t[ok], s[ok]
