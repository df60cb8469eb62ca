//! GPU detector backend: the stages of `detect::cpu` as WGSL compute kernels (`shaders/`) on
//! wgpu. Weights are uploaded once; patches go through in chunks sized to the adapter's
//! storage-binding limit. Per chunk: one submission runs encode → dense ×3 → star_conv →
//! dense ×2 → cell_logits → select; the host reads the selection count; a second submission
//! runs offsets (selected cells only) and decode, and only the selected cells, their offsets
//! and decoded triangles come back (never the logits, unless asked for).
//!
//! Parity with the CPU backend: floats agree to f32 rounding; the selection is the same set
//! except for logits within rounding of the threshold; decoding runs in f32 on the GPU and every
//! centre whose f32 decision is within a margin of a tie, of `fit_tol` or of the degeneracy
//! bound is redone on the host in f64 with the CPU twin (`decode::decode_patch`), so decoding a
//! given set of offsets gives exactly the CPU twin's triangles.
//!
//! Errors: a lost device or a failed allocation comes back as a [`GpuError`] whose
//! [`GpuError::is_device_fault`] is true (`detect::fallback` then finishes the run on the CPU).
//!
//! Testing hook: [`GpuOptions::fault_after_chunks`], or the environment variable
//! `CIRCMESH_GPU_FAULT_AFTER=N` read once in [`GpuDetector::new`] when the option is unset,
//! runs the first `N` chunks normally and then loses the device on purpose (`wgpu`'s
//! `Device::destroy`) just before the next chunk's submission, so that it and every later call
//! fail with a device-lost error as after a real loss. Unset, it costs one branch per chunk.

use std::ops::Range;

use rayon::prelude::*;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use super::{
    check_call, logit_threshold, sigmoid, DetectError, DetectOptions, Detections, Detector,
    Selected,
};
use crate::detect::decode::decode_patch;
use crate::gpu::{bind, bytes_of, AdapterSummary, GpuContext, GpuError};
use crate::knn::Patches;
use crate::mesh::Candidate;
use crate::model::{Dense, Model};

