//! CPU detector backend: every layer is a batched single-threaded sgemm over a chunk of
//! patches; chunks run in parallel on rayon. Stage functions are named after their WGSL twins.

use std::cell::RefCell;
use std::sync::Arc;

use rayon::prelude::*;

use super::fused::{self, point_mlp_fused, star_conv_fused};
use super::{
    check_call, logit_threshold, sigmoid, DetectError, DetectOptions, Detections, Detector,
    Selected,
};
use crate::knn::Patches;
use crate::model::{Dense, Model};

/// Patches per rayon task (the rows of the global MLP and head GEMMs).
pub const DEFAULT_CHUNK: usize = 256;
/// Patches per block of the per-neighbour stages (encode, point MLP, star conv).
pub const DEFAULT_NEIGHBOUR_BLOCK: usize = 32;
/// Patches per star-convolution sub-block (keeps the `[rows, C*beta]` buffer in L2).
pub const DEFAULT_STAR_BLOCK: usize = 4;

/// The CPU backend.
pub struct CpuDetector {
    model: Arc<Model>,
    /// `head.offset.w` transposed per cell: `[T][S*3][G]`, so the offsets of one selected cell
    /// are `S*3` contiguous dot products with `z`.
    offset_t: Vec<f32>,
    chunk: usize,
    neighbour_block: usize,
    star_block: usize,
    /// The point MLP and the star convolution run as [`point_mlp_fused`] and
    /// [`star_conv_fused`] (AVX2/FMA, checked at run time).
    fused_point: bool,
    fused_star: bool,
}

/// Per-thread buffers, grown on demand and reused across chunks and calls.
#[derive(Default)]
struct Scratch {
    pe: Vec<f32>,
    ha: Vec<f32>,
    hb: Vec<f32>,
    g: Vec<f32>,
    s: Vec<f32>,
    za: Vec<f32>,
    zb: Vec<f32>,
    logits: Vec<f32>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

fn grow(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    if v.len() < n {
        v.resize(n, 0.0);
    }
    &mut v[..n]
}

/// Output of one chunk.
#[derive(Default)]
struct ChunkOut {
    selected: Vec<Selected>,
    offsets: Vec<f32>,
    logits: Vec<f32>,
}

impl CpuDetector {
    pub fn new(model: impl Into<Arc<Model>>) -> Self {
        let model = model.into();
        let cfg = &model.config;
        let (t_cells, s3, g) = (cfg.n_cells(), cfg.s * 3, cfg.global_width());
        let w = &model.weights.offset;
        let mut offset_t = vec![0f32; t_cells * s3 * g];
        for t in 0..t_cells {
            for col in 0..s3 {
                let dst = &mut offset_t[(t * s3 + col) * g..(t * s3 + col + 1) * g];
                for (i, d) in dst.iter_mut().enumerate() {
                    *d = w.at(i, t * s3 + col);
                }
            }
        }
        let fused_point = fused::point_mlp_available(&model.weights.point);
        let fused_star = fused::star_available(model.weights.star.n_out, cfg.widths.star_beta);
        CpuDetector {
            model,
            offset_t,
            chunk: DEFAULT_CHUNK,
            neighbour_block: DEFAULT_NEIGHBOUR_BLOCK,
            star_block: DEFAULT_STAR_BLOCK,
            fused_point,
            fused_star,
        }
    }

    /// Sets the number of patches per rayon task (default [`DEFAULT_CHUNK`]).
    pub fn with_chunk(mut self, chunk: usize) -> Self {
        self.chunk = chunk.max(1);
        self
    }

    /// Sets the block sizes (in patches) of the per-neighbour stages and of the star
    /// convolution (defaults [`DEFAULT_NEIGHBOUR_BLOCK`], [`DEFAULT_STAR_BLOCK`]); results do
    /// not depend on them beyond f32 rounding.
    pub fn with_blocks(mut self, neighbour: usize, star: usize) -> Self {
        self.neighbour_block = neighbour.max(1);
        self.star_block = star.max(1);
        self
    }

