//! Cracks versus openings: which boundary loops longer than `max_hole` are closed.
//!
//! A loop is measured, never judged by its length:
//! - *width*: for each loop vertex, the distance to the nearest boundary vertex *across* it,
//!   relative to the loop's spacing `s` (median boundary edge length): a vertex of another
//!   boundary loop (a crack that runs all around a part, e.g. the missing rim of a blade
//!   thinner than the spacing, leaves one loop on each side), or of the same loop at least
//!   [`CrackOptions::min_steps`] loop steps away and at least [`CrackOptions::min_detour`]
//!   times farther along the loop than in space (a straight or gently curved border, a corner,
//!   a round hole are never across themselves; the two sides of a crack are);
//! - *planarity*: RMS distance of the loop vertices to their least-squares plane, relative to
//!   the loop's radius (RMS distance to its centroid);
//! - *points inside*: points used by no face among the loop vertices' nearest neighbours.
//!
//! Rule: a loop is a **crack** when at least `min_across` of its vertices have a vertex across
//! within `max_width * s` (its two sides lie a few spacings apart all along it, whatever its
//! length), or when at least `min_across_inside` of them do and it holds points inside (at
//! least one per `inside_per_edges` loop edges: the surface is sampled there, the detector
//! just missed it). Every other long loop is an **opening** (the border of an open surface, a
//! hole in it, an occlusion) and stays open. Planarity decides how a crack is closed: first
//! cut by proposals across it, then what is left is triangulated as a whole only when it is
//! near-planar (at most `max_planarity`), since ear clipping needs one normal for the loop.

use super::geom::{point, triangle_quality};
use super::holes::{boundary_loops, fill_holes_where, HoleOptions, HoleStats};
use super::proposals::{circumradius, PointIndex};
use super::topo::{fx_map_with_capacity, FxMap};
use super::Candidate;
use glam::DVec3;

/// The boundary of a mesh (`loops`: its boundary loops), which vertices have a face, and the
/// geometry of each loop longer than `max_hole` (by loop index); `measured` as in
/// [`classify_loop`].
pub fn long_loops(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
    loops: Vec<Vec<u32>>,
    index: &PointIndex,
    max_hole: usize,
    copts: &CrackOptions,
    measured: Option<&[bool]>,
) -> (Boundary, Vec<bool>, Vec<(usize, LoopGeometry)>) {
    let nv = vertices.len();
    let mut used = vec![false; nv];
    for t in faces {
        for &v in t {
            if let Some(u) = used.get_mut(v as usize) {
                *u = true;
            }
        }
    }
    let boundary = Boundary::new(vertices, loops, max_hole);
    let long = (0..boundary.loops.len())
        .map(|l| {
            (
                l,
                classify_loop(vertices, index, &used, &boundary, l, copts, measured),
            )
        })
        .collect();
    (boundary, used, long)
}

/// Hole filling of what is left of the cracks, whatever its length: the loops of `faces`
/// longer than `hopts.max_hole` that are cracks and near-planar (one normal fits them, as ear
/// clipping needs), and that `allow` accepts (a tile: only loops whose vertices are settled);
/// `measured` as in [`classify_loop`]. The in-memory assembly and each tile close cracks
/// through this one rule.
pub fn fill_crack_holes(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    index: &PointIndex,
    hopts: &HoleOptions,
    copts: &CrackOptions,
    measured: Option<&[bool]>,
    allow: impl Fn(&[u32]) -> bool,
) -> HoleStats {
    let loops = boundary_loops(vertices.len(), faces);
    let (boundary, _, long) = long_loops(
        vertices,
        faces,
        loops,
        index,
        hopts.max_hole,
        copts,
        measured,
    );
    // each closable loop named by its smallest vertex (loops of a manifold mesh share none)
    let mut closable: Vec<u32> = long
        .into_iter()
        .filter(|(_, g)| g.crack && g.planarity <= copts.max_planarity)
        .filter_map(|(l, _)| boundary.loops[l].iter().min().copied())
        .collect();
    if closable.is_empty() {
        return HoleStats::default();
    }
    closable.sort_unstable();
    let all = HoleOptions {
        max_hole: usize::MAX,
        ..hopts.clone()
    };
    fill_holes_where(vertices, faces, &all, |lp| {
        lp.iter()
            .min()
            .is_some_and(|v| closable.binary_search(v).is_ok())
            && allow(lp)
    })
}

