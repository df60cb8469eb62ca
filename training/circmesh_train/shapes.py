"""Procedural shapes: CAD solids (manifold3d booleans), organic blobs, open surfaces.

Every generator takes a numpy Generator and returns (V f64 [n, 3], F int64 [m, 3], kind, name);
meshes are coarse/faceted inputs for remeshing, not yet normalised.
"""
from __future__ import annotations

import math

import gpytoolbox as gpy
import manifold3d as m3d
import numpy as np

SEG = 64


def _mesh(man: m3d.Manifold):
    mesh = man.to_mesh()
    v = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    f = np.asarray(mesh.tri_verts, dtype=np.int64)
    return v, f


def _rot(rng):
    return [float(a) for a in rng.uniform(-180, 180, 3)]


def _cyl(h, r, r2=-1.0, center=True):
    return m3d.Manifold.cylinder(h, r, r2, SEG, center)


def _slot(rng, length, width, depth):
    a = _cyl(depth, width / 2).translate([-length / 2, 0, 0])
    b = _cyl(depth, width / 2).translate([length / 2, 0, 0])
    return m3d.Manifold.batch_hull([a, b])


def _torus(R, r):
    return m3d.CrossSection.circle(r, SEG).translate([R, 0]).revolve(SEG)


def cad_shape(rng: np.random.Generator):
    """A random CAD-like solid: a base primitive with bosses, holes, slots and cuts."""
    kind = rng.integers(0, 6)
    u = rng.uniform
    if kind == 0:
        base = m3d.Manifold.cube([u(1, 2), u(0.6, 1.5), u(0.3, 1.0)], True)
    elif kind == 1:
        base = _cyl(u(0.4, 1.5), u(0.4, 1.0))
    elif kind == 2:
        base = _cyl(u(0.6, 1.5), u(0.5, 1.0), u(0.1, 0.5))  # cone frustum
    elif kind == 3:
        base = _torus(u(0.6, 1.0), u(0.15, 0.35))
    elif kind == 4:
        base = m3d.Manifold.sphere(u(0.6, 1.0), SEG) ^ m3d.Manifold.cube([u(1, 1.8)] * 2 + [u(0.5, 1.2)], True)
    else:
        base = m3d.Manifold.cube([u(1.2, 2), u(0.2, 0.5), u(0.8, 1.4)], True) + \
            m3d.Manifold.cube([u(1.2, 2), u(0.8, 1.4), u(0.2, 0.5)], True).translate([0, 0, -0.4])
    lo, hi = np.array(base.bounding_box()[:3]), np.array(base.bounding_box()[3:])
    ext = hi - lo
    for _ in range(rng.integers(0, 3)):  # bosses
        p = lo + ext * u(0.2, 0.8, 3)
        boss = _cyl(u(0.2, 0.6), u(0.08, 0.25)) if rng.random() < 0.6 else \
            m3d.Manifold.cube(list(u(0.15, 0.5, 3)), True)
        base = base + boss.rotate(_rot(rng) if rng.random() < 0.3 else [0, 0, 0]).translate(list(p))
    for _ in range(rng.integers(1, 4)):  # through holes (genus)
        p = lo + ext * u(0.25, 0.75, 3)
        hole = _cyl(4.0, u(0.06, 0.2))
        if rng.random() < 0.5:
            hole = hole.rotate([90, 0, 0] if rng.random() < 0.5 else [0, 90, 0])
        base = base - hole.translate(list(p))
    if rng.random() < 0.6:  # slot
        p = lo + ext * u(0.3, 0.7, 3)
        sl = _slot(rng, u(0.2, 0.6), u(0.08, 0.2), u(0.3, 3.0)).rotate([0, 0, float(u(0, 180))])
        base = base - sl.translate(list(p))
    if rng.random() < 0.4:  # chamfer-like planar cut
        c = m3d.Manifold.cube([3, 3, 3], True).translate([1.5 + float(u(0.3, 0.6)) * ext[0] / 2, 0, 0])
        base = base - c.rotate([0, float(u(-50, 50)), float(u(-50, 50))])
    if base.is_empty() or base.num_vert() < 8:
        raise ValueError("empty CAD shape")
    v, f = _mesh(base.rotate(_rot(rng)))
    return v, f, "cad", f"cad{kind}"


def _fourier_noise(rng, x, n_terms=6, freq=(0.8, 3.5), amp=0.15):
    out = np.zeros(x.shape[0])
    for _ in range(n_terms):
        w = rng.normal(size=3)
        w *= rng.uniform(*freq) / np.linalg.norm(w)
        out += rng.uniform(0.3, 1.0) * np.sin(x @ w + rng.uniform(0, 2 * math.pi))
    return amp * out / math.sqrt(n_terms)


