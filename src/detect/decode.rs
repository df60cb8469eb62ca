//! Circumcenter to triangle decoding (docs/model-contract.md, "Decoding a circumcentre into a
//! triangle"); CPU twin of `shaders/decode.wgsl`. All maths in f64.

use rayon::prelude::*;

use super::Detections;
use crate::knn::Patches;
use crate::mesh::Candidate;
use crate::model::AnchorGrid;

/// Sine threshold of the degeneracy test, squared: `|u x v|^2 <= 1e-12 |u|^2 |v|^2`.
pub const DEGENERATE_SIN2: f64 = 1e-12;

/// Why a circumcentre did not decode into a triangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// `r == 0` (or not finite).
    ZeroRadius,
    /// The second-best row fits worse than `fit_tol`.
    BadFit,
    /// The triangle `(p, x_u, x_v)` is degenerate at `p`.
    Degenerate,
    /// `u` and `v` are the same point.
    SamePoint,
}

/// The two rows `(u, v)` whose distance to `c` best matches `|c|`: `e_k = ||x_k - c| - r| / r`,
/// smallest first, ties to the smaller row index. Rejects as the contract says (the same-point
/// test needs indices and is done by [`decode_patch`]).
pub fn decode_rows(rows: &[[f64; 3]], c: [f64; 3], fit_tol: f64) -> Result<(usize, usize), Reject> {
    let r = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    if !(r > 0.0 && r.is_finite()) {
        return Err(Reject::ZeroRadius);
    }
    let (mut e1, mut u) = (f64::INFINITY, usize::MAX);
    let (mut e2, mut v) = (f64::INFINITY, usize::MAX);
    for (k, x) in rows.iter().enumerate() {
        let d = [x[0] - c[0], x[1] - c[1], x[2] - c[2]];
        let e = ((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() - r).abs() / r;
        if e < e1 {
            (e2, v) = (e1, u);
            (e1, u) = (e, k);
        } else if e < e2 {
            (e2, v) = (e, k);
        }
    }
    if v == usize::MAX || e2.is_nan() || e2 > fit_tol {
        return Err(Reject::BadFit);
    }
    let (a, b) = (rows[u], rows[v]);
    let cr = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    let n2 = |x: [f64; 3]| x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
    if n2(cr) <= DEGENERATE_SIN2 * n2(a) * n2(b) {
        return Err(Reject::Degenerate);
    }
    Ok((u, v))
}

/// Decodes circumcentre `c` (patch frame) of patch `p` into the triangle
/// `(centre, idx[u], idx[v])`.
pub fn decode_patch(
    patches: &Patches,
    p: usize,
    c: [f64; 3],
    fit_tol: f64,
) -> Result<[u32; 3], Reject> {
    let (u, v) = decode_rows(patches.rows(p), c, fit_tol)?;
    let nb = patches.neighbours(p);
    if nb[u] == nb[v] {
        return Err(Reject::SamePoint);
    }
    Ok([patches.centre[p], nb[u], nb[v]])
}

/// All triangles of a batch of detections, in detection order (patch, cell, offset slot).
pub fn decode_detections(
    patches: &Patches,
    det: &Detections,
    grid: &AnchorGrid,
    fit_tol: f64,
) -> Vec<Candidate> {
    let s = det.s;
    det.selected
        .par_iter()
        .enumerate()
        .with_min_len(256)
        .flat_map_iter(|(n, sel)| {
            (0..s).filter_map(move |j| {
                let o = &det.offsets[(n * s + j) * 3..(n * s + j) * 3 + 3];
                let c = grid.decode(sel.cell as usize, [o[0], o[1], o[2]]);
                decode_patch(patches, sel.patch as usize, c, fit_tol)
                    .ok()
                    .map(|tri| Candidate {
                        tri,
                        confidence: sel.confidence,
                    })
            })
        })
        .collect()
}
