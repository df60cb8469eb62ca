import math

import numpy as np
import pytest

from circmesh_train.anchors import AnchorGrid
from circmesh_train.decode import decode_centres, decode_patches
from circmesh_train.geometry import circumcentres, triangle_angles
from circmesh_train.patches import build_patches, knn


def test_circumcentre_equidistant():
    rng = np.random.default_rng(0)
    a, b, c = rng.normal(size=(3, 1000, 3))
    o = circumcentres(a, b, c)
    da, db, dc = (np.linalg.norm(o - p, axis=1) for p in (a, b, c))
    assert np.allclose(da, db, rtol=1e-8) and np.allclose(da, dc, rtol=1e-8)
    # in the triangle's plane
    n = np.cross(b - a, c - a)
    assert np.allclose(np.einsum("nc,nc->n", o - a, n) / np.linalg.norm(n, axis=1), 0, atol=1e-8)
    # a right triangle's circumcentre is its hypotenuse midpoint
    o = circumcentres(np.zeros(3), np.array([2.0, 0, 0]), np.array([0, 4.0, 0]))
    assert np.allclose(o, [1, 2, 0])


def test_angles():
    ang = triangle_angles(np.zeros(3), np.array([1.0, 0, 0]), np.array([0.5, math.sqrt(3) / 2, 0]))
    assert np.allclose(ang, 60.0)


def test_cell_round_trip():
    g = AnchorGrid()
    rng = np.random.default_rng(1)
    d = rng.normal(size=(5000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    c = d * rng.uniform(1e-4, 0.1999, size=(5000, 1))
    t, off, ok = g.match(c)
    assert ok.all() and t.min() >= 0 and t.max() < 720
    assert np.all(np.abs(off) <= 0.5 + 1e-9)
    assert np.allclose(g.decode(t, off), c, atol=1e-12)
    # the index order of the contract
    i_rho, i_theta, i_phi = g.unflat(t)
    assert np.array_equal(t, (i_rho * 12 + i_theta) * 6 + i_phi)
    # out of range
    _, _, ok = g.match(np.array([[0.2, 0, 0], [0.25, 0.0, 0.0]]))
    assert not ok.any()
    # theta = pi lands in the last theta cell; phi = pi/2 in the last phi cell
    t, _, _ = g.match(np.array([[-0.05, 0.0, 0.0], [0.0, 0.0, 0.05]]))
    assert g.unflat(t[0])[1] == 11 and g.unflat(t[1])[2] == 5


def test_anchor_centre_values():
    g = AnchorGrid()
    a = g.anchor_centres(np.array([0, 719]))
    assert np.allclose(a[0], [0.01, -math.pi + math.pi / 12, -math.pi / 2 + math.pi / 12])
    assert np.allclose(a[1], [0.19, math.pi - math.pi / 12, math.pi / 2 - math.pi / 12])


def test_knn_contract_order_and_ties():
    # a grid has many exact distance ties: order must be by distance, then index
    gx = np.stack(np.meshgrid(np.arange(6), np.arange(6), np.arange(4), indexing="ij"), -1).reshape(-1, 3)
    pts = gx.astype(np.float64)
    perm = np.random.default_rng(2).permutation(pts.shape[0])
    pts = pts[perm]
    idx, _d2 = knn(pts, None, k=50)
    for i in range(pts.shape[0]):
        d = np.sum((pts - pts[i]) ** 2, axis=1)
        d[i] = np.inf
        ref = np.lexsort((np.arange(pts.shape[0]), d))[:50]
        assert np.array_equal(idx[i], ref)
    x, idx, _scale, q = build_patches(pts, np.array([0, 5]), k=50)
    assert np.allclose(np.linalg.norm(x[:, 0], axis=1), 0.01)
    assert not np.any(idx == q[:, None])


def test_knn_rejects_duplicates():
    pts = np.random.default_rng(0).normal(size=(100, 3))
    pts[7] = pts[3]
    with pytest.raises(ValueError, match="duplicate"):
        knn(pts, None, k=10)


def test_decode_synthetic_patch():
    # p at the origin, neighbours on a plane; the centre of a triangle (p, q_u, q_v) whose
    # circumsphere holds no other row (a Delaunay triangle at p) must decode to it; a triangle
    # whose circumsphere holds rows must not.
    rng = np.random.default_rng(3)
    pts = np.concatenate([np.zeros((1, 3)), rng.uniform(-1, 1, (300, 2)) @ np.eye(2, 3)], 0)
    pts[:, 2] += 1e-3 * rng.normal(size=301)
    x, idx, _scale, q = build_patches(pts, np.array([0]), k=50)

    def inside(u, v):
        cc = circumcentres(np.zeros(3), x[0, u], x[0, v])
        dist = np.linalg.norm(x[0] - cc, axis=1)
        return int(np.sum((dist < 0.98 * np.linalg.norm(cc)) & (np.arange(50) != u) & (np.arange(50) != v)))

    pairs = [(a, b) for a in range(12) for b in range(a + 1, 12)]
    empty = [pr for pr in pairs if inside(*pr) == 0]
    full = [pr for pr in pairs if inside(*pr) >= 3]
    assert len(empty) >= 3 and full
    for u_true, v_true in empty:
        c = circumcentres(np.zeros(3), x[0, u_true], x[0, v_true])
        u, v, ok = decode_centres(x, c[None])
        assert ok[0] and {int(u[0]), int(v[0])} == {u_true, v_true}
    for pr in full:
        u, v, ok = decode_centres(x, circumcentres(np.zeros(3), x[0, pr[0]], x[0, pr[1]])[None])
        assert not (ok[0] and {int(u[0]), int(v[0])} == set(pr))
    u_true, v_true = empty[0]
    c = circumcentres(np.zeros(3), x[0, u_true], x[0, v_true])
    # through the cell/offset path with a one-hot logit
    g = AnchorGrid()
    t, off, inr = g.match(c[None])
    assert inr[0]
    logits = np.full((1, 720), -10.0, np.float32)
    logits[0, t[0]] = 5.0
    offsets = np.zeros((1, 720, 2, 3), np.float32)
    offsets[0, t[0]] = off[0].astype(np.float32)
    tris, conf, _rows, _cells, _ss = decode_patches(x, idx, q, logits, offsets, 0.8)
    assert tris.shape == (2, 3)
    assert all(sorted(tr[1:]) == sorted([idx[0, u_true], idx[0, v_true]]) for tr in tris.tolist())
    assert np.allclose(conf, 1 / (1 + np.exp(-5.0)))
    # rejections: r == 0; neighbours collinear with p (degenerate); a sphere that fits no neighbour
    _, _, ok = decode_centres(x, np.zeros((1, 3)))
    assert not ok[0]
    line = np.zeros((1, 50, 3))
    line[0, :, 0] = 0.01 * np.arange(1, 51) * np.where(np.arange(50) % 2, 1, -1)
    _, _, ok = decode_centres(line, np.array([[0.02, 0.0, 0.0]]))
    assert not ok[0]
    _, _, ok = decode_centres(x, np.array([[0.0, 0.0, 0.001]]))  # tiny sphere: every pair's circumcentre is far from it
    assert not ok[0]
