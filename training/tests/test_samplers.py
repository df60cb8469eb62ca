import math

import gpytoolbox as gpy
import numpy as np
from scipy.spatial import cKDTree

from circmesh_train import rooms, samplers
from circmesh_train.dataset import MeshItem, make_patch_batch


def plane(nx=40, ny=40, sx=1.0, sy=1.0, z=0.0, x0=0.0, y0=0.0):
    """A grid of triangles on [x0, x0 + sx] x [y0, y0 + sy] at height z."""
    v, f = rooms._grid_quad(np.array([x0, y0, z]), np.array([sx, 0, 0.0]), np.array([0, sy, 0.0]), nx, ny)
    return v, f


def surface_distance(p, v, f):
    sq, _, _ = gpy.squared_distance(p, v, f.astype(np.int32), use_cpp=True)
    return np.sqrt(sq)


def test_uniform_is_by_area_and_white_noise():
    # left half finely, right half coarsely triangulated: counts must follow area, not faces
    vl, fl = plane(40, 40, 1.0, 1.0)
    vr, fr = plane(4, 4, 1.0, 1.0, x0=1.0)
    v, f = rooms.merge([(vl, fl), (vr, fr)])
    rng = np.random.default_rng(0)
    c = samplers.uniform(v, f, 8000, rng)
    left = (c.clean[:, 0] < 1.0).mean()
    assert abs(left - 0.5) < 0.03, left
    # white noise (a Poisson process): mean NN distance 0.5 / sqrt(density), far below blue noise
    p = c.clean
    inner = (p[:, 0] > 0.1) & (p[:, 0] < 1.9) & (p[:, 1] > 0.1) & (p[:, 1] < 0.9)
    d, _ = cKDTree(p).query(p[inner], k=2)
    expect = 0.5 / math.sqrt(8000 / 2.0)
    assert abs(d[:, 1].mean() / expect - 1) < 0.05, (d[:, 1].mean(), expect)
    assert np.all(np.abs(c.clean[:, 2]) < 1e-12) and np.array_equal(c.points, c.clean)


def test_density_ramp_has_the_requested_ratio():
    v, f = plane()
    rng = np.random.default_rng(1)
    c = samplers.density_ramp(v, f, 30000, rng, ratio=8.0, direction=[1.0, 0, 0])
    x = c.clean[:, 0]
    lo, hi = (x < 0.1).sum(), (x > 0.9).sum()
    expect = 8.0 ** 0.9  # ratio of the integrals of 8^(t - 1) over [0.9, 1] and [0, 0.1]
    assert abs(hi / lo / expect - 1) < 0.12, (hi / lo, expect)
    # the end-to-end density ratio is the requested one: slabs at the two very ends
    assert abs(((x > 0.98).sum() / (x < 0.02).sum()) / 8.0 - 1) < 0.25


def test_density_blobs_peak_is_ratio_times_background():
    v, f = plane(60, 60, 2.0, 2.0)
    rng = np.random.default_rng(2)
    c = samplers.density_blobs(v, f, 40000, rng, ratio=8.0, centres=[[1.0, 1.0, 0.0]], radius=(0.08, 0.08))
    p = c.clean
    r = np.linalg.norm(p[:, :2] - 1.0, axis=1)
    peak = (r < 0.03).sum() / (math.pi * 0.03 ** 2)
    far = (np.abs(p[:, :2] - 1.0).max(1) > 0.7).sum() / (4.0 - 1.4 ** 2)
    # sigma = 0.08 x bounding radius (sqrt 2): the bump is ~0.99 inside r < 0.03
    assert abs(peak / far / 8.0 - 1) < 0.15, peak / far


def test_scan_lines_are_anisotropic_and_ordered_along_the_curves():
    # planes x = const cut the unit square in lines along y: across = h, along = h / 4
    v, f = plane()
    rng = np.random.default_rng(3)
    c = samplers.scan_lines(v, f, 4000, rng, aniso=4.0, direction=[1.0, 0, 0])
    h, ha = c.meta["h_across"], c.meta["h_along"]
    assert math.isclose(h / ha, 4.0)
    xs = np.unique(np.round(c.clean[:, 0], 9))
    assert np.allclose(np.diff(xs), h, rtol=1e-6)
    line = c.meta["line"]
    same = line[1:] == line[:-1]
    step = np.linalg.norm(np.diff(c.clean, axis=0), axis=1)[same]
    assert np.allclose(step, ha, rtol=1e-6)  # consecutive points of a line: exactly h_along apart
    # on a curved closed surface the cut curves are loops walked in order
    vs, fs = gpy.icosphere(3)
    c = samplers.scan_lines(vs, fs, 3000, rng, aniso=4.0)
    line = c.meta["line"]
    same = line[1:] == line[:-1]
    step = np.linalg.norm(np.diff(c.clean, axis=0), axis=1)[same]
    ha = c.meta["h_along"]
    assert np.median(np.abs(step / ha - 1)) < 0.01 and (np.abs(step / ha - 1) < 0.1).mean() > 0.97
    assert surface_distance(c.clean, vs, fs).max() < 1e-9
    # the nearest point on another line is about 4 x farther than the next point on the same one
    tree = cKDTree(c.clean)
    d, j = tree.query(c.clean, k=30)
    other = line[j] != line[:, None]
    d_other = np.where(other, d, np.inf).min(1)
    assert np.median(d_other) / ha > 3.0


def two_squares():
    back = plane(20, 20, 2.0, 2.0, z=0.0, x0=-1.0, y0=-1.0)
    front = plane(6, 6, 0.6, 0.6, z=1.0, x0=-0.3, y0=-0.3)
    return rooms.merge([back, front])


