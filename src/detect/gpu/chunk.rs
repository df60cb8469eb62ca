//! One chunk of patches through the GPU: the network passes and the selection in a first
//! submission (just before which the fault-injection hook may lose the device), the selection
//! count read back (the selection list regrown and the select pass rerun if it overflowed),
//! then offsets and decode for the selected cells only in a second submission, whose results
//! are read back and sorted into the CPU backend's order. The host side of decoding (point
//! indices, f64 redos of uncertain centres) is [`ChunkOut::candidates`].

use std::ops::Range;

use rayon::prelude::*;

use super::buffers::ChunkBuffers;
use super::device::{pod_vec, GpuError};
use super::passes::{Staged, StagedOutputs};
use super::{status, GpuDetector, RunState, StageDump};
use crate::detect::decode::{decode_patch, DecodeRule};
use crate::detect::{sigmoid, Selected};
use crate::knn::Patches;
use crate::mesh::Candidate;
use crate::model::Model;

/// What a chunk reads back beyond the selection and its offsets.
#[derive(Clone, Copy)]
pub(super) struct Want {
    /// Decode the selected centres into triangles (the candidates path).
    pub decode: bool,
    /// All cell logits (`DetectOptions::keep_logits`).
    pub logits: bool,
    /// Every intermediate stage output ([`GpuDetector::debug_stages`]).
    pub dump: bool,
}

/// What one chunk returns, in (patch, cell) order.
#[derive(Default)]
pub(super) struct ChunkOut {
    pub selected: Vec<Selected>,
    pub offsets: Vec<f32>,
    /// `(u, v, status)` per (selection, slot), when decoded.
    pub decode: Vec<(u32, u32, u32)>,
    pub logits: Vec<f32>,
    pub dump: Option<StageDump>,
}

/// The second submission's read-back: the selection as the select kernel left it (arbitrary
/// order), with offsets and packed decode words per entry.
struct RawSelection {
    keys: Vec<u32>,
    logits: Vec<f32>,
    offsets: Vec<f32>,
    /// `u | v << 16, status` per (entry, slot); empty unless decoded.
    decode: Vec<u32>,
}

impl GpuDetector {
    /// Runs patches `range` of `patches` (one chunk) with logit threshold `lt`.
    pub(super) fn run_chunk(
        &self,
        st: &mut RunState,
        patches: &Patches,
        range: Range<usize>,
        lt: f32,
        want: Want,
    ) -> Result<ChunkOut, GpuError> {
        let np = range.len();
        if np == 0 {
            return Ok(ChunkOut::default());
        }
        let first_patch = range.start as u32;
        let input = patches.input(range);
        self.ctx
            .queue
            .write_buffer(&st.bufs.rows, 0, bytemuck::cast_slice(input));

        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        let staged = self.record_network(&mut enc, &st.bufs, np, want);
        self.record_select(&mut enc, &st.bufs, np, lt);
        self.resolve_times(&mut enc, &st.bufs, 0..self.slots.select() + 1);
        self.inject_fault(st);
        self.ctx.queue.submit([enc.finish()]);
        let count = self.count_selected(st, np, lt)?;

        let mut out = self.read_staged(staged)?;
        st.stats.patches += np as u64;
        st.stats.chunks += 1;
        st.stats.selected += count as u64;
        if count == 0 {
            return Ok(out);
        }
        let raw = self.run_head(st, count, want.decode)?;
        self.sort_selection(&mut out, raw, first_patch);
        if want.decode {
            st.stats.decoded += (count * self.model.config.s) as u64;
        }
        Ok(out)
    }

    /// The selection count of the first submission (which it waits for). A count past the
    /// list's capacity grows the list and reruns the select pass, the logits being still in
    /// place.
    fn count_selected(&self, st: &mut RunState, np: usize, lt: f32) -> Result<usize, GpuError> {
        let select = self.slots.select();
        let count = self.read_count(&st.bufs)?;
        self.collect_times(st, 0..select + 1)?;
        if count <= st.bufs.selection.cap {
            return Ok(count);
        }
        let cfg = &self.model.config;
        st.bufs
            .grow_selection(&self.ctx, count, self.chunk * cfg.n_cells(), cfg.s);
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        self.record_select(&mut enc, &st.bufs, np, lt);
        self.resolve_times(&mut enc, &st.bufs, select..select + 1);
        self.ctx.queue.submit([enc.finish()]);
        let count = self.read_count(&st.bufs)?;
        self.collect_times(st, select..select + 1)?;
        if count > st.bufs.selection.cap {
            return Err(GpuError::Device(format!(
                "selection overflow: {count} > {}",
                st.bufs.selection.cap
            )));
        }
        Ok(count)
    }

    fn read_count(&self, b: &ChunkBuffers) -> Result<usize, GpuError> {
        let words: Vec<u32> = self.ctx.read(&b.count_staging, 16, pod_vec)?;
        Ok(words[0] as usize)
    }

    /// The fault-injection hook ([`super::GpuOptions::fault_after_chunks`]): loses the device
    /// once that many chunks went through.
    fn inject_fault(&self, st: &mut RunState) {
        if let Some(n) = self.opts.fault_after_chunks {
            if st.submitted == n {
                self.ctx.lose_device(&format!(
                    "injected fault before chunk {} (testing hook fault_after_chunks = {n})",
                    n + 1
                ));
            }
        }
        st.submitted += 1;
    }