    fn run_chunk(&self, rows: &[f32], base: u32, lt: f32, keep_logits: bool) -> ChunkOut {
        SCRATCH.with(|sc| {
            let sc = &mut *sc.borrow_mut();
            let m = &*self.model;
            let cfg = &m.config;
            let w = &m.weights;
            let k = cfg.k;
            let np = rows.len() / (k * 3);
            let t_cells = cfg.n_cells();

            // Per-neighbour stages in sub-blocks (buffers stay in cache), one star-conv row
            // per patch.
            let s = grow(&mut sc.s, np * w.star.n_out);
            for p0 in (0..np).step_by(self.neighbour_block) {
                let nb = self.neighbour_block.min(np - p0);
                let r = nb * k;
                let block = &rows[p0 * k * 3..(p0 + nb) * k * 3];
                // encode
                let pe = grow(&mut sc.pe, r * cfg.pe_width());
                encode(block, cfg.pe_levels, pe);
                // point MLP
                let h: &[f32] = if self.fused_point {
                    let h = grow(&mut sc.ha, r * w.star.n_in); // the last point layer's width
                    point_mlp_fused(pe, r, &w.point, h);
                    h
                } else {
                    mlp(pe, r, &w.point, &mut sc.ha, &mut sc.hb)
                };
                // star conv
                let s_block = &mut s[p0 * w.star.n_out..(p0 + nb) * w.star.n_out];
                let beta = cfg.widths.star_beta;
                if self.fused_star {
                    star_conv_fused(h, k, &w.star.w, &w.star.b, beta, s_block);
                } else {
                    star_conv(h, nb, k, &w.star, beta, self.star_block, &mut sc.g, s_block);
                }
            }

            // global MLP
            let z = mlp(s, np, &w.global, &mut sc.za, &mut sc.zb);

            // head
            let logits = grow(&mut sc.logits, np * t_cells);
            cell_logits(z, np, &w.logit, logits);
            let mut out = ChunkOut::default();
            select(logits, np, t_cells, base, lt, &mut out.selected);
            offsets(
                z,
                cfg.global_width(),
                base,
                &out.selected,
                &self.offset_t,
                &w.offset.b,
                cfg.s * 3,
                &mut out.offsets,
            );
            if keep_logits {
                out.logits.extend_from_slice(logits);
            }
            out
        })
    }
}

impl Detector for CpuDetector {
    fn name(&self) -> &str {
        "cpu"
    }

    fn model(&self) -> &Model {
        &self.model
    }

