//! Greedy manifold selection of a triangle soup.
//!
//! 1. *Greedy pass* in priority order (votes desc, confidence desc, quality desc, key asc).
//!    A triangle is accepted when each of its edges stays at <= 2 faces, it is not a fold
//!    (opening angle at a shared edge below `min_dihedral_deg`) or a duplicate, and every
//!    vertex link stays a disjoint union of paths (several open fans are tolerated here, so
//!    growth from separate seeds is not blocked) or one single cycle (a closed fan, which then
//!    accepts nothing more). A triangle predicted by a single vertex may not start a second
//!    fan at a vertex that already has a multi-vote face (the signature of noise overlapping a
//!    confirmed surface). Each accepted face also joins an orientation union-find (with
//!    parity): a triangle whose neighbours demand contradictory windings inside one component
//!    would make the surface non-orientable (a twist) and is refused, so the output is
//!    orientable and comes out consistently wound. A triangle that folds sharply against an
//!    accepted neighbour (opening angle below `defer_dihedral_deg`) waits until every smoother
//!    one was offered; joins of orientation components among the waiting ones are decided by
//!    vote (`deferred`: a fold accepted first would wind everything grown from it inwards).
//! 2. *Pinch repair*: a vertex left with several fans gets small triangles joining the end of
//!    one fan to the end of another (the common case: one missing face between two fans).
//! 3. *Resolution*: at each vertex still holding several fans, the faces of all but the
//!    largest fan are removed, iterating over the vertices touched until none is left.
//! 4. *Strict refill*: the triangles not in the mesh are offered again in priority order, now
//!    accepted only when no vertex gets a second fan.
//!
//! The output has no edge with more than two faces and no vertex with more than one fan.
//! Everything is O(F log F) with hash maps keyed by edges.
//!
//! Layout: `builder` holds the incremental state and the acceptance rules of steps 1, 2 and
//! 4, `edge_table` its edge table (the loops prefetch the offers ahead), `deferred` the
//! second offer of the sharp folds, `fans` the per-vertex fan bookkeeping, `winding` the
//! orientation union-find, `resolve` the whole-mesh repair of step 3; this file runs the
//! steps in order.

mod builder;
mod deferred;
mod edge_table;
mod fans;
mod resolve;
mod winding;

use resolve::enforce_manifold_pinched;
pub use resolve::{enforce_manifold, enforce_manifold_keep, Crowding};

use super::geom::{cos_limit_from_deg, point, triangle_quality};
use super::soup::{SoupTriangle, TriangleSoup};
use builder::{Builder, Mode, Refusal};
use rayon::prelude::*;

/// Options of [`select_manifold`].
#[derive(Debug, Clone, PartialEq)]
pub struct ManifoldOptions {
    /// Refuse a triangle whose opening angle with an accepted neighbour across a shared edge is
    /// below this (degrees; 0 disables). Catches flaps folding back onto the surface.
    pub min_dihedral_deg: f64,
    /// Triangles with radius ratio (2r/R) below this are dropped; exactly degenerate triangles
    /// (quality 0 or non-finite coordinates) are always dropped.
    pub min_quality: f64,
    /// Join the fans of a pinched vertex with small new triangles before resolution.
    pub repair_pinches: bool,
    /// Minimum radius ratio of a pinch-repair triangle.
    pub pinch_min_quality: f64,
    /// Offer the rejected triangles again after resolution (strict mode).
    pub refill: bool,
    /// A triangle whose opening angle against an accepted neighbour is below this (degrees)
    /// is deferred until the smoother ones were offered; deferred triangles that join two
    /// orientation components are decided by vote (see `deferred`). 0 disables.
    pub defer_dihedral_deg: f64,
}

impl ManifoldOptions {
    /// Smallest opening angle accepted by default between faces sharing an edge, in the
    /// selection, hole filling and assembly.
    pub const DEFAULT_MIN_DIHEDRAL_DEG: f64 = 20.0;
    /// Sharpest opening angle the selection accepts before the smoother faces were offered
    /// (bench/results/cracks.md, "Smooth faces first").
    pub const DEFAULT_DEFER_DIHEDRAL_DEG: f64 = 120.0;
    /// Default radius-ratio floor of the candidates: 0 keeps every non-degenerate one.
    pub const DEFAULT_MIN_QUALITY: f64 = 0.0;
    /// Default radius-ratio floor of a pinch-repair triangle.
    pub const DEFAULT_PINCH_MIN_QUALITY: f64 = 0.3;
}

