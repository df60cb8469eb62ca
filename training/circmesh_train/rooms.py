"""Generated indoor scenes for the panoramic-station sampler (issue 11).

A room is a closed box (floor, ceiling, four walls; each face a grid of about 0.5 m cells) with
a few furniture objects standing on the floor: meshes of the given pool (training meshes for the
training rooms, evaluation meshes for the evaluation rooms), scaled to 0.25-0.8 m bounding
radius, turned at random and kept inside the walls. Stations are 1.2-1.8 m above the floor, at
least 0.3 m away from every object's bounding circle.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation


def _grid_quad(origin, du, dv, nu, nv, flip=False):
    """A planar quad origin + s du + t dv (s, t in [0, 1]) as an nu x nv grid of triangle pairs."""
    s, t = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1), indexing="ij")
    v = origin + s.reshape(-1, 1) * du + t.reshape(-1, 1) * dv
    i = np.arange(nu)[:, None] * (nv + 1) + np.arange(nv)[None]
    i = i.reshape(-1)
    a, b, c, d = i, i + nv + 1, i + nv + 2, i + 1
    f = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return v, (f[:, ::-1] if flip else f)


def room_box(w: float, d: float, h: float, cell: float = 0.5):
    """Floor, ceiling and four walls of [0, w] x [0, d] x [0, h], normals towards the inside."""
    def n(x):
        return max(1, math.ceil(x / cell))
    ex, ey, ez = np.array([w, 0, 0.0]), np.array([0, d, 0.0]), np.array([0, 0, h])
    o = np.zeros(3)
    quads = [(o, ex, ey, n(w), n(d), False), (o + ez, ex, ey, n(w), n(d), True),
             (o, ex, ez, n(w), n(h), True), (o + ey, ex, ez, n(w), n(h), False),
             (o, ey, ez, n(d), n(h), False), (o + ex, ey, ez, n(d), n(h), True)]
    return merge([_grid_quad(*q) for q in quads])


def merge(parts):
    vs, fs, off = [], [], 0
    for v, f in parts:
        vs.append(np.asarray(v, np.float64))
        fs.append(np.asarray(f, np.int64) + off)
        off += vs[-1].shape[0]
    return np.concatenate(vs), np.concatenate(fs)


def room_scene(rng: np.random.Generator, pool: list, n_objects=(3, 6), size=((3.0, 7.0), (3.0, 6.0), (2.4, 3.2)),
               radius=(0.25, 0.8), n_stations=(1, 3)):
    """(V, F, stations [s, 3], info) of a room with furniture drawn from pool [(V, F), ...]."""
    w, d, h = (rng.uniform(*s) for s in size)
    parts = [room_box(w, d, h)]
    placed = []  # (x, y, radius)
    names = []
    for _ in range(int(rng.integers(n_objects[0], n_objects[1] + 1))):
        j = int(rng.integers(len(pool)))
        v, f = pool[j][0], pool[j][1]
        v = v - (v.min(0) + v.max(0)) / 2
        r = rng.uniform(*radius)
        v = v / np.linalg.norm(v, axis=1).max() * r
        v = v @ Rotation.random(random_state=rng).as_matrix().T
        rxy = float(np.linalg.norm(v[:, :2], axis=1).max())
        for _try in range(20):
            x, y = rng.uniform(rxy + 0.05, w - rxy - 0.05), rng.uniform(rxy + 0.05, d - rxy - 0.05)
            if all(math.hypot(x - px, y - py) > rxy + pr for px, py, pr in placed):
                break
        else:
            continue
        placed.append((x, y, rxy))
        v = v + np.array([x, y, -v[:, 2].min() + 1e-3])   # standing on the floor
        parts.append((v, f))
        names.append(pool[j][2] if len(pool[j]) > 2 else str(j))
    stations = []
    for _ in range(int(rng.integers(n_stations[0], n_stations[1] + 1))):
        for _try in range(50):
            s = np.array([rng.uniform(0.4, w - 0.4), rng.uniform(0.4, d - 0.4), rng.uniform(1.2, 1.8)])
            if all(math.hypot(s[0] - px, s[1] - py) > pr + 0.3 for px, py, pr in placed):
                stations.append(s)
                break
    if not stations:
        stations.append(np.array([w / 2, d / 2, 1.5]))
    V, F = merge(parts)
    return V, F, np.array(stations), {"size": [w, d, h], "objects": names}
