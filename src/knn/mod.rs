//! KNN patches (docs/model-contract.md, "Patches").
//!
//! A [`KnnIndex`] holds a kiddo tree over the usable points of a cloud; [`KnnIndex::patches`]
//! builds the normalised patches of a batch of centre points in parallel (rayon), so the caller
//! controls memory by choosing the batch size. Patch maths is f64; `rows_f32` is the network
//! input, `rows_f64` the same rows for decoding.

use std::num::NonZeroUsize;
use std::ops::Range;

pub mod frame;

use frame::{canonical_frame, rotate};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;

/// Points per rayon task when building patches.
const CHUNK: usize = 64;
/// Neighbours queried beyond `K + 1`, so that ties at the K-th distance are resolved by index.
const EXTRA: usize = 8;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum KnnError {
    #[error("{usable} usable points, need at least {needed} (K + 1) to build patches")]
    TooFewPoints { usable: usize, needed: usize },
    #[error("usable mask has {mask} entries for {points} points")]
    MaskLength { mask: usize, points: usize },
    #[error("{0} points exceed the u32 index range")]
    TooManyPoints(usize),
    #[error("centre index {0} out of range")]
    CentreOutOfRange(u32),
    #[error("k-d tree construction failed: {0}")]
    Tree(String),
}

/// Patch parameters (from the model metadata).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PatchParams {
    pub k: usize,
    pub eta0: f64,
}

impl PatchParams {
    pub fn from_config(c: &crate::model::ModelConfig) -> Self {
        PatchParams {
            k: c.k,
            eta0: c.eta0,
        }
    }
}

/// A batch of patches, all arrays patch-major.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Patches {
    /// Neighbours per patch.
    pub k: usize,
    /// Index (into the point slice) of each patch's centre point, `n`.
    pub centre: Vec<u32>,
    /// Neighbour point indices, `n * k`, sorted by (squared distance, index).
    pub idx: Vec<u32>,
    /// Normalised rows `x_k = (q_k - p) * eta0 / d0` as f32, `n * k * 3` (network input).
    pub rows_f32: Vec<f32>,
    /// The same rows in f64, `n * k` (for decoding).
    pub rows_f64: Vec<[f64; 3]>,
    /// Nearest-neighbour distance `d0` of each patch (world units), `n`.
    pub d0: Vec<f64>,
    /// Requested centres that got no patch: not usable, or a duplicate (d0 == 0).
    pub skipped: Vec<u32>,
}

impl Patches {
    /// Number of patches.
    pub fn len(&self) -> usize {
        self.centre.len()
    }

    pub fn is_empty(&self) -> bool {
        self.centre.is_empty()
    }

    /// Neighbour indices of patch `p`.
    pub fn neighbours(&self, p: usize) -> &[u32] {
        &self.idx[p * self.k..(p + 1) * self.k]
    }

    /// f64 rows of patch `p`.
    pub fn rows(&self, p: usize) -> &[[f64; 3]] {
        &self.rows_f64[p * self.k..(p + 1) * self.k]
    }

    /// f32 network input of patches `range`, `[range.len(), k, 3]` flattened.
    pub fn input(&self, range: Range<usize>) -> &[f32] {
        &self.rows_f32[range.start * self.k * 3..range.end * self.k * 3]
    }

    fn append(&mut self, mut other: Patches) {
        self.centre.append(&mut other.centre);
        self.idx.append(&mut other.idx);
        self.rows_f32.append(&mut other.rows_f32);
        self.rows_f64.append(&mut other.rows_f64);
        self.d0.append(&mut other.d0);
        self.skipped.append(&mut other.skipped);
    }
}

/// A k-d tree over the usable points of a cloud.
pub struct KnnIndex<'a> {
    points: &'a [[f64; 3]],
    usable: Option<&'a [bool]>,
    tree: ImmutableKdTree<f64, 3>,
    /// Tree item -> point index.
    tree_to_point: Vec<u32>,
    params: PatchParams,
}

impl<'a> KnnIndex<'a> {
    /// Builds the index over `points` (only those with `usable[i]` when a mask is given).
    pub fn new(
        points: &'a [[f64; 3]],
        usable: Option<&'a [bool]>,
        params: PatchParams,
    ) -> Result<Self, KnnError> {
        if points.len() > u32::MAX as usize {
            return Err(KnnError::TooManyPoints(points.len()));
        }
        if let Some(m) = usable {
            if m.len() != points.len() {
                return Err(KnnError::MaskLength {
                    mask: m.len(),
                    points: points.len(),
                });
            }
        }
        let (coords, tree_to_point): (Vec<[f64; 3]>, Vec<u32>) = points
            .iter()
            .enumerate()
            .filter(|(i, _)| usable.is_none_or(|m| m[*i]))
            .map(|(i, p)| (*p, i as u32))
            .unzip();
        let needed = params.k + 1;
        if coords.len() < needed {
            return Err(KnnError::TooFewPoints {
                usable: coords.len(),
                needed,
            });
        }
        let tree = ImmutableKdTree::<f64, 3>::new_from_slice(&coords)
            .map_err(|e| KnnError::Tree(format!("{e:?}")))?;
        Ok(KnnIndex {
            points,
            usable,
            tree,
            tree_to_point,
            params,
        })
    }