/// Options of [`classify_loop`].
#[derive(Debug, Clone, PartialEq)]
pub struct CrackOptions {
    /// Largest width of a crack, in loop spacings.
    pub max_width: f64,
    /// Share of the loop's vertices that must have a vertex across within `max_width`.
    pub min_across: f64,
    /// Loop steps that separate "across" from "along".
    pub min_steps: usize,
    /// Along-the-loop distance over straight distance that makes two loop vertices "across".
    pub min_detour: f64,
    /// One point inside per this many loop edges makes the loop a crack.
    pub inside_per_edges: usize,
    /// Share of vertices with a vertex across that suffices when there are points inside.
    pub min_across_inside: f64,
    /// Largest planarity of a crack that is triangulated as a whole.
    pub max_planarity: f64,
    /// Neighbours searched around each loop vertex.
    pub k: usize,
}

impl Default for CrackOptions {
    fn default() -> Self {
        Self {
            max_width: 4.0,
            min_across: 0.75,
            min_steps: 3,
            min_detour: 3.0,
            inside_per_edges: 8,
            min_across_inside: 0.4,
            max_planarity: 0.35,
            k: 32,
        }
    }
}

/// What was measured on one loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopGeometry {
    pub edges: usize,
    /// Median boundary edge length.
    pub spacing: f64,
    /// Share of vertices with a vertex across within `max_width` spacings.
    pub across: f64,
    /// Median width (distance across) in spacings; infinite when no vertex has one nearby.
    pub width: f64,
    /// RMS distance to the fitted plane relative to the loop's radius (0 = planar).
    pub planarity: f64,
    /// Unused points among the loop vertices' neighbours.
    pub inside: usize,
    pub crack: bool,
}

/// The boundary loops of a mesh, with each loop vertex's loop and position.
pub struct Boundary {
    pub loops: Vec<Vec<u32>>,
    at: FxMap<u32, (u32, u32)>,
    /// Arc length along each loop from its first vertex (one more entry than the loop).
    arcs: Vec<Vec<f64>>,
    /// Median edge length of each loop.
    pub spacing: Vec<f64>,
}

impl Boundary {
    /// `loops`: the boundary loops; only those longer than `min_len` edges are partners across
    /// from other loops (a small hole beside a border does not make the border a crack).
    pub fn new(vertices: &[[f64; 3]], loops: Vec<Vec<u32>>, min_len: usize) -> Self {
        let loops: Vec<Vec<u32>> = loops.into_iter().filter(|l| l.len() > min_len).collect();
        let mut at = fx_map_with_capacity(loops.iter().map(Vec::len).sum());
        let mut arcs = Vec::with_capacity(loops.len());
        let mut spacing = Vec::with_capacity(loops.len());
        for (l, lp) in loops.iter().enumerate() {
            let n = lp.len();
            let p = |v: u32| point(vertices, v);
            let mut lens: Vec<f64> = (0..n)
                .map(|i| (p(lp[i]) - p(lp[(i + 1) % n])).length())
                .collect();
            let mut arc = Vec::with_capacity(n + 1);
            arc.push(0.0);
            for x in &lens {
                arc.push(arc[arc.len() - 1] + x);
            }
            lens.sort_unstable_by(f64::total_cmp);
            spacing.push(lens.get(n / 2).copied().unwrap_or(0.0));
            arcs.push(arc);
            for (i, &v) in lp.iter().enumerate() {
                at.insert(v, (l as u32, i as u32));
            }
        }
        Boundary {
            loops,
            at,
            arcs,
            spacing,
        }
    }

    /// Whether the triangle's three vertices lie on one loop within `max_span` loop steps: an
    /// ear (or a bite) of the loop's rim, which only closes the loop further.
    pub fn on_rim(&self, t: [u32; 3], max_span: usize) -> bool {
        let mut pos = [0usize; 3];
        let mut lp = u32::MAX;
        for (k, v) in t.iter().enumerate() {
            match self.at.get(v) {
                Some(&(l, i)) if lp == u32::MAX || lp == l => {
                    lp = l;
                    pos[k] = i as usize;
                }
                _ => return false,
            }
        }
        let n = self.loops[lp as usize].len();
        pos.sort_unstable();
        let gaps = [pos[1] - pos[0], pos[2] - pos[1], n + pos[0] - pos[2]];
        n - gaps.iter().max().copied().unwrap_or(0) <= max_span
    }

