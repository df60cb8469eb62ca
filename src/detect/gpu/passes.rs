//! Recording the compute passes: the pass order derived from the model's depth ([`PassSlots`]:
//! which `Params` uniform and which pair of timestamp queries each pass uses), one recording
//! function per stage filling that kernel's typed parameters and buffers, the generic
//! [`GpuDetector::dispatch`] (write parameters, bind, dispatch a grid), and the collection of
//! the passes' GPU times. What is submitted when is `chunk.rs`.

use std::ops::Range;

use super::buffers::{ChunkBuffers, DenseWeights};
use super::chunk::Want;
use super::device::{pod_vec, GpuError};
use super::params::*;
use super::{GpuDetector, RunState, STAGES};

/// The passes of one chunk in dispatch order, derived from the model's depth: encode, one per
/// point layer, star_conv, one per global layer, cell_logits, select, offsets, decode. Each
/// slot owns a `Params` uniform and a (begin, end) timestamp pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct PassSlots {
    point_layers: usize,
    global_layers: usize,
}

impl PassSlots {
    pub const ENCODE: usize = 0;

    pub fn new(point_layers: usize, global_layers: usize) -> PassSlots {
        PassSlots {
            point_layers,
            global_layers,
        }
    }

    /// Slot of point layer `i`.
    pub fn point(&self, i: usize) -> usize {
        debug_assert!(i < self.point_layers);
        Self::ENCODE + 1 + i
    }
    pub fn star(&self) -> usize {
        Self::ENCODE + 1 + self.point_layers
    }
    /// Slot of global layer `i`.
    pub fn global(&self, i: usize) -> usize {
        debug_assert!(i < self.global_layers);
        self.star() + 1 + i
    }
    pub fn logits(&self) -> usize {
        self.star() + 1 + self.global_layers
    }
    pub fn select(&self) -> usize {
        self.logits() + 1
    }
    pub fn offsets(&self) -> usize {
        self.select() + 1
    }
    pub fn decode(&self) -> usize {
        self.offsets() + 1
    }
    /// Number of slots.
    pub fn count(&self) -> usize {
        self.decode() + 1
    }

    /// Index in [`STAGES`] of the stage that `slot` runs (both MLPs are `dense`).
    pub fn stage(&self, slot: usize) -> usize {
        let stage = |name| STAGES.iter().position(|s| *s == name).unwrap_or(0);
        match slot {
            Self::ENCODE => stage("encode"),
            s if s == self.star() => stage("star_conv"),
            s if s == self.logits() => stage("cell_logits"),
            s if s == self.select() => stage("select"),
            s if s == self.offsets() => stage("offsets"),
            s if s == self.decode() => stage("decode"),
            _ => stage("dense"),
        }
    }
}

