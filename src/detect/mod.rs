//! Detector backends.
//!
//! A [`Detector`] runs the network on a batch of [`Patches`] and returns the cells whose
//! probability exceeds the threshold, with their `S` offset triples (offsets are computed only
//! for those cells). [`candidates`] chains detection and decoding into triangle candidates.
//!
//! Stages (same names in the CPU backend and the WGSL kernels): `encode` → `dense` (point MLP)
//! → `star_conv` → `dense` (global MLP) → `cell_logits` → `select` → `offsets` → `decode`.

pub mod backend;
pub mod cpu;
pub mod decode;
pub mod fallback;
pub mod fused;
pub mod gpu;

pub use cpu::CpuDetector;
pub use fallback::FallbackDetector;
pub use gpu::{GpuDetector, GpuOptions};

use crate::knn::Patches;
use crate::mesh::Candidate;
use crate::model::Model;

/// One selected cell of one patch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selected {
    /// Patch index within the batch.
    pub patch: u32,
    /// Cell index `t`.
    pub cell: u32,
    /// The raw logit.
    pub logit: f32,
    /// `sigmoid(logit)`.
    pub confidence: f32,
}

/// Detector output for a batch of patches.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Detections {
    /// Offset triples per selected cell (`S`).
    pub s: usize,
    /// Selected cells, ordered by patch then cell.
    pub selected: Vec<Selected>,
    /// Offsets of the selected cells, `selected.len() * s * 3`, `(n*S + j)*3 + a` with `a` in
    /// (rho, theta, phi) order, in cell units.
    pub offsets: Vec<f32>,
    /// All cell logits `[n, T]`, when [`DetectOptions::keep_logits`] is set.
    pub logits: Option<Vec<f32>>,
}

impl Detections {
    /// Offset triple `j` of selection `n`.
    pub fn offset(&self, n: usize, j: usize) -> [f32; 3] {
        let o = &self.offsets[(n * self.s + j) * 3..(n * self.s + j) * 3 + 3];
        [o[0], o[1], o[2]]
    }
}

/// Options of one detection call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectOptions {
    /// A cell is selected when `sigmoid(logit) > threshold`.
    pub threshold: f32,
    /// Also return all logits (tests, diagnostics).
    pub keep_logits: bool,
}

impl DetectOptions {
    pub fn new(threshold: f32) -> Self {
        DetectOptions {
            threshold,
            keep_logits: false,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    #[error("patches have K = {got}, the model expects K = {expected}")]
    WrongK { got: usize, expected: usize },
    #[error("threshold {0} is not in (0, 1)")]
    BadThreshold(f32),
    #[error("detector backend failed: {0}")]
    Backend(String),
    #[error("GPU backend failed: {0}")]
    Gpu(#[from] gpu::GpuError),
}

impl DetectError {
    /// A lost GPU device or a failed GPU allocation ([`gpu::GpuError::is_device_fault`]):
    /// the batch may be redone on another backend.
    pub fn is_device_fault(&self) -> bool {
        matches!(self, DetectError::Gpu(e) if e.is_device_fault())
    }
}

/// A detector backend (CPU now; GPU/wgpu later with the same stages).
pub trait Detector: Send + Sync {
    /// Backend name for logs ("cpu", "gpu").
    fn name(&self) -> &str;
    /// The model the detector runs.
    fn model(&self) -> &Model;
    /// Runs the network on all patches of the batch.
    fn detect(&self, patches: &Patches, opts: &DetectOptions) -> Result<Detections, DetectError>;

    /// Detect + decode: the triangle candidates of a batch, in (patch, cell, offset slot)
    /// order. The default decodes [`Detector::detect`]'s output on the CPU; the GPU backend
    /// decodes on the device and reads back only triangles.
    fn candidates(&self, patches: &Patches, threshold: f32) -> Result<Vec<Candidate>, DetectError> {
        let det = self.detect(patches, &DetectOptions::new(threshold))?;
        let model = self.model();
        Ok(decode::decode_detections(
            patches,
            &det,
            &model.anchors,
            &decode::DecodeRule::from(&model.config.decode),
        ))
    }
}

/// Logit threshold equivalent to a probability threshold: `ln(t / (1 - t))`, as f32.
pub fn logit_threshold(threshold: f32) -> f32 {
    let t = threshold as f64;
    (t / (1.0 - t)).ln() as f32
}

/// `sigmoid(x)` computed in f64, returned as f32.
pub fn sigmoid(x: f32) -> f32 {
    (1.0 / (1.0 + (-(x as f64)).exp())) as f32
}

/// Checks common to all backends.
pub fn check_call(
    model: &Model,
    patches: &Patches,
    opts: &DetectOptions,
) -> Result<(), DetectError> {
    if !(opts.threshold > 0.0 && opts.threshold < 1.0) {
        return Err(DetectError::BadThreshold(opts.threshold));
    }
    if !patches.is_empty() && patches.k != model.config.k {
        return Err(DetectError::WrongK {
            got: patches.k,
            expected: model.config.k,
        });
    }
    Ok(())
}

/// Detect + decode: the triangle candidates of a batch of patches.
pub fn candidates(
    detector: &dyn Detector,
    patches: &Patches,
    threshold: f32,
) -> Result<Vec<Candidate>, DetectError> {
    detector.candidates(patches, threshold)
}
