//! The model metadata (`metadata_props["circmesh.config"]`), see docs/model-contract.md.

use serde::{Deserialize, Serialize};

/// Metadata key holding the JSON config.
pub const CONFIG_KEY: &str = "circmesh.config";
/// The only format version this importer understands.
pub const FORMAT_VERSION: u32 = 2;
/// The only architecture this importer implements.
pub const ARCHITECTURE: &str = "circnet-star-v1";
/// The only canonical patch frame implemented (`crate::knn::frame`).
pub const FRAME: &str = "pca-nn-v1";
/// Largest neighbourhood accepted (the contract uses 50); bounds per-patch buffers.
pub const MAX_K: usize = 1 << 16;
/// Largest `decode.candidates` (bounds the decoder's per-centre arrays and the shader's).
pub const MAX_DECODE_CANDIDATES: usize = 8;
/// The cell ordering string of the contract.
pub const CELL_ORDER: &str = "t = (i_rho * n_theta + i_theta) * n_phi + i_phi";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelConfig {
    pub format_version: u32,
    pub architecture: String,
    pub k: usize,
    pub eta0: f64,
    /// Canonical patch frame the rows are rotated into.
    pub frame: String,
    pub pe_levels: usize,
    pub s: usize,
    pub anchors: AnchorConfig,
    pub widths: Widths,
    pub threshold: f64,
    pub decode: DecodeConfig,
    /// Free-form training summary.
    #[serde(default)]
    pub training: serde_json::Value,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnchorConfig {
    pub n_rho: usize,
    pub n_theta: usize,
    pub n_phi: usize,
    pub d_rho: f64,
    pub d_theta: f64,
    pub d_phi: f64,
    pub cell_order: String,
    pub offset_order: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Widths {
    pub point: Vec<usize>,
    pub star_beta: usize,
    pub global: Vec<usize>,
}

/// Parameters of the empty-circumsphere decoding (docs/model-contract.md, "Decoding").
/// Files written before that rule carry only `fit_tol`; the others take their defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DecodeConfig {
    /// Tolerance of the nearest-sphere rule of format 2's first files; kept so that they load,
    /// not used by the decoding any more.
    #[serde(default = "default_fit_tol")]
    pub fit_tol: f64,
    /// Rows, ranked by their sphere fit, that may form the triangle (2..=8).
    #[serde(default = "default_candidates")]
    pub candidates: usize,
    /// Largest distance of the triangle's circumcentre from the predicted centre, relative to
    /// the predicted radius.
    #[serde(default = "default_centre_tol")]
    pub centre_tol: f64,
    /// A row closer to the circumcentre than `(1 - empty_margin)` times the circumradius
    /// makes the circumsphere non-empty.
    #[serde(default = "default_empty_margin")]
    pub empty_margin: f64,
}

fn default_fit_tol() -> f64 {
    0.2
}

fn default_candidates() -> usize {
    6
}

fn default_centre_tol() -> f64 {
    0.8
}

fn default_empty_margin() -> f64 {
    0.02
}

impl ModelConfig {
    /// Number of anchor cells `T`.
    pub fn n_cells(&self) -> usize {
        self.anchors.n_rho * self.anchors.n_theta * self.anchors.n_phi
    }

    /// Width `C` of the point features (last point MLP layer).
    pub fn point_width(&self) -> usize {
        self.widths.point.last().copied().unwrap_or(0)
    }

    /// Width of the star convolution output, `C * beta`.
    pub fn star_width(&self) -> usize {
        self.point_width() * self.widths.star_beta
    }

    /// Width `G` of the global features (last global MLP layer).
    pub fn global_width(&self) -> usize {
        self.widths.global.last().copied().unwrap_or(0)
    }

    /// Per-neighbour input width after positional encoding: `3 + 6 L`.
    pub fn pe_width(&self) -> usize {
        3 + 6 * self.pe_levels
    }

    /// Semantic checks beyond the JSON shape; the error is a short reason.
    pub fn validate(&self) -> Result<(), String> {
        if self.format_version != FORMAT_VERSION {
            return Err(format!(
                "format_version {}, expected {FORMAT_VERSION}",
                self.format_version
            ));
        }
        if self.architecture != ARCHITECTURE {
            return Err(format!(
                "architecture {}, expected {ARCHITECTURE}",
                self.architecture
            ));
        }
        if self.frame != FRAME {
            return Err(format!("patch frame {}, expected {FRAME}", self.frame));
        }
        let a = &self.anchors;
        if self.k < 2 {
            return Err(format!("k = {} (need at least 2)", self.k));
        }
        if self.k > MAX_K {
            return Err(format!("k = {} too large (at most {MAX_K})", self.k));
        }
        if !(self.eta0.is_finite() && self.eta0 > 0.0) {
            return Err(format!("eta0 = {} is not positive", self.eta0));
        }
        if self.pe_levels == 0 || self.pe_levels > 60 {
            return Err(format!("pe_levels = {} out of range", self.pe_levels));
        }
        if self.s == 0 {
            return Err("s = 0".into());
        }
        if a.n_rho == 0 || a.n_theta == 0 || a.n_phi == 0 {
            return Err("empty anchor grid".into());
        }
        for (name, d) in [
            ("d_rho", a.d_rho),
            ("d_theta", a.d_theta),
            ("d_phi", a.d_phi),
        ] {
            if !(d.is_finite() && d > 0.0) {
                return Err(format!("anchors.{name} = {d} is not positive"));
            }
        }
        if a.cell_order != CELL_ORDER {
            return Err(format!(
                "anchors.cell_order \"{}\" unsupported",
                a.cell_order
            ));
        }
        if a.offset_order != ["rho", "theta", "phi"] {
            return Err(format!(
                "anchors.offset_order {:?}, expected [rho, theta, phi]",
                a.offset_order
            ));
        }
        let w = &self.widths;
        if w.point.len() != 3 || w.global.len() != 2 {
            return Err(format!(
                "widths: {} point and {} global layers, expected 3 and 2",
                w.point.len(),
                w.global.len()
            ));
        }
        if w.point.iter().chain(&w.global).any(|&x| x == 0) || w.star_beta == 0 {
            return Err("a layer width is 0".into());
        }
        // Sizes are multiplied later (cells, C * beta, T * S * 3): they must not overflow.
        let cells = a
            .n_rho
            .checked_mul(a.n_theta)
            .and_then(|x| x.checked_mul(a.n_phi));
        let offsets = cells.and_then(|t| t.checked_mul(self.s)?.checked_mul(3));
        let star = w.point[2].checked_mul(w.star_beta);
        if offsets.is_none() || star.is_none() {
            return Err("anchor grid or layer widths too large (sizes overflow)".into());
        }
        if !(self.threshold > 0.0 && self.threshold < 1.0) {
            return Err(format!("threshold = {} not in (0, 1)", self.threshold));
        }
        let d = &self.decode;
        if !(d.fit_tol.is_finite() && d.fit_tol >= 0.0) {
            return Err(format!("decode.fit_tol = {} invalid", d.fit_tol));
        }
        if !(2..=MAX_DECODE_CANDIDATES).contains(&d.candidates) {
            return Err(format!("decode.candidates = {} not in 2..=8", d.candidates));
        }
        if !(d.centre_tol.is_finite() && d.centre_tol >= 0.0) {
            return Err(format!("decode.centre_tol = {} invalid", d.centre_tol));
        }
        if !(d.empty_margin.is_finite() && (0.0..1.0).contains(&d.empty_margin)) {
            return Err(format!(
                "decode.empty_margin = {} not in [0, 1)",
                d.empty_margin
            ));
        }
        Ok(())
    }
}