    fn detect(&self, patches: &Patches, opts: &DetectOptions) -> Result<Detections, DetectError> {
        check_call(&self.model, patches, opts)?;
        let k = self.model.config.k;
        let lt = logit_threshold(opts.threshold);
        let per = self.chunk * k * 3;
        let parts: Vec<ChunkOut> = patches
            .rows_f32
            .par_chunks(per)
            .enumerate()
            .map(|(ci, rows)| self.run_chunk(rows, (ci * self.chunk) as u32, lt, opts.keep_logits))
            .collect();
        let mut det = Detections {
            s: self.model.config.s,
            selected: Vec::with_capacity(parts.iter().map(|p| p.selected.len()).sum()),
            offsets: Vec::with_capacity(parts.iter().map(|p| p.offsets.len()).sum()),
            logits: opts
                .keep_logits
                .then(|| Vec::with_capacity(patches.len() * self.model.config.n_cells())),
        };
        for p in parts {
            det.selected.extend_from_slice(&p.selected);
            det.offsets.extend_from_slice(&p.offsets);
            if let Some(l) = det.logits.as_mut() {
                l.extend_from_slice(&p.logits);
            }
        }
        Ok(det)
    }
}

/// Row-major single-threaded `C = A (m x k) * B (k x n) + beta * C`.
fn gemm(m: usize, k: usize, n: usize, a: &[f32], b: &[f32], c: &mut [f32], beta: f32) {
    assert!(a.len() >= m * k && b.len() >= k * n && c.len() >= m * n);
    if m == 0 || n == 0 {
        return;
    }
    // SAFETY: the slices hold at least m*k, k*n and m*n elements (checked above), and the
    // strides describe dense row-major matrices of exactly those sizes.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            k as isize,
            1,
            b.as_ptr(),
            n as isize,
            1,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}

/// Positional encoding of `rows` (`[r, 3]`) into `pe` (`[r, 3 + 6L]`):
/// `[x, sin(2^i x_c) at 3 + c*L + i, cos(2^i x_c) at 3 + 3L + c*L + i]`.
/// sin/cos of `x_c` are computed in f64 and doubled up the levels in f64 (error ~1e-11).
pub fn encode(rows: &[f32], levels: usize, pe: &mut [f32]) {
    let width = 3 + 6 * levels;
    let n_rows = rows.len() / 3;
    assert!(pe.len() >= n_rows * width);
    if levels <= MAX_ENCODE_LEVELS {
        // The doubling is a chain of dependent multiplies per coordinate: ENCODE_LANES rows
        // at once run 3 * ENCODE_LANES chains side by side (one SIMD loop per level), each
        // value computed by the same operations as one row at a time, so the same bits.
        let mut ts = [[0f32; ENCODE_CHAINS]; MAX_ENCODE_LEVELS];
        let mut tc = [[0f32; ENCODE_CHAINS]; MAX_ENCODE_LEVELS];
        let groups = rows.chunks_exact(ENCODE_CHAINS);
        for (x, out) in groups.zip(pe.chunks_exact_mut(width * ENCODE_LANES)) {
            let mut s = [0f64; ENCODE_CHAINS];
            let mut co = [0f64; ENCODE_CHAINS];
            for ((sv, cv), &xv) in s.iter_mut().zip(co.iter_mut()).zip(x) {
                (*sv, *cv) = (xv as f64).sin_cos();
            }
            for (ts_i, tc_i) in ts.iter_mut().zip(tc.iter_mut()).take(levels) {
                for j in 0..ENCODE_CHAINS {
                    let (a, b) = (s[j], co[j]);
                    ts_i[j] = a as f32;
                    tc_i[j] = b as f32;
                    (s[j], co[j]) = (2.0 * a * b, (b - a) * (b + a));
                }
            }
            for (lane, o) in out.chunks_exact_mut(width).enumerate() {
                o[..3].copy_from_slice(&x[3 * lane..3 * lane + 3]);
                for c in 0..3 {
                    let j = 3 * lane + c;
                    let sin_out = &mut o[3 + c * levels..3 + (c + 1) * levels];
                    for (v, t) in sin_out.iter_mut().zip(&ts) {
                        *v = t[j];
                    }
                    let cos_out = &mut o[3 + (3 + c) * levels..3 + (4 + c) * levels];
                    for (v, t) in cos_out.iter_mut().zip(&tc) {
                        *v = t[j];
                    }
                }
            }
        }
    }
    let done = if levels <= MAX_ENCODE_LEVELS {
        n_rows / ENCODE_LANES * ENCODE_LANES
    } else {
        0
    };
    for (x, out) in rows[3 * done..3 * n_rows]
        .chunks_exact(3)
        .zip(pe[done * width..].chunks_exact_mut(width))
    {
        encode_row(x, levels, out);
    }
}

/// Rows encoded together by [`encode`], their coordinates, and the most levels it keeps
/// on the stack for them (more levels go one row at a time).
const ENCODE_LANES: usize = 4;
const ENCODE_CHAINS: usize = 3 * ENCODE_LANES;
const MAX_ENCODE_LEVELS: usize = 24;

/// [`encode`] of one row.
fn encode_row(x: &[f32], levels: usize, out: &mut [f32]) {
    out[..3].copy_from_slice(x);
    for c in 0..3 {
        let (mut s, mut co) = (x[c] as f64).sin_cos();
        for i in 0..levels {
            out[3 + c * levels + i] = s as f32;
            out[3 + 3 * levels + c * levels + i] = co as f32;
            (s, co) = (2.0 * s * co, (co - s) * (co + s));
        }
    }
}

/// A ReLU MLP over `rows` rows, ping-ponging between two scratch buffers.
fn mlp<'s>(
    input: &'s [f32],
    rows: usize,
    layers: &[Dense],
    a: &'s mut Vec<f32>,
    b: &'s mut Vec<f32>,
) -> &'s [f32] {
    let mut bufs = [a, b];
    for (i, layer) in layers.iter().enumerate() {
        let (x, y) = bufs.split_at_mut(1);
        let (src, dst) = if i % 2 == 0 {
            (&*y[0], &mut *x[0])
        } else {
            (&*x[0], &mut *y[0])
        };
        let inp = if i == 0 {
            input
        } else {
            &src[..rows * layer.n_in]
        };
        let out = grow(dst, rows * layer.n_out);
        dense(inp, rows, layer, out, true);
    }
    match layers.last() {
        None => input,
        Some(l) => {
            let [a, b] = bufs;
            let last = if layers.len() % 2 == 1 { a } else { b };
            &last[..rows * l.n_out]
        }
    }
}

/// `out = act(input @ W + b)` for `rows` rows.
pub fn dense(input: &[f32], rows: usize, layer: &Dense, out: &mut [f32], relu: bool) {
    let n = layer.n_out;
    for row in out[..rows * n].chunks_exact_mut(n) {
        row.copy_from_slice(&layer.b);
    }
    gemm(rows, layer.n_in, n, input, &layer.w, out, 1.0);
    if relu {
        for v in &mut out[..rows * n] {
            *v = v.max(0.0);
        }
    }
}

