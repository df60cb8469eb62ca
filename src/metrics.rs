//! Quality metrics for `circmesh eval` (as in CircNet and Neural Dual Contouring).
//!
//! Both meshes are mapped into one frame: centred on the *reference's* bounding-box centre and
//! divided by the *reference's* bbox diagonal (so the reference has diagonal 1 and the
//! evaluated mesh is not rescaled to hide a size error). Each is sampled area-uniformly with
//! the same seed (so a mesh compared with itself gives exactly CD1 = 0, F1 = 1); every sample
//! carries its face normal. See [`SurfaceMetrics`] for the definitions.

mod checks;
mod compare;
mod sample;

pub use checks::{mesh_checks, MeshChecks};
pub use compare::{
    compare_samples, edge_mask, SurfaceMetrics, EDGE_MAX_DOT, EDGE_RADIUS, EF_THRESHOLD,
    F_THRESHOLD,
};
pub use sample::{reference_frame, sample_surface, write_samples_npy, Samples};

use crate::mesh::Mesh;
use serde::Serialize;
use std::fmt;

pub const DEFAULT_SAMPLES: usize = 100_000;
pub const DEFAULT_SEED: u64 = 2024;
/// Beyond this, memory (48 bytes a sample, twice) rather than precision becomes the issue.
pub const MAX_SAMPLES: usize = 10_000_000;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    #[error("{which} mesh has no faces with non-zero area")]
    NoArea { which: &'static str },
    #[error("reference mesh's bounding box has diagonal {diagonal}; cannot normalise")]
    DegenerateReference { diagonal: f64 },
    #[error("{which} mesh: face {face} refers to vertex {index}, but there are {vertices}")]
    BadIndex {
        which: &'static str,
        face: usize,
        index: u32,
        vertices: usize,
    },
    #[error("the number of samples must be between 1 and {MAX_SAMPLES}")]
    SampleCount,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EvalOptions {
    /// Samples drawn on each mesh.
    pub samples: usize,
    pub seed: u64,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            samples: DEFAULT_SAMPLES,
            seed: DEFAULT_SEED,
        }
    }
}

/// Everything `circmesh eval` reports; `--json` serialises this (NaN and missing values as null).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    pub samples: usize,
    pub seed: u64,
    #[serde(flatten)]
    pub surface: SurfaceMetrics,
    /// Topology of the evaluated mesh.
    pub mesh: MeshChecks,
    /// Explanations for values that could not be computed.
    pub notes: Vec<String>,
}

/// Samples both meshes in the reference's frame.
pub fn sample_pair(
    pred: &Mesh,
    reference: &Mesh,
    opts: &EvalOptions,
) -> Result<(Samples, Samples), MetricsError> {
    if opts.samples == 0 || opts.samples > MAX_SAMPLES {
        return Err(MetricsError::SampleCount);
    }
    let frame = reference_frame(reference)?;
    let ref_samples = sample_surface(reference, "reference", &frame, opts.samples, opts.seed)?;
    let pred_samples = sample_surface(pred, "evaluated", &frame, opts.samples, opts.seed)?;
    Ok((pred_samples, ref_samples))
}

/// Builds the report from samples already drawn (see [`sample_pair`]).
pub fn report_from_samples(
    pred: &Mesh,
    pred_samples: &Samples,
    ref_samples: &Samples,
    opts: &EvalOptions,
) -> EvalReport {
    let surface = compare_samples(pred_samples, ref_samples);
    let mut notes = Vec::new();
    for (count, which) in [
        (surface.edge_samples_pred, "evaluated"),
        (surface.edge_samples_ref, "reference"),
    ] {
        if count == 0 {
            notes.push(format!(
                "ECD1/EF1 undefined: the {which} mesh has no edge samples (no sharp features)"
            ));
        }
    }
    EvalReport {
        samples: opts.samples,
        seed: opts.seed,
        surface,
        mesh: mesh_checks(pred),
        notes,
    }
}

/// Compares the evaluated mesh `pred` with `reference`.
pub fn evaluate(
    pred: &Mesh,
    reference: &Mesh,
    opts: &EvalOptions,
) -> Result<EvalReport, MetricsError> {
    let (pred_samples, ref_samples) = sample_pair(pred, reference, opts)?;
    Ok(report_from_samples(pred, &pred_samples, &ref_samples, opts))
}

fn opt(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        _ => "n/a".to_string(),
    }
}

impl fmt::Display for EvalReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = &self.surface;
        writeln!(f, "{:<24}{}", "samples per mesh", self.samples)?;
        writeln!(f, "{:<24}{}", "CD1 (x100)", opt(Some(s.cd1), 4))?;
        writeln!(f, "{:<24}{}", "CD2 (x1e5)", opt(Some(s.cd2), 4))?;
        writeln!(
            f,
            "{:<24}{} (precision {}, recall {})",
            format!("F1 @{F_THRESHOLD}"),
            opt(Some(s.f1), 4),
            opt(Some(s.precision), 4),
            opt(Some(s.recall), 4)
        )?;
        writeln!(f, "{:<24}{}", "NC", opt(Some(s.nc), 4))?;
        writeln!(f, "{:<24}{}", "NR (degrees)", opt(Some(s.nr), 3))?;
        writeln!(f, "{:<24}{}", "ECD1 (x100)", opt(s.ecd1, 4))?;
        writeln!(f, "{:<24}{}", format!("EF1 @{EF_THRESHOLD}"), opt(s.ef1, 4))?;
        writeln!(
            f,
            "{:<24}{} evaluated, {} reference",
            "edge samples", s.edge_samples_pred, s.edge_samples_ref
        )?;
        write!(f, "{}", self.mesh)?;
        for note in &self.notes {
            write!(f, "\nnote: {note}")?;
        }
        Ok(())
    }
}