impl GpuDetector {
    /// Records one pass in `slot`: writes `params` into the slot's uniform, binds it and
    /// `buffers` (bindings 0, 1..), and dispatches enough workgroups for `threads`
    /// invocations. The pipeline follows from the buffers' kernel, so parameters, buffers and
    /// pipeline cannot belong to different kernels.
    pub(super) fn dispatch<'a, B: KernelBuffers<'a>>(
        &self,
        enc: &mut wgpu::CommandEncoder,
        bufs: &'a ChunkBuffers,
        slot: usize,
        params: B::Params,
        buffers: B,
        threads: u64,
    ) {
        let kernel = self.kernels.get(<B::Params as KernelParams>::KERNEL);
        let uniform = &bufs.params[slot];
        self.ctx
            .queue
            .write_buffer(uniform, 0, bytemuck::bytes_of(&params));
        let mut bound = vec![uniform];
        bound.extend(buffers.in_binding_order());
        let group = kernel.bind(&self.ctx, &bound);
        let timestamp_writes = bufs
            .timestamps
            .as_ref()
            .map(|t| wgpu::ComputePassTimestampWrites {
                query_set: &t.set,
                beginning_of_pass_write_index: Some(2 * slot as u32),
                end_of_pass_write_index: Some(2 * slot as u32 + 1),
            });
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some(STAGES[self.slots.stage(slot)]),
            timestamp_writes,
        });
        pass.set_pipeline(&kernel.pipeline);
        pass.set_bind_group(0, &group, &[]);
        let (x, y) = self.ctx.grid(threads, self.opts.max_workgroups_per_dim);
        pass.dispatch_workgroups(x, y, 1);
    }

    /// Records the resolution of the timestamps of `slots` into the start of the staging
    /// buffer (read by [`GpuDetector::collect_times`] after the submission).
    pub(super) fn resolve_times(
        &self,
        enc: &mut wgpu::CommandEncoder,
        bufs: &ChunkBuffers,
        slots: Range<usize>,
    ) {
        if let Some(t) = &bufs.timestamps {
            let queries = 2 * slots.start as u32..2 * slots.end as u32;
            let bytes = (queries.len() * 8) as u64;
            enc.resolve_query_set(&t.set, queries, &t.resolve, 0);
            enc.copy_buffer_to_buffer(&t.resolve, 0, &t.staging, 0, bytes);
        }
    }

    /// Adds the GPU times of `slots` to their stages (after the submission that resolved them).
    pub(super) fn collect_times(
        &self,
        st: &mut RunState,
        slots: Range<usize>,
    ) -> Result<(), GpuError> {
        let Some(t) = &st.bufs.timestamps else {
            return Ok(());
        };
        let ticks: Vec<u64> = self
            .ctx
            .read(&t.staging, (2 * slots.len() * 8) as u64, pod_vec)?;
        let period = self.ctx.queue.get_timestamp_period() as f64;
        for (i, slot) in slots.enumerate() {
            let (begin, end) = (ticks[2 * i], ticks[2 * i + 1]);
            // A pass the driver did not time (or reordered) leaves end <= begin.
            if end > begin {
                st.stage_ns[self.slots.stage(slot)] += (end - begin) as f64 * period;
            }
        }
        Ok(())
    }
}

/// A device buffer's first `bytes` copied into a staging buffer, read after the submission.
pub(super) struct Staged(pub wgpu::Buffer, pub u64);

/// Staged copies of the network's stage outputs, recorded in the first submission.
#[derive(Default)]
pub(super) struct StagedOutputs {
    pub pe: Option<Staged>,
    pub point: Vec<Staged>,
    pub star: Option<Staged>,
    pub global: Vec<Staged>,
    pub logits: Option<Staged>,
}

/// Output buffer `i` of an MLP alternates between the two ping-pong buffers.
pub(super) fn ping_pong(pair: [&wgpu::Buffer; 2], layer: usize) -> &wgpu::Buffer {
    pair[layer % 2]
}

impl GpuDetector {
    /// Records encode, the point MLP, star_conv, the global MLP and cell_logits, with staged
    /// copies of the outputs `want` asks for.
    pub(super) fn record_network(
        &self,
        enc: &mut wgpu::CommandEncoder,
        b: &ChunkBuffers,
        np: usize,
        want: Want,
    ) -> StagedOutputs {
        let cfg = &self.model.config;
        let w = &self.weights;
        let rows = np * cfg.k;
        let mut staged = StagedOutputs::default();
        self.record_encode(enc, b, rows);
        if want.dump {
            staged.pe = Some(self.stage(enc, &b.pe, rows * cfg.pe_width()));
        }

        let point_dumps = want.dump.then_some(&mut staged.point);
        let point_slot = |i| self.slots.point(i);
        let h = self.record_mlp(
            enc,
            b,
            &w.point,
            &b.pe,
            [&b.ha, &b.hb],
            rows,
            point_slot,
            point_dumps,
        );

        self.record_star_conv(enc, b, h, np);
        if want.dump {
            staged.star = Some(self.stage(enc, &b.s, np * w.star.n_out));
        }

        let global_dumps = want.dump.then_some(&mut staged.global);
        let global_slot = |i| self.slots.global(i);
        let z = self.record_mlp(
            enc,
            b,
            &w.global,
            &b.s,
            [&b.za, &b.zb],
            np,
            global_slot,
            global_dumps,
        );

        // The cell logits are a dense layer without ReLU (the CPU twin's maths).
        self.record_dense(
            enc,
            b,
            self.slots.logits(),
            &w.logit,
            z,
            &b.logits,
            np,
            false,
        );
        if want.logits {
            staged.logits = Some(self.stage(enc, &b.logits, np * self.model.config.n_cells()));
        }
        staged
    }