    /// Reads the staged outputs (the first submission has completed) into a [`ChunkOut`].
    fn read_staged(&self, staged: StagedOutputs) -> Result<ChunkOut, GpuError> {
        let read = |s: &Staged| self.ctx.read(&s.0, s.1, pod_vec::<f32>);
        let read_opt = |s: &Option<Staged>| s.as_ref().map_or(Ok(Vec::new()), read);
        let read_all = |v: &[Staged]| v.iter().map(read).collect::<Result<Vec<_>, _>>();
        let mut out = ChunkOut {
            logits: read_opt(&staged.logits)?,
            ..Default::default()
        };
        if staged.pe.is_some() {
            out.dump = Some(StageDump {
                pe: read_opt(&staged.pe)?,
                point: read_all(&staged.point)?,
                star: read_opt(&staged.star)?,
                global: read_all(&staged.global)?,
                ..Default::default()
            });
        }
        Ok(out)
    }

    /// The second submission: offsets (and decode) for the `count` selected entries, and the
    /// read-back of keys, logits, offsets and decode words in one staging buffer.
    fn run_head(
        &self,
        st: &mut RunState,
        count: usize,
        decode: bool,
    ) -> Result<RawSelection, GpuError> {
        let s = self.model.config.s;
        let sizes = [
            count * 4,
            count * 4,
            count * s * 3 * 4,
            if decode { count * s * 2 * 4 } else { 0 },
        ];
        let total: usize = sizes.iter().sum();
        st.bufs.ensure_readback(&self.ctx, total as u64);

        let b = &st.bufs;
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        self.record_offsets(&mut enc, b, count);
        if decode {
            self.record_decode(&mut enc, b, count);
        }
        let sel = &b.selection;
        let mut at = 0u64;
        for (src, &n) in [&sel.keys, &sel.vals, &sel.offs, &sel.tris]
            .iter()
            .zip(&sizes)
        {
            if n > 0 {
                enc.copy_buffer_to_buffer(src, 0, &b.readback, at, n as u64);
            }
            at += n as u64;
        }
        let last = if decode {
            self.slots.decode()
        } else {
            self.slots.offsets()
        };
        let slots = self.slots.offsets()..last + 1;
        self.resolve_times(&mut enc, b, slots.clone());
        self.ctx.queue.submit([enc.finish()]);
        let raw = self.ctx.read(&b.readback, total as u64, |bytes| {
            let (keys, rest) = bytes.split_at(sizes[0]);
            let (logits, rest) = rest.split_at(sizes[1]);
            let (offsets, decode) = rest.split_at(sizes[2]);
            RawSelection {
                keys: pod_vec(keys),
                logits: pod_vec(logits),
                offsets: pod_vec(offsets),
                decode: pod_vec(decode),
            }
        })?;
        self.collect_times(st, slots)?;
        Ok(raw)
    }

    /// Sorts the selection by key = (patch, cell), the CPU backend's order, into `out`;
    /// `first_patch` makes the chunk-local patch indices batch indices.
    fn sort_selection(&self, out: &mut ChunkOut, raw: RawSelection, first_patch: u32) {
        let cfg = &self.model.config;
        let (t_cells, s) = (cfg.n_cells(), cfg.s);
        let s3 = s * 3;
        let count = raw.keys.len();
        let mut order: Vec<u32> = (0..count as u32).collect();
        order.par_sort_unstable_by_key(|&i| raw.keys[i as usize]);
        out.selected.reserve(count);
        out.offsets.reserve(count * s3);
        for i in order.into_iter().map(|i| i as usize) {
            let key = raw.keys[i] as usize;
            out.selected.push(Selected {
                patch: first_patch + (key / t_cells) as u32,
                cell: (key % t_cells) as u32,
                logit: raw.logits[i],
                confidence: sigmoid(raw.logits[i]),
            });
            out.offsets
                .extend_from_slice(&raw.offsets[i * s3..(i + 1) * s3]);
            if !raw.decode.is_empty() {
                for q in i * s..(i + 1) * s {
                    let uv = raw.decode[2 * q];
                    out.decode
                        .push((uv & 0xffff, uv >> 16, raw.decode[2 * q + 1]));
                }
            }
        }
    }
}

impl ChunkOut {
    /// The host side of decoding, in parallel: accepted triangles map their rows to point
    /// indices; centres flagged uncertain are redone in f64 with the CPU twin. Returns the
    /// candidates in (patch, cell, slot) order and how many centres were redone.
    pub(super) fn candidates(&self, model: &Model, patches: &Patches) -> (Vec<Candidate>, usize) {
        let s = model.config.s;
        let rule = DecodeRule::from(&model.config.decode);
        let anchors = &model.anchors;
        let redone = self
            .decode
            .iter()
            .filter(|d| d.2 & status::UNCERTAIN != 0)
            .count();
        let found = self
            .selected
            .par_iter()
            .enumerate()
            .with_min_len(256)
            .flat_map_iter(|(n, sel)| {
                let p = sel.patch as usize;
                (0..s).filter_map(move |j| {
                    let (u, v, decoded) = self.decode[n * s + j];
                    let tri = if decoded & status::UNCERTAIN != 0 {
                        let o = &self.offsets[(n * s + j) * 3..(n * s + j) * 3 + 3];
                        let c = anchors.decode(sel.cell as usize, [o[0], o[1], o[2]]);
                        decode_patch(patches, p, c, &rule).ok()
                    } else if decoded == status::ACCEPT {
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
        (found, redone)
    }
}
