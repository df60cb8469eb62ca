"""Point samplers that imitate the clouds real scanners produce (issue 11).

Every sampler takes a ground-truth triangle mesh (V f64 [n, 3], F int64 [m, 3]) and a numpy
Generator and returns a `Cloud`: `clean` positions on the surface (what the labels are built
from), `points` (what the network sees: range noise along the ray, outliers), and `fid`, the
face under each clean point (-1 for outliers). Isotropic noise is applied later, per batch
(`add_noise`, used by dataset.augment), so the labels stay those of the clean positions.

| kind | function |
|---|---|
| uniform random by area (white noise) | `uniform` |
| density ramp / blobs, density ratio up to 1:8 | `density_ramp`, `density_blobs` |
| anisotropic scan lines (spacing along the line 1/aniso of the spacing across) | `scan_lines` |
| perspective range scanner, several views, first hits, range noise | `range_scan` |
| panoramic indoor stations (use on `rooms.room_scene`) | `panoramic_scan` |
| isotropic Gaussian noise, outliers | `add_noise`, `add_outliers` |
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import gpytoolbox as gpy
import numpy as np
from scipy.spatial import cKDTree


@dataclass
class Cloud:
    clean: np.ndarray          # f64 [n, 3] positions on the surface (outliers: their own position)
    points: np.ndarray         # f64 [n, 3] positions the network sees
    fid: np.ndarray            # int64 [n] face of the clean position, -1 for outliers
    kind: str = ""
    meta: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.clean.shape[0])

    def subset(self, keep: np.ndarray) -> Cloud:
        return Cloud(self.clean[keep], self.points[keep], self.fid[keep], self.kind, dict(self.meta))


def face_areas(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    return 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)


def face_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(ln > 0, ln, 1.0)


def mean_spacing(points: np.ndarray) -> float:
    """Mean nearest-neighbour distance."""
    d, _ = cKDTree(points).query(points, k=2)
    return float(d[:, 1].mean())


def spacing_for(area: float, n: int) -> float:
    """Spacing h of n points spread over `area` (one point per h^2)."""
    return math.sqrt(area / max(n, 1))


def sample_on_faces(v: np.ndarray, f: np.ndarray, n: int, rng: np.random.Generator,
                    face_weight: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """n points uniform by area (times face_weight when given): (points [n, 3], face ids [n])."""
    w = face_areas(v, f)
    if face_weight is not None:
        w = w * face_weight
    fid = rng.choice(f.shape[0], size=n, p=w / w.sum())
    s, r2 = np.sqrt(rng.random(n)), rng.random(n)
    tri = v[f[fid]]
    pts = (1 - s)[:, None] * tri[:, 0] + (s * (1 - r2))[:, None] * tri[:, 1] + (s * r2)[:, None] * tri[:, 2]
    return pts, fid.astype(np.int64)


def uniform(v: np.ndarray, f: np.ndarray, n: int, rng: np.random.Generator) -> Cloud:
    """White noise: i.i.d. points uniform by area (no minimum distance, clumps and gaps)."""
    p, fid = sample_on_faces(v, f, n, rng)
    return Cloud(p, p.copy(), fid, "uniform")


def _rejection(v, f, n, rng, weight_fn, kind, meta) -> Cloud:
    """n points with density proportional to weight_fn(x) in (0, 1] (rejection from uniform)."""
    pts, fids = [], []
    got = 0
    while got < n:
        p, fid = sample_on_faces(v, f, max(2 * (n - got), 256), rng)
        keep = rng.random(p.shape[0]) < weight_fn(p)
        pts.append(p[keep])
        fids.append(fid[keep])
        got += int(keep.sum())
    p, fid = np.concatenate(pts)[:n], np.concatenate(fids)[:n]
    return Cloud(p, p.copy(), fid, kind, meta)


def random_direction(rng: np.random.Generator) -> np.ndarray:
    d = rng.normal(size=3)
    return d / np.linalg.norm(d)


def density_ramp(v, f, n, rng, ratio: float = 8.0, direction=None) -> Cloud:
    """Density growing geometrically along a direction: ratio between the two extreme ends.

    density(x) ~ ratio^(t(x) - 1), t = normalised coordinate along `direction` over the mesh.
    """
    d = random_direction(rng) if direction is None else np.asarray(direction, np.float64)
    s = v @ d
    lo, hi = float(s.min()), float(s.max())
    def w(p):
        return ratio ** (np.clip((p @ d - lo) / (hi - lo), 0, 1) - 1.0)
    return _rejection(v, f, n, rng, w, "ramp", {"ratio": ratio, "direction": d.tolist()})


def density_blobs(v, f, n, rng, ratio: float = 8.0, n_blobs: int | None = None, radius=(0.1, 0.3),
                  centres=None) -> Cloud:
    """Dense blobs on a sparse background: density 1 far from the blobs, `ratio` at their centres
    (Gaussian bumps, radius in units of the mesh's bounding radius)."""
    r_mesh = float(np.linalg.norm(v - v.mean(0), axis=1).max())
    if centres is None:
        k = int(rng.integers(2, 6)) if n_blobs is None else n_blobs
        centres, _ = sample_on_faces(v, f, k, rng)
    centres = np.asarray(centres, np.float64)
    sig = rng.uniform(radius[0], radius[1], centres.shape[0]) * r_mesh
    def w(p):
        d2 = ((p[:, None, :] - centres[None]) ** 2).sum(-1)
        bump = np.exp(-0.5 * d2 / sig[None] ** 2).max(1)
        return (1.0 + (ratio - 1.0) * bump) / ratio
    return _rejection(v, f, n, rng, w, "blobs", {"ratio": ratio, "centres": centres.tolist()})


def _plane_segments(v, f, a, h, phase):
    """Segments where the planes x.a = phase + k h cut the faces: (P [s, 3], Q [s, 3], face [s],
    plane index [s], mesh-edge keys of P and Q [s] (sorted vertex pair))."""
    s = v @ a
    sf = s[f]                                                   # [m, 3]
    kmin = np.ceil((sf.min(1) - phase) / h).astype(np.int64)
    kmax = np.floor((sf.max(1) - phase) / h).astype(np.int64)
    cnt = np.maximum(kmax - kmin + 1, 0)
    face = np.repeat(np.arange(f.shape[0]), cnt)
    k = np.repeat(kmin, cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
    lev = phase + k * h
    ends = []
    # a mesh edge is identified by its sorted vertex pair, so neighbouring faces share the key
    for i, j in ((0, 1), (1, 2), (2, 0)):
        si, sj = sf[face, i], sf[face, j]
        cross = (si - lev) * (sj - lev) < 0
        t = np.where(cross, (lev - si) / np.where(cross, sj - si, 1.0), 0.0)
        vi, vj = f[face, i], f[face, j]
        pt = v[vi] + t[:, None] * (v[vj] - v[vi])
        ekey = np.minimum(vi, vj) * v.shape[0] + np.maximum(vi, vj)
        ends.append((cross, pt, ekey))
    cr = np.stack([e[0] for e in ends], 1)
    ok = cr.sum(1) == 2
    first = np.argmax(cr, 1)
    second = 2 - np.argmax(cr[:, ::-1], 1)
    pts = np.stack([e[1] for e in ends], 1)
    ek = np.stack([e[2] for e in ends], 1)
    r = np.arange(face.shape[0])
    return (pts[r, first][ok], pts[r, second][ok], face[ok], k[ok],
            ek[r, first][ok], ek[r, second][ok])


def _chains(k, ka, kb):
    """Order segments (endpoint keys ka, kb on plane k) into chains. Returns a list of
    (segment ids, reversed flags) in walking order."""
    ns = k.shape[0]
    kk = np.concatenate([k, k])
    ek = np.concatenate([ka, kb])
    seg = np.concatenate([np.arange(ns), np.arange(ns)])
    end = np.concatenate([np.zeros(ns, np.int64), np.ones(ns, np.int64)])
    order = np.lexsort((ek, kk))
    kk, ek, seg, end = kk[order], ek[order], seg[order], end[order]
    same = (kk[1:] == kk[:-1]) & (ek[1:] == ek[:-1])
    link = -np.ones((ns, 2), np.int64)  # link[s, e]: segment joined at end e of s
    link_end = -np.ones((ns, 2), np.int64)
    for i in np.flatnonzero(same):
        s0, e0, s1, e1 = seg[i], end[i], seg[i + 1], end[i + 1]
        if link[s0, e0] < 0 and link[s1, e1] < 0 and s0 != s1:
            link[s0, e0], link_end[s0, e0] = s1, e1
            link[s1, e1], link_end[s1, e1] = s0, e0
    seen = np.zeros(ns, bool)
    out = []
    for s in range(ns):
        if seen[s]:
            continue
        # walk backwards from s (leaving through end 0) to the chain's start
        cur, leave = s, 0
        for _ in range(ns):
            nxt = link[cur, leave]
            if nxt < 0 or nxt == s:
                break
            cur, leave = nxt, 1 - link_end[cur, leave]
        start, rev = cur, leave == 1  # the chain enters `start` at the end it would leave from
        ids, flips = [], []
        cur, enter_end = start, (1 if rev else 0)
        while cur >= 0 and not seen[cur]:
            seen[cur] = True
            ids.append(cur)
            flips.append(enter_end == 1)
            out_end = 1 - enter_end
            nxt, nxt_end = link[cur, out_end], link_end[cur, out_end]
            cur, enter_end = nxt, nxt_end
        out.append((np.asarray(ids), np.asarray(flips)))
    return out


def scan_lines(v, f, n, rng, aniso: float = 4.0, direction=None) -> Cloud:
    """Scan-line sampling: the surface cut by parallel planes (normal `direction`, random when
    None) spaced h_across apart; along each cut curve, points every h_along = h_across / aniso
    of arc length (random phase per curve). h_across is chosen so that about n points result."""
    a = random_direction(rng) if direction is None else np.asarray(direction, np.float64)
    area = float(face_areas(v, f).sum())
    h_across = math.sqrt(area * aniso * (math.pi / 4) / n)  # cut length per area: E sin = pi/4 / h
    h_along = h_across / aniso
    P, Q, face, k, ka, kb = _plane_segments(v, f, a, h_across, rng.uniform(0, h_across))
    pts, fids, line = [], [], []
    for ids, flips in _chains(k, ka, kb):
        p0 = np.where(flips[:, None], Q[ids], P[ids])
        p1 = np.where(flips[:, None], P[ids], Q[ids])
        ln = np.linalg.norm(p1 - p0, axis=1)
        cum = np.concatenate([[0.0], np.cumsum(ln)])
        s = np.arange(rng.uniform(0, h_along), cum[-1], h_along)
        j = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, ids.shape[0] - 1)
        t = (s - cum[j]) / np.where(ln[j] > 0, ln[j], 1.0)
        pts.append(p0[j] + t[:, None] * (p1[j] - p0[j]))
        fids.append(face[ids[j]])
        line.append(np.full(s.shape[0], k[ids[0]]))
    p = np.concatenate(pts) if pts else np.zeros((0, 3))
    return Cloud(p, p.copy(), np.concatenate(fids).astype(np.int64) if fids else np.zeros(0, np.int64),
                 "scanline", {"direction": a.tolist(), "h_across": h_across, "h_along": h_along,
                              "line": np.concatenate(line) if line else np.zeros(0, np.int64)})


def first_hits(v, f, origins, dirs, intersector=None):
    """Ray casting (gpytoolbox/Embree): (t [r], face [r]) of the first hit, t = inf and -1 if none."""
    t, ids, _ = gpy.ray_mesh_intersect(np.ascontiguousarray(origins, np.float64),
                                       np.ascontiguousarray(dirs, np.float64), v, f.astype(np.int32),
                                       intersector=intersector)
    return np.asarray(t, np.float64), np.asarray(ids, np.int64)


def _keep_hits(o, d, t, fid, normals, min_cos, noise_rel, step, rng):
    """Shared by the range and panoramic scanners: drop misses and grazing returns, add range
    noise along the ray with sigma = noise_rel x the beam spacing at that range (t x step)."""
    hit = np.isfinite(t) & (fid >= 0)
    o, d, t, fid = o[hit], d[hit], t[hit], fid[hit]
    cosang = np.abs(np.einsum("rc,rc->r", d, normals[fid]))
    ok = cosang >= min_cos
    o, d, t, fid = o[ok], d[ok], t[ok], fid[ok]
    clean = o + t[:, None] * d
    sigma = noise_rel * t * step
    noisy = o + (t + rng.normal(size=t.shape[0]) * sigma)[:, None] * d
    return clean, noisy, fid, sigma


def range_scan(v, f, rng, n: int = 6000, n_views: int = 6, noise_rel: float = 0.1,
               min_cos: float = 0.08, distance=(2.5, 4.0), cameras=None) -> Cloud:
    """Simulated range scanner: n_views perspective cameras around the object (random directions,
    `distance` x the bounding radius, looking at the centre), each a square grid of rays covering
    the bounding sphere; first hits only (self-occlusion leaves shadows), grazing returns
    (|cos| < min_cos) dropped, range noise along the ray (sigma = noise_rel x beam spacing at
    the hit). About n points in total."""
    c = (v.min(0) + v.max(0)) / 2
    r = float(np.linalg.norm(v - c, axis=1).max())
    fn = face_normals(v, f)
    isect = gpy.ray_mesh_intersect_precompute(v, f.astype(np.int32))
    if cameras is None:
        cameras = [c + random_direction(rng) * r * rng.uniform(*distance) for _ in range(n_views)]
    frames = []
    for o in cameras:
        o = np.asarray(o, np.float64)
        fwd = c - o
        dist = float(np.linalg.norm(fwd))
        up = np.cross(fwd, random_direction(rng))
        up /= np.linalg.norm(up)
        frames.append((o, fwd / dist, up, np.cross(fwd / dist, up),
                       math.tan(math.asin(min(r / dist, 0.99))) * 1.05))

    def shoot(res):
        outs = []
        for o, fwd, up, right, half in frames:
            g = (np.arange(res) + 0.5) / res * 2 - 1
            gx, gy = np.meshgrid(g * half, g * half, indexing="ij")
            d = fwd + gx.reshape(-1, 1) * right + gy.reshape(-1, 1) * up
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            oo = np.broadcast_to(o, d.shape).copy()
            t, fid = first_hits(v, f, oo, d, isect)
            outs.append(_keep_hits(oo, d, t, fid, fn, min_cos, noise_rel, 2 * half / res, rng))
        return outs
    # a coarse pass measures how much of the grid sees the mesh; the final grid gives about n
    probe = 48
    got = sum(x[0].shape[0] for x in shoot(probe))
    res = max(8, int(probe * math.sqrt(n / max(got, 1))))
    outs = shoot(res)
    clean = np.concatenate([x[0] for x in outs])
    return Cloud(clean, np.concatenate([x[1] for x in outs]), np.concatenate([x[2] for x in outs]),
                 "range", {"cameras": [np.asarray(o).tolist() for o in cameras], "res": res,
                           "beam_step": [2 * fr[4] / res for fr in frames],
                           "noise_sigma_mean": float(np.concatenate([x[3] for x in outs]).mean())})


def panoramic_scan(v, f, rng, stations, step_deg: float = 1.5, elevation=(-65.0, 89.0),
                   noise_rel: float = 0.1, min_cos: float = 0.05) -> Cloud:
    """Panoramic (terrestrial laser) stations: from each station, rays on a regular grid of
    azimuth x elevation with `step_deg` between rays; first hits (occlusion shadows behind
    furniture), density falling with distance and at grazing angles, grazing returns
    (|cos| < min_cos) dropped, range noise along the ray (noise_rel x beam spacing at the hit)."""
    fn = face_normals(v, f)
    isect = gpy.ray_mesh_intersect_precompute(v, f.astype(np.int32))
    step = math.radians(step_deg)
    outs = []
    for s in stations:
        az = np.arange(rng.uniform(0, step), 2 * math.pi, step)
        el = np.arange(math.radians(elevation[0]) + rng.uniform(0, step), math.radians(elevation[1]), step)
        A, E = np.meshgrid(az, el, indexing="ij")
        A, E = A.reshape(-1), E.reshape(-1)
        d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1)
        o = np.broadcast_to(np.asarray(s, np.float64), d.shape).copy()
        t, fid = first_hits(v, f, o, d, isect)
        outs.append(_keep_hits(o, d, t, fid, fn, min_cos, noise_rel, step, rng))
    clean = np.concatenate([x[0] for x in outs])
    return Cloud(clean, np.concatenate([x[1] for x in outs]), np.concatenate([x[2] for x in outs]),
                 "indoor", {"stations": [np.asarray(s).tolist() for s in stations], "step_deg": step_deg})