    /// For each vertex of loop `l`, up to `keep` boundary vertices across from it within
    /// `max_width` spacings, nearest first; also the unused points among their neighbours.
    fn across(
        &self,
        vertices: &[[f64; 3]],
        index: &PointIndex,
        used: &[bool],
        l: usize,
        opts: &CrackOptions,
        keep: usize,
    ) -> (Vec<Vec<(f64, u32)>>, usize) {
        let lp = &self.loops[l];
        let (n, arc, s) = (lp.len(), &self.arcs[l], self.spacing[l]);
        let total = arc[n];
        let mut nb = Vec::with_capacity(opts.k + 1);
        let mut out = vec![Vec::new(); n];
        let mut inside: FxMap<u32, ()> = fx_map_with_capacity(16);
        for (i, &v) in lp.iter().enumerate() {
            index.nearest_to_vertex(vertices, v, opts.k + 1, &mut nb);
            for &(d2, w) in &nb {
                let d = d2.sqrt();
                let ok = match self.at.get(&w) {
                    Some(&(lw, j)) if lw as usize == l => {
                        let j = j as usize;
                        let steps = i.abs_diff(j).min(n - i.abs_diff(j));
                        let along = (arc[i] - arc[j]).abs();
                        steps >= opts.min_steps && along.min(total - along) >= opts.min_detour * d
                    }
                    Some(_) => true,
                    None => {
                        if !used.get(w as usize).copied().unwrap_or(true) {
                            inside.insert(w, ());
                        }
                        false
                    }
                };
                if ok && d <= opts.max_width * s && out[i].len() < keep {
                    out[i].push((d, w));
                }
            }
        }
        (out, inside.len())
    }
}

/// Measures loop `l` of `boundary` and decides crack or opening. `used[v]`: vertex `v` has a
/// face. `measured` (per vertex; `None`: all): the loop vertices whose sides count; a tile
/// leaves out those whose faces are not all known yet (the rim of its view is no opening).
pub fn classify_loop(
    vertices: &[[f64; 3]],
    index: &PointIndex,
    used: &[bool],
    boundary: &Boundary,
    l: usize,
    opts: &CrackOptions,
    measured: Option<&[bool]>,
) -> LoopGeometry {
    let lp = &boundary.loops[l];
    let n = lp.len();
    let spacing = boundary.spacing[l];
    let (across, inside) = boundary.across(vertices, index, used, l, opts, 1);
    let counts =
        |i: usize| measured.is_none_or(|m| m.get(lp[i] as usize).copied().unwrap_or(false));
    let m = (0..n).filter(|&i| counts(i)).count();
    let near = (0..n)
        .filter(|&i| counts(i) && !across[i].is_empty())
        .count();
    let mut widths: Vec<f64> = (0..n)
        .filter(|&i| counts(i))
        .map(|i| across[i].first().map_or(f64::INFINITY, |x| x.0 / spacing))
        .collect();
    widths.sort_unstable_by(f64::total_cmp);
    let across = if m > 0 { near as f64 / m as f64 } else { 0.0 };
    let planarity = planarity(&lp.iter().map(|&v| vertices[v as usize]).collect::<Vec<_>>());
    let crack = spacing > 0.0
        && m > 0
        && (across >= opts.min_across
            || (across >= opts.min_across_inside && inside * opts.inside_per_edges.max(1) >= m));
    LoopGeometry {
        edges: n,
        spacing,
        across,
        width: widths.get(m / 2).copied().unwrap_or(f64::INFINITY),
        planarity,
        inside,
        crack,
    }
}

