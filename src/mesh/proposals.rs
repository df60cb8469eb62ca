//! Geometric proposals for what the detector left open.
//!
//! Around every *seed* vertex (a vertex whose fan is not closed: on a boundary loop, or used by
//! no face) the seed and its `k` nearest points are projected on their least-squares plane and
//! triangulated (2D Delaunay, `spade`); the Delaunay triangles at the seed whose three vertices
//! are all open are proposed. A triangle proposed from several seeds gets one vote per seed (the
//! local triangulations agree), like a triangle the detector predicts from several vertices.
//!
//! Filters, all relative to the seed's local spacing `s` (`r_k * sqrt(pi / k)`, `r_k` the
//! distance to the k-th neighbour: the mean spacing of a uniform sample):
//! - circumradius at most `max_radius * s`: a gap wider than `2 * max_radius` spacings is never
//!   bridged, which is what keeps real openings open (an alpha-shape rule with a local alpha);
//! - radius ratio at least `min_quality` (no slivers along the hull of a one-sided
//!   neighbourhood, i.e. along the border of an open surface);
//! - the triangle's normal within `max_tilt_deg` of the fitted plane's (the projection did not
//!   squash it).
//!
//! The selection ([`super::extend::extend_manifold`]) then takes them under the usual rules.

use super::geom::{point, triangle_quality};
use super::soup::TriangleSoup;
use super::Candidate;
use crate::mesh::topo::FxMap;
use glam::DVec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use spade::{DelaunayTriangulation, HasPosition, Point2, Triangulation};
use std::num::NonZeroUsize;
use std::sync::Mutex;

/// Options of [`propose`].
#[derive(Debug, Clone, PartialEq)]
pub struct ProposalOptions {
    /// Neighbours of each local triangulation.
    pub k: usize,
    /// Largest circumradius, in local spacings.
    pub max_radius: f64,
    /// Smallest radius ratio (2r/R).
    pub min_quality: f64,
    /// Largest angle (degrees) between a proposal's normal and the fitted plane's normal.
    pub max_tilt_deg: f64,
}

impl Default for ProposalOptions {
    fn default() -> Self {
        Self {
            k: 16,
            max_radius: 2.0,
            min_quality: 0.2,
            max_tilt_deg: 50.0,
        }
    }
}

/// The filtered local triangles of each seed triangulated so far.
type LocalTriangles = FxMap<u32, Vec<Candidate>>;

/// A k-d tree over the distinct finite vertices (of several exactly equal points only the
/// first is indexed, so later copies stay unused, as in the selection).
pub struct PointIndex {
    tree: Option<ImmutableKdTree<f64, 3>>,
    item_to_vertex: Vec<u32>,
    /// Local triangles already computed per seed, per set of options (see [`propose`]).
    cache: Mutex<Vec<(ProposalOptions, LocalTriangles)>>,
    /// Neighbours already found per (vertex, k) by [`PointIndex::nearest_to_vertex`]: the
    /// crack rounds measure the same loops again and again.
    near: Mutex<FxMap<u64, Box<[u32]>>>,
}

impl PointIndex {
    pub fn new(vertices: &[[f64; 3]]) -> Self {
        let mut order: Vec<u32> = (0..vertices.len() as u32)
            .filter(|&i| vertices[i as usize].iter().all(|c| c.is_finite()))
            .collect();
        let bits = |i: u32| vertices[i as usize].map(|c| (c + 0.0).to_bits());
        order.par_sort_unstable_by(|&a, &b| bits(a).cmp(&bits(b)).then(a.cmp(&b)));
        order.dedup_by(|b, a| bits(*a) == bits(*b));
        order.sort_unstable();
        let coords: Vec<[f64; 3]> = order.iter().map(|&i| vertices[i as usize]).collect();
        let tree = if coords.len() >= 3 {
            ImmutableKdTree::<f64, 3>::new_from_slice(&coords).ok()
        } else {
            None
        };
        PointIndex {
            tree,
            item_to_vertex: order,
            cache: Mutex::new(Vec::new()),
            near: Mutex::new(FxMap::default()),
        }
    }

    /// Whether vertex `v` is indexed (finite, first of its position).
    pub fn contains(&self, v: u32) -> bool {
        self.item_to_vertex.binary_search(&v).is_ok()
    }

    /// The `k` nearest indexed vertices of `p` (itself included when indexed) as
    /// `(squared distance, vertex)`, nearest first.
    pub fn nearest(&self, vertices: &[[f64; 3]], p: [f64; 3], k: usize, out: &mut Vec<(f64, u32)>) {
        out.clear();
        let Some(tree) = &self.tree else {
            return;
        };
        let n = k.min(self.item_to_vertex.len());
        let Some(n) = NonZeroUsize::new(n) else {
            return;
        };
        for r in tree
            .query(&p)
            .nearest_n::<SquaredEuclidean<f64>>(n)
            .execute()
        {
            let v = self.item_to_vertex[r.item as usize];
            out.push((
                (point(vertices, v) - DVec3::from_array(p)).length_squared(),
                v,
            ));
        }
        out.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    }