def add_noise(points: np.ndarray, rng: np.random.Generator, sigma_rel: float,
              spacing: float | None = None, clip: float = 3.0) -> tuple[np.ndarray, float]:
    """Isotropic Gaussian noise, sigma = sigma_rel x spacing (default: the mean nearest-neighbour
    distance), clipped at `clip` sigma per coordinate. Returns (noisy points, sigma)."""
    if spacing is None:
        spacing = mean_spacing(points)
    sigma = float(sigma_rel) * float(spacing)
    if sigma <= 0:
        return np.asarray(points, np.float64).copy(), 0.0
    return points + np.clip(rng.normal(size=points.shape) * sigma, -clip * sigma, clip * sigma), sigma


def outlier_points(points: np.ndarray, rng: np.random.Generator, share: float, margin: float = 0.1) -> np.ndarray:
    """round(share x n / (1 - share)) points uniform in the bounding box of `points` grown by
    `margin` of its diagonal: appended to n points, `share` of the result are outliers."""
    m = round(share * points.shape[0] / max(1e-9, 1.0 - share))
    lo, hi = points.min(0), points.max(0)
    g = margin * float(np.linalg.norm(hi - lo))
    return rng.uniform(lo - g, hi + g, size=(m, 3))


def add_outliers(cloud: Cloud, rng: np.random.Generator, share: float, margin: float = 0.1) -> Cloud:
    """The cloud with `outlier_points` appended (fid = -1, clean = their own position)."""
    out = outlier_points(cloud.points, rng, share, margin)
    return Cloud(np.concatenate([cloud.clean, out]), np.concatenate([cloud.points, out]),
                 np.concatenate([cloud.fid, -np.ones(out.shape[0], np.int64)]), cloud.kind,
                 dict(cloud.meta, outlier_share=share))
