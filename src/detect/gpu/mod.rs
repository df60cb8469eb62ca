//! GPU detector backend: the stages of `detect::cpu` as WGSL compute kernels (`shaders/`) on
//! wgpu. Weights are uploaded once; patches go through in chunks sized to the adapter's
//! storage-binding limit. Per chunk: one submission runs encode → dense per point layer →
//! star_conv → dense per global layer → cell_logits → select; the host reads the selection
//! count; a second submission runs offsets (selected cells only) and decode, and only the
//! selected cells, their offsets and decoded triangles come back (never the logits, unless
//! asked for).
//!
//! Layout, one file per concern:
//! - `device.rs`: adapter choice, limits, [`probe`], the device with captured errors.
//! - `params.rs`: each kernel's `#[repr(C)]` `Params` and buffers, declared once (checked
//!   against the WGSL by the `gpu_shaders` integration test).
//! - `buffers.rs`: compiled kernels, uploaded weights, the per-chunk working buffers.
//! - `passes.rs`: the pass order derived from the model's depth; recording one pass.
//! - `chunk.rs`: one chunk's passes, submissions and read-back.
//!
//! Parity with the CPU backend: floats agree to f32 rounding; the selection is the same set
//! except for logits within rounding of the threshold; decoding runs in f32 on the GPU and every
//! centre whose f32 decision is within a margin of a tie (the candidate rows' ranking, two
//! pairs' centre distances), of `centre_tol`, of the emptiness bound or of a near-degenerate
//! pair is redone on the host in f64 with the CPU twin (`decode::decode_patch`), so decoding a
//! given set of offsets gives exactly the CPU twin's triangles.
//!
//! Errors: a lost device or a failed allocation comes back as a [`GpuError`] whose
//! [`GpuError::is_device_fault`] is true (`detect::fallback` then finishes the run on the CPU).
//! Nothing here reads the environment: test hooks and the shader directory are
//! [`GpuOptions`] fields (the CLI maps its environment variables onto them).

mod buffers;
mod chunk;
mod device;
pub mod params;
mod passes;

use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;

use super::{check_call, logit_threshold, DetectError, DetectOptions, Detections, Detector};
use crate::knn::Patches;
use crate::mesh::Candidate;
use crate::model::Model;
pub use buffers::SHADERS;
use buffers::{ChunkBuffers, Kernels, Weights};
use chunk::Want;
use device::GpuContext;
pub use device::{probe, AdapterSummary, GpuError, WORKGROUP};
use passes::PassSlots;
pub use wgpu;

/// Stage names, the order of [`GpuStats::stage_seconds`].
pub const STAGES: &[&str] = &[
    "encode",
    "dense",
    "star_conv",
    "cell_logits",
    "select",
    "offsets",
    "decode",
];

/// Decode status codes written by `shaders/decode.wgsl`.
pub mod status {
    pub const ACCEPT: u32 = 0;
    pub const ZERO_RADIUS: u32 = 2;
    pub const BAD_FIT: u32 = 3;
    pub const DEGENERATE: u32 = 4;
    /// Flag: redo in f64 on the host.
    pub const UNCERTAIN: u32 = 16;
}

/// Automatic chunk size on software adapters (lavapipe): keeps buffers near 100 MB.
pub const SOFTWARE_CHUNK: usize = 2048;
/// Automatic chunk size on hardware GPUs.
pub const HARDWARE_CHUNK: usize = 32768;

/// Options of the GPU backend.
#[derive(Debug, Clone, PartialEq)]
pub struct GpuOptions {
    /// Patches per chunk, capped by the adapter's storage-binding limit; 0 = automatic:
    /// [`SOFTWARE_CHUNK`] on software adapters, [`HARDWARE_CHUNK`] on real GPUs (which need
    /// large dispatches to fill their cores).
    pub chunk_patches: usize,
    /// Collect per-stage GPU times with timestamp queries when the adapter supports them.
    pub timestamps: bool,
    /// Relative margin on the decode's comparisons below which an f32 decision is redone in f64.
    pub decode_margin: f32,
    /// Lowers the workgroups-per-dimension limit past which dispatches go 2D (0: the
    /// adapter's limit, normally 65,535); tests set it small to exercise the 2D path.
    pub max_workgroups_per_dim: u32,
    /// Kernel development: a directory whose `<kernel>.wgsl` files replace the embedded
    /// sources of those kernels (others stay embedded), so a kernel can be edited without a
    /// rebuild. The CLI sets it from `CIRCMESH_SHADER_DIR`.
    pub shader_dir: Option<PathBuf>,
    /// Testing hook: run this many chunks normally, then lose the device on purpose
    /// (`wgpu::Device::destroy`) just before the next chunk's submission, so that it and every
    /// later call fail with a device-lost error as after a real loss. `None` costs one branch
    /// per chunk. The CLI sets it from `CIRCMESH_GPU_FAULT_AFTER`.
    #[doc(hidden)]
    pub fault_after_chunks: Option<u64>,
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions {
            chunk_patches: 0,
            timestamps: true,
            decode_margin: 1e-4,
            max_workgroups_per_dim: 0,
            shader_dir: None,
            fault_after_chunks: None,
        }
    }
}

