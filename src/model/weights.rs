//! Typed network weights, as stored in the ONNX file (dense weights row-major `[in, out]`).

/// One dense layer: `y = x @ w + b`, `w` row-major `[n_in, n_out]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Dense {
    pub n_in: usize,
    pub n_out: usize,
    pub w: Vec<f32>,
    pub b: Vec<f32>,
}

impl Dense {
    /// Weight `w[i, o]`.
    #[inline]
    pub fn at(&self, i: usize, o: usize) -> f32 {
        self.w[i * self.n_out + o]
    }
}

/// All weights of a `circnet-star-v1` network.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    /// Positional-encoding frequency matrix `[3, 3L]` (checked against the contract on import).
    pub pe_freq: Vec<f32>,
    /// Point MLP layers (ReLU after each).
    pub point: Vec<Dense>,
    /// Star convolution weight generator `C -> C*beta` (ReLU).
    pub star: Dense,
    /// Global MLP layers (ReLU after each).
    pub global: Vec<Dense>,
    /// Cell logits `G -> T`.
    pub logit: Dense,
    /// Offsets `G -> T*S*3`, column `(t*S + s)*3 + a`.
    pub offset: Dense,
}

/// The contract's frequency matrix: `F[c, c*L + i] = 2^i`, zero elsewhere, row-major `[3, 3L]`.
pub fn expected_pe_freq(levels: usize) -> Vec<f32> {
    let cols = 3 * levels;
    let mut f = vec![0f32; 3 * cols];
    for c in 0..3 {
        for i in 0..levels {
            f[c * cols + c * levels + i] = (2f64.powi(i as i32)) as f32;
        }
    }
    f
}
