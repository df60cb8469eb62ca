//! GPU → CPU fallback: a [`Detector`] that runs a primary detector (the GPU backend) and, the
//! first time a call fails with a device fault (lost device, failed allocation:
//! [`DetectError::is_device_fault`]), reports it once through a warning callback, switches
//! permanently to a CPU detector of the same model (built then) and redoes the failed batch
//! on it. Every batch from the failed one on is therefore exactly what a CPU run gives; the
//! batches before it keep the GPU's results. Errors that are not device faults (bad
//! threshold, wrong K, validation errors) are returned as they are.
//!
//! The CLI wraps the GPU detector in this only for `--backend auto`; `--backend gpu` runs the
//! GPU detector bare, so a device fault fails the run.
//!
//! Testing hooks of the CLI (read by `main.rs`, cheap, compiled in every build):
//! - `CIRCMESH_GPU_FAULT_AFTER=N`: sets `GpuOptions::fault_after_chunks`, so the GPU detector
//!   loses its device on purpose after `N` chunks.
//! - `CIRCMESH_GPU_ALLOW_SOFTWARE=1`: the CLI's `--backend auto` also accepts a software
//!   adapter such as lavapipe (normally it uses hardware GPUs only), so that this fallback can
//!   be tested on machines without a GPU.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

use super::{CpuDetector, DetectError, DetectOptions, Detections, Detector, GpuDetector};
use crate::knn::Patches;
use crate::mesh::Candidate;
use crate::model::Model;

/// Warning sink of a [`FallbackDetector`]: gets one line (without a `warning:` prefix).
pub type WarnFn = Box<dyn Fn(&str) + Send + Sync>;

/// A primary detector (by default the GPU backend) with a CPU fallback on device faults.
pub struct FallbackDetector<P: Detector = GpuDetector> {
    primary: P,
    cpu: OnceLock<CpuDetector>,
    /// Set once a device fault switched the run to the CPU (never cleared).
    fell_back: AtomicBool,
    /// The fault that caused the switch.
    fault: OnceLock<String>,
    warn: WarnFn,
}

impl<P: Detector> FallbackDetector<P> {
    /// Wraps `primary`; `warn` is called once, with a line such as "GPU device lost: ...;
    /// continuing on the CPU backend", when the switch happens.
    pub fn new(primary: P, warn: impl Fn(&str) + Send + Sync + 'static) -> Self {
        FallbackDetector {
            primary,
            cpu: OnceLock::new(),
            fell_back: AtomicBool::new(false),
            fault: OnceLock::new(),
            warn: Box::new(warn),
        }
    }

    /// The primary detector (its statistics cover the work it did before any fault).
    pub fn primary(&self) -> &P {
        &self.primary
    }

    /// Whether a device fault switched the run to the CPU backend.
    pub fn fell_back(&self) -> bool {
        self.fell_back.load(Ordering::Acquire)
    }

    /// The device fault that switched the run to the CPU backend, if one did.
    pub fn fault(&self) -> Option<&str> {
        self.fault.get().map(String::as_str)
    }

    fn cpu(&self) -> &CpuDetector {
        self.cpu
            .get_or_init(|| CpuDetector::new(self.primary.model().clone()))
    }

    /// Runs `f` on the primary detector unless the run already fell back; on a device fault
    /// switches to the CPU (warning once, whichever thread saw the fault first) and runs `f`
    /// there.
    fn run<T>(
        &self,
        f: impl Fn(&dyn Detector) -> Result<T, DetectError>,
    ) -> Result<T, DetectError> {
        if !self.fell_back() {
            match f(&self.primary) {
                Err(e) if e.is_device_fault() => self.switch(&e),
                other => return other,
            }
        }
        f(self.cpu())
    }

    fn switch(&self, e: &DetectError) {
        let why = match e {
            DetectError::Gpu(g) => g.to_string(),
            other => other.to_string(),
        };
        // Build the CPU detector before other threads see the flag (they would build it too
        // otherwise; OnceLock makes that safe, this just avoids the wait).
        self.cpu();
        if self
            .fell_back
            .compare_exchange(false, true, Ordering::AcqRel, Ordering::Acquire)
            .is_ok()
        {
            let _ = self.fault.set(why.clone());
            (self.warn)(&format!(
                "{why}; continuing on the CPU backend for the remaining work"
            ));
        }
    }
}

impl<P: Detector> Detector for FallbackDetector<P> {
    /// The primary's name, or "cpu (after a GPU fault)" once the run fell back.
    fn name(&self) -> &str {
        if self.fell_back() {
            "cpu (after a GPU fault)"
        } else {
            self.primary.name()
        }
    }

    fn model(&self) -> &Model {
        self.primary.model()
    }

    fn detect(&self, patches: &Patches, opts: &DetectOptions) -> Result<Detections, DetectError> {
        self.run(|d| d.detect(patches, opts))
    }

    fn candidates(&self, patches: &Patches, threshold: f32) -> Result<Vec<Candidate>, DetectError> {
        self.run(|d| d.candidates(patches, threshold))
    }
}