/// Accumulated statistics of a [`GpuDetector`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GpuStats {
    /// Patches processed.
    pub patches: u64,
    /// Chunks (two submissions each).
    pub chunks: u64,
    /// Selected cells.
    pub selected: u64,
    /// Centres decoded on the GPU.
    pub decoded: u64,
    /// Centres the GPU flagged as near a tie and the host redid in f64.
    pub redone_f64: u64,
    /// Wall-clock seconds spent in detection calls (upload, GPU, readback, sorting).
    pub wall_seconds: f64,
    /// GPU seconds per stage (names in [`STAGES`]), from timestamp queries; `None` when the
    /// adapter has no timestamp queries.
    pub stage_seconds: Option<Vec<(&'static str, f64)>>,
}

impl GpuStats {
    /// Total GPU seconds over all stages (timestamps only).
    pub fn gpu_seconds(&self) -> Option<f64> {
        self.stage_seconds
            .as_ref()
            .map(|v| v.iter().map(|(_, s)| s).sum())
    }

    /// One line per stage: seconds and share of the GPU time.
    pub fn stage_table(&self) -> String {
        match &self.stage_seconds {
            None => "per-stage GPU times: timestamp queries not supported by this adapter".into(),
            Some(v) => {
                let total: f64 = v.iter().map(|(_, s)| s).sum::<f64>().max(1e-12);
                let mut out = String::new();
                for (n, s) in v {
                    out.push_str(&format!(
                        "  {n:<12} {:>9.4} s  {:>5.1}%\n",
                        s,
                        100.0 * s / total
                    ));
                }
                out.push_str(&format!("  {:<12} {:>9.4} s", "total", total));
                out
            }
        }
    }
}

/// Intermediate outputs of every stage for one chunk (parity tests and diagnostics).
#[derive(Debug, Clone, Default)]
pub struct StageDump {
    /// `[rows, 3 + 6L]`.
    pub pe: Vec<f32>,
    /// Outputs of the point MLP layers.
    pub point: Vec<Vec<f32>>,
    /// Star convolution `[np, C*beta]`.
    pub star: Vec<f32>,
    /// Outputs of the global MLP layers.
    pub global: Vec<Vec<f32>>,
    /// `[np, T]`.
    pub logits: Vec<f32>,
    /// Selected cells sorted by (patch, cell), with GPU logits.
    pub selected: Vec<super::Selected>,
    /// Their offsets, `selected.len() * S * 3`.
    pub offsets: Vec<f32>,
    /// Raw GPU decode per (selection, slot): `(u, v, status)` (see [`status`]).
    pub decode: Vec<(u32, u32, u32)>,
}

/// What a detection call changes: the working buffers and the counters.
struct RunState {
    bufs: ChunkBuffers,
    stats: GpuStats,
    /// GPU nanoseconds per stage of [`STAGES`].
    stage_ns: [f64; STAGES.len()],
    /// Chunks submitted so far (for the fault-injection hook).
    submitted: u64,
}

/// The wgpu backend.
pub struct GpuDetector {
    model: Arc<Model>,
    ctx: GpuContext,
    kernels: Kernels,
    weights: Weights,
    opts: GpuOptions,
    chunk: usize,
    slots: PassSlots,
    state: Mutex<RunState>,
}

/// What the kernels cannot run: they index neighbours in 16 bits and hold at most 16 offset
/// columns per cell, and the star convolution reads the last point layer.
fn check_supported(model: &Model) -> Result<(), GpuError> {
    let cfg = &model.config;
    let w = &model.weights;
    if cfg.k > 65535 {
        return Err(GpuError::Unsupported(format!("K = {} > 65535", cfg.k)));
    }
    if cfg.s * 3 > 16 {
        return Err(GpuError::Unsupported(format!("S = {} > 5", cfg.s)));
    }
    if w.point.is_empty() || w.global.is_empty() {
        return Err(GpuError::Unsupported("empty MLP".into()));
    }
    let c = w.star.n_in;
    if w.star.n_out != c * cfg.widths.star_beta || w.point.last().map(|l| l.n_out) != Some(c) {
        return Err(GpuError::Unsupported("star widths".into()));
    }
    Ok(())
}

impl GpuDetector {
    /// Creates the device (best adapter: hardware first, software such as lavapipe last),
    /// compiles the pipelines and uploads the weights.
    pub fn new(model: impl Into<Arc<Model>>, opts: GpuOptions) -> Result<GpuDetector, GpuError> {
        let model = model.into();
        let ctx = GpuContext::new(opts.timestamps)?;
        check_supported(&model)?;
        let kernels = Kernels::compile(&ctx, opts.shader_dir.as_deref())?;
        let weights = Weights::upload(&ctx, &model);
        let chunk = buffers::chunk_patches(&ctx, &model, &opts);
        let slots = PassSlots::new(model.weights.point.len(), model.weights.global.len());
        let bufs = ChunkBuffers::new(&ctx, &model, chunk, &slots);
        ctx.wait()?;
        let state = RunState {
            bufs,
            stats: GpuStats::default(),
            stage_ns: [0.0; STAGES.len()],
            submitted: 0,
        };
        Ok(GpuDetector {
            model,
            ctx,
            kernels,
            weights,
            opts,
            chunk,
            slots,
            state: Mutex::new(state),
        })
    }

