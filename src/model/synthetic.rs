//! Models with deterministic random weights at chosen widths, for parity tests and benchmarks
//! that must exercise real layer sizes without a trained file of those widths.

use super::{Dense, Model};

/// `base` (for its metadata: K, anchors, levels) re-widthed to point `[c, c, c]`, star `beta`
/// and global `[g, g]`, with He-scaled weights from a fixed linear congruential generator
/// seeded by `seed`; logit biases start at `logit_bias` so that few cells are selected.
pub fn random_model(
    base: &Model,
    c: usize,
    beta: usize,
    g: usize,
    seed: u64,
    logit_bias: f32,
) -> Model {
    let mut m = base.clone();
    m.config.widths.point = vec![c, c, c];
    m.config.widths.star_beta = beta;
    m.config.widths.global = vec![g, g];
    let mut x = seed;
    let mut rnd = move || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let mut dense = |n_in: usize, n_out: usize, bias: f32| Dense {
        n_in,
        n_out,
        w: (0..n_in * n_out)
            .map(|_| (rnd() * (6.0 / n_in as f64).sqrt()) as f32)
            .collect(),
        b: (0..n_out).map(|_| bias + 0.1 * rnd() as f32).collect(),
    };
    let pw = m.config.pe_width();
    let t = m.config.n_cells();
    let s3 = m.config.s * 3;
    m.weights.point = vec![dense(pw, c, 0.0), dense(c, c, 0.0), dense(c, c, 0.0)];
    m.weights.star = dense(c, c * beta, 0.0);
    m.weights.global = vec![dense(c * beta, g, 0.0), dense(g, g, 0.0)];
    m.weights.logit = dense(g, t, logit_bias);
    m.weights.offset = dense(g, t * s3, 0.0);
    m
}