    fn record_encode(&self, enc: &mut wgpu::CommandEncoder, b: &ChunkBuffers, rows: usize) {
        let cfg = &self.model.config;
        let params = EncodeParams {
            rows: rows as u32,
            levels: cfg.pe_levels as u32,
            width: cfg.pe_width() as u32,
            ..Default::default()
        };
        let buffers = EncodeBuffers {
            x: &b.rows,
            pe: &b.pe,
        };
        // One invocation per (row, coordinate).
        let threads = (rows * 3) as u64;
        self.dispatch(enc, b, PassSlots::ENCODE, params, buffers, threads);
    }

    fn record_star_conv<'b>(
        &self,
        enc: &mut wgpu::CommandEncoder,
        b: &'b ChunkBuffers,
        h: &'b wgpu::Buffer,
        np: usize,
    ) {
        let star = &self.weights.star;
        let params = StarConvParams {
            np: np as u32,
            k: self.model.config.k as u32,
            c: star.n_in as u32,
            cb: star.n_out as u32,
            cb_pad: star.n_pad as u32,
            beta: self.model.config.widths.star_beta as u32,
            ..Default::default()
        };
        let buffers = StarConvBuffers {
            h,
            w: &star.w,
            b: &star.b,
            s: &b.s,
        };
        // One invocation per block of 8 patches × 8 columns.
        let threads = np.div_ceil(8) * (star.n_pad / 8);
        self.dispatch(enc, b, self.slots.star(), params, buffers, threads as u64);
    }

    /// Records an MLP (ReLU after every layer) from `input` through the ping-pong pair;
    /// returns the buffer holding its output.
    #[allow(clippy::too_many_arguments)]
    fn record_mlp<'b>(
        &self,
        enc: &mut wgpu::CommandEncoder,
        b: &'b ChunkBuffers,
        layers: &[DenseWeights],
        input: &'b wgpu::Buffer,
        pair: [&'b wgpu::Buffer; 2],
        rows: usize,
        slot: impl Fn(usize) -> usize,
        mut dumps: Option<&mut Vec<Staged>>,
    ) -> &'b wgpu::Buffer {
        let mut src = input;
        for (i, layer) in layers.iter().enumerate() {
            let dst = ping_pong(pair, i);
            self.record_dense(enc, b, slot(i), layer, src, dst, rows, true);
            if let Some(d) = dumps.as_mut() {
                d.push(self.stage(enc, dst, rows * layer.n_out));
            }
            src = dst;
        }
        src
    }

    #[allow(clippy::too_many_arguments)]
    fn record_dense<'b>(
        &self,
        enc: &mut wgpu::CommandEncoder,
        b: &'b ChunkBuffers,
        slot: usize,
        layer: &'b DenseWeights,
        x: &'b wgpu::Buffer,
        y: &'b wgpu::Buffer,
        rows: usize,
        relu: bool,
    ) {
        let params = DenseParams {
            rows: rows as u32,
            n_in: layer.n_in as u32,
            n_out: layer.n_out as u32,
            n_pad: layer.n_pad as u32,
            relu: relu as u32,
            ..Default::default()
        };
        let buffers = DenseBuffers {
            x,
            w: &layer.w,
            b: &layer.b,
            y,
        };
        // One invocation per block of 8 rows × 16 columns.
        let threads = rows.div_ceil(8) * (layer.n_pad / 16);
        self.dispatch(enc, b, slot, params, buffers, threads as u64);
    }

    /// Records clearing the counter, the select pass and copying the count to staging.
    pub(super) fn record_select(
        &self,
        enc: &mut wgpu::CommandEncoder,
        b: &ChunkBuffers,
        np: usize,
        lt: f32,
    ) {
        let cells = np * self.model.config.n_cells();
        enc.clear_buffer(&b.count, 0, None);
        let params = SelectParams {
            n: cells as u32,
            cap: b.selection.cap as u32,
            lt,
            ..Default::default()
        };
        let buffers = SelectBuffers {
            logits: &b.logits,
            count: &b.count,
            keys: &b.selection.keys,
            vals: &b.selection.vals,
        };
        self.dispatch(enc, b, self.slots.select(), params, buffers, cells as u64);
        enc.copy_buffer_to_buffer(&b.count, 0, &b.count_staging, 0, 16);
    }

    /// Records a copy of the first `floats` values of `src` into a new staging buffer.
    fn stage(&self, enc: &mut wgpu::CommandEncoder, src: &wgpu::Buffer, floats: usize) -> Staged {
        let bytes = (floats * 4) as u64;
        let staging = self.ctx.staging("stage output", bytes);
        if bytes > 0 {
            enc.copy_buffer_to_buffer(src, 0, &staging, 0, bytes);
        }
        Staged(staging, bytes)
    }

    pub(super) fn record_offsets(
        &self,
        enc: &mut wgpu::CommandEncoder,
        b: &ChunkBuffers,
        count: usize,
    ) {
        let cfg = &self.model.config;
        let w = &self.weights;
        let s3 = cfg.s * 3;
        let global = &w.global;
        let params = OffsetsParams {
            count: count as u32,
            g: global.last().map_or(0, |l| l.n_out) as u32,
            s3: s3 as u32,
            t: cfg.n_cells() as u32,
            s4: s3.div_ceil(4) as u32,
            ..Default::default()
        };
        let buffers = OffsetsBuffers {
            z: ping_pong([&b.za, &b.zb], global.len() - 1),
            keys: &b.selection.keys,
            w: &w.offset_w,
            b: &w.offset_b,
            off: &b.selection.offs,
        };
        self.dispatch(enc, b, self.slots.offsets(), params, buffers, count as u64);
    }

    pub(super) fn record_decode(
        &self,
        enc: &mut wgpu::CommandEncoder,
        b: &ChunkBuffers,
        count: usize,
    ) {
        let cfg = &self.model.config;
        let a = &self.model.anchors;
        let params = DecodeParams {
            count: count as u32,
            s: cfg.s as u32,
            k: cfg.k as u32,
            t: cfg.n_cells() as u32,
            centre_tol: cfg.decode.centre_tol as f32,
            margin: self.opts.decode_margin,
            d_rho: a.d_rho as f32,
            d_theta: a.d_theta as f32,
            d_phi: a.d_phi as f32,
            candidates: cfg.decode.candidates as u32,
            empty_margin: cfg.decode.empty_margin as f32,
            ..Default::default()
        };
        let buffers = DecodeBuffers {
            rows: &b.rows,
            keys: &b.selection.keys,
            off: &b.selection.offs,
            anchors: &self.weights.anchors,
            out: &b.selection.tris,
        };
        let threads = count * cfg.s;
        self.dispatch(enc, b, self.slots.decode(), params, buffers, threads as u64);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_of_the_shipped_depth() {
        // 3 point layers and 2 global layers: the order the detector has always used.
        let s = PassSlots::new(3, 2);
        let stages: Vec<&str> = (0..s.count()).map(|i| STAGES[s.stage(i)]).collect();
        assert_eq!(
            stages,
            [
                "encode",
                "dense",
                "dense",
                "dense",
                "star_conv",
                "dense",
                "dense",
                "cell_logits",
                "select",
                "offsets",
                "decode"
            ]
        );
        assert_eq!((s.star(), s.logits(), s.select()), (4, 7, 8));
    }

    #[test]
    fn slots_follow_the_depth() {
        for (p, g) in [(1, 1), (2, 4), (5, 3)] {
            let s = PassSlots::new(p, g);
            assert_eq!(s.count(), p + g + 6);
            let points: Vec<usize> = (0..p).map(|i| s.point(i)).collect();
            let globals: Vec<usize> = (0..g).map(|i| s.global(i)).collect();
            assert_eq!(points, (1..=p).collect::<Vec<_>>());
            assert_eq!(s.star(), p + 1);
            assert_eq!(globals, (p + 2..p + 2 + g).collect::<Vec<_>>());
            assert_eq!(s.logits(), p + g + 2);
            // Every slot is used once, in order.
            let mut all = vec![PassSlots::ENCODE];
            all.extend(&points);
            all.push(s.star());
            all.extend(&globals);
            all.extend([s.logits(), s.select(), s.offsets(), s.decode()]);
            assert_eq!(all, (0..s.count()).collect::<Vec<_>>());
            for slot in points.iter().chain(&globals) {
                assert_eq!(STAGES[s.stage(*slot)], "dense");
            }
        }
    }
}