def test_range_scan_first_hits_shadows_and_noise_along_the_ray():
    v, f = two_squares()
    cam = np.array([0.0, 0.0, 4.0])
    rng = np.random.default_rng(4)
    c = samplers.range_scan(v, f, rng, 8000, cameras=[cam], noise_rel=0.2)
    assert c.n > 3000
    assert surface_distance(c.clean, v, f).max() < 1e-6
    # first hits: the segment from the camera to each point crosses nothing before it
    d = c.clean - cam
    t = np.linalg.norm(d, axis=1)
    th, _ = samplers.first_hits(v, f, np.broadcast_to(cam, d.shape), d / t[:, None])
    assert np.allclose(th, t, atol=1e-5)
    # the front square's shadow on the back one ([-0.4, 0.4]^2 seen from z = 4) is empty
    back = c.clean[:, 2] < 0.5
    shadow = back & (np.abs(c.clean[:, 0]) < 0.39) & (np.abs(c.clean[:, 1]) < 0.39)
    assert shadow.sum() == 0 and back.sum() > 1000 and (~back).sum() > 500
    # range noise: along the ray, sigma = 0.2 x beam spacing at the hit
    disp = c.points - c.clean
    along = np.einsum("nc,nc->n", disp, d / t[:, None])
    assert np.abs(disp - along[:, None] * d / t[:, None]).max() < 1e-9
    # the bounding sphere (centre (0, 0, 0.5), radius 1.5) seen from 3.5 away fills the grid
    step = 2 * math.tan(math.asin(1.5 / 3.5)) * 1.05 / c.meta["res"]
    assert math.isclose(step, c.meta["beam_step"][0])
    z = along / (0.2 * t * step)
    assert abs(z.std() - 1) < 0.05 and abs(z.mean()) < 0.05


def test_panoramic_station_sees_first_hits_with_density_falling_with_distance():
    box_v, box_f = rooms.room_box(6.0, 4.0, 3.0)
    cube_v, cube_f = gpy.icosphere(2)
    cube_v = cube_v * 0.3 + np.array([3.0, 1.0, 1.5])  # an object between the station and a wall
    v, f = rooms.merge([(box_v, box_f), (cube_v, cube_f)])
    st = np.array([3.0, 2.5, 1.5])
    rng = np.random.default_rng(5)
    c = samplers.panoramic_scan(v, f, rng, [st], step_deg=1.5, noise_rel=0.0)
    assert surface_distance(c.clean, v, f).max() < 1e-6
    d = c.clean - st
    t = np.linalg.norm(d, axis=1)
    th, _ = samplers.first_hits(v, f, np.broadcast_to(st, d.shape), d / t[:, None])
    assert np.allclose(th, t, atol=1e-5)
    # shadow of the sphere on the wall y = 0 around x = 3, z = 1.5 (sphere radius 0.3 at 1.5 m
    # from the station, the wall at 2.5 m: shadow radius about 0.5)
    wall = c.clean[:, 1] < 1e-6
    r = np.hypot(c.clean[:, 0] - 3.0, c.clean[:, 2] - 1.5)
    assert (wall & (r < 0.4)).sum() == 0 and (wall & (r > 0.7)).sum() > 100
    # floor spacing grows with the distance from the station
    floor = c.clean[:, 2] < 1e-6
    p = c.clean[floor]
    dd, _ = cKDTree(p).query(p, k=2)
    rxy = np.linalg.norm(p[:, :2] - st[:2], axis=1)
    assert np.median(dd[rxy > 2.0, 1]) > 1.8 * np.median(dd[rxy < 1.0, 1])


def test_noise_has_the_requested_sigma_and_outliers_the_requested_share():
    v, f = plane(30, 30)
    rng = np.random.default_rng(6)
    p = samplers.uniform(v, f, 20000, rng).clean
    noisy, sigma = samplers.add_noise(p, rng, 0.3, spacing=0.01)
    assert math.isclose(sigma, 0.003)
    disp = noisy - p
    assert abs(disp.std() / sigma - 1) < 0.03 and np.abs(disp).max() <= 3 * sigma + 1e-15
    _, s2 = samplers.add_noise(p, rng, 0.3)
    assert math.isclose(s2, 0.3 * samplers.mean_spacing(p))
    c = samplers.add_outliers(samplers.Cloud(p, p.copy(), np.zeros(p.shape[0], np.int64)), rng, 0.05)
    share = (c.fid < 0).mean()
    assert abs(share - 0.05) < 1e-4
    out = c.points[c.fid < 0]
    assert np.abs(out[:, 2]).mean() > 0.05  # off the plane, spread over the grown box
    assert np.all(out >= p.min(0) - 0.1 * math.sqrt(2) - 1e-12) and np.all(out <= p.max(0) + 0.1 * math.sqrt(2) + 1e-12)


def test_batches_with_outliers_have_negative_outlier_patches():
    v, f = gpy.icosphere(3)
    it = MeshItem(v, f, weld=False)
    rng = np.random.default_rng(7)
    acfg = {"rotate": False, "outlier_prob": 1.0, "outlier_max": 0.3}
    b = make_patch_batch([it], rng, acfg, per_mesh=400)
    q = b["detail"][0]["query"]
    outl = q >= v.shape[0]
    assert outl.any() and (~outl).any()
    rows_pos = np.zeros(q.shape[0], bool)
    rows_pos[b["pos_row"]] = True
    assert not rows_pos[outl].any() and rows_pos[~outl].mean() > 0.95
