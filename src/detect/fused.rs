//! Fused AVX2/FMA kernels of the CPU backend's per-neighbour stages, used where the processor
//! has both (checked at run time) and the widths fit their register blocks; the portable
//! GEMM path (`cpu`) runs otherwise. Written by hand because these stages are narrow (32
//! channels): a general GEMM packs its operands on every call and runs at about half of the
//! FMA rate here, and no GEMM library offers an epilogue for the star convolution's reduction
//! (bench/results/speed-notes.md). Results equal the portable path's up to f32 rounding (fused
//! multiply-adds, another summation order); the tests bound the difference.
//!
//! * [`star_conv_fused`]: `relu(h W + b)` of each neighbour row stays in registers and is
//!   reduced into the patch's row at once (the portable path writes the `[K, C*beta]`
//!   intermediate and reads it back).
//! * [`point_mlp_fused`]: the point MLP, every layer 32 wide, two rows at a time through all
//!   layers without leaving the cache.

use crate::model::Dense;
#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// Columns of one register block: 4 AVX registers of 8 lanes.
const COLS: usize = 32;

/// Whether this processor runs the kernels (AVX2 and FMA).
fn simd() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether [`star_conv_fused`] runs here for `cb = C * beta` columns.
pub fn star_available(cb: usize, beta: usize) -> bool {
    cb.is_multiple_of(COLS) && beta.is_multiple_of(8) && simd()
}

/// Whether [`point_mlp_fused`] runs here for these layers (each `COLS` wide).
pub fn point_mlp_available(layers: &[Dense]) -> bool {
    !layers.is_empty()
        && layers.iter().all(|l| l.n_out == COLS)
        && layers.windows(2).all(|p| p[1].n_in == COLS)
        && simd()
}