impl Default for ManifoldOptions {
    fn default() -> Self {
        Self {
            min_dihedral_deg: Self::DEFAULT_MIN_DIHEDRAL_DEG,
            min_quality: Self::DEFAULT_MIN_QUALITY,
            repair_pinches: true,
            pinch_min_quality: Self::DEFAULT_PINCH_MIN_QUALITY,
            refill: true,
            defer_dihedral_deg: Self::DEFAULT_DEFER_DIHEDRAL_DEG,
        }
    }
}

/// Counters of [`select_manifold`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ManifoldStats {
    pub soup_triangles: usize,
    /// Out-of-range indices, degenerate or below `min_quality`.
    pub invalid: usize,
    pub accepted_greedy: usize,
    pub refused_edge: usize,
    pub refused_vertex: usize,
    pub refused_fold: usize,
    /// Refused because the surface would become non-orientable (a twist).
    pub refused_orientation: usize,
    /// Faces the greedy pass deferred (sharp folds against their neighbours), and how many of
    /// them were accepted afterwards (counted in `accepted_greedy` too).
    pub deferred: usize,
    pub deferred_accepted: usize,
    pub pinch_faces: usize,
    /// Faces removed to make every vertex a single fan.
    pub removed_nonmanifold: usize,
    pub refilled: usize,
    pub faces: usize,
    /// Fixed faces that could not be seeded (see [`select_manifold_with_fixed`]; expected 0).
    pub fixed_refused: usize,
}

/// Selects an edge- and vertex-manifold, orientable subset of the soup (plus a few pinch-repair
/// triangles). Returns the faces, consistently wound within each component, and counters.
pub fn select_manifold(
    vertices: &[[f64; 3]],
    soup: &TriangleSoup,
    opts: &ManifoldOptions,
) -> (Vec<[u32; 3]>, ManifoldStats) {
    select_manifold_with_fixed(vertices, soup, &[], &[], opts)
}

/// [`select_manifold`] around faces that are already final (`fixed`: e.g. the faces of a
/// neighbouring tile that was finalised earlier). The fixed faces must be edge- and
/// vertex-manifold and consistently wound together; they seed the edge, vertex-fan and
/// orientation state, are never removed and keep their winding, and a soup triangle equal to a
/// fixed face is a duplicate. Returns only the new faces (wound consistently with the fixed
/// ones); `stats.faces` counts them, `stats.fixed_refused` the fixed faces that could not be
/// seeded (0 when the fixed faces are manifold). Vertices with `frozen[v]` (e.g. those whose
/// fixed faces were not all passed) receive no new face, soup or pinch repair.
pub fn select_manifold_with_fixed(
    vertices: &[[f64; 3]],
    soup: &TriangleSoup,
    fixed: &[[u32; 3]],
    frozen: &[bool],
    opts: &ManifoldOptions,
) -> (Vec<[u32; 3]>, ManifoldStats) {
    let (sel, stats) = select_core(vertices, soup, fixed, None, frozen, opts);
    let faces = sel
        .faces
        .into_iter()
        .filter(|f| f.fixed.is_none())
        .map(|f| f.tri)
        .collect();
    (faces, stats)
}

/// One face of a [`FreeWinding`] selection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LabelledFace {
    /// Wound consistently with its component (for fixed faces: the stored winding, possibly
    /// flipped; see `flipped`).
    pub tri: [u32; 3],
    /// Orientation component (faces with equal labels are wound consistently together).
    pub label: u32,
    /// Index into the `fixed` slice, for fixed faces.
    pub fixed: Option<u32>,
    /// For fixed faces: `tri` is the stored winding reversed.
    pub flipped: bool,
}

/// Result of [`select_manifold_free_winding`]: fixed faces first, then the new ones.
#[derive(Debug, Clone, Default)]
pub struct FreeWinding {
    pub faces: Vec<LabelledFace>,
}

/// [`select_manifold_with_fixed`] where the fixed faces' windings bind only within a group: a
/// new face may join fixed faces of different `fixed_group`s whose stored windings disagree
/// (e.g. two fragments a neighbouring tile wound independently, which this selection
/// connects), while the fixed faces of one group count as one consistently wound component. Every face comes back wound
/// consistently within its orientation component, with the component's label; a fixed face
/// says whether that is its stored winding reversed, so the caller can flip whole fragments
/// later. Topology (which faces are selected) is unaffected by windings.
pub fn select_manifold_free_winding(
    vertices: &[[f64; 3]],
    soup: &TriangleSoup,
    fixed: &[[u32; 3]],
    fixed_group: &[u32],
    frozen: &[bool],
    opts: &ManifoldOptions,
) -> (FreeWinding, ManifoldStats) {
    select_core(vertices, soup, fixed, Some(fixed_group), frozen, opts)
}

