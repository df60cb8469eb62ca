//! Circumcentre to triangle decoding (docs/model-contract.md, "Decoding a circumcentre into a
//! triangle"); CPU twin of `shaders/decode.wgsl`. All maths in f64.

use rayon::prelude::*;

use super::Detections;
use crate::knn::Patches;
use crate::mesh::Candidate;
use crate::model::{AnchorGrid, DecodeConfig};

/// Sine threshold of the degeneracy test, squared: `|u x v|^2 <= 1e-12 |u|^2 |v|^2`.
pub const DEGENERATE_SIN2: f64 = 1e-12;
/// Pairs whose circumcentre distances `d` (relative to `r`) differ by at most this are tied;
/// the first in rank order wins.
pub const TIE_TOL: f64 = 1e-5;
/// Largest number of candidate rows the contract allows (`decode.candidates`); bounds the
/// per-centre arrays here and in the shader.
pub const MAX_CANDIDATES: usize = crate::model::MAX_DECODE_CANDIDATES;
const MAX_PAIRS: usize = MAX_CANDIDATES * (MAX_CANDIDATES - 1) / 2;
/// Rows handled per block in the per-row loops (the contract's K = 50 is one block).
const ROW_BLOCK: usize = 64;

/// Why a circumcentre did not decode into a triangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// `r == 0` (or not finite).
    ZeroRadius,
    /// No pair of candidate rows has an empty circumsphere whose centre lies within
    /// `centre_tol` of `c`.
    BadFit,
    /// Every pair of candidate rows is degenerate at `p`.
    Degenerate,
    /// `u` and `v` are the same point.
    SamePoint,
}

/// The decoding rule's parameters, checked (`ModelConfig::validate` bounds them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecodeRule {
    /// Rows ranked by the sphere fit `e_k` that may form the triangle.
    pub candidates: usize,
    /// Largest `|cc - c| / |c|` accepted.
    pub centre_tol: f64,
    /// A row inside `(1 - empty_margin)` times the circumradius makes a pair non-empty.
    pub empty_margin: f64,
}