    pub fn params(&self) -> PatchParams {
        self.params
    }

    /// Number of points of the slice the index was built over (usable or not).
    pub fn points_len(&self) -> usize {
        self.points.len()
    }

    /// Number of points in the tree.
    pub fn len(&self) -> usize {
        self.tree_to_point.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tree_to_point.is_empty()
    }

    /// The `K` nearest other usable points of point `i` as `(squared distance, index)`, sorted
    /// by distance then index; written into `out` (cleared first).
    pub fn neighbours_into(&self, i: u32, out: &mut Vec<(f64, u32)>) {
        self.nearest_into(i, self.params.k, out);
    }

    /// The `k` nearest other usable points of point `i` (fewer when the tree holds fewer),
    /// sorted by distance then index, as in [`KnnIndex::neighbours_into`].
    pub fn nearest_into(&self, i: u32, k: usize, out: &mut Vec<(f64, u32)>) {
        let k = k.max(1);
        let n_tree = self.tree_to_point.len();
        let p = self.points[i as usize];
        let mut n_query = (k + 1 + EXTRA).min(n_tree);
        loop {
            out.clear();
            let res = self
                .tree
                .query(&p)
                .nearest_n::<SquaredEuclidean<f64>>(NonZeroUsize::new(n_query).expect("n > 0"))
                .execute();
            let mut far = f64::NEG_INFINITY;
            for r in &res {
                let j = self.tree_to_point[r.item as usize];
                let q = self.points[j as usize];
                let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
                let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                far = far.max(d2);
                if j != i {
                    out.push((d2, j));
                }
            }
            out.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let complete = n_query >= n_tree;
            // Accept when every point at the K-th distance is certainly inside the result set:
            // something strictly (with margin for kiddo's own rounding) farther was returned.
            if complete || (out.len() > k && far > out[k - 1].0 * (1.0 + 1e-9)) {
                out.truncate(k);
                return;
            }
            n_query = (n_query * 2).min(n_tree);
        }
    }

    /// Patches for the points `range` (indices into the point slice).
    pub fn patches_range(&self, range: Range<usize>) -> Result<Patches, KnnError> {
        if range.end > self.points.len() {
            return Err(KnnError::CentreOutOfRange(range.end as u32));
        }
        let centres: Vec<u32> = (range.start as u32..range.end as u32).collect();
        self.patches(&centres)
    }

    /// Patches for the given centre points, in the given order (skipping unusable centres and
    /// centres with d0 == 0, which are listed in `skipped`).
    pub fn patches(&self, centres: &[u32]) -> Result<Patches, KnnError> {
        if let Some(&c) = centres.iter().find(|&&c| c as usize >= self.points.len()) {
            return Err(KnnError::CentreOutOfRange(c));
        }
        let parts: Vec<Patches> = centres
            .par_chunks(CHUNK)
            .map(|chunk| self.patch_chunk(chunk))
            .collect();
        let mut out = Patches {
            k: self.params.k,
            ..Default::default()
        };
        let n = centres.len();
        let k = self.params.k;
        out.centre.reserve(n);
        out.idx.reserve(n * k);
        out.rows_f32.reserve(n * k * 3);
        out.rows_f64.reserve(n * k);
        out.d0.reserve(n);
        for p in parts {
            out.append(p);
        }
        Ok(out)
    }

    fn patch_chunk(&self, centres: &[u32]) -> Patches {
        let k = self.params.k;
        let n = centres.len();
        let mut out = Patches {
            k,
            centre: Vec::with_capacity(n),
            idx: Vec::with_capacity(n * k),
            rows_f32: Vec::with_capacity(n * k * 3),
            rows_f64: Vec::with_capacity(n * k),
            d0: Vec::with_capacity(n),
            skipped: Vec::new(),
        };
        let mut nb = Vec::with_capacity(k + 1 + EXTRA);
        for &i in centres {
            if self.usable.is_some_and(|m| !m[i as usize]) {
                out.skipped.push(i);
                continue;
            }
            self.neighbours_into(i, &mut nb);
            let d0 = nb[0].0.sqrt();
            if !(d0 > 0.0 && d0.is_finite()) {
                out.skipped.push(i);
                continue;
            }
            let p = self.points[i as usize];
            let scale = self.params.eta0 / d0;
            out.centre.push(i);
            out.d0.push(d0);
            let start = out.rows_f64.len();
            for &(_, j) in &nb {
                let q = self.points[j as usize];
                let x = [
                    (q[0] - p[0]) * scale,
                    (q[1] - p[1]) * scale,
                    (q[2] - p[2]) * scale,
                ];
                out.idx.push(j);
                out.rows_f64.push(x);
            }
            // Into the patch's canonical frame (docs/model-contract.md).
            let rows = &mut out.rows_f64[start..];
            let frame = canonical_frame(rows);
            for x in rows.iter_mut() {
                *x = rotate(&frame, *x);
                out.rows_f32.extend(x.iter().map(|&v| v as f32));
            }
        }
        out
    }
}
