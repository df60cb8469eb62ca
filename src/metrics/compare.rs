//! Sample-to-sample comparisons: Chamfer distances, F-score, normal consistency, and the same
//! distances restricted to edge samples (sharp features).

use super::sample::Samples;
use glam::DVec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use serde::Serialize;

/// F-score distance threshold (normalised units).
pub const F_THRESHOLD: f64 = 0.003;
/// Edge samples: another sample of the same mesh within this radius...
pub const EDGE_RADIUS: f64 = 0.004;
/// ...whose normal makes |n·n'| below this.
pub const EDGE_MAX_DOT: f64 = 0.2;
/// Edge F-score threshold.
pub const EF_THRESHOLD: f64 = 0.005;

/// Surface metrics between two sample sets in the same normalised frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SurfaceMetrics {
    /// (mean pred→ref distance + mean ref→pred distance) × 100.
    pub cd1: f64,
    /// Same with squared distances, × 1e5.
    pub cd2: f64,
    /// Harmonic mean of precision and recall at [`F_THRESHOLD`], in [0, 1].
    pub f1: f64,
    /// Share of pred samples within the threshold of a ref sample.
    pub precision: f64,
    /// Share of ref samples within the threshold of a pred sample.
    pub recall: f64,
    /// Mean |n·n'| over nearest samples, both directions averaged.
    pub nc: f64,
    /// Mean angle arccos(|n·n'|) in degrees, both directions averaged.
    pub nr: f64,
    /// CD1 on edge samples only; `None` when either mesh has no edge samples.
    pub ecd1: Option<f64>,
    /// F-score at [`EF_THRESHOLD`] on edge samples only; `None` as for `ecd1`.
    pub ef1: Option<f64>,
    pub edge_samples_pred: usize,
    pub edge_samples_ref: usize,
}

struct Tree {
    tree: ImmutableKdTree<f64, 3>,
}

impl Tree {
    /// `None` for an empty set, where no query has an answer.
    fn new(points: &[[f64; 3]]) -> Option<Tree> {
        if points.is_empty() {
            return None;
        }
        ImmutableKdTree::new_from_slice(points)
            .ok()
            .map(|tree| Tree { tree })
    }

    /// (distance, index) of the nearest tree point for each query.
    fn nearest(&self, queries: &[[f64; 3]]) -> Vec<(f64, usize)> {
        queries
            .par_iter()
            .map(|q| {
                let r = self
                    .tree
                    .query(q)
                    .nearest_one::<SquaredEuclidean<f64>>()
                    .execute();
                (r.distance.sqrt(), r.item as usize)
            })
            .collect()
    }
}

/// |n·n'| of two unit normals as the samples store them.
fn abs_dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    DVec3::from_array(a).dot(DVec3::from_array(b)).abs()
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        sum / n as f64
    }
}

fn f_score(precision: f64, recall: f64) -> f64 {
    if precision + recall > 0.0 {
        2.0 * precision * recall / (precision + recall)
    } else {
        0.0
    }
}

/// One direction of a comparison: nearest distances and normal agreement.
struct OneWay {
    dist: Vec<f64>,
    abs_dot: Vec<f64>,
}

fn one_way(from: &Samples, to: &Samples, to_tree: &Tree) -> OneWay {
    let nn = to_tree.nearest(&from.points);
    let abs_dot = nn
        .iter()
        .zip(&from.normals)
        .map(|(&(_, j), n)| abs_dot(*n, to.normals[j]).min(1.0))
        .collect();
    OneWay {
        dist: nn.into_iter().map(|(d, _)| d).collect(),
        abs_dot,
    }
}

fn share_within(dist: &[f64], threshold: f64) -> f64 {
    dist.iter().filter(|&&d| d < threshold).count() as f64 / dist.len().max(1) as f64
}

/// Marks samples that have another sample of the same set within [`EDGE_RADIUS`] whose normal
/// is nearly perpendicular (|n·n'| < [`EDGE_MAX_DOT`]).
pub fn edge_mask(samples: &Samples) -> Vec<bool> {
    let Some(tree) = Tree::new(&samples.points) else {
        return Vec::new();
    };
    samples
        .points
        .par_iter()
        .zip(&samples.normals)
        .enumerate()
        .map(|(i, (p, n))| {
            tree.tree
                .query(p)
                .within::<SquaredEuclidean<f64>>(EDGE_RADIUS * EDGE_RADIUS)
                .unsorted()
                .execute()
                .iter()
                .any(|r| {
                    r.item as usize != i
                        && abs_dot(*n, samples.normals[r.item as usize]) < EDGE_MAX_DOT
                })
        })
        .collect()
}

/// Compares predicted and reference samples (both non-empty, same frame).
pub fn compare_samples(pred: &Samples, reference: &Samples) -> SurfaceMetrics {
    let (Some(pred_tree), Some(ref_tree)) = (Tree::new(&pred.points), Tree::new(&reference.points))
    else {
        return SurfaceMetrics::undefined(0, 0);
    };
    let pr = one_way(pred, reference, &ref_tree);
    let rp = one_way(reference, pred, &pred_tree);
    let precision = share_within(&pr.dist, F_THRESHOLD);
    let recall = share_within(&rp.dist, F_THRESHOLD);
    let angle = |d: &f64| d.acos().to_degrees();
    let pred_edges = pred.subset(&edge_mask(pred));
    let ref_edges = reference.subset(&edge_mask(reference));
    let (ecd1, ef1) = edge_metrics(&pred_edges, &ref_edges);
    SurfaceMetrics {
        cd1: (mean(pr.dist.iter().copied()) + mean(rp.dist.iter().copied())) * 100.0,
        cd2: (mean(pr.dist.iter().map(|d| d * d)) + mean(rp.dist.iter().map(|d| d * d))) * 1e5,
        f1: f_score(precision, recall),
        precision,
        recall,
        nc: 0.5 * (mean(pr.abs_dot.iter().copied()) + mean(rp.abs_dot.iter().copied())),
        nr: 0.5 * (mean(pr.abs_dot.iter().map(angle)) + mean(rp.abs_dot.iter().map(angle))),
        ecd1,
        ef1,
        edge_samples_pred: pred_edges.len(),
        edge_samples_ref: ref_edges.len(),
    }
}

fn edge_metrics(pred: &Samples, reference: &Samples) -> (Option<f64>, Option<f64>) {
    let (Some(pred_tree), Some(ref_tree)) = (Tree::new(&pred.points), Tree::new(&reference.points))
    else {
        return (None, None);
    };
    let pr = one_way(pred, reference, &ref_tree);
    let rp = one_way(reference, pred, &pred_tree);
    let ecd1 = (mean(pr.dist.iter().copied()) + mean(rp.dist.iter().copied())) * 100.0;
    let ef1 = f_score(
        share_within(&pr.dist, EF_THRESHOLD),
        share_within(&rp.dist, EF_THRESHOLD),
    );
    (Some(ecd1), Some(ef1))
}

impl SurfaceMetrics {
    fn undefined(edge_samples_pred: usize, edge_samples_ref: usize) -> Self {
        SurfaceMetrics {
            cd1: f64::NAN,
            cd2: f64::NAN,
            f1: f64::NAN,
            precision: f64::NAN,
            recall: f64::NAN,
            nc: f64::NAN,
            nr: f64::NAN,
            ecd1: None,
            ef1: None,
            edge_samples_pred,
            edge_samples_ref,
        }
    }
}
