//! Unsampled holes of closed parts ("shadows"), closed after every other stage.
//!
//! A range scanner leaves holes where no ray reached: concavities, the side facing away from
//! every view. Such a hole holds no points and is wider than a crack, so the crack rule
//! ([`super::cracks`]) keeps it open, as it must keep the border of an open surface. The two
//! differ in the *part* they belong to (a connected set of faces), not in the loop itself: a
//! closed object seen from a few views is a surface with a few small holes, an open surface has
//! one border as large as a good share of it. Rule, for each part:
//! - each of its long loops (more than `max_hole` edges) spans at most
//!   [`ShadowOptions::max_loop_share`] of the part, and
//! - all of them together at most [`ShadowOptions::max_part_share`];
//!
//! then every long loop of the part is a shadow and is triangulated with its own vertices
//! (the exact programme of [`super::holes`] up to [`ShadowOptions::max_edges`] edges, so that
//! loops far from planar close too). A loop's span is counted in faces of its own spacing: its
//! vector area over the area of an equilateral triangle with the loop's median edge, against
//! the part's face count. That needs no coordinates besides the loop's, so the tiles' seam pass
//! decides from the boundary it keeps and one pass over the final faces.
//!
//! Measured on the benchmark's meshes (bench/results/cracks.md, "Shadows"): the open surfaces
//! have a largest loop of 0.18–0.48 of their part (patch-01 0.22, three_peaks 0.28–0.48, the
//! blade 0.18–0.47, the building scan 0.17); the closed range scans 0.047 at most (anchor: four
//! loops, 0.066 in all), the rooms' shadows behind furniture 0.006.

use super::geom::point;
use super::holes::{boundary_loops, fill_holes_where, HoleOptions, HoleStats};
use super::topo::{fx_map_with_capacity, FxMap, UnionFind};
use glam::DVec3;

/// Options of [`fill_shadows`].
#[derive(Debug, Clone, PartialEq)]
pub struct ShadowOptions {
    /// Largest span of one long loop, as a share of its part's faces.
    pub max_loop_share: f64,
    /// Largest span of all the long loops of a part together.
    pub max_part_share: f64,
    /// Longest shadow loop triangulated (the exact programme is O(n^3)).
    pub max_edges: usize,
}

impl Default for ShadowOptions {
    fn default() -> Self {
        Self {
            max_loop_share: 0.06,
            max_part_share: 0.1,
            max_edges: 200,
        }
    }
}

/// A loop's span in faces of its own spacing (see the module docs); 0 for degenerate loops.
pub fn loop_span(pts: &[DVec3]) -> f64 {
    let n = pts.len();
    if n < 3 {
        return 0.0;
    }
    let c = pts.iter().copied().sum::<DVec3>() / n as f64;
    let mut area = DVec3::ZERO;
    let mut edges: Vec<f64> = Vec::with_capacity(n);
    for i in 0..n {
        let (a, b) = (pts[i], pts[(i + 1) % n]);
        area += (a - c).cross(b - c);
        edges.push(a.distance(b));
    }
    edges.sort_unstable_by(f64::total_cmp);
    let s = edges[n / 2];
    let tri = 3f64.sqrt() / 4.0 * s * s;
    let span = 0.5 * area.length() / tri;
    if span.is_finite() {
        span
    } else {
        0.0
    }
}

/// One long loop as the rule sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LongLoop {
    /// Smallest vertex of the loop (its name: loops of a manifold mesh share no vertex).
    pub key: u32,
    /// The part it bounds (any id shared by the part's loops).
    pub part: u32,
    pub span: f64,
}

/// The keys (ascending) of the loops that are shadows; `part_faces` gives each part's faces.
pub fn shadow_keys(
    loops: &[LongLoop],
    part_faces: impl Fn(u32) -> u64,
    opts: &ShadowOptions,
) -> Vec<u32> {
    // per part: (largest span, sum of spans)
    let mut parts: FxMap<u32, (f64, f64)> = fx_map_with_capacity(loops.len());
    for l in loops {
        let e = parts.entry(l.part).or_insert((0.0, 0.0));
        e.0 = e.0.max(l.span);
        e.1 += l.span;
    }
    let closed = |part: u32| {
        let (most, all) = parts[&part];
        let f = part_faces(part) as f64;
        f > 0.0 && most <= opts.max_loop_share * f && all <= opts.max_part_share * f
    };
    let mut keys: Vec<u32> = loops
        .iter()
        .filter(|l| closed(l.part))
        .map(|l| l.key)
        .collect();
    keys.sort_unstable();
    keys
}

/// The parts of a mesh (faces sharing a vertex): a forest over the vertices, then each
/// part's face count. Faces are given twice: all to [`Self::join`], then all to
/// [`Self::tally`].
pub struct Parts {
    forest: UnionFind,
    faces: FxMap<u32, u64>,
}

impl Parts {
    pub fn new() -> Self {
        Self {
            forest: UnionFind::new(0),
            faces: fx_map_with_capacity(16),
        }
    }

