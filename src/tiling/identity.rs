//! Identity of a tiled run, for `--resume` and for catching an input that changes under a
//! running job: a BLAKE3 digest of the points as read (every coordinate's bits, in input
//! order, computed while a pass streams them), of the model (configuration and every weight)
//! and of every option that changes the result.

use super::options::TileOptions;
use crate::detect::Detector;
use crate::model::Model;
use crate::pipeline::{MeshError, MeshOptions};
use std::path::Path;

/// Digest of a stream of points, fed chunk by chunk.
#[derive(Clone, Default)]
pub struct PointDigest {
    hasher: blake3::Hasher,
    points: u64,
}

impl PointDigest {
    pub fn of(points: &[[f64; 3]]) -> PointDigest {
        let mut d = PointDigest::default();
        d.update(points);
        d
    }

    pub fn update(&mut self, chunk: &[[f64; 3]]) {
        // the coordinates' bits in native byte order: the digest only compares runs on one
        // machine (a state directory is not portable across byte orders anyway)
        self.hasher.update(bytemuck::cast_slice(chunk));
        self.points += chunk.len() as u64;
    }

    pub fn points(&self) -> u64 {
        self.points
    }

    /// Point count and digest, in hex.
    pub fn summary(&self) -> String {
        format!("{} {}", self.points, self.hasher.finalize().to_hex())
    }
}

impl PartialEq for PointDigest {
    fn eq(&self, other: &Self) -> bool {
        self.points == other.points && self.hasher.finalize() == other.hasher.finalize()
    }
}

/// Digest of a model: its configuration, opset and every weight.
pub fn model_digest(m: &Model) -> blake3::Hash {
    let mut h = blake3::Hasher::new();
    h.update(format!("{:?} {}", m.config, m.opset).as_bytes());
    let w = &m.weights;
    let dense = w
        .point
        .iter()
        .chain([&w.star])
        .chain(&w.global)
        .chain([&w.logit, &w.offset]);
    let mut floats: Vec<&[f32]> = vec![&w.pe_freq];
    for d in dense {
        h.update(&(d.n_in as u64).to_le_bytes());
        h.update(&(d.n_out as u64).to_le_bytes());
        floats.push(&d.w);
        floats.push(&d.b);
    }
    for f in floats {
        h.update(&(f.len() as u64).to_le_bytes());
        for x in f {
            h.update(&x.to_bits().to_le_bytes());
        }
    }
    h.finalize()
}

/// The key a `--resume` must match: the input's points, the model and every option that
/// changes the result.
pub(crate) fn run_key(
    input: &PointDigest,
    detector: &dyn Detector,
    opts: &MeshOptions,
    topts: &TileOptions,
) -> String {
    run_key_of(&input.summary(), detector, opts, topts)
}

/// [`run_key`] from the points' [`PointDigest::summary`] (as a run directory stores it).
pub(crate) fn run_key_of(
    points: &str,
    detector: &dyn Detector,
    opts: &MeshOptions,
    topts: &TileOptions,
) -> String {
    // every option that changes a tile's detections or faces: a saved detection of another
    // scope would otherwise be reused by a resumed run
    let text = format!(
        "points {} model {} threshold {:?} second_chance {:?} assemble {:?} drop_invalid {} \
         drop_outliers {} tile_points {} detect {:?}",
        points,
        model_digest(detector.model()).to_hex(),
        opts.threshold,
        opts.second_chance,
        opts.assemble,
        opts.drop_invalid,
        opts.drop_outliers,
        topts.tile_points,
        opts.detect,
    );
    blake3::hash(text.as_bytes()).to_hex().to_string()
}

/// Fails, in one line, when a later pass over `input` read other points than the first pass.
pub(crate) fn check_unchanged(
    input: &Path,
    first: &PointDigest,
    again: &PointDigest,
) -> Result<(), MeshError> {
    if first == again {
        return Ok(());
    }
    Err(MeshError::Input(crate::io::InputError::Changed {
        path: input.to_path_buf(),
        before: first.points(),
        after: again.points(),
    }))
}

/// [`check_unchanged`] against a stored [`PointDigest::summary`] of `points` points.
pub(crate) fn check_unchanged_summary(
    input: &Path,
    (summary, points): (&str, u64),
    again: &PointDigest,
) -> Result<(), MeshError> {
    if again.summary() == summary {
        return Ok(());
    }
    Err(MeshError::Input(crate::io::InputError::Changed {
        path: input.to_path_buf(),
        before: points,
        after: again.points(),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::CpuDetector;
    use crate::model::shipped::shipped_model;
    use crate::pipeline::DetectScope;

    #[test]
    fn runs_of_another_detect_scope_have_another_key() {
        let det = CpuDetector::new(shipped_model().unwrap());
        let topts = TileOptions::default();
        let key = |detect| {
            let opts = MeshOptions {
                detect,
                ..MeshOptions::default()
            };
            run_key_of("100 points", &det, &opts, &topts)
        };
        assert_ne!(key(DetectScope::All), key(DetectScope::Needed));
        assert_eq!(key(DetectScope::All), key(DetectScope::All));
    }
}