/// Star convolution: `g = relu(h @ W_s + b_s)` per neighbour, then
/// `s[c*beta + j] = sum_k g[k, c*beta + j] * h[k, c]` per patch. `h` is `[np*k, C]`, `s` is
/// `[np, C*beta]`; `g` is scratch; `block` patches go through one GEMM.
#[allow(clippy::too_many_arguments)]
pub fn star_conv(
    h: &[f32],
    np: usize,
    k: usize,
    star: &Dense,
    beta: usize,
    block: usize,
    g: &mut Vec<f32>,
    s: &mut [f32],
) {
    let c_in = star.n_in;
    let cb = star.n_out;
    let gbuf = grow(g, block * k * cb);
    let bias = &star.b;
    let mut hexp = vec![0f32; cb];
    for p0 in (0..np).step_by(block) {
        let nb = block.min(np - p0);
        let rows = nb * k;
        gemm(
            rows,
            c_in,
            cb,
            &h[p0 * k * c_in..(p0 + nb) * k * c_in],
            &star.w,
            gbuf,
            0.0,
        );
        for q in 0..nb {
            let srow = &mut s[(p0 + q) * cb..(p0 + q + 1) * cb];
            srow.fill(0.0);
            for kk in 0..k {
                let hk = &h[((p0 + q) * k + kk) * c_in..((p0 + q) * k + kk + 1) * c_in];
                let gk = &gbuf[(q * k + kk) * cb..(q * k + kk + 1) * cb];
                // h spread over the C*beta columns, so the update below is one row-long loop
                // the compiler vectorises (beta-long inner loops stay scalar). Bit-identical to
                // skipping h == 0: adding relu(.) * 0 = +0 leaves every partial sum unchanged.
                for (hx, &hv) in hexp.chunks_exact_mut(beta).zip(hk) {
                    hx.fill(hv);
                }
                for (((sv, &gv), &bv), &hv) in srow.iter_mut().zip(gk).zip(bias).zip(&*hexp) {
                    *sv += (gv + bv).max(0.0) * hv;
                }
            }
        }
    }
}

/// All cell logits `[np, T]`.
pub fn cell_logits(z: &[f32], np: usize, logit: &Dense, out: &mut [f32]) {
    dense(z, np, logit, out, false);
}

/// Cells with `logit > lt`, ordered by patch then cell.
pub fn select(
    logits: &[f32],
    np: usize,
    t_cells: usize,
    base: u32,
    lt: f32,
    out: &mut Vec<Selected>,
) {
    for q in 0..np {
        for (t, &l) in logits[q * t_cells..(q + 1) * t_cells].iter().enumerate() {
            if l > lt {
                out.push(Selected {
                    patch: base + q as u32,
                    cell: t as u32,
                    logit: l,
                    confidence: sigmoid(l),
                });
            }
        }
    }
}

/// Offsets of the selected cells only: `S*3` dot products of `z` with the cell's transposed
/// columns of `head.offset.w`, plus bias.
#[allow(clippy::too_many_arguments)]
pub fn offsets(
    z: &[f32],
    g: usize,
    base: u32,
    selected: &[Selected],
    offset_t: &[f32],
    bias: &[f32],
    s3: usize,
    out: &mut Vec<f32>,
) {
    out.reserve(selected.len() * s3);
    for sel in selected {
        let q = (sel.patch - base) as usize;
        let zr = &z[q * g..(q + 1) * g];
        let t = sel.cell as usize;
        for col in 0..s3 {
            let wcol = &offset_t[(t * s3 + col) * g..(t * s3 + col + 1) * g];
            out.push(bias[t * s3 + col] + dot(zr, wcol));
        }
    }
}

#[inline]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    let mut sum = acc.iter().sum::<f32>();
    for (x, y) in ra.iter().zip(rb) {
        sum += x * y;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_encoded_together_match_rows_encoded_alone() {
        // 11 rows: two groups of ENCODE_LANES and a remainder; values of every sign and size
        let rows: Vec<f32> = (0..33)
            .map(|i| {
                ((i * 7919 % 201) as f32 - 100.0) * 0.0137 * if i % 5 == 0 { 40.0 } else { 1.0 }
            })
            .collect();
        let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        for levels in [1, 16, MAX_ENCODE_LEVELS, MAX_ENCODE_LEVELS + 1] {
            let width = 3 + 6 * levels;
            let mut together = vec![f32::NAN; 11 * width];
            encode(&rows, levels, &mut together);
            for (x, got) in rows.chunks_exact(3).zip(together.chunks_exact(width)) {
                let mut alone = vec![f32::NAN; width];
                encode_row(x, levels, &mut alone);
                assert_eq!(bits(got), bits(&alone), "levels {levels}, row {x:?}");
            }
        }
        let (levels, width) = (16, 99);
        let mut together = vec![f32::NAN; 11 * width];
        encode(&rows, levels, &mut together);
        // the last level doubles the first: sin(2^15 x) from the recurrence tracks libm's
        let x = rows[4] as f64;
        let s15 = together[width + 3 + levels + 15] as f64;
        assert!((s15 - (x * 32768.0).sin()).abs() < 1e-3, "{s15}");
    }
}