    /// Ties the vertices of face `t` (the forest grows to its largest index).
    pub fn join(&mut self, t: [u32; 3]) {
        let top = t.iter().copied().max().unwrap_or(0) as usize + 1;
        self.forest.grow(top);
        self.forest.union(t[0], t[1]);
        self.forest.union(t[0], t[2]);
    }

    /// Counts face `t` in its part (after every face was joined).
    pub fn tally(&mut self, t: [u32; 3]) {
        let r = self.part(t[0]);
        *self.faces.entry(r).or_insert(0) += 1;
    }

    /// The part of vertex `v` (a vertex of no face: its own).
    pub fn part(&mut self, v: u32) -> u32 {
        if (v as usize) < self.forest.len() {
            self.forest.find(v)
        } else {
            v
        }
    }

    pub fn faces_of(&self, part: u32) -> u64 {
        self.faces.get(&part).copied().unwrap_or(0)
    }

    /// The shadows among `loops` (each a loop of the mesh whose parts these are, with its
    /// vertices' coordinates): their keys, ascending.
    pub fn shadow_keys(
        &mut self,
        loops: &[(Vec<u32>, Vec<DVec3>)],
        opts: &ShadowOptions,
    ) -> Vec<u32> {
        let long: Vec<LongLoop> = loops
            .iter()
            .filter(|(lp, _)| !lp.is_empty())
            .map(|(lp, pts)| LongLoop {
                key: lp.iter().copied().min().unwrap_or(0),
                part: self.part(lp[0]),
                span: loop_span(pts),
            })
            .collect();
        shadow_keys(&long, |p| self.faces_of(p), opts)
    }
}

impl Default for Parts {
    fn default() -> Self {
        Self::new()
    }
}

/// Closes the shadows of `faces` (see the module docs) among the loops `allow` accepts.
/// `faces` must be edge- and vertex-manifold; it stays so.
pub fn fill_shadows(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    max_hole: usize,
    min_dihedral_deg: f64,
    opts: &ShadowOptions,
    allow: impl Fn(&[u32]) -> bool,
) -> HoleStats {
    let loops = boundary_loops(vertices.len(), faces);
    if loops.iter().all(|lp| lp.len() <= max_hole) {
        return HoleStats::default();
    }
    let mut parts = Parts::new();
    faces.iter().for_each(|&t| parts.join(t));
    faces.iter().for_each(|&t| parts.tally(t));
    let long: Vec<(Vec<u32>, Vec<DVec3>)> = loops
        .into_iter()
        .filter(|lp| lp.len() > max_hole)
        .map(|lp| {
            let pts = lp.iter().map(|&v| point(vertices, v)).collect();
            (lp, pts)
        })
        .collect();
    let keys = parts.shadow_keys(&long, opts);
    fill_shadow_keys(vertices, faces, &keys, min_dihedral_deg, opts, allow)
}

/// Triangulates the loops named by `keys` (ascending smallest vertices) that `allow` accepts.
pub fn fill_shadow_keys(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    keys: &[u32],
    min_dihedral_deg: f64,
    opts: &ShadowOptions,
    allow: impl Fn(&[u32]) -> bool,
) -> HoleStats {
    if keys.is_empty() {
        return HoleStats::default();
    }
    let hopts = HoleOptions {
        max_hole: opts.max_edges,
        min_dihedral_deg,
        dp_max: opts.max_edges,
    };
    fill_holes_where(vertices, faces, &hopts, |lp| {
        lp.iter()
            .min()
            .is_some_and(|v| keys.binary_search(v).is_ok())
            && allow(lp)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A square loop of side 10 with 40 unit edges spans 100 / (sqrt(3) / 4) faces.
    #[test]
    fn span_counts_faces_of_the_loop_spacing() {
        let mut pts = Vec::new();
        for i in 0..10 {
            pts.push(DVec3::new(i as f64, 0.0, 0.0));
        }
        for i in 0..10 {
            pts.push(DVec3::new(10.0, i as f64, 0.0));
        }
        for i in 0..10 {
            pts.push(DVec3::new(10.0 - i as f64, 10.0, 0.0));
        }
        for i in 0..10 {
            pts.push(DVec3::new(0.0, 10.0 - i as f64, 0.0));
        }
        let want = 100.0 / (3f64.sqrt() / 4.0);
        assert!((loop_span(&pts) - want).abs() < 1e-9, "{}", loop_span(&pts));
    }

    /// A part with one large loop keeps all its loops; a part with small ones only closes them.
    #[test]
    fn a_large_loop_keeps_its_part_open() {
        let opts = ShadowOptions::default();
        let loops = [
            LongLoop {
                key: 5,
                part: 0,
                span: 40.0,
            },
            LongLoop {
                key: 9,
                part: 0,
                span: 300.0,
            },
            LongLoop {
                key: 20,
                part: 1,
                span: 40.0,
            },
            LongLoop {
                key: 30,
                part: 1,
                span: 30.0,
            },
        ];
        let keys = shadow_keys(&loops, |_| 1000, &opts);
        assert_eq!(keys, vec![20, 30]);
        // together too large, though each is small
        let keys = shadow_keys(&loops[2..], |_| 680, &opts);
        assert!(keys.is_empty(), "{keys:?}");
    }
}