    /// [`PointIndex::nearest`] of vertex `v`'s position, remembered per (`v`, `k`): the same
    /// answer, found once (distances are recomputed the way `nearest` computes them).
    pub fn nearest_to_vertex(
        &self,
        vertices: &[[f64; 3]],
        v: u32,
        k: usize,
        out: &mut Vec<(f64, u32)>,
    ) {
        let key = ((v as u64) << 32) | (k.min(u32::MAX as usize) as u64);
        let p = vertices[v as usize];
        let lock = || self.near.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(ids) = lock().get(&key) {
            out.clear();
            let q = DVec3::from_array(p);
            out.extend(
                ids.iter()
                    .map(|&w| ((point(vertices, w) - q).length_squared(), w)),
            );
            return;
        }
        self.nearest(vertices, p, k, out);
        lock().insert(key, out.iter().map(|x| x.1).collect());
    }
}

struct Planar {
    pos: Point2<f64>,
    v: u32,
}

impl HasPosition for Planar {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.pos
    }
}

/// Circumradius of a triangle (infinite when degenerate).
pub(crate) fn circumradius(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let (la, lb, lc) = ((b - c).length(), (a - c).length(), (a - b).length());
    let area2 = (b - a).cross(c - a).length();
    let r = la * lb * lc / (2.0 * area2);
    if r.is_finite() {
        r
    } else {
        f64::INFINITY
    }
}

/// Local spacing of a point from its sorted neighbour list (itself included at distance 0).
pub(crate) fn local_spacing(nb: &[(f64, u32)]) -> f64 {
    let k = nb.len().saturating_sub(1);
    if k == 0 {
        return 0.0;
    }
    nb[k].0.sqrt() * (std::f64::consts::PI / k as f64).sqrt()
}

/// The triangles at one seed of its local triangulation that pass the filters, as candidates
/// predicted by the seed, in the triangulation's order. They depend on the points and the
/// options only, not on which vertices are open: later rounds reuse them.
fn local_triangles(
    vertices: &[[f64; 3]],
    index: &PointIndex,
    seed: u32,
    opts: &ProposalOptions,
) -> Vec<Candidate> {
    let mut out = Vec::new();
    let mut nb = Vec::with_capacity(opts.k + 1);
    index.nearest(vertices, vertices[seed as usize], opts.k + 1, &mut nb);
    let p0 = point(vertices, seed);
    if nb.len() < 4 || nb[0].1 != seed {
        return out;
    }
    let s = local_spacing(&nb);
    if !(s > 0.0 && s.is_finite()) {
        return out;
    }
    let pts: Vec<[f64; 3]> = nb.iter().map(|&(_, v)| vertices[v as usize]).collect();
    let nrm = DVec3::from_array(crate::knn::frame::plane_normal(&pts));
    // in-plane basis
    let helper = if nrm.x.abs() < 0.6 {
        DVec3::X
    } else {
        DVec3::Y
    };
    let e1 = {
        let c = nrm.cross(helper);
        c / c.length()
    };
    let e2 = nrm.cross(e1);
    let planar: Vec<Planar> = nb
        .iter()
        .map(|&(_, v)| {
            let d = point(vertices, v) - p0;
            Planar {
                pos: Point2::new(d.dot(e1) / s, d.dot(e2) / s),
                v,
            }
        })
        .collect();
    let Ok(dt) = DelaunayTriangulation::<Planar>::bulk_load(planar) else {
        return out;
    };
    let cos_tilt = opts.max_tilt_deg.to_radians().cos();
    for f in dt.inner_faces() {
        let [a, b, c] = f.vertices().map(|h| h.data().v);
        if a != seed && b != seed && c != seed {
            continue;
        }
        let [pa, pb, pc] = [a, b, c].map(|v| point(vertices, v));
        if circumradius(pa, pb, pc) > opts.max_radius * s {
            continue;
        }
        let q = triangle_quality(pa, pb, pc);
        if q < opts.min_quality {
            continue;
        }
        let n = (pb - pa).cross(pc - pa);
        let ln = n.length();
        if ln.is_nan() || ln <= 0.0 || n.dot(nrm).abs() < cos_tilt * ln {
            continue;
        }
        // the seed first: it is the predicting vertex
        let tri = if a == seed {
            [a, b, c]
        } else if b == seed {
            [b, c, a]
        } else {
            [c, a, b]
        };
        out.push(Candidate {
            tri,
            confidence: q as f32,
        });
    }
    out
}

