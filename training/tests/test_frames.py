"""Canonical patch frames (docs/model-contract.md): orthonormal, right-handed, rotation
invariant, and ground-truth centres rotate with the rows."""
import numpy as np
from scipy.spatial.transform import Rotation

from circmesh_train.geometry import circumcentres
from circmesh_train.patches import build_patches, canonical_frames


def cloud(n=400, seed=0):
    rng = np.random.default_rng(seed)
    u, v = rng.uniform(-1, 1, (2, n))
    return np.stack([u, v, 0.3 * np.sin(2 * u) + 0.2 * v * v], axis=1)


def test_frames_are_rotations():
    x, _, _, _, frames = build_patches(cloud(), np.arange(0, 400, 7), return_frames=True)
    eye = np.einsum("nij,nkj->nik", frames, frames)
    assert np.allclose(eye, np.eye(3)[None], atol=1e-12)
    assert np.allclose(np.linalg.det(frames), 1.0, atol=1e-12)
    # The nearest neighbour lies on +x (up to its out-of-plane part).
    assert np.all(x[:, 0, 0] > 0)
    assert np.allclose(x[:, 0, 1], 0.0, atol=1e-12)


def test_rows_are_rotation_invariant_up_to_the_normal_sign():
    pts = cloud()
    q = np.arange(0, 400, 5)
    x, idx, _, _ = build_patches(pts, q)
    rot = Rotation.from_euler("xyz", [0.4, -1.1, 2.0]).as_matrix()
    xr, idxr, _, _ = build_patches(pts @ rot.T, q)
    assert np.array_equal(idx, idxr)
    # The normal's sign is fixed in world coordinates, so a rotation may mirror the frame:
    # (x, y, z) -> (x, -y, -z). Either way the rows agree.
    same = np.abs(x - xr).max(axis=(1, 2)) < 1e-9
    mirrored = np.abs(x * np.array([1, -1, -1]) - xr).max(axis=(1, 2)) < 1e-9
    assert np.all(same | mirrored)


def test_plane_patch_is_flat_in_its_frame():
    rng = np.random.default_rng(3)
    uv = rng.uniform(-1, 1, (300, 2))
    basis = Rotation.from_euler("zyx", [0.3, 0.9, -0.5]).as_matrix()
    pts = uv @ basis[:2]
    x, _, _, _ = build_patches(pts, np.arange(10))
    assert np.abs(x[..., 2]).max() < 1e-12


def test_centres_rotate_with_rows():
    pts = cloud()
    x, idx, scale, _q, frames = build_patches(pts, np.array([11]), return_frames=True)
    p, a, b = pts[11], pts[idx[0, 0]], pts[idx[0, 1]]
    c = (circumcentres(p[None], a[None], b[None])[0] - p) * scale[0]
    c_rot = frames[0] @ c
    # Equidistant from the origin (p) and the two rotated rows.
    r = np.linalg.norm(c_rot)
    assert np.isclose(np.linalg.norm(x[0, 0] - c_rot), r, rtol=1e-9)
    assert np.isclose(np.linalg.norm(x[0, 1] - c_rot), r, rtol=1e-9)


def test_canonical_frames_pick_smallest_axis():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(1, 50, 3)) * np.array([1.0, 0.5, 0.01])
    f = canonical_frames(x)
    assert abs(f[0, 2, 2]) > 0.999