/// Triangles that zip a crack shut: for each edge `(a, b)` of loop `l`, the triangles
/// `(a, b, c)` with `c` a boundary vertex across from `a` or `b` (see [`classify_loop`]). The
/// triangle counts as predicted by `a` when `c` is across from `a`, and by `b` when across from
/// `b`, so one confirmed by both ends of the edge has two votes. Unlike proposals on a fitted
/// plane these also close the rim of a part thinner than the spacing (two sheets meeting at a
/// knife edge), whose triangles stand across the sheets.
pub fn zipper_candidates(
    vertices: &[[f64; 3]],
    index: &PointIndex,
    used: &[bool],
    boundary: &Boundary,
    l: usize,
    opts: &CrackOptions,
    out: &mut Vec<Candidate>,
) {
    let lp = &boundary.loops[l];
    let n = lp.len();
    if n < 3 {
        return;
    }
    let (across, _) = boundary.across(vertices, index, used, l, opts, 3);
    let spacing = boundary.spacing[l];
    let p = |v: u32| point(vertices, v);
    let has = |i: usize, c: u32| across[i].iter().any(|x| x.1 == c);
    for i in 0..n {
        let j = (i + 1) % n;
        let (a, b) = (lp[i], lp[j]);
        let mut cs: Vec<u32> = across[i].iter().chain(&across[j]).map(|x| x.1).collect();
        cs.sort_unstable();
        cs.dedup();
        for c in cs {
            if c == a || c == b {
                continue;
            }
            let (pa, pb, pc) = (p(a), p(b), p(c));
            let q = triangle_quality(pa, pb, pc);
            if q < 0.1 || circumradius(pa, pb, pc) > 0.5 * opts.max_width * spacing {
                continue;
            }
            if has(i, c) {
                out.push(Candidate {
                    tri: [a, b, c],
                    confidence: q as f32,
                });
            }
            if has(j, c) {
                out.push(Candidate {
                    tri: [b, c, a],
                    confidence: q as f32,
                });
            }
        }
    }
}

/// RMS distance to the least-squares plane over RMS distance to the centroid.
fn planarity(pts: &[[f64; 3]]) -> f64 {
    if pts.len() < 3 {
        return 0.0;
    }
    let nrm = DVec3::from_array(crate::knn::frame::plane_normal(pts));
    let m = pts.len() as f64;
    let mut c = DVec3::ZERO;
    for &q in pts {
        c += DVec3::from_array(q) / m;
    }
    let (mut off, mut rad) = (0.0, 0.0);
    for &q in pts {
        let d = DVec3::from_array(q) - c;
        let h = d.dot(nrm);
        off += h * h;
        rad += d.length_squared();
    }
    if rad > 0.0 {
        (off / rad).sqrt()
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::holes::boundary_loops;

    /// A 40 x 10 grid with a slit one spacing wide from its left border 30 cells in: one loop,
    /// the rectangle and the slit's two sides. Measured everywhere it is an opening (most of
    /// its vertices have nothing across); measured only where the faces are known, as a tile
    /// whose view ends at the rectangle does, it is the crack it is.
    #[test]
    fn unmeasured_rim_does_not_hide_a_crack() {
        let (w, h, slit) = (40u32, 10u32, 30u32);
        let v = |x: u32, y: u32| y * (w + 1) + x;
        let vertices: Vec<[f64; 3]> = (0..=h)
            .flat_map(|y| (0..=w).map(move |x| [x as f64, y as f64, 0.0]))
            .collect();
        let mut faces = Vec::new();
        for y in 0..h {
            for x in 0..w {
                if y == h / 2 && x < slit {
                    continue;
                }
                faces.push([v(x, y), v(x + 1, y), v(x, y + 1)]);
                faces.push([v(x + 1, y), v(x + 1, y + 1), v(x, y + 1)]);
            }
        }
        let boundary = Boundary::new(&vertices, boundary_loops(vertices.len(), &faces), 0);
        assert_eq!(boundary.loops.len(), 1);
        let index = PointIndex::new(&vertices);
        let used = vec![true; vertices.len()];
        let opts = CrackOptions::default();
        let all = classify_loop(&vertices, &index, &used, &boundary, 0, &opts, None);
        assert!(!all.crack, "{all:?}");
        let inner: Vec<bool> = vertices
            .iter()
            .map(|p| p[0] > 0.0 && p[0] < w as f64 && p[1] > 0.0 && p[1] < h as f64)
            .collect();
        let seen = classify_loop(&vertices, &index, &used, &boundary, 0, &opts, Some(&inner));
        assert!(seen.crack, "{seen:?}");
        assert!(seen.width <= 1.5, "{seen:?}");
    }
}