    /// The adapter this detector runs on.
    pub fn adapter(&self) -> &AdapterSummary {
        &self.ctx.adapter
    }

    /// Patches per chunk actually used.
    pub fn chunk_patches(&self) -> usize {
        self.chunk
    }

    /// Whether per-stage timestamps are collected.
    pub fn has_timestamps(&self) -> bool {
        self.ctx.timestamps
    }

    /// Statistics accumulated since creation (or the last [`GpuDetector::reset_stats`]).
    pub fn stats(&self) -> GpuStats {
        match self.state.lock() {
            Ok(st) => {
                let mut s = st.stats.clone();
                if self.ctx.timestamps {
                    s.stage_seconds = Some(
                        STAGES
                            .iter()
                            .zip(st.stage_ns)
                            .map(|(n, ns)| (*n, ns * 1e-9))
                            .collect(),
                    );
                }
                s
            }
            Err(_) => GpuStats::default(),
        }
    }

    pub fn reset_stats(&self) {
        if let Ok(mut st) = self.state.lock() {
            st.stats = GpuStats::default();
            st.stage_ns = [0.0; STAGES.len()];
        }
    }

    fn lock(&self) -> Result<MutexGuard<'_, RunState>, GpuError> {
        self.state
            .lock()
            .map_err(|_| GpuError::Device("detector state poisoned by a panic".into()))
    }

    /// The chunks of a batch of `n` patches.
    fn chunks(&self, n: usize) -> impl Iterator<Item = std::ops::Range<usize>> {
        let chunk = self.chunk;
        (0..n).step_by(chunk).map(move |s| s..(s + chunk).min(n))
    }

    /// Detect and decode on the GPU: the triangle candidates of a batch of patches, in the
    /// order of `detect::candidates` (patch, cell, offset slot). Only selected cells and their
    /// triangles are read back.
    pub fn candidates(
        &self,
        patches: &Patches,
        threshold: f32,
    ) -> Result<Vec<Candidate>, DetectError> {
        check_call(&self.model, patches, &DetectOptions::new(threshold))?;
        let lt = logit_threshold(threshold);
        let want = Want {
            decode: true,
            logits: false,
            dump: false,
        };
        let t0 = Instant::now();
        let mut st = self.lock()?;
        let mut out = Vec::new();
        for range in self.chunks(patches.len()) {
            let ch = self.run_chunk(&mut st, patches, range, lt, want)?;
            let (found, redone) = ch.candidates(&self.model, patches);
            out.extend(found);
            st.stats.redone_f64 += redone as u64;
        }
        st.stats.wall_seconds += t0.elapsed().as_secs_f64();
        Ok(out)
    }

    /// Runs the first chunk of `patches` and returns every stage's output (tests, diagnostics).
    pub fn debug_stages(&self, patches: &Patches, threshold: f32) -> Result<StageDump, GpuError> {
        let lt = logit_threshold(threshold);
        let mut st = self.lock()?;
        let range = 0..patches.len().min(self.chunk);
        let want = Want {
            decode: true,
            logits: true,
            dump: true,
        };
        let ch = self.run_chunk(&mut st, patches, range, lt, want)?;
        let mut d = ch.dump.unwrap_or_default();
        d.logits = ch.logits;
        d.selected = ch.selected;
        d.offsets = ch.offsets;
        d.decode = ch.decode;
        Ok(d)
    }
}

impl Detector for GpuDetector {
    fn name(&self) -> &str {
        "gpu"
    }

    fn model(&self) -> &Model {
        &self.model
    }

    fn detect(&self, patches: &Patches, opts: &DetectOptions) -> Result<Detections, DetectError> {
        check_call(&self.model, patches, opts)?;
        let lt = logit_threshold(opts.threshold);
        let want = Want {
            decode: false,
            logits: opts.keep_logits,
            dump: false,
        };
        let t0 = Instant::now();
        let mut st = self.lock()?;
        let mut det = Detections {
            s: self.model.config.s,
            logits: opts.keep_logits.then(Vec::new),
            ..Default::default()
        };
        for range in self.chunks(patches.len()) {
            let ch = self.run_chunk(&mut st, patches, range, lt, want)?;
            det.selected.extend_from_slice(&ch.selected);
            det.offsets.extend_from_slice(&ch.offsets);
            if let Some(l) = det.logits.as_mut() {
                l.extend_from_slice(&ch.logits);
            }
        }
        st.stats.wall_seconds += t0.elapsed().as_secs_f64();
        Ok(det)
    }

    fn candidates(&self, patches: &Patches, threshold: f32) -> Result<Vec<Candidate>, DetectError> {
        GpuDetector::candidates(self, patches, threshold)
    }
}
