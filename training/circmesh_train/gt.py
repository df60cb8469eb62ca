"""Ground truth for patches (docs/model-contract.md, "Ground truth").

For each query vertex p and each adjacent face (p, a, b): the 3D circumcentre, in p's normalised
and rotated (canonical) patch frame, matched to an anchor cell. A pair is a *positive* when its centre is finite, within
R, both other vertices are in the patch, and the triangle is not degenerate (every angle in
[min_angle, max_angle]). Cells holding only non-positive pairs that are in range are *ignored* by
the loss (neither positive nor negative).
"""
from __future__ import annotations

import numpy as np

from .anchors import DEFAULT_GRID, AnchorGrid
from .geometry import circumcentres, triangle_angles

MAX_CENTRES = 4  # centres kept per positive cell for the offset assignment


def gather_ranges(ptr: np.ndarray, items: np.ndarray, query: np.ndarray):
    """Concatenate items[ptr[q]:ptr[q+1]] for q in query; returns (values, row of each value)."""
    starts, ends = ptr[query], ptr[query + 1]
    counts = ends - starts
    rows = np.repeat(np.arange(query.shape[0]), counts)
    off = np.arange(rows.shape[0]) - np.repeat(np.cumsum(counts) - counts, counts)
    return items[np.repeat(starts, counts) + off], rows


def adjacent_pairs(verts, faces, csr, query, idx, scale, frames, grid: AnchorGrid = DEFAULT_GRID,
                   min_angle: float = 15.0, max_angle: float = 150.0) -> dict:
    """All (query vertex, adjacent face) pairs with their centre, cell, offsets and flags."""
    ptr, fids = csr
    face, rows = gather_ranges(ptr, fids, query)
    tri = faces[face]
    p = query[rows]
    pos = np.argmax(tri == p[:, None], axis=1)
    ar = np.arange(tri.shape[0])
    a, b = tri[ar, (pos + 1) % 3], tri[ar, (pos + 2) % 3]
    vp, va, vb = verts[p], verts[a], verts[b]
    c = (circumcentres(vp, va, vb) - vp) * scale[rows, None]
    c = np.einsum("nij,nj->ni", frames[rows], c)  # into the patch's canonical frame
    finite = np.all(np.isfinite(c), axis=1)
    c = np.where(finite[:, None], c, 0.0)
    ang = triangle_angles(vp, va, vb)
    degenerate = (ang.min(1) < min_angle) | (ang.max(1) > max_angle)
    nb = idx[rows]
    in_patch = np.any(nb == a[:, None], axis=1) & np.any(nb == b[:, None], axis=1)
    t, g, in_range = grid.match(c)
    in_range &= finite
    return {"row": rows, "face": face, "a": a, "b": b, "centre": c, "cell": t, "offset": g,
            "in_range": in_range, "in_patch": in_patch, "degenerate": degenerate,
            "positive": in_range & in_patch & ~degenerate}


def cell_targets(pairs: dict, n_patches: int, n_cells: int, max_centres: int = MAX_CENTRES):
    """Dense occupancy/ignore [n, T] and sparse offset targets of the positive cells.

    Returns occ f32 [n, T], ignore bool [n, T], pos_row [P], pos_cell [P], pos_g f32 [P, M, 3],
    pos_n int [P] (number of centres, capped at M; the first M by face order are kept).
    """
    occ = np.zeros((n_patches, n_cells), np.float32)
    ignore = np.zeros((n_patches, n_cells), bool)
    pr, pc = pairs["row"], pairs["cell"]
    posm = pairs["positive"]
    rng_only = pairs["in_range"] & ~posm
    ignore[pr[rng_only], pc[rng_only]] = True
    occ[pr[posm], pc[posm]] = 1.0
    ignore &= occ == 0
    key = pr[posm].astype(np.int64) * n_cells + pc[posm]
    g = pairs["offset"][posm]
    order = np.argsort(key, kind="stable")
    key, g = key[order], g[order]
    uk, start, counts = np.unique(key, return_index=True, return_counts=True)
    rank = np.arange(key.shape[0]) - np.repeat(start, counts)
    keep = rank < max_centres
    slot = np.repeat(np.arange(uk.shape[0]), counts)
    pos_g = np.zeros((uk.shape[0], max_centres, 3), np.float32)
    pos_g[slot[keep], rank[keep]] = g[keep]
    return occ, ignore, (uk // n_cells), (uk % n_cells), pos_g, np.minimum(counts, max_centres)
