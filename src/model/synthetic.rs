//! Models with deterministic random weights at chosen widths, for parity tests and benchmarks
//! that must exercise real layer sizes without a trained file of those widths.

use super::{Dense, Model};

/// `base` (for its metadata: K, anchors, levels) re-widthed to point `[c, c, c]`, star `beta`
/// and global `[g, g]` (the shipped depth), as [`random_model_with_layers`].
pub fn random_model(
    base: &Model,
    c: usize,
    beta: usize,
    g: usize,
    seed: u64,
    logit_bias: f32,
) -> Model {
    random_model_with_layers(base, &[c, c, c], beta, &[g, g], seed, logit_bias)
}

/// `base` re-built with the given point and global layer widths (any depth) and star `beta`,
/// with He-scaled weights from a fixed linear congruential generator seeded by `seed`; logit
/// biases start at `logit_bias` so that few cells are selected.
pub fn random_model_with_layers(
    base: &Model,
    point: &[usize],
    beta: usize,
    global: &[usize],
    seed: u64,
    logit_bias: f32,
) -> Model {
    let mut m = base.clone();
    m.config.widths.point = point.to_vec();
    m.config.widths.star_beta = beta;
    m.config.widths.global = global.to_vec();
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
    // weights are drawn in layer order, so a given depth and seed always give the same model
    let mlp = |n_in: usize, widths: &[usize], dense: &mut dyn FnMut(usize, usize, f32) -> Dense| {
        let mut n = n_in;
        widths
            .iter()
            .map(|&w| {
                let layer = dense(n, w, 0.0);
                n = w;
                layer
            })
            .collect::<Vec<_>>()
    };
    let c = *point.last().expect("at least one point layer");
    let g = *global.last().expect("at least one global layer");
    let (t, s3) = (m.config.n_cells(), m.config.s * 3);
    m.weights.point = mlp(m.config.pe_width(), point, &mut dense);
    m.weights.star = dense(c, c * beta, 0.0);
    m.weights.global = mlp(c * beta, global, &mut dense);
    m.weights.logit = dense(g, t, logit_bias);
    m.weights.offset = dense(g, t * s3, 0.0);
    m
}