/// Stage names, in dispatch order of the timestamp slots.
pub const STAGES: &[&str] = &[
    "encode",
    "dense",
    "star_conv",
    "cell_logits",
    "select",
    "offsets",
    "decode",
];
/// Stage of each pass slot (encode, 3 point layers, star, 2 global layers, logits, select,
/// offsets, decode).
const SLOT_STAGE: [usize; 11] = [0, 1, 1, 1, 2, 1, 1, 3, 4, 5, 6];
const N_SLOTS: usize = 11;
const SLOT_SELECT: usize = 8;
const SLOT_OFFSETS: usize = 9;
const SLOT_DECODE: usize = 10;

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
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpuOptions {
    /// Patches per chunk, capped by the adapter's storage-binding limit; 0 = automatic:
    /// [`SOFTWARE_CHUNK`] on software adapters, [`HARDWARE_CHUNK`] on real GPUs (which need
    /// large dispatches to fill their cores).
    pub chunk_patches: usize,
    /// Collect per-stage GPU times with timestamp queries when the adapter supports them.
    pub timestamps: bool,
    /// Margin on the decode error `e` below which an f32 decision is redone in f64.
    pub decode_margin: f32,
    /// Lowers the workgroups-per-dimension limit past which dispatches go 2D (0: the
    /// adapter's limit, normally 65,535); tests set it small to exercise the 2D path.
    pub max_workgroups_per_dim: u32,
    /// Testing hook: lose the device after this many chunks (see the module docs); `None`
    /// reads `CIRCMESH_GPU_FAULT_AFTER`.
    pub fault_after_chunks: Option<u64>,
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions {
            chunk_patches: 0,
            timestamps: true,
            decode_margin: 3e-5,
            max_workgroups_per_dim: 0,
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
    pub selected: Vec<Selected>,
    /// Their offsets, `selected.len() * S * 3`.
    pub offsets: Vec<f32>,
    /// Raw GPU decode per (selection, slot): `(u, v, status)` (see [`status`]).
    pub decode: Vec<(u32, u32, u32)>,
}

struct DenseBuf {
    w: wgpu::Buffer,
    b: wgpu::Buffer,
    n_in: usize,
    n_out: usize,
    n_pad: usize,
}

struct Pipes {
    encode: wgpu::ComputePipeline,
    dense: wgpu::ComputePipeline,
    star: wgpu::ComputePipeline,
    logits: wgpu::ComputePipeline,
    select: wgpu::ComputePipeline,
    offsets: wgpu::ComputePipeline,
    decode: wgpu::ComputePipeline,
}

struct Weights {
    point: Vec<DenseBuf>,
    star: DenseBuf,
    global: Vec<DenseBuf>,
    logit: DenseBuf,
    /// `head.offset.w` as `[T][G][S4]` vec4.
    offset_w: wgpu::Buffer,
    offset_b: wgpu::Buffer,
    anchors: wgpu::Buffer,
}

/// Buffers sized for one chunk, plus the growable selection buffers.
struct State {
    rows: wgpu::Buffer,
    pe: wgpu::Buffer,
    ha: wgpu::Buffer,
    hb: wgpu::Buffer,
    s: wgpu::Buffer,
    za: wgpu::Buffer,
    zb: wgpu::Buffer,
    logits: wgpu::Buffer,
    count: wgpu::Buffer,
    /// Selection capacity (entries).
    cap: usize,
    keys: wgpu::Buffer,
    vals: wgpu::Buffer,
    offs: wgpu::Buffer,
    tris: wgpu::Buffer,
    params: Vec<wgpu::Buffer>,
    small: wgpu::Buffer,
    big: wgpu::Buffer,
    queries: Option<(wgpu::QuerySet, wgpu::Buffer, wgpu::Buffer)>,
    stats: GpuStats,
    stage_ns: [f64; 7],
    /// Chunks submitted so far (for the fault-injection hook).
    submitted: u64,
}

/// What one chunk returns, in (patch, cell) order.
#[derive(Default)]
struct ChunkOut {
    selected: Vec<Selected>,
    offsets: Vec<f32>,
    /// `(u, v, status)` per (selection, slot), when decoded.
    decode: Vec<(u32, u32, u32)>,
    logits: Vec<f32>,
    dump: Option<StageDump>,
}

#[derive(Clone, Copy)]
struct Want {
    decode: bool,
    logits: bool,
    dump: bool,
}

/// The wgpu backend.
pub struct GpuDetector {
    model: Arc<Model>,
    ctx: GpuContext,
    pipes: Pipes,
    w: Weights,
    opts: GpuOptions,
    chunk: usize,
    /// Testing hook: lose the device after this many chunks.
    fault_after: Option<u64>,
    state: Mutex<State>,
}

/// Column padding of dense weights: a multiple of the dense kernel's 16-column block.
fn pad16(n: usize) -> usize {
    n.div_ceil(16) * 16
}

fn upload_dense(ctx: &GpuContext, d: &Dense, label: &str) -> DenseBuf {
    let n_pad = pad16(d.n_out);
    let mut w = vec![0f32; d.n_in * n_pad];
    for i in 0..d.n_in {
        w[i * n_pad..i * n_pad + d.n_out].copy_from_slice(&d.w[i * d.n_out..(i + 1) * d.n_out]);
    }
    let mut b = vec![0f32; n_pad];
    b[..d.n_out].copy_from_slice(&d.b);
    DenseBuf {
        w: ctx.storage_init(label, bytes_of(&w)),
        b: ctx.storage_init(label, bytes_of(&b)),
        n_in: d.n_in,
        n_out: d.n_out,
        n_pad,
    }
}

fn f32_bits(v: f32) -> u32 {
    v.to_bits()
}

fn read_f32(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

fn read_u32(b: &[u8]) -> Vec<u32> {
    b.chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

fn read_u64(b: &[u8]) -> Vec<u64> {
    b.chunks_exact(8)
        .map(|c| u64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
        .collect()
}

impl GpuDetector {
    /// Creates the device (best adapter: hardware first, software such as lavapipe last),
    /// compiles the pipelines and uploads the weights.
    pub fn new(model: impl Into<Arc<Model>>, opts: GpuOptions) -> Result<GpuDetector, GpuError> {
        let model = model.into();
        let ctx = GpuContext::new(opts.timestamps)?;
        let cfg = &model.config;
        let w = &model.weights;
        let (k, t_cells, s3) = (cfg.k, cfg.n_cells(), cfg.s * 3);
        if k > 65535 {
            return Err(GpuError::Unsupported(format!("K = {k} > 65535")));
        }
        if s3 > 16 {
            return Err(GpuError::Unsupported(format!("S = {} > 5", cfg.s)));
        }
        if w.point.is_empty() || w.global.is_empty() {
            return Err(GpuError::Unsupported("empty MLP".into()));
        }
        let c = w.star.n_in;
        let cb = w.star.n_out;
        let g = w.offset.n_in;
        let beta = cfg.widths.star_beta;
        if cb != c * beta || w.point.last().map(|l| l.n_out) != Some(c) {
            return Err(GpuError::Unsupported("star widths".into()));
        }

        let pipes = Pipes {
            encode: ctx.pipeline("encode")?,
            dense: ctx.pipeline("dense")?,
            star: ctx.pipeline("star_conv")?,
            // cell_logits is the dense kernel with relu = 0 (same maths as the CPU twin).
            logits: ctx.pipeline("dense")?,
            select: ctx.pipeline("select")?,
            offsets: ctx.pipeline("offsets")?,
            decode: ctx.pipeline("decode")?,
        };

        // Offsets transposed per cell: [T][G][S4 * 4], zero-padded columns.
        let s4 = s3.div_ceil(4);
        let mut ow = vec![0f32; t_cells * g * s4 * 4];
        for t in 0..t_cells {
            for i in 0..g {
                for col in 0..s3 {
                    ow[(t * g + i) * s4 * 4 + col] = w.offset.at(i, t * s3 + col);
                }
            }
        }
        let mut anchors = Vec::with_capacity(t_cells * 3);
        for t in 0..t_cells {
            anchors.extend(model.anchors.centre(t).iter().map(|&v| v as f32));
        }
        let wb = Weights {
            point: w
                .point
                .iter()
                .map(|d| upload_dense(&ctx, d, "point"))
                .collect(),
            star: upload_dense(&ctx, &w.star, "star"),
            global: w
                .global
                .iter()
                .map(|d| upload_dense(&ctx, d, "global"))
                .collect(),
            logit: upload_dense(&ctx, &w.logit, "logit"),
            offset_w: ctx.storage_init("offset.w", bytes_of(&ow)),
            offset_b: ctx.storage_init("offset.b", bytes_of(&w.offset.b)),
            anchors: ctx.storage_init("anchors", bytes_of(&anchors)),
        };

        // Chunk size: every buffer bound whole must fit one storage binding.
        let h_w = w.point.iter().map(|l| l.n_out).max().unwrap_or(1);
        let z_w = w.global.iter().map(|l| l.n_out).max().unwrap_or(1);
        let per_patch = [
            k * cfg.pe_width(),
            k * h_w,
            k * 3,
            cb,
            z_w,
            t_cells,
            t_cells * s3,
            t_cells * cfg.s * 2,
        ]
        .into_iter()
        .max()
        .unwrap_or(1) as u64
            * 4;
        let by_limit = (ctx.max_binding() / per_patch).max(1) as usize;
        let want = match opts.chunk_patches {
            0 if ctx.adapter.is_hardware() => HARDWARE_CHUNK,
            0 => SOFTWARE_CHUNK,
            n => n,
        };
        let chunk = want.clamp(1, by_limit);

        let n = chunk as u64;
        let cap = (chunk * 16).max(256);
        let params = (0..N_SLOTS)
            .map(|_| ctx.uniform("params", 64))
            .collect::<Vec<_>>();
        let queries = ctx.timestamps.then(|| {
            let qs = ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("stage times"),
                ty: wgpu::QueryType::Timestamp,
                count: 2 * N_SLOTS as u32,
            });
            let resolve = ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("ts resolve"),
                size: (2 * N_SLOTS * 8) as u64,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            let staging = ctx.staging("ts staging", (2 * N_SLOTS * 8) as u64);
            (qs, resolve, staging)
        });
        let state = State {
            rows: ctx.storage("rows", n * k as u64 * 12),
            pe: ctx.storage("pe", n * (k * cfg.pe_width()) as u64 * 4),
            ha: ctx.storage("ha", n * (k * h_w) as u64 * 4),
            hb: ctx.storage("hb", n * (k * h_w) as u64 * 4),
            s: ctx.storage("s", n * cb as u64 * 4),
            za: ctx.storage("za", n * z_w as u64 * 4),
            zb: ctx.storage("zb", n * z_w as u64 * 4),
            logits: ctx.storage("logits", n * t_cells as u64 * 4),
            count: ctx.storage("count", 16),
            cap,
            keys: ctx.storage("keys", cap as u64 * 4),
            vals: ctx.storage("vals", cap as u64 * 4),
            offs: ctx.storage("offs", (cap * s3) as u64 * 4),
            tris: ctx.storage("tris", (cap * cfg.s * 2) as u64 * 4),
            params,
            small: ctx.staging("count staging", 16),
            big: ctx.staging("readback", 1 << 16),
            queries,
            stats: GpuStats::default(),
            stage_ns: [0.0; 7],
            submitted: 0,
        };
        ctx.wait()?;
        let fault_after = opts.fault_after_chunks.or_else(|| {
            std::env::var("CIRCMESH_GPU_FAULT_AFTER")
                .ok()
                .and_then(|v| v.trim().parse().ok())
        });
        Ok(GpuDetector {
            model,
            ctx,
            pipes,
            w: wb,
            opts,
            chunk,
            fault_after,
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
            st.stage_ns = [0.0; 7];
        }
    }

    fn lock(&self) -> Result<std::sync::MutexGuard<'_, State>, GpuError> {
        self.state
            .lock()
            .map_err(|_| GpuError::Device("detector state poisoned by a panic".into()))
    }

    /// Detect and decode on the GPU: the triangle candidates of a batch of patches, in the
    /// order of `detect::candidates` (patch, cell, offset slot). Only selected cells and their
    /// triangles are read back.
    pub fn candidates(
        &self,
        patches: &Patches,
        threshold: f32,
    ) -> Result<Vec<Candidate>, DetectError> {
        let opts = DetectOptions::new(threshold);
        check_call(&self.model, patches, &opts)?;
        let lt = logit_threshold(threshold);
        let want = Want {
            decode: true,
            logits: false,
            dump: false,
        };
        let t0 = Instant::now();
        let mut st = self.lock().map_err(be)?;
        let mut out = Vec::new();
        let fit_tol = self.model.config.decode.fit_tol;
        let s = self.model.config.s;
        for start in (0..patches.len()).step_by(self.chunk) {
            let range = start..(start + self.chunk).min(patches.len());
            let ch = self
                .run_chunk(&mut st, patches, range, lt, want)
                .map_err(be)?;
            // Host side in parallel: map rows to point indices, redo flagged centres in f64.
            let anchors = &self.model.anchors;
            let redone: usize = ch
                .decode
                .iter()
                .filter(|d| d.2 & status::UNCERTAIN != 0)
                .count();
            let found: Vec<Candidate> = ch
                .selected
                .par_iter()
                .enumerate()
                .with_min_len(256)
                .flat_map_iter(|(n, sel)| {
                    let (ch, p) = (&ch, sel.patch as usize);
                    (0..s).filter_map(move |j| {
                        let (u, v, stt) = ch.decode[n * s + j];
                        let tri = if stt & status::UNCERTAIN != 0 {
                            let o = &ch.offsets[(n * s + j) * 3..(n * s + j) * 3 + 3];
                            let c = anchors.decode(sel.cell as usize, [o[0], o[1], o[2]]);
                            decode_patch(patches, p, c, fit_tol).ok()
                        } else if stt == status::ACCEPT {
                            let nb = patches.neighbours(p);
                            let (a, b) = (nb[u as usize], nb[v as usize]);
                            (a != b).then_some([patches.centre[p], a, b])
                        } else {
                            None
                        };
                        tri.map(|tri| Candidate {
                            tri,
                            confidence: sel.confidence,
                        })
                    })
                })
                .collect();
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

    fn write_params(&self, st: &State, slot: usize, words: &[u32]) {
        let mut w = [0u32; 16];
        w[..words.len()].copy_from_slice(words);
        self.ctx.queue.write_buffer(
            &st.params[slot],
            0,
            bytes_of(&w[..words.len().next_multiple_of(4)]),
        );
    }

    #[allow(clippy::too_many_arguments)]
    fn pass(
        &self,
        enc: &mut wgpu::CommandEncoder,
        st: &State,
        slot: usize,
        pipe: &wgpu::ComputePipeline,
        bufs: &[&wgpu::Buffer],
        threads: u64,
    ) {
        let bg = bind(&self.ctx, pipe, bufs);
        let tw = st
            .queries
            .as_ref()
            .map(|(q, _, _)| wgpu::ComputePassTimestampWrites {
                query_set: q,
                beginning_of_pass_write_index: Some(2 * slot as u32),
                end_of_pass_write_index: Some(2 * slot as u32 + 1),
            });
        let mut p = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some(STAGES[SLOT_STAGE[slot]]),
            timestamp_writes: tw,
        });
        p.set_pipeline(pipe);
        p.set_bind_group(0, &bg, &[]);
        let limit = match self.opts.max_workgroups_per_dim {
            0 => u32::MAX,
            l => l,
        };
        let (x, y) = self.ctx.grid_limited(threads, limit);
        p.dispatch_workgroups(x, y, 1);
    }

    /// Resolves the timestamps of `slots` into the start of the staging buffer.
    fn resolve_times(&self, enc: &mut wgpu::CommandEncoder, st: &State, slots: Range<usize>) {
        if let Some((q, resolve, staging)) = &st.queries {
            let n = 2 * slots.len() as u32;
            enc.resolve_query_set(q, 2 * slots.start as u32..2 * slots.end as u32, resolve, 0);
            enc.copy_buffer_to_buffer(resolve, 0, staging, 0, n as u64 * 8);
        }
    }

    /// Adds the timestamps of `slots` (read after the submission completed).
    fn collect_times(&self, st: &mut State, slots: Range<usize>) -> Result<(), GpuError> {
        let Some((_, _, staging)) = &st.queries else {
            return Ok(());
        };
        let ticks = self
            .ctx
            .read(staging, (2 * slots.len() * 8) as u64, read_u64)?;
        let period = self.ctx.queue.get_timestamp_period() as f64;
        for (i, slot) in slots.enumerate() {
            let (a, b) = (ticks[2 * i], ticks[2 * i + 1]);
            if b > a {
                st.stage_ns[SLOT_STAGE[slot]] += (b - a) as f64 * period;
            }
        }
        Ok(())
    }

    fn dump_copy(
        &self,
        enc: &mut wgpu::CommandEncoder,
        dumps: &mut Vec<(wgpu::Buffer, u64)>,
        src: &wgpu::Buffer,
        floats: usize,
    ) {
        let bytes = (floats * 4) as u64;
        let b = self.ctx.staging("dump", bytes);
        if bytes > 0 {
            enc.copy_buffer_to_buffer(src, 0, &b, 0, bytes);
        }
        dumps.push((b, bytes));
    }

    fn grow_selection(&self, st: &mut State, need: usize) {
        let cfg = &self.model.config;
        // Never past a whole chunk's cells: that bound is what the chunk size was fitted to.
        let cap = need
            .next_power_of_two()
            .min(self.chunk * cfg.n_cells())
            .max(need);
        st.cap = cap;
        st.keys = self.ctx.storage("keys", cap as u64 * 4);
        st.vals = self.ctx.storage("vals", cap as u64 * 4);
        st.offs = self.ctx.storage("offs", (cap * cfg.s * 3) as u64 * 4);
        st.tris = self.ctx.storage("tris", (cap * cfg.s * 2) as u64 * 4);
    }

    fn run_select(&self, enc: &mut wgpu::CommandEncoder, st: &State, np: usize, lt: f32) {
        let t_cells = self.model.config.n_cells();
        enc.clear_buffer(&st.count, 0, None);
        self.write_params(
            st,
            SLOT_SELECT,
            &[(np * t_cells) as u32, st.cap as u32, f32_bits(lt)],
        );
        self.pass(
            enc,
            st,
            SLOT_SELECT,
            &self.pipes.select,
            &[
                &st.params[SLOT_SELECT],
                &st.logits,
                &st.count,
                &st.keys,
                &st.vals,
            ],
            (np * t_cells) as u64,
        );
        enc.copy_buffer_to_buffer(&st.count, 0, &st.small, 0, 16);
    }

    /// The fault-injection hook (module docs): loses the device once `fault_after` chunks
    /// went through.
    fn inject_fault(&self, st: &mut State) {
        if let Some(n) = self.fault_after {
            if st.submitted == n {
                self.ctx.lose_device(&format!(
                    "injected fault before chunk {} (CIRCMESH_GPU_FAULT_AFTER={n} testing hook)",
                    n + 1
                ));
            }
        }
        st.submitted += 1;
    }

    fn read_count(&self, st: &State) -> Result<usize, GpuError> {
        Ok(self.ctx.read(&st.small, 16, read_u32)?[0] as usize)
    }

    fn run_chunk(
        &self,
        st: &mut State,
        patches: &Patches,
        range: Range<usize>,
        lt: f32,
        want: Want,
    ) -> Result<ChunkOut, GpuError> {
        let m = &*self.model;
        let cfg = &m.config;
        let (k, t_cells, s, levels) = (cfg.k, cfg.n_cells(), cfg.s, cfg.pe_levels);
        let s3 = s * 3;
        let np = range.len();
        let base = range.start as u32;
        let mut out = ChunkOut::default();
        if np == 0 {
            return Ok(out);
        }
        let rows = np * k;
        let dev = &self.ctx.device;
        self.ctx
            .queue
            .write_buffer(&st.rows, 0, bytes_of(patches.input(range.clone())));

        let mut enc = dev.create_command_encoder(&Default::default());
        let mut dumps: Vec<(wgpu::Buffer, u64)> = Vec::new();

        // encode
        let pw = cfg.pe_width();
        self.write_params(st, 0, &[rows as u32, levels as u32, pw as u32]);
        self.pass(
            &mut enc,
            st,
            0,
            &self.pipes.encode,
            &[&st.params[0], &st.rows, &st.pe],
            (rows * 3) as u64,
        );
        if want.dump {
            self.dump_copy(&mut enc, &mut dumps, &st.pe, rows * pw);
        }

        // point MLP: pe -> ha -> hb -> ha ...
        let mut src = &st.pe;
        for (i, layer) in self.w.point.iter().enumerate() {
            let dst = if i % 2 == 0 { &st.ha } else { &st.hb };
            self.dense(&mut enc, st, 1 + i, layer, src, dst, rows, true);
            if want.dump {
                self.dump_copy(&mut enc, &mut dumps, dst, rows * layer.n_out);
            }
            src = dst;
        }
        let h = src;

        // star conv
        let sw = &self.w.star;
        self.write_params(
            st,
            4,
            &[
                np as u32,
                k as u32,
                sw.n_in as u32,
                sw.n_out as u32,
                sw.n_pad as u32,
                cfg.widths.star_beta as u32,
            ],
        );
        self.pass(
            &mut enc,
            st,
            4,
            &self.pipes.star,
            &[&st.params[4], h, &sw.w, &sw.b, &st.s],
            (np.div_ceil(8) * (sw.n_pad / 8)) as u64,
        );
        if want.dump {
            self.dump_copy(&mut enc, &mut dumps, &st.s, np * sw.n_out);
        }

        // global MLP: s -> za -> zb ...
        let mut src = &st.s;
        for (i, layer) in self.w.global.iter().enumerate() {
            let dst = if i % 2 == 0 { &st.za } else { &st.zb };
            self.dense(&mut enc, st, 5 + i, layer, src, dst, np, true);
            if want.dump {
                self.dump_copy(&mut enc, &mut dumps, dst, np * layer.n_out);
            }
            src = dst;
        }
        let z = src;
        let z_is_a = std::ptr::eq(z, &st.za);

        // cell logits
        let lw = &self.w.logit;
        self.write_params(
            st,
            7,
            &[
                np as u32,
                lw.n_in as u32,
                lw.n_out as u32,
                lw.n_pad as u32,
                0,
            ],
        );
        self.pass(
            &mut enc,
            st,
            7,
            &self.pipes.logits,
            &[&st.params[7], z, &lw.w, &lw.b, &st.logits],
            (np.div_ceil(8) * (lw.n_pad / 16)) as u64,
        );
        if want.logits {
            self.dump_copy(&mut enc, &mut dumps, &st.logits, np * t_cells);
        }

        // select
        self.run_select(&mut enc, st, np, lt);
        self.resolve_times(&mut enc, st, 0..SLOT_SELECT + 1);
        self.inject_fault(st);
        self.ctx.queue.submit([enc.finish()]);
        let mut count = self.read_count(st)?;
        self.collect_times(st, 0..SLOT_SELECT + 1)?;
        if count > st.cap {
            self.grow_selection(st, count);
            let mut enc = dev.create_command_encoder(&Default::default());
            self.run_select(&mut enc, st, np, lt);
            self.resolve_times(&mut enc, st, SLOT_SELECT..SLOT_SELECT + 1);
            self.ctx.queue.submit([enc.finish()]);
            count = self.read_count(st)?;
            self.collect_times(st, SLOT_SELECT..SLOT_SELECT + 1)?;
            if count > st.cap {
                return Err(GpuError::Device(format!(
                    "selection overflow: {count} > {}",
                    st.cap
                )));
            }
        }

        // Intermediate dumps (and logits) are ready now.
        let mut dumped: Vec<Vec<f32>> = Vec::with_capacity(dumps.len());
        for (b, bytes) in &dumps {
            dumped.push(self.ctx.read(b, *bytes, read_f32)?);
        }
        if want.logits {
            out.logits = dumped.pop().unwrap_or_default();
        }
        if want.dump {
            let mut it = dumped.into_iter();
            let mut d = StageDump {
                pe: it.next().unwrap_or_default(),
                ..Default::default()
            };
            for _ in 0..self.w.point.len() {
                d.point.push(it.next().unwrap_or_default());
            }
            d.star = it.next().unwrap_or_default();
            for _ in 0..self.w.global.len() {
                d.global.push(it.next().unwrap_or_default());
            }
            out.dump = Some(d);
        }

        st.stats.patches += np as u64;
        st.stats.chunks += 1;
        st.stats.selected += count as u64;
        if count == 0 {
            return Ok(out);
        }

        // offsets (+ decode) for the selected cells only
        let zbuf = if z_is_a { &st.za } else { &st.zb };
        let g = self.w.global.last().map(|l| l.n_out).unwrap_or(0);
        let mut enc = dev.create_command_encoder(&Default::default());
        self.write_params(
            st,
            SLOT_OFFSETS,
            &[
                count as u32,
                g as u32,
                s3 as u32,
                t_cells as u32,
                s3.div_ceil(4) as u32,
            ],
        );
        self.pass(
            &mut enc,
            st,
            SLOT_OFFSETS,
            &self.pipes.offsets,
            &[
                &st.params[SLOT_OFFSETS],
                zbuf,
                &st.keys,
                &self.w.offset_w,
                &self.w.offset_b,
                &st.offs,
            ],
            count as u64,
        );
        if want.decode {
            let a = &m.anchors;
            self.write_params(
                st,
                SLOT_DECODE,
                &[
                    count as u32,
                    s as u32,
                    k as u32,
                    t_cells as u32,
                    f32_bits(cfg.decode.fit_tol as f32),
                    f32_bits(self.opts.decode_margin),
                    f32_bits(a.d_rho as f32),
                    f32_bits(a.d_theta as f32),
                    f32_bits(a.d_phi as f32),
                ],
            );
            self.pass(
                &mut enc,
                st,
                SLOT_DECODE,
                &self.pipes.decode,
                &[
                    &st.params[SLOT_DECODE],
                    &st.rows,
                    &st.keys,
                    &st.offs,
                    &self.w.anchors,
                    &st.tris,
                ],
                (count * s) as u64,
            );
        }
        // Read back keys, logits, offsets, triangles.
        let sizes = [
            count * 4,
            count * 4,
            count * s3 * 4,
            if want.decode { count * s * 8 } else { 0 },
        ];
        let total: usize = sizes.iter().sum();
        if (st.big.size() as usize) < total {
            st.big = self
                .ctx
                .staging("readback", (total as u64).next_power_of_two());
        }
        let srcs = [&st.keys, &st.vals, &st.offs, &st.tris];
        let mut at = 0u64;
        for (b, &n) in srcs.iter().zip(&sizes) {
            if n > 0 {
                enc.copy_buffer_to_buffer(b, 0, &st.big, at, n as u64);
            }
            at += n as u64;
        }
        let slots = if want.decode {
            SLOT_OFFSETS..SLOT_DECODE + 1
        } else {
            SLOT_OFFSETS..SLOT_OFFSETS + 1
        };
        self.resolve_times(&mut enc, st, slots.clone());
        self.ctx.queue.submit([enc.finish()]);
        let (keys, vals, offs, tris) = self.ctx.read(&st.big, total as u64, |b| {
            let (k_, rest) = b.split_at(sizes[0]);
            let (v_, rest) = rest.split_at(sizes[1]);
            let (o_, t_) = rest.split_at(sizes[2]);
            (read_u32(k_), read_f32(v_), read_f32(o_), read_u32(t_))
        })?;
        self.collect_times(st, slots)?;

        // Sort by key = (patch, cell): the CPU backend's order.
        let mut order: Vec<u32> = (0..count as u32).collect();
        order.par_sort_unstable_by_key(|&i| keys[i as usize]);
        out.selected.reserve(count);
        out.offsets.reserve(count * s3);
        for &i in &order {
            let i = i as usize;
            let key = keys[i] as usize;
            out.selected.push(Selected {
                patch: base + (key / t_cells) as u32,
                cell: (key % t_cells) as u32,
                logit: vals[i],
                confidence: sigmoid(vals[i]),
            });
            out.offsets.extend_from_slice(&offs[i * s3..(i + 1) * s3]);
            if want.decode {
                for j in 0..s {
                    let q = i * s + j;
                    let uv = tris[2 * q];
                    out.decode.push((uv & 0xffff, uv >> 16, tris[2 * q + 1]));
                }
            }
        }
        if want.decode {
            st.stats.decoded += (count * s) as u64;
        }
        Ok(out)
    }

    #[allow(clippy::too_many_arguments)]
    fn dense(
        &self,
        enc: &mut wgpu::CommandEncoder,
        st: &State,
        slot: usize,
        layer: &DenseBuf,
        src: &wgpu::Buffer,
        dst: &wgpu::Buffer,
        m: usize,
        relu: bool,
    ) {
        self.write_params(
            st,
            slot,
            &[
                m as u32,
                layer.n_in as u32,
                layer.n_out as u32,
                layer.n_pad as u32,
                relu as u32,
            ],
        );
        self.pass(
            enc,
            st,
            slot,
            &self.pipes.dense,
            &[&st.params[slot], src, &layer.w, &layer.b, dst],
            (m.div_ceil(8) * (layer.n_pad / 16)) as u64,
        );
    }
}

fn be(e: GpuError) -> DetectError {
    DetectError::Gpu(e)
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
        let mut st = self.lock().map_err(be)?;
        let mut det = Detections {
            s: self.model.config.s,
            logits: opts.keep_logits.then(Vec::new),
            ..Default::default()
        };
        for start in (0..patches.len()).step_by(self.chunk) {
            let range = start..(start + self.chunk).min(patches.len());
            let ch = self
                .run_chunk(&mut st, patches, range, lt, want)
                .map_err(be)?;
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
