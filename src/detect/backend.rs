//! Choosing the detector a run uses (`--backend auto|gpu|cpu`), kept concrete so that callers
//! can print backend statistics afterwards.

use super::gpu::{GpuDetector, GpuError, GpuOptions};
use super::{CpuDetector, Detector, FallbackDetector};
use crate::model::Model;

/// Which backend to use.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum BackendChoice {
    /// A real GPU when wgpu finds one, falling back to the CPU (with a warning) if it cannot be
    /// set up or if the device is lost or runs out of memory during the run; else the CPU.
    #[default]
    Auto,
    /// wgpu on any adapter, software ones included; a device fault fails the run.
    Gpu,
    /// The rayon backend.
    Cpu,
}

/// How [`Backend::new`] behaves besides the choice itself.
#[derive(Debug, Clone, Default)]
pub struct BackendOptions {
    /// Let `Auto` use a software adapter such as lavapipe (tests do; users get the CPU backend,
    /// which is faster than a software GPU).
    pub allow_software: bool,
    pub gpu: GpuOptions,
}

/// The detector of a run.
pub enum Backend {
    Cpu(CpuDetector),
    /// [`BackendChoice::Gpu`]: a device fault fails the run.
    Gpu(Box<GpuDetector>),
    /// [`BackendChoice::Auto`] on a GPU: a device fault moves the rest of the run to the CPU.
    AutoGpu(Box<FallbackDetector<GpuDetector>>),
}

impl Backend {
    /// Sets up the chosen backend. `warn` receives the one-line warnings of `Auto` (an
    /// unusable GPU, a fallback during the run); `note` a line on which backend was picked.
    pub fn new(
        choice: BackendChoice,
        model: Model,
        opts: &BackendOptions,
        warn: impl Fn(&str) + Send + Sync + 'static,
        note: impl Fn(&str),
    ) -> Result<Backend, GpuError> {
        match choice {
            BackendChoice::Cpu => Ok(Backend::Cpu(CpuDetector::new(model))),
            BackendChoice::Gpu => {
                GpuDetector::new(model, opts.gpu.clone()).map(|d| Backend::Gpu(Box::new(d)))
            }
            BackendChoice::Auto => {
                let usable = super::gpu::probe().filter(|a| a.is_hardware() || opts.allow_software);
                if let Some(adapter) = usable {
                    match GpuDetector::new(model.clone(), opts.gpu.clone()) {
                        Ok(d) => {
                            let d = FallbackDetector::new(d, warn);
                            return Ok(Backend::AutoGpu(Box::new(d)));
                        }
                        Err(e) => warn(&format!(
                            "GPU {} unusable ({e}); using the CPU backend",
                            adapter.name
                        )),
                    }
                }
                note("backend: cpu (no hardware GPU adapter)");
                Ok(Backend::Cpu(CpuDetector::new(model)))
            }
        }
    }

    pub fn detector(&self) -> &dyn Detector {
        match self {
            Backend::Cpu(d) => d,
            Backend::Gpu(d) => d.as_ref(),
            Backend::AutoGpu(d) => d.as_ref(),
        }
    }

    /// The GPU detector, when the run uses one (for its adapter and stage times).
    pub fn gpu(&self) -> Option<&GpuDetector> {
        match self {
            Backend::Cpu(_) => None,
            Backend::Gpu(d) => Some(d),
            Backend::AutoGpu(d) => Some(d.primary()),
        }
    }
}