/// `groups`: `None` keeps every fixed face's winding; `Some(g)` frees them across groups.
fn select_core(
    vertices: &[[f64; 3]],
    soup: &TriangleSoup,
    fixed: &[[u32; 3]],
    groups: Option<&[u32]>,
    frozen: &[bool],
    opts: &ManifoldOptions,
) -> (FreeWinding, ManifoldStats) {
    let free_fixed = groups.is_some();
    let nv = vertices.len();
    let tris = &soup.triangles;
    let mut stats = ManifoldStats {
        soup_triangles: tris.len(),
        ..Default::default()
    };
    let min_q = if opts.min_quality.is_finite() {
        opts.min_quality.max(0.0)
    } else {
        0.0
    };
    // shape quality; -1 marks invalid triangles (bad index, degenerate, below min_quality)
    let quality: Vec<f64> = tris
        .par_iter()
        .map(|t| {
            if t.key.iter().any(|&v| v as usize >= nv) {
                return -1.0;
            }
            let [a, b, c] = t.key.map(|v| point(vertices, v));
            let q = triangle_quality(a, b, c);
            if q > 0.0 && q >= min_q {
                q
            } else {
                -1.0
            }
        })
        .collect();
    // Priority as one sortable integer: votes desc, confidence desc, quality desc (as f32),
    // then index asc (the soup is sorted by key, so this is key asc).
    let ord_f32 = |x: f32| {
        let b = x.to_bits();
        if b >> 31 == 1 {
            !b
        } else {
            b | 0x8000_0000
        }
    };
    let mut prio: Vec<u128> = tris
        .par_iter()
        .enumerate()
        .filter(|(i, _)| quality[*i] > 0.0)
        .map(|(i, t)| {
            let v = 3u128 - t.votes.min(3) as u128;
            let c = !ord_f32(t.confidence) as u128;
            let q = !ord_f32(quality[i] as f32) as u128;
            (v << 96) | (c << 64) | (q << 32) | i as u128
        })
        .collect();
    stats.invalid = tris.len() - prio.len();
    prio.par_sort_unstable();
    let order: Vec<u32> = prio.iter().map(|&p| p as u32).collect();
    drop(prio);
    let cos_fold = cos_limit_from_deg(opts.min_dihedral_deg);
    let mut b = Builder::new(
        vertices,
        order.len().min(4 * nv + 16) + fixed.len(),
        cos_fold,
    );
    b.frozen = frozen;
    b.free_fixed = free_fixed;
    // fixed index of each face of `b` (u32::MAX: a new face)
    let mut fixed_of: Vec<u32> = Vec::with_capacity(fixed.len());
    for (i, t) in fixed.iter().enumerate() {
        let ok = t.iter().all(|&v| (v as usize) < nv)
            && b.try_add_fixed(*t, u32::MAX, 3, Mode::Force, true).is_ok();
        if ok {
            fixed_of.push(i as u32);
        } else {
            stats.fixed_refused += 1;
        }
    }
    // the rebuild below seeds the same fixed faces first: start it from this state
    let seeded = (!fixed_of.is_empty()).then(|| b.clone());
    if let Some(g) = groups {
        b.join_groups(&fixed_of, g);
    }
    let cos_defer = cos_limit_from_deg(opts.defer_dihedral_deg);
    b.cos_defer = cos_defer;
    let mut deferred: Vec<u32> = Vec::new();
    for (r, &i) in order.iter().enumerate() {
        prefetch_offer(&b, &order, tris, r);
        let t = &tris[i as usize];
        match b.try_add(t.key, r as u32, t.votes, Mode::Lenient) {
            Ok(()) => stats.accepted_greedy += 1,
            Err(Refusal::Edge) | Err(Refusal::Duplicate) => stats.refused_edge += 1,
            Err(Refusal::Fold) => stats.refused_fold += 1,
            Err(Refusal::Vertex) => stats.refused_vertex += 1,
            Err(Refusal::Orientation) => stats.refused_orientation += 1,
            Err(Refusal::Defer) => deferred.push(r as u32),
        }
    }
    stats.deferred = deferred.len();
    stats.deferred_accepted =
        deferred::offer_deferred(&mut b, deferred, &order, tris, Mode::Lenient);
    stats.accepted_greedy += stats.deferred_accepted;
    if opts.repair_pinches {
        stats.pinch_faces = b.repair_pinches(opts.pinch_min_quality);
    }
    let pinched_at: Vec<bool> = b.fans.iter().map(|s| s.is_pinched()).collect();
    let pinched = pinched_at.iter().any(|&p| p);
    let faces = std::mem::take(&mut b.faces);
    let rank = std::mem::take(&mut b.rank);
    let is_fixed = std::mem::take(&mut b.is_fixed);
    let mut out = FreeWinding::default();
    if pinched || opts.refill {
        let mut alive = vec![true; faces.len()];
        if pinched {
            stats.removed_nonmanifold =
                enforce_manifold_pinched(nv, &faces, &rank, &mut alive, &is_fixed, pinched_at);
        }
        // rebuild from the surviving faces (fixed ones first: they come first in `faces`)
        let mut used = vec![false; order.len()];
        let mut fixed_of2: Vec<u32> = Vec::with_capacity(fixed_of.len());
        // fixed faces are never removed; when all of them stay, the rebuild's first steps
        // give the seeded state again
        let n_fixed = fixed_of.len();
        let (mut b2, from) = match seeded {
            Some(s) if alive[..n_fixed].iter().all(|&a| a) => {
                fixed_of2.extend_from_slice(&fixed_of);
                (s, n_fixed)
            }
            _ => {
                let mut b2 = Builder::new(vertices, faces.len() + 16, cos_fold);
                b2.frozen = frozen;
                b2.free_fixed = free_fixed;
                (b2, 0)
            }
        };
        b2.cos_defer = cos_defer;
        for (f, t) in faces.iter().enumerate().skip(from) {
            if alive[f]
                && b2
                    .try_add_fixed(*t, rank[f], 3, Mode::Force, is_fixed[f])
                    .is_ok()
            {
                if is_fixed[f] {
                    fixed_of2.push(fixed_of[f]);
                } else if let Some(u) = used.get_mut(rank[f] as usize) {
                    *u = true;
                }
            }
        }
        if let Some(g) = groups {
            b2.join_groups(&fixed_of2, g);
        }
        if opts.refill {
            let mut deferred: Vec<u32> = Vec::new();
            for (r, &i) in order.iter().enumerate() {
                prefetch_offer(&b2, &order, tris, r);
                let t = &tris[i as usize];
                if used[r] {
                    continue;
                }
                match b2.try_add(t.key, r as u32, t.votes, Mode::Strict) {
                    Ok(()) => stats.refilled += 1,
                    Err(Refusal::Defer) => deferred.push(r as u32),
                    Err(_) => {}
                }
            }
            stats.refilled +=
                deferred::offer_deferred(&mut b2, deferred, &order, tris, Mode::Strict);
        }
        labelled_faces(&mut b2, &fixed_of2, &mut out);
    } else {
        let mut b = b;
        b.faces = faces;
        b.is_fixed = is_fixed;
        labelled_faces(&mut b, &fixed_of, &mut out);
    }
    stats.faces = out.faces.iter().filter(|f| f.fixed.is_none()).count();
    (out, stats)
}