def organic_shape(rng: np.random.Generator):
    """Noise-displaced spheres/ellipsoids/tori, or metaball unions (marching cubes)."""
    kind = rng.integers(0, 3)
    if kind == 0 or kind == 1:
        if kind == 0:
            v, f = gpy.icosphere(4)
        else:
            v, f = gpy.torus(96, 48, float(rng.uniform(0.6, 0.9)), float(rng.uniform(0.2, 0.4)))
        v = v * rng.uniform(0.6, 1.4, 3)
        n = gpy.per_vertex_normals(v, f)
        v = v + n * _fourier_noise(rng, v, amp=rng.uniform(0.05, 0.2))[:, None]
        name = "blob" if kind == 0 else "torus"
    else:
        res = 56
        g = np.linspace(-1.3, 1.3, res)
        gx, gy, gz = np.meshgrid(g, g, g, indexing="ij")
        gv = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], -1)
        field = np.zeros(gv.shape[0])
        for _ in range(rng.integers(3, 7)):
            c = rng.uniform(-0.6, 0.6, 3)
            r = rng.uniform(0.2, 0.45)
            field += np.exp(-np.sum((gv - c) ** 2, 1) / (r * r))
        v, f = gpy.marching_cubes(0.5 - field, gv, res, res, res, 0.0)
        f = np.asarray(f, np.int64)
        v = np.asarray(v, np.float64)
        name = "metaballs"
    return np.asarray(v, np.float64), np.asarray(f, np.int64), "organic", name


def _grid(nu, nv, rng):
    uu, vv = np.meshgrid(np.linspace(0, 1, nu), np.linspace(0, 1, nv), indexing="ij")
    ids = np.arange(nu * nv).reshape(nu, nv)
    a, b, c, d = ids[:-1, :-1].ravel(), ids[1:, :-1].ravel(), ids[1:, 1:].ravel(), ids[:-1, 1:].ravel()
    flip = rng.random(a.shape[0]) < 0.5
    f1 = np.where(flip[:, None], np.stack([a, b, c], 1), np.stack([a, b, d], 1))
    f2 = np.where(flip[:, None], np.stack([a, c, d], 1), np.stack([b, c, d], 1))
    return uu.ravel(), vv.ravel(), np.concatenate([f1, f2])


def _weld(v, f, tol=1e-9):
    key = np.round(v / tol).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    f = inv.reshape(-1)[f]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    return v[first], f[keep]


def open_shape(rng: np.random.Generator, h: float):
    """Open surfaces with boundary spacing about h (boundary vertices stay fixed when remeshing)."""
    kind = rng.integers(0, 3)
    if kind == 0:  # height field
        sx, sy = rng.uniform(1.2, 2.0), rng.uniform(1.2, 2.0)
        nu, nv = max(int(sx / h), 8) + 1, max(int(sy / h), 8) + 1
        uu, vv, f = _grid(nu, nv, rng)
        xy = np.stack([(uu - 0.5) * sx, (vv - 0.5) * sy, np.zeros_like(uu)], -1)
        z = _fourier_noise(rng, xy * 1.0, n_terms=8, freq=(1.0, 4.0), amp=rng.uniform(0.1, 0.35))
        v = np.stack([xy[:, 0], xy[:, 1], z], -1)
        name = "heightfield"
    elif kind == 1:  # folded / bent sheet
        sx, sy = rng.uniform(1.5, 2.2), rng.uniform(1.0, 1.8)
        nu, nv = max(int(sx / h), 8) + 1, max(int(sy / h), 8) + 1
        uu, vv, f = _grid(nu, nv, rng)
        x, y = (uu - 0.5) * sx, (vv - 0.5) * sy
        if rng.random() < 0.5:  # sharp fold along a line
            ang = math.radians(rng.uniform(30, 120))
            c = rng.uniform(-0.3, 0.3)
            d = x - c
            v = np.stack([np.where(d > 0, c + d * math.cos(ang), x), y,
                          np.where(d > 0, d * math.sin(ang), 0.0)], -1)
            name = "fold"
        else:  # bent around a cylinder
            R = rng.uniform(0.35, 1.0)
            v = np.stack([R * np.sin(x / R), y, R * (1 - np.cos(x / R))], -1)
            name = "bent"
    else:  # room corner: floor + two walls
        a, b, c = rng.uniform(1.0, 2.0, 3)
        parts = []
        # all three parts oriented with normals towards the room interior
        for dims, mk, flip in (((a, b), lambda s, t: np.stack([s, t, 0 * s], -1), False),
                               ((a, c), lambda s, t: np.stack([s, 0 * s, t], -1), True),
                               ((b, c), lambda s, t: np.stack([0 * s, s, t], -1), False)):
            nu, nv = max(int(dims[0] / h), 6) + 1, max(int(dims[1] / h), 6) + 1
            uu, vv, ff = _grid(nu, nv, rng)
            parts.append((mk(uu * dims[0], vv * dims[1]), ff[:, ::-1] if flip else ff))
        off = 0
        vs, fs = [], []
        for pv, pf in parts:
            vs.append(pv)
            fs.append(pf + off)
            off += pv.shape[0]
        v, f = _weld(np.concatenate(vs), np.concatenate(fs), tol=1e-7)
        name = "corner"
    return np.asarray(v, np.float64), np.asarray(f, np.int64), "open", name
