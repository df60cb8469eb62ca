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
use glam::DVec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use spade::{DelaunayTriangulation, HasPosition, Point2, Triangulation};
use std::num::NonZeroUsize;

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

/// A k-d tree over the distinct finite vertices (of several exactly equal points only the
/// first is indexed, so later copies stay unused, as in the selection).
pub struct PointIndex {
    tree: Option<ImmutableKdTree<f64, 3>>,
    item_to_vertex: Vec<u32>,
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

/// The proposals of one seed, appended to `out` as candidates predicted by the seed.
fn propose_at(
    vertices: &[[f64; 3]],
    index: &PointIndex,
    open: &[bool],
    seed: u32,
    opts: &ProposalOptions,
    out: &mut Vec<Candidate>,
) {
    let mut nb = Vec::with_capacity(opts.k + 1);
    index.nearest(vertices, vertices[seed as usize], opts.k + 1, &mut nb);
    let p0 = point(vertices, seed);
    if nb.len() < 4 || nb[0].1 != seed {
        return;
    }
    let s = local_spacing(&nb);
    if !(s > 0.0 && s.is_finite()) {
        return;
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
        return;
    };
    let cos_tilt = opts.max_tilt_deg.to_radians().cos();
    for f in dt.inner_faces() {
        let [a, b, c] = f.vertices().map(|h| h.data().v);
        if a != seed && b != seed && c != seed {
            continue;
        }
        if ![a, b, c]
            .iter()
            .all(|&v| open.get(v as usize).copied().unwrap_or(false))
        {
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
}

/// Proposals around `seeds` (each must be open); only triangles whose three vertices are open
/// (`open[v]`) are proposed. Votes = seeds whose local triangulation holds the triangle,
/// confidence = radius ratio.
pub fn propose(
    vertices: &[[f64; 3]],
    index: &PointIndex,
    open: &[bool],
    seeds: &[u32],
    opts: &ProposalOptions,
) -> TriangleSoup {
    let cands: Vec<Candidate> = seeds
        .par_iter()
        .with_min_len(64)
        .fold(Vec::new, |mut acc, &v| {
            if (v as usize) < vertices.len() && index.contains(v) {
                propose_at(vertices, index, open, v, opts, &mut acc);
            }
            acc
        })
        .reduce(Vec::new, |mut a, mut b| {
            a.append(&mut b);
            a
        });
    TriangleSoup::from_candidates(&cands)
}
