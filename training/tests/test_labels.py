import gpytoolbox as gpy
import numpy as np

from circmesh_train import labels, rooms, samplers
from circmesh_train.dataset import MeshItem, make_patch_batch
from circmesh_train.gt import adjacent_pairs
from circmesh_train.patches import build_patches


def test_closed_fans_of_a_tetrahedron():
    f = np.array([[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]])
    assert labels.closed_fans(f, 4).all()
    open_ = labels.closed_fans(f[1:], 4)  # face (0, 1, 2) removed: only vertex 3 keeps its fan
    assert open_.tolist() == [False, False, False, True]
    # two tetrahedra sharing vertex 0 only: its link is two cycles, not one fan
    g = np.concatenate([f, np.where(f == 0, 0, f + 3)])
    assert not labels.closed_fans(g, 7)[0] and labels.closed_fans(g, 7)[1:].all()


def test_restricted_delaunay_of_a_sphere_is_a_closed_genus_0_surface():
    v, f = gpy.icosphere(4)
    rng = np.random.default_rng(0)
    c = samplers.uniform(v, f, 3000, rng)
    faces = labels.restricted_delaunay(c.clean, v, f, rng)
    q = labels.label_quality(c.clean, faces, v, f, n_chamfer=5000)
    assert q["closed_fan"] > 0.995 and q["edge_manifold"] == 1.0 and q["has_triangle"] == 1.0
    e, _ = labels.edge_counts(faces)
    assert c.n - e.shape[0] + faces.shape[0] == 2  # Euler characteristic of the sphere
    assert q["chamfer_x100"] < 0.2
    # a wrong labelling (each triangle's third vertex replaced by a random point) is caught
    bad = faces.copy()
    bad[:, 2] = rng.integers(0, c.n, bad.shape[0])
    qb = labels.label_quality(c.clean, bad, v, f, n_chamfer=5000)
    assert qb["closed_fan"] < 0.1 and qb["chamfer_x100"] > 5 * q["chamfer_x100"]


def test_restricted_delaunay_of_coplanar_cocircular_grid():
    # exactly coplanar and co-circular samples (a square grid on a plane): still a triangulation
    m = 12
    g = np.stack(np.meshgrid(np.arange(m), np.arange(m), indexing="ij"), -1).reshape(-1, 2) / (m - 1)
    pts = np.concatenate([g, np.zeros((g.shape[0], 1))], 1)
    vv, ff = rooms._grid_quad(np.array([-0.2, -0.2, 0]), np.array([1.4, 0, 0.0]), np.array([0, 1.4, 0.0]), 7, 7)
    faces = labels.restricted_delaunay(pts, vv, ff, np.random.default_rng(1))
    assert faces.shape[0] == 2 * (m - 1) ** 2
    area = samplers.face_areas(pts, faces)
    assert np.isclose(area.sum(), 1.0) and area.min() > 0.4 / (m - 1) ** 2
    inner = np.flatnonzero(np.all((g > 0) & (g < 1), axis=1))
    assert labels.closed_fans(faces, pts.shape[0])[inner].all()


def test_noisy_points_keep_clean_labels_and_noisy_circumcentres():
    # gt.adjacent_pairs is used unchanged: faces from the clean samples, centres from the
    # positions the network sees
    v, f = gpy.icosphere(3)
    rng = np.random.default_rng(2)
    c = samplers.uniform(v, f, 1500, rng)
    faces = labels.restricted_delaunay(c.clean, v, f, rng)
    noisy, _ = samplers.add_noise(c.clean, rng, 0.2)
    it = MeshItem(noisy, faces, weld=False)
    q = np.arange(0, 1500, 7)
    x, idx, scale, q, frames = build_patches(noisy, q, return_frames=True)
    pairs = adjacent_pairs(noisy, faces, it.csr, q, idx, scale, frames)
    # each centre is equidistant (in the patch frame) from p (origin) and the two noisy rows
    ok = pairs["in_patch"] & np.all(np.isfinite(pairs["centre"]), 1)
    r = np.linalg.norm(pairs["centre"][ok], axis=1)
    rows = pairs["row"][ok]
    for other in ("a", "b"):
        k = np.argmax(idx[rows] == pairs[other][ok][:, None], axis=1)
        xa = x[rows, k]
        assert np.allclose(np.linalg.norm(xa - pairs["centre"][ok], axis=1), r, rtol=1e-6)
    b = make_patch_batch([it], rng, None, 0, query=[q])
    assert b["pos_row"].shape[0] > 0.9 * q.shape[0]


def test_tangent_delaunay_fans_on_a_plane():
    rng = np.random.default_rng(3)
    m = 30
    g = np.stack(np.meshgrid(np.arange(m), np.arange(m), indexing="ij"), -1).reshape(-1, 2) / (m - 1)
    g = g + rng.uniform(-0.2, 0.2, g.shape) / (m - 1)   # a jittered grid: no co-circular ties
    pts = np.concatenate([g, np.zeros((g.shape[0], 1))], 1)
    nrm = np.tile([0.0, 0.0, 1.0], (pts.shape[0], 1))
    t = labels.tangent_delaunay(pts, nrm)
    inner = np.flatnonzero(np.all((g > 0.15) & (g < 0.85), axis=1))
    assert labels.closed_fans(t, pts.shape[0])[inner].mean() > 0.99
    # on a plane it agrees with the restricted Delaunay triangulation away from the border
    vv, ff = rooms._grid_quad(np.array([-0.2, -0.2, 0]), np.array([1.4, 0, 0.0]), np.array([0, 1.4, 0.0]), 7, 7)
    r = labels.restricted_delaunay(pts, vv, ff, rng)
    inner_set = set(inner.tolist())
    ti = {tuple(x) for x in t.tolist() if set(x) <= inner_set}
    ri = {tuple(x) for x in r.tolist() if set(x) <= inner_set}
    assert len(ti ^ ri) <= 0.01 * len(ri)