impl From<&DecodeConfig> for DecodeRule {
    fn from(d: &DecodeConfig) -> Self {
        DecodeRule {
            candidates: d.candidates,
            centre_tol: d.centre_tol,
            empty_margin: d.empty_margin,
        }
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Circumcentre of the triangle `(0, a, b)` in its plane, or `None` when it is degenerate at
/// the origin (`|a x b|^2 <= DEGENERATE_SIN2 |a|^2 |b|^2`).
pub fn circumcentre_at_origin(a: [f64; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let n = cross(a, b);
    let (la, lb, ln) = (dot(a, a), dot(b, b), dot(n, n));
    if ln <= DEGENERATE_SIN2 * la * lb {
        return None;
    }
    let (t1, t2) = (cross(n, a), cross(b, n));
    Some(std::array::from_fn(|i| {
        (lb * t1[i] + la * t2[i]) / (2.0 * ln)
    }))
}

/// The `m` rows with the smallest sphere-fit error `e_k = ||x_k - c| - r| / r`, smallest
/// first, ties to the smaller row index. Ranked by `||x_k - c| - r|`: dividing every row by the
/// same `r` does not change the order.
fn ranked_rows(
    rows: &[[f64; 3]],
    c: [f64; 3],
    r: f64,
    m: usize,
) -> ([usize; MAX_CANDIDATES], usize) {
    let mut best = [(f64::INFINITY, usize::MAX); MAX_CANDIDATES];
    let mut n = 0;
    for (block, chunk) in rows.chunks(ROW_BLOCK).enumerate() {
        // Distances first, in a loop the compiler vectorises; then the (cheap) ranking.
        let mut e = [0.0f64; ROW_BLOCK];
        for (ek, &x) in e.iter_mut().zip(chunk) {
            *ek = (dot(sub(x, c), sub(x, c)).sqrt() - r).abs();
        }
        for (i, &ek) in e[..chunk.len()].iter().enumerate() {
            let ek = if ek.is_nan() { f64::INFINITY } else { ek };
            if n == m {
                if ek >= best[m - 1].0 {
                    continue;
                }
            } else {
                n += 1;
            }
            let mut at = n - 1;
            while at > 0 && ek < best[at - 1].0 {
                best[at] = best[at - 1];
                at -= 1;
            }
            best[at] = (ek, block * ROW_BLOCK + i);
        }
    }
    (std::array::from_fn(|i| best[i].1), n)
}

/// Whether no row other than `u`, `v` lies strictly inside the sphere around `cc` of
/// `(1 - margin)` times its radius `|cc|` (the sphere passes through p at the origin).
fn circumsphere_is_empty(rows: &[[f64; 3]], cc: [f64; 3], margin: f64, u: usize, v: usize) -> bool {
    let inner = dot(cc, cc).sqrt() * (1.0 - margin);
    let inner2 = inner * inner;
    // Blocks without a branch per row (vectorised); the first block holding a row inside ends
    // the test.
    rows.chunks(ROW_BLOCK).enumerate().all(|(block, chunk)| {
        let inside = chunk.iter().enumerate().fold(0u32, |acc, (i, &x)| {
            let k = block * ROW_BLOCK + i;
            let d2 = dot(sub(x, cc), sub(x, cc));
            acc + u32::from(d2 < inner2 && k != u && k != v)
        });
        inside == 0
    })
}

/// The two rows `(u, v)` that the centre `c` decodes to: among the `candidates` rows with the
/// best sphere fit, the pair whose triangle `(p, x_u, x_v)` has an empty circumsphere and the
/// circumcentre nearest to `c` (pairs within [`TIE_TOL`] of the nearest: the first in rank
/// order). Rejects as the contract
/// says (the same-point test needs indices and is done by [`decode_patch`]).
pub fn decode_rows(
    rows: &[[f64; 3]],
    c: [f64; 3],
    rule: &DecodeRule,
) -> Result<(usize, usize), Reject> {
    decode_rows_with(rows, c, rule, &mut PairCache::default())
}

/// [`decode_rows`] with the circumcentres and emptiness of row pairs taken from `cache` when
/// an earlier centre of the same patch computed them (the same values: they depend on the rows
/// only). A cache not started for a patch computes every pair afresh.
fn decode_rows_with(
    rows: &[[f64; 3]],
    c: [f64; 3],
    rule: &DecodeRule,
    cache: &mut PairCache,
) -> Result<(usize, usize), Reject> {
    let r = dot(c, c).sqrt();
    if !(r > 0.0 && r.is_finite()) {
        return Err(Reject::ZeroRadius);
    }
    let m = rule.candidates.clamp(2, MAX_CANDIDATES);
    let (ranked, n) = ranked_rows(rows, c, r, m);
    // The non-degenerate pairs, in rank order (fixed arrays: this runs for every centre).
    let mut found = [(0, 0, [0.0; 3]); MAX_PAIRS];
    let mut nf = 0;
    for i in 0..n {
        for j in i + 1..n {
            let (u, v) = (ranked[i], ranked[j]);
            if let Some(cc) = cache.circumcentre(rows, u, v) {
                found[nf] = (u, v, cc);
                nf += 1;
            }
        }
    }
    let all_degenerate = nf == 0;
    // Their distances to c, then those within the tolerance: apart, so that no branch waits
    // for a square root and a division (the test's outcome is not predictable).
    let mut dist = [0.0f64; MAX_PAIRS];
    for (d, &(_, _, cc)) in dist.iter_mut().zip(&found[..nf]) {
        *d = dot(sub(cc, c), sub(cc, c)).sqrt() / r;
    }
    let mut pairs = [(0.0, 0, 0, [0.0; 3]); MAX_PAIRS];
    let mut np = 0;
    for (&d, &(u, v, cc)) in dist.iter().zip(&found[..nf]) {
        pairs[np] = (d, u, v, cc);
        np += usize::from(d <= rule.centre_tol);
    }
    if n >= 2 && all_degenerate {
        return Err(Reject::Degenerate);
    }
    let pairs = &pairs[..np];
    let mut empty = |q: usize| {
        let (_, u, v, cc) = pairs[q];
        cache.is_empty(rows, cc, rule.empty_margin, u, v)
    };
    // The nearest empty pair (the emptiness test, K rows each, runs in order of distance only
    // until one passes) ...
    // Each round takes the nearest pair not tested yet (ties: rank order), the order a sort
    // by (distance, rank) gives; the first pair tested is usually empty, so no sort is needed.
    let mut untested = [true; MAX_PAIRS];
    let nearest = loop {
        let next = (0..np)
            .filter(|&q| untested[q])
            .min_by(|&a, &b| pairs[a].0.total_cmp(&pairs[b].0).then(a.cmp(&b)));
        let Some(q) = next else {
            return Err(Reject::BadFit);
        };
        if empty(q) {
            break q;
        }
        untested[q] = false;
    };
    // ... then the first pair in rank order within TIE_TOL of it: cocircular rows (regular
    // grids, CAD faces) give several pairs with the same circumcentre, and rounding alone
    // must not choose among them.
    let limit = pairs[nearest].0 + TIE_TOL;
    let q = (0..np)
        .find(|&q| q == nearest || (pairs[q].0 <= limit && empty(q)))
        .expect("the nearest empty pair ends the search");
    Ok((pairs[q].1, pairs[q].2))
}

/// Decodes circumcentre `c` (patch frame) of patch `p` into the triangle
/// `(centre, idx[u], idx[v])`.
pub fn decode_patch(
    patches: &Patches,
    p: usize,
    c: [f64; 3],
    rule: &DecodeRule,
) -> Result<[u32; 3], Reject> {
    let uv = decode_rows(patches.rows(p), c, rule)?;
    triangle_of(patches, p, uv)
}

/// [`decode_patch`] through a cache that serves consecutive centres of one patch.
fn decode_patch_with(
    patches: &Patches,
    p: usize,
    c: [f64; 3],
    rule: &DecodeRule,
    cache: &mut PairCache,
) -> Result<[u32; 3], Reject> {
    cache.start(p, patches.k);
    let uv = decode_rows_with(patches.rows(p), c, rule, cache)?;
    triangle_of(patches, p, uv)
}

fn triangle_of(patches: &Patches, p: usize, (u, v): (usize, usize)) -> Result<[u32; 3], Reject> {
    let nb = patches.neighbours(p);
    if nb[u] == nb[v] {
        return Err(Reject::SamePoint);
    }
    Ok([patches.centre[p], nb[u], nb[v]])
}

/// All triangles of a batch of detections, in detection order (patch, cell, offset slot).
/// Entries of one patch are contiguous, so each worker's [`PairCache`] serves a patch's centres.
pub fn decode_detections(
    patches: &Patches,
    det: &Detections,
    grid: &AnchorGrid,
    rule: &DecodeRule,
) -> Vec<Candidate> {
    let s = det.s;
    det.selected
        .par_iter()
        .enumerate()
        .with_min_len(256)
        .map_init(PairCache::default, |cache, (n, sel)| {
            (0..s)
                .filter_map(|j| {
                    let o = &det.offsets[(n * s + j) * 3..(n * s + j) * 3 + 3];
                    let c = grid.decode(sel.cell as usize, [o[0], o[1], o[2]]);
                    decode_patch_with(patches, sel.patch as usize, c, rule, cache)
                        .ok()
                        .map(|tri| Candidate {
                            tri,
                            confidence: sel.confidence,
                        })
                })
                .collect::<Vec<_>>()
        })
        .flat_map_iter(|found| found)
        .collect()
}

/// Largest K whose pairs [`PairCache`] keeps (the contract's K is 50); larger patches compute
/// every pair afresh.
const CACHE_MAX_K: usize = 64;

/// The circumcentres and emptiness of the row pairs `(u, v)` (ordered, as ranked) of one patch,
/// computed at most once each; stamped per patch so that starting the next one costs nothing.
#[derive(Default)]
struct PairCache {
    patch: Option<usize>,
    k: usize,
    stamp: u32,
    /// Per pair `u * k + v`: the stamp of the patch its entry belongs to.
    seen: Vec<u32>,
    entry: Vec<PairEntry>,
}

/// What is known of one pair of the current patch.
#[derive(Clone, Copy)]
enum PairEntry {
    Unknown,
    /// The circumcentre (`None`: degenerate), emptiness not tested yet.
    Centre(Option<[f64; 3]>),
    /// The circumcentre and whether its circumsphere is empty.
    Tested([f64; 3], bool),
}

impl PairCache {
    /// Serve patch `p` (with `k` rows) from now on; a new patch invalidates every entry.
    fn start(&mut self, p: usize, k: usize) {
        if self.patch == Some(p) {
            return;
        }
        self.patch = Some(p);
        if k > CACHE_MAX_K {
            self.k = 0;
            return;
        }
        if self.k != k {
            self.k = k;
            self.seen = vec![0; k * k];
            self.entry = vec![PairEntry::Unknown; k * k];
            self.stamp = 0;
        }
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.seen.fill(0);
            self.stamp = 1;
        }
    }

    /// The entry of pair `(u, v)` for the current patch, or `None` when nothing is cached.
    fn slot(&mut self, u: usize, v: usize) -> Option<&mut PairEntry> {
        if self.k == 0 || self.patch.is_none() {
            return None;
        }
        let at = u * self.k + v;
        if self.seen[at] != self.stamp {
            self.seen[at] = self.stamp;
            self.entry[at] = PairEntry::Unknown;
        }
        Some(&mut self.entry[at])
    }

    fn circumcentre(&mut self, rows: &[[f64; 3]], u: usize, v: usize) -> Option<[f64; 3]> {
        let Some(entry) = self.slot(u, v) else {
            return circumcentre_at_origin(rows[u], rows[v]);
        };
        match *entry {
            PairEntry::Unknown => {
                let cc = circumcentre_at_origin(rows[u], rows[v]);
                *entry = PairEntry::Centre(cc);
                cc
            }
            PairEntry::Centre(cc) => cc,
            PairEntry::Tested(cc, _) => Some(cc),
        }
    }

    fn is_empty(
        &mut self,
        rows: &[[f64; 3]],
        cc: [f64; 3],
        margin: f64,
        u: usize,
        v: usize,
    ) -> bool {
        let Some(entry) = self.slot(u, v) else {
            return circumsphere_is_empty(rows, cc, margin, u, v);
        };
        if let PairEntry::Tested(_, empty) = *entry {
            return empty;
        }
        let empty = circumsphere_is_empty(rows, cc, margin, u, v);
        *entry = PairEntry::Tested(cc, empty);
        empty
    }
}
