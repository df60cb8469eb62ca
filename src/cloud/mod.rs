//! Point storage and validation (NaN/Inf, duplicates, degenerate clouds).
//!
//! Points are never removed: output vertex indices must equal input indices, so validation
//! produces a `usable` mask of the points that take part in meshing instead.

mod error;
pub mod outliers;
mod validate;

pub use error::CloudError;
pub use validate::{mean_spacing, CloudStats, ValidateOptions, ValidationReport};

/// K + 1 for the detector's K = 50 neighbours.
pub const MIN_POINTS: usize = 51;

/// An input point cloud; coordinates are kept in f64 whatever the file precision.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    pub points: Vec<[f64; 3]>,
}

/// Axis-aligned bounding box of finite points.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Bbox {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl Bbox {
    /// Bounding box of the finite points, or `None` when there are none.
    pub fn of<'a>(points: impl IntoIterator<Item = &'a [f64; 3]>) -> Option<Bbox> {
        let mut bbox: Option<Bbox> = None;
        for p in points
            .into_iter()
            .filter(|p| p.iter().all(|c| c.is_finite()))
        {
            Bbox::grow(&mut bbox, p);
        }
        bbox
    }

    /// Grows `bbox` (started when `None`) to hold `p`; for passes that stream the points.
    pub fn grow(bbox: &mut Option<Bbox>, p: &[f64; 3]) {
        let b = bbox.get_or_insert(Bbox { min: *p, max: *p });
        b.min = std::array::from_fn(|k| b.min[k].min(p[k]));
        b.max = std::array::from_fn(|k| b.max[k].max(p[k]));
    }

    /// Centre, computed without overflow even for extents near f64::MAX.
    pub fn centre(&self) -> [f64; 3] {
        std::array::from_fn(|k| self.min[k] * 0.5 + self.max[k] * 0.5)
    }

    /// Extent per axis; infinite when the range overflows f64.
    pub fn extent(&self) -> [f64; 3] {
        std::array::from_fn(|k| self.max[k] - self.min[k])
    }

    pub fn max_extent(&self) -> f64 {
        self.extent().into_iter().fold(0.0, f64::max)
    }

    /// Diagonal length, scaled so that 1e-200 or 1e200 extents do not under/overflow.
    pub fn diagonal(&self) -> f64 {
        let m = self.max_extent();
        if m == 0.0 || !m.is_finite() {
            return m;
        }
        let e = self.extent();
        m * e.iter().map(|x| (x / m) * (x / m)).sum::<f64>().sqrt()
    }
}

/// A similarity frame: `local = (world - centre) / scale`. Meshing and metrics work in such
/// frames so that 1e30 and 1e-30 coordinate scales behave like unit-sized clouds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub centre: [f64; 3],
    pub scale: f64,
}

impl Frame {
    /// Frame centred on the bbox with `scale` = its largest extent (1 if the box is a point).
    pub fn of_bbox(bbox: &Bbox) -> Frame {
        let s = bbox.max_extent();
        Frame {
            centre: bbox.centre(),
            scale: if s > 0.0 && s.is_finite() { s } else { 1.0 },
        }
    }

    pub fn to_local(&self, p: &[f64; 3]) -> [f64; 3] {
        std::array::from_fn(|k| (p[k] - self.centre[k]) / self.scale)
    }

    pub fn to_world(&self, p: &[f64; 3]) -> [f64; 3] {
        std::array::from_fn(|k| p[k] * self.scale + self.centre[k])
    }
}

/// Largest extents, as powers of two, that meshing handles in world units: squared distances
/// and squared areas (fourth powers of the point spacing) stay inside f64's normal range.
/// Tiled meshing refuses clouds outside it ([`check_tiled_scale`]); in-memory meshing rescales.
pub const WORLD_EXTENT_EXP: i32 = 150;

/// In-memory meshing rescales clouds whose largest extent is outside 2^±this.
const RESCALE_EXP: i32 = 64;

/// `e` with `2^e <= x < 2^(e+1)` (about; only used to pick a scale), for finite `x > 0`.
fn exponent(x: f64) -> i32 {
    x.log2().floor() as i32
}

/// `points` scaled by an exact power of two (only exponents change, so every comparison and
/// ratio of distances is as before) that brings `bbox`'s largest extent to about 1, when that
/// extent is outside 2^±64; `None` when it is inside (or zero, or not finite). Meshing the
/// result gives the faces the same cloud gets at unit scale.
pub fn rescaled_pow2(points: &[[f64; 3]], bbox: &Bbox) -> Option<Vec<[f64; 3]>> {
    let extent = bbox.max_extent();
    if !(extent > 0.0 && extent.is_finite()) {
        return None;
    }
    let e = exponent(extent);
    if e.abs() <= RESCALE_EXP {
        return None;
    }
    // Two factors, each a normal power of two, so that 2^-e is reachable for any f64 extent
    // (e from -1074 to 1023) and the intermediate stays near 2^(e/2).
    let half = -e / 2;
    let (f1, f2) = (2f64.powi(half), 2f64.powi(-e - half));
    Some(points.iter().map(|p| p.map(|c| c * f1 * f2)).collect())
}

/// Fails with [`CloudError::ScaleUnsupported`] when `bbox`'s largest extent is outside
/// 2^±[`WORLD_EXTENT_EXP`] (tiled meshing does not rescale).
pub fn check_tiled_scale(bbox: &Bbox) -> Result<(), CloudError> {
    let extent = bbox.max_extent();
    if extent > 0.0 && extent.is_finite() && exponent(extent).abs() > WORLD_EXTENT_EXP {
        return Err(CloudError::ScaleUnsupported {
            extent,
            min: 2f64.powi(-WORLD_EXTENT_EXP),
            max: 2f64.powi(WORLD_EXTENT_EXP),
        });
    }
    Ok(())
}
