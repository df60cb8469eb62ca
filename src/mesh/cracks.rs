//! Cracks versus openings: which boundary loops longer than `max_hole` are closed.
//!
//! A loop is measured, never judged by its length:
//! - *width*: for each loop vertex, the distance to the nearest vertex of the same loop that
//!   lies *across* it: at least [`CrackOptions::min_steps`] loop steps away and at least
//!   [`CrackOptions::min_detour`] times farther along the loop than in space (a straight or
//!   gently curved border, a corner, a round hole are never across themselves; the two sides
//!   of a crack are), relative to the loop's spacing `s` (median boundary edge length);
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

use super::geom::{norm2, sub, P3};
use super::proposals::PointIndex;
use super::topo::{fx_map_with_capacity, FxMap};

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

/// Measures loop `lp` (vertex sequence of a boundary loop) and decides crack or opening.
/// `used[v]`: vertex `v` has a face.
pub fn classify_loop(
    vertices: &[[f64; 3]],
    index: &PointIndex,
    used: &[bool],
    lp: &[u32],
    opts: &CrackOptions,
) -> LoopGeometry {
    let n = lp.len();
    let p = |v: u32| vertices[v as usize];
    let edge_len: Vec<f64> = (0..n)
        .map(|i| norm2(sub(p(lp[i]), p(lp[(i + 1) % n]))).sqrt())
        .collect();
    // arc length from lp[0] to lp[i]
    let mut arc = Vec::with_capacity(n + 1);
    arc.push(0.0);
    for l in &edge_len {
        arc.push(arc[arc.len() - 1] + l);
    }
    let total = arc[n];
    let mut lens = edge_len;
    lens.sort_unstable_by(f64::total_cmp);
    let spacing = lens.get(n / 2).copied().unwrap_or(0.0);
    let pos: FxMap<u32, usize> = {
        let mut m = fx_map_with_capacity(n);
        for (i, &v) in lp.iter().enumerate() {
            m.insert(v, i);
        }
        m
    };
    let mut nb = Vec::with_capacity(opts.k + 1);
    let mut widths = Vec::with_capacity(n);
    let mut inside: FxMap<u32, ()> = fx_map_with_capacity(16);
    let mut near = 0usize;
    for (i, &v) in lp.iter().enumerate() {
        index.nearest(vertices, p(v), opts.k + 1, &mut nb);
        let mut best = f64::INFINITY;
        for &(d2, w) in &nb {
            if let Some(&j) = pos.get(&w) {
                let steps = i.abs_diff(j).min(n - i.abs_diff(j));
                let along = (arc[i] - arc[j]).abs();
                let along = along.min(total - along);
                let d = d2.sqrt();
                if steps >= opts.min_steps && along >= opts.min_detour * d {
                    best = best.min(d);
                }
            } else if !used.get(w as usize).copied().unwrap_or(true) {
                inside.insert(w, ());
            }
        }
        let wr = best / spacing;
        if wr <= opts.max_width {
            near += 1;
        }
        widths.push(wr);
    }
    widths.sort_unstable_by(f64::total_cmp);
    let across = if n > 0 { near as f64 / n as f64 } else { 0.0 };
    let planarity = planarity(&lp.iter().map(|&v| p(v)).collect::<Vec<_>>());
    let inside = inside.len();
    let crack = spacing > 0.0
        && (across >= opts.min_across
            || (across >= opts.min_across_inside && inside * opts.inside_per_edges.max(1) >= n));
    LoopGeometry {
        edges: n,
        spacing,
        across,
        width: widths.get(n / 2).copied().unwrap_or(f64::INFINITY),
        planarity,
        inside,
        crack,
    }
}

/// RMS distance to the least-squares plane over RMS distance to the centroid.
fn planarity(pts: &[P3]) -> f64 {
    if pts.len() < 3 {
        return 0.0;
    }
    let nrm = crate::patch_frame::plane_normal(pts);
    let m = pts.len() as f64;
    let mut c = [0.0; 3];
    for q in pts {
        for k in 0..3 {
            c[k] += q[k] / m;
        }
    }
    let (mut off, mut rad) = (0.0, 0.0);
    for q in pts {
        let d = sub(*q, c);
        let h = d[0] * nrm[0] + d[1] * nrm[1] + d[2] * nrm[2];
        off += h * h;
        rad += norm2(d);
    }
    if rad > 0.0 {
        (off / rad).sqrt()
    } else {
        0.0
    }
}
