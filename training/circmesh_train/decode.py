"""Circumcentre -> triangle decoding (docs/model-contract.md, "Decoding"), numpy f64."""
from __future__ import annotations

import math

import numpy as np

from .anchors import DEFAULT_GRID, AnchorGrid

DEFAULT_RULE = {"candidates": 6, "centre_tol": 0.8, "empty_margin": 0.02}
DEGENERATE_SIN2 = 1e-12
TIE_TOL = 1e-5  # circumcentre distances (relative to r) this close are tied


def decode_rule(meta: dict) -> dict:
    """The decoding parameters of a model's metadata; files that predate a field take its default."""
    d = meta.get("decode", {})
    return {key: type(val)(d.get(key, val)) for key, val in DEFAULT_RULE.items()}


def circumcentres_at_origin(a: np.ndarray, b: np.ndarray):
    """Circumcentres of the triangles (0, a, b) [n, 3] in their planes, and the mask of the
    non-degenerate ones (|a x b|^2 > 1e-12 |a|^2 |b|^2)."""
    n = np.cross(a, b)
    la, lb, ln = (np.einsum("nc,nc->n", v, v) for v in (a, b, n))
    good = ln > DEGENERATE_SIN2 * la * lb
    with np.errstate(all="ignore"):
        cc = (lb[:, None] * np.cross(n, a) + la[:, None] * np.cross(b, n)) / (2.0 * ln[:, None])
    return np.where(good[:, None], cc, 0.0), good


def decode_centres(x: np.ndarray, c: np.ndarray, rule: dict | None = None):
    """Decode centres c [n, 3] against their patch rows x [n, K, 3] (both f64, same patch frame).

    The `candidates` rows with the best sphere fit e_k = ||x_k - c| - r| / r are ranked (ties:
    smaller row first); among their pairs (u, v), the triangle (p, x_u, x_v) not degenerate at
    p whose circumsphere is empty (no other row closer to its centre cc than (1 -
    empty_margin) |cc|) and whose cc is nearest to c, within centre_tol x r (pairs within
    TIE_TOL of the nearest: the first in rank order). Returns (u, v, ok): row indices [n] and
    the acceptance mask.
    """
    rule = {**DEFAULT_RULE, **(rule or {})}
    m, tol, em = int(rule["candidates"]), float(rule["centre_tol"]), float(rule["empty_margin"])
    x = np.asarray(x, np.float64)
    c = np.asarray(c, np.float64)
    n, k = c.shape[0], x.shape[1]
    if n == 0:
        z = np.zeros(0, np.int64)
        return z, z, np.zeros(0, bool)
    r = np.linalg.norm(c, axis=-1)
    safe_r = np.where(r > 0, r, 1.0)
    e = np.abs(np.linalg.norm(x - c[:, None, :], axis=-1) - r[:, None]) / safe_r[:, None]
    e = np.where(np.isnan(e), np.inf, e)
    order = np.argsort(e, axis=-1, kind="stable")[:, :m]
    rows = np.arange(n)
    pm = min(m, k)
    pairs = [(i, j) for i in range(pm) for j in range(i + 1, pm)]  # rank order
    ds = np.full((n, len(pairs)), np.inf)
    cols = np.arange(k)[None, :]
    for q, (i, j) in enumerate(pairs):
        u, v = order[:, i], order[:, j]
        cc, good = circumcentres_at_origin(x[rows, u], x[rows, v])
        d = np.linalg.norm(cc - c, axis=-1) / safe_r
        inner = np.linalg.norm(cc, axis=-1) * (1.0 - em)
        dist2 = np.einsum("nkc,nkc->nk", x - cc[:, None, :], x - cc[:, None, :])
        inside = (dist2 < (inner * inner)[:, None]) & (cols != u[:, None]) & (cols != v[:, None])
        ds[:, q] = np.where(good & (d <= tol) & ~inside.any(axis=1), d, np.inf)
    best = ds.min(axis=1) if pairs else np.full(n, np.inf)
    # The first pair in rank order within TIE_TOL of the nearest (cocircular rows tie).
    first = np.argmax(ds <= (best + TIE_TOL)[:, None], axis=1) if pairs else np.zeros(n, np.int64)
    pi = np.array([p[0] for p in pairs] or [0])[first]
    pj = np.array([p[1] for p in pairs] or [1])[first]
    u_best, v_best = order[rows, pi], order[rows, np.minimum(pj, order.shape[1] - 1)]
    ok = (r > 0) & np.isfinite(r) & np.isfinite(best) & (u_best != v_best)
    return u_best, v_best, ok


def logit_threshold(threshold: float) -> float:
    return math.log(threshold / (1.0 - threshold))


def decode_patches(x: np.ndarray, idx: np.ndarray, query: np.ndarray, logits: np.ndarray,
                   offsets: np.ndarray, threshold: float = 0.8, rule: dict | None = None,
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
    u, v, ok = decode_centres(x[b], c, rule)
    conf = 1.0 / (1.0 + np.exp(-np.asarray(logits[b, t], np.float64)))
    tris = np.stack([np.asarray(query)[b], idx[b, u], idx[b, v]], axis=-1)
    return tris[ok], conf[ok], b[ok], t[ok], s[ok]