/// Proposals around `seeds` (each must be open); only triangles whose three vertices are open
/// (`open[v]`) are proposed. Votes = seeds whose local triangulation holds the triangle,
/// confidence = radius ratio. Each seed's local triangulation is computed once per index and
/// options and kept in the index for later rounds (the completion stages propose around the
/// same open vertices round after round), so an index serves one `vertices` only.
pub fn propose(
    vertices: &[[f64; 3]],
    index: &PointIndex,
    open: &[bool],
    seeds: &[u32],
    opts: &ProposalOptions,
) -> TriangleSoup {
    // the lock is never held across the parallel part (a stolen task could wait on it)
    let lock = || index.cache.lock().unwrap_or_else(|e| e.into_inner());
    let mut missing: Vec<u32> = {
        let cache = lock();
        let known = cache.iter().find(|(o, _)| o == opts).map(|(_, k)| k);
        seeds
            .iter()
            .copied()
            .filter(|&v| (v as usize) < vertices.len())
            .filter(|v| known.is_none_or(|k| !k.contains_key(v)))
            .collect()
    };
    missing.sort_unstable();
    missing.dedup();
    let computed: Vec<(u32, Vec<Candidate>)> = missing
        .par_iter()
        .with_min_len(64)
        .map(|&v| {
            let local = match index.contains(v) {
                true => local_triangles(vertices, index, v, opts),
                false => Vec::new(),
            };
            (v, local)
        })
        .collect();
    let mut cache = lock();
    let slot = match cache.iter().position(|(o, _)| o == opts) {
        Some(i) => i,
        None => {
            cache.push((opts.clone(), FxMap::default()));
            cache.len() - 1
        }
    };
    let known = &mut cache[slot].1;
    known.extend(computed);
    let is_open = |v: &u32| open.get(*v as usize).copied().unwrap_or(false);
    let cands: Vec<Candidate> = seeds
        .iter()
        .filter_map(|v| known.get(v))
        .flatten()
        .filter(|c| c.tri.iter().all(is_open))
        .copied()
        .collect();
    TriangleSoup::from_candidates(&cands)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A jittered 30 x 30 grid on a gently curved sheet.
    pub(crate) fn sheet() -> Vec<[f64; 3]> {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut jitter = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        (0..900)
            .map(|i| {
                let (x, y) = (
                    (i % 30) as f64 + 0.4 * jitter(),
                    (i / 30) as f64 + 0.4 * jitter(),
                );
                [x, y, 0.02 * (x * x + y * y).sqrt()]
            })
            .collect()
    }

    /// The remembered neighbours of a vertex are `nearest`'s answer, on the first call and on
    /// later ones, for each k.
    #[test]
    fn remembered_neighbours_equal_a_fresh_query() {
        let v = sheet();
        let index = PointIndex::new(&v);
        let (mut fresh, mut kept) = (Vec::new(), Vec::new());
        for round in 0..2 {
            for w in (0..v.len() as u32).step_by(37) {
                for k in [5, 17, 33] {
                    index.nearest(&v, v[w as usize], k, &mut fresh);
                    index.nearest_to_vertex(&v, w, k, &mut kept);
                    assert_eq!(fresh.len(), k);
                    assert_eq!(fresh, kept, "vertex {w}, k {k}, round {round}");
                }
            }
        }
    }

    #[test]
    fn later_rounds_reuse_local_triangulations_with_the_same_proposals() {
        let v = sheet();
        let opts = ProposalOptions::default();
        let seeds_of = |open: &[bool]| -> Vec<u32> {
            (0..v.len() as u32).filter(|&i| open[i as usize]).collect()
        };
        let all = vec![true; v.len()];
        // the second round: a band of the sheet closed meanwhile
        let fewer: Vec<bool> = (0..v.len()).map(|i| i % 30 < 12 || i % 30 > 17).collect();
        let cached = PointIndex::new(&v);
        let first = propose(&v, &cached, &all, &seeds_of(&all), &opts);
        let second = propose(&v, &cached, &fewer, &seeds_of(&fewer), &opts);
        let fresh = propose(&v, &PointIndex::new(&v), &fewer, &seeds_of(&fewer), &opts);
        assert!(second.len() > 100 && second.len() < first.len());
        assert_eq!(second.triangles, fresh.triangles);
        // other options are triangulated anew, not served from the first options' entries
        let wide = ProposalOptions {
            max_radius: 4.0,
            ..opts.clone()
        };
        let w_cached = propose(&v, &cached, &fewer, &seeds_of(&fewer), &wide);
        let w_fresh = propose(&v, &PointIndex::new(&v), &fewer, &seeds_of(&fewer), &wide);
        assert_eq!(w_cached.triangles, w_fresh.triangles);
        assert!(w_cached.len() >= second.len());
        // no proposal uses a closed vertex
        let closed = |t: &crate::mesh::SoupTriangle| t.key.iter().any(|&x| !fewer[x as usize]);
        assert!(!second.triangles.iter().any(closed));
    }
}