/// `relu(... relu(x W_1 + b_1) ... W_n + b_n)` of the `rows` rows of `input`
/// (`[rows, layers[0].n_in]`) into `out` (`[rows, 32]`). Panics unless
/// [`point_mlp_available`].
pub fn point_mlp_fused(input: &[f32], rows: usize, layers: &[Dense], out: &mut [f32]) {
    assert!(point_mlp_available(layers), "fused point MLP unavailable");
    assert!(input.len() >= rows * layers[0].n_in && out.len() >= rows * COLS);
    for l in layers {
        assert!(l.w.len() == l.n_in * COLS && l.b.len() == COLS);
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `point_mlp_available` checked AVX2 and FMA; the lengths above bound every access.
    unsafe {
        mlp_kernel(input, rows, layers, out)
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn mlp_kernel(input: &[f32], rows: usize, layers: &[Dense], out: &mut [f32]) {
    let zero = _mm256_setzero_ps();
    let n_in0 = layers[0].n_in;
    // the rows between layers (the next layer broadcasts their values one by one)
    let mut buf = [[0f32; COLS]; 2];
    let mut r = 0;
    while r < rows {
        let two = r + 1 < rows;
        let x0 = input.as_ptr().add(r * n_in0);
        let x1 = if two { x0.add(n_in0) } else { x0 };
        for (li, l) in layers.iter().enumerate() {
            let (s0, s1) = if li == 0 {
                (x0, x1)
            } else {
                (buf[0].as_ptr(), buf[1].as_ptr())
            };
            let (g0, g1) = two_rows(s0, s1, l.n_in, l.w.as_ptr(), COLS, l.b.as_ptr());
            let last = li + 1 == layers.len();
            let (d0, d1) = if last {
                let d0 = out.as_mut_ptr().add(r * COLS);
                (
                    d0,
                    if two {
                        d0.add(COLS)
                    } else {
                        buf[1].as_mut_ptr()
                    },
                )
            } else {
                (buf[0].as_mut_ptr(), buf[1].as_mut_ptr())
            };
            for i in 0..4 {
                _mm256_storeu_ps(d0.add(8 * i), _mm256_max_ps(g0[i], zero));
                _mm256_storeu_ps(d1.add(8 * i), _mm256_max_ps(g1[i], zero));
            }
        }
        r += 2;
    }
}

/// `x W + b` of two rows `x0`, `x1` (`n_in` values each) for one block of `COLS` columns: `w`
/// points at the block's first column of a row-major `[n_in, stride]` matrix, `b` at its
/// first bias. Both rows share every load of W.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn two_rows(
    x0: *const f32,
    x1: *const f32,
    n_in: usize,
    w: *const f32,
    stride: usize,
    b: *const f32,
) -> ([__m256; 4], [__m256; 4]) {
    let b: [__m256; 4] = std::array::from_fn(|i| _mm256_loadu_ps(b.add(8 * i)));
    let (mut g0, mut g1) = (b, b);
    for c in 0..n_in {
        let wrow = w.add(c * stride);
        let (v0, v1) = (_mm256_set1_ps(*x0.add(c)), _mm256_set1_ps(*x1.add(c)));
        for i in 0..4 {
            let wv = _mm256_loadu_ps(wrow.add(8 * i));
            g0[i] = _mm256_fmadd_ps(v0, wv, g0[i]);
            g1[i] = _mm256_fmadd_ps(v1, wv, g1[i]);
        }
    }
    (g0, g1)
}

/// `s[q, c*beta + j] = sum_k relu(h[q*K + k] W + b)[c*beta + j] * h[q*K + k, c]` for the `np`
/// patches of `h` (`[np*K, C]`); `w` is `[C, C*beta]` row-major. Panics unless
/// [`star_available`].
pub fn star_conv_fused(h: &[f32], k: usize, w: &[f32], bias: &[f32], beta: usize, s: &mut [f32]) {
    let cb = bias.len();
    assert!(
        star_available(cb, beta),
        "fused star convolution unavailable"
    );
    let c_in = cb / beta;
    let np = s.len() / cb;
    assert!(w.len() == c_in * cb && h.len() >= np * k * c_in && s.len() == np * cb);
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `star_available` checked AVX2 and FMA; the lengths above bound every access.
    unsafe {
        kernel(h, k, c_in, w, bias, beta, s)
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn kernel(
    h: &[f32],
    k: usize,
    c_in: usize,
    w: &[f32],
    bias: &[f32],
    beta: usize,
    s: &mut [f32],
) {
    let cb = bias.len();
    let zero = _mm256_setzero_ps();
    let (hp, wp) = (h.as_ptr(), w.as_ptr());
    for (q, sq) in s.chunks_exact_mut(cb).enumerate() {
        let hq = hp.add(q * k * c_in);
        for c0 in (0..cb).step_by(COLS) {
            // channel of each 8-column group (beta is a multiple of 8)
            let ch: [usize; 4] = std::array::from_fn(|i| (c0 + 8 * i) / beta);
            let mut acc = [zero; 4];
            // two neighbour rows at a time (`two_rows`)
            let mut kk = 0;
            while kk < k {
                let two = kk + 1 < k;
                let r0 = hq.add(kk * c_in);
                let r1 = if two { r0.add(c_in) } else { r0 };
                let (g0, g1) = two_rows(r0, r1, c_in, wp.add(c0), cb, bias.as_ptr().add(c0));
                for i in 0..4 {
                    let e0 = _mm256_set1_ps(*r0.add(ch[i]));
                    acc[i] = _mm256_fmadd_ps(_mm256_max_ps(g0[i], zero), e0, acc[i]);
                    if two {
                        let e1 = _mm256_set1_ps(*r1.add(ch[i]));
                        acc[i] = _mm256_fmadd_ps(_mm256_max_ps(g1[i], zero), e1, acc[i]);
                    }
                }
                kk += 2;
            }
            for (i, a) in acc.iter().enumerate() {
                _mm256_storeu_ps(sq.as_mut_ptr().add(c0 + 8 * i), *a);
            }
        }
    }
}

#[cfg(test)]
mod tests_support {
    pub(super) fn values(n: usize, seed: u64, zeros: bool) -> Vec<f32> {
        let mut x = seed;
        (0..n)
            .map(|_| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let v = ((x >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0;
                // ReLU outputs of the point MLP: a share of exact zeros
                if zeros && v < -0.4 {
                    0.0
                } else {
                    v
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::tests_support::values;
    use super::*;
    use crate::detect::cpu::star_conv;

    #[test]
    fn fused_star_convolution_matches_the_gemm_path() {
        // k odd: the last row goes alone; beta 8 and 16
        for (k, c_in, beta) in [(50, 32, 8), (7, 16, 16), (1, 8, 8)] {
            let cb = c_in * beta;
            if !star_available(cb, beta) {
                eprintln!("no AVX2/FMA here: nothing to compare");
                return;
            }
            let np = 3;
            let h = values(np * k * c_in, 7, true);
            let star = Dense {
                n_in: c_in,
                n_out: cb,
                w: values(c_in * cb, 11, false),
                b: values(cb, 13, false),
            };
            let mut reference = vec![0f32; np * cb];
            star_conv(&h, np, k, &star, beta, 2, &mut Vec::new(), &mut reference);
            let mut fused = vec![f32::NAN; np * cb];
            star_conv_fused(&h, k, &star.w, &star.b, beta, &mut fused);
            let scale = reference.iter().fold(0f32, |m, v| m.max(v.abs()));
            assert!(scale > 0.1, "a test that sums something");
            for (i, (a, b)) in fused.iter().zip(&reference).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-5 * scale,
                    "k {k}, column {i}: {a} vs {b}"
                );
            }
        }
    }
}

#[cfg(test)]
mod mlp_tests {
    use super::tests_support::values;
    use super::*;
    use crate::detect::cpu::dense;

    #[test]
    fn fused_point_mlp_matches_the_gemm_path() {
        // 99 inputs as the shipped model's encoding; odd and even row counts
        for (rows, n_in, depth) in [(101, 99, 3), (4, 32, 1), (1, 7, 2)] {
            let layers: Vec<Dense> = (0..depth)
                .map(|d| {
                    let n = if d == 0 { n_in } else { COLS };
                    Dense {
                        n_in: n,
                        n_out: COLS,
                        w: values(n * COLS, 17 + d as u64, false),
                        b: values(COLS, 19 + d as u64, false),
                    }
                })
                .collect();
            if !point_mlp_available(&layers) {
                eprintln!("no AVX2/FMA here: nothing to compare");
                return;
            }
            let input = values(rows * n_in, 23, false);
            let mut reference = input.clone();
            for l in &layers {
                let mut o = vec![0f32; rows * COLS];
                dense(&reference, rows, l, &mut o, true);
                reference = o;
            }
            let mut fused = vec![f32::NAN; rows * COLS];
            point_mlp_fused(&input, rows, &layers, &mut fused);
            let scale = reference.iter().fold(0f32, |m, v| m.max(v.abs()));
            assert!(
                scale > 0.1 && reference.contains(&0.0),
                "ReLU active and not"
            );
            for (i, (a, b)) in fused.iter().zip(&reference).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-5 * scale,
                    "rows {rows}, value {i}: {a} vs {b}"
                );
            }
        }
    }
}