/// How many offers ahead the greedy loops prefetch a triangle's state (and twice as far the
/// triangle itself): enough to cover a memory latency, few enough to stay in the L1 cache.
const PREFETCH_AHEAD: usize = 8;

/// Prefetches for the offer `PREFETCH_AHEAD` after `r` in `order` (see [`Builder::prefetch`]).
#[inline]
fn prefetch_offer(b: &Builder, order: &[u32], tris: &[SoupTriangle], r: usize) {
    if let Some(&j) = order.get(r + 2 * PREFETCH_AHEAD) {
        edge_table::prefetch_item(tris, j as usize);
    }
    if let Some(&j) = order.get(r + PREFETCH_AHEAD) {
        b.prefetch(tris[j as usize].key);
    }
}

/// The faces of `b` with their orientation components; `fixed_of[i]` is the fixed index of
/// the i-th fixed face of `b`.
fn labelled_faces(b: &mut Builder, fixed_of: &[u32], out: &mut FreeWinding) {
    let mut next_fixed = 0;
    out.faces.reserve(b.faces.len());
    for f in 0..b.faces.len() as u32 {
        let tri = b.oriented(f);
        let label = b.component(f);
        let fixed = b.is_fixed[f as usize].then(|| {
            next_fixed += 1;
            fixed_of[next_fixed - 1]
        });
        out.faces.push(LabelledFace {
            tri,
            label,
            fixed,
            flipped: fixed.is_some() && tri != b.faces[f as usize],
        });
    }
}
