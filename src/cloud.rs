//! Point storage and validation (NaN/Inf, duplicates, degenerate clouds).
//!
//! Points are never removed: output vertex indices must equal input indices, so validation
//! produces a `usable` mask of the points that take part in meshing instead.

use crate::io::InputError;
use crate::vec3::{cross, sub};
use std::collections::HashSet;
use std::hash::{BuildHasherDefault, Hasher};

/// K + 1 for the detector's K = 50 neighbours.
pub const MIN_POINTS: usize = 51;

/// Relative distance (to the largest bbox extent) under which points count as on a line/plane.
/// Loose enough to catch lines stored in f32 (relative rounding ~6e-8).
const FLAT_TOLERANCE: f64 = 1e-6;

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

/// Fails with [`InputError::ScaleUnsupported`] when `bbox`'s largest extent is outside
/// 2^±[`WORLD_EXTENT_EXP`] (tiled meshing does not rescale).
pub fn check_tiled_scale(bbox: &Bbox) -> Result<(), InputError> {
    let extent = bbox.max_extent();
    if extent > 0.0 && extent.is_finite() && exponent(extent).abs() > WORLD_EXTENT_EXP {
        return Err(InputError::ScaleUnsupported {
            extent,
            min: 2f64.powi(-WORLD_EXTENT_EXP),
            max: 2f64.powi(WORLD_EXTENT_EXP),
        });
    }
    Ok(())
}

/// Options for [`PointCloud::validate`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ValidateOptions {
    /// Mark NaN/Inf points unusable instead of failing.
    pub drop_invalid: bool,
    /// Fewest distinct usable points accepted (K + 1).
    pub min_points: usize,
    /// Mark far outliers ([`crate::outliers`]) unusable instead of failing.
    pub drop_outliers: bool,
}

impl Default for ValidateOptions {
    fn default() -> Self {
        ValidateOptions {
            drop_invalid: false,
            min_points: MIN_POINTS,
            drop_outliers: false,
        }
    }
}

/// Counts that do not depend on options; computed once and shared by `validate` and `info`.
#[derive(Debug, Clone, PartialEq)]
pub struct CloudStats {
    /// Finite and the first occurrence of its coordinates.
    pub usable: Vec<bool>,
    pub usable_count: usize,
    pub non_finite: usize,
    pub first_non_finite: Option<usize>,
    /// Finite points equal to an earlier point.
    pub duplicates: usize,
    /// Bounding box of the finite points.
    pub bbox: Option<Bbox>,
}

/// Outcome of a successful validation.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidationReport {
    /// Points that take part in meshing; all points are still written out.
    pub usable: Vec<bool>,
    pub usable_count: usize,
    /// NaN/Inf points (marked unusable; only possible with `drop_invalid`).
    pub non_finite: usize,
    /// Exact duplicates of an earlier point (marked unusable).
    pub duplicates: usize,
    /// Far outliers (marked unusable; only possible with `drop_outliers`).
    pub far_outliers: usize,
    pub bbox: Bbox,
    /// Normalised local frame for the usable points.
    pub frame: Frame,
    /// All usable points lie in one plane (allowed; reported for information).
    pub coplanar: bool,
}

/// Bit pattern key for exact-duplicate detection; -0.0 and 0.0 are the same point.
fn key(p: &[f64; 3]) -> (u64, u64, u64) {
    let b = p.map(|c| if c == 0.0 { 0u64 } else { c.to_bits() });
    (b[0], b[1], b[2])
}

/// Multiply-rotate hasher for duplicate keys: SipHash's flooding resistance is not needed to
/// find equal points, and this keeps a million-point check a few times faster.
#[derive(Default, Clone, Copy)]
struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        // Murmur3 finaliser: the table indexes by low bits, which the multiply leaves weak
        // (integer coordinates have all-zero low mantissa bits).
        let mut h = self.0;
        h ^= h >> 33;
        h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
        h ^= h >> 33;
        h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
        h ^ (h >> 33)
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }

    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
}

impl PointCloud {
    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Bounding box of the finite points.
    pub fn bbox(&self) -> Option<Bbox> {
        Bbox::of(&self.points)
    }

    /// NaN/Inf and duplicate counts, and the mask of finite first occurrences.
    pub fn stats(&self) -> CloudStats {
        let mut seen = HashSet::with_capacity_and_hasher(
            self.points.len(),
            BuildHasherDefault::<KeyHasher>::default(),
        );
        let mut stats = CloudStats {
            usable: Vec::with_capacity(self.points.len()),
            usable_count: 0,
            non_finite: 0,
            first_non_finite: None,
            duplicates: 0,
            bbox: self.bbox(),
        };
        for (i, p) in self.points.iter().enumerate() {
            let ok = if !p.iter().all(|c| c.is_finite()) {
                stats.non_finite += 1;
                stats.first_non_finite.get_or_insert(i);
                false
            } else if !seen.insert(key(p)) {
                stats.duplicates += 1;
                false
            } else {
                true
            };
            stats.usable.push(ok);
            stats.usable_count += ok as usize;
        }
        stats
    }

    /// Checks the cloud can be meshed and returns the mask of usable points.
    pub fn validate(&self, opts: &ValidateOptions) -> Result<ValidationReport, InputError> {
        let mut stats = self.stats();
        let far_outliers = self.mark_far_outliers(&mut stats, opts.drop_outliers)?;
        if let (false, Some(first)) = (opts.drop_invalid, stats.first_non_finite) {
            return Err(InputError::NonFinite {
                count: stats.non_finite,
                first,
            });
        }
        let finite = self.points.len() - stats.non_finite;
        if stats.usable_count == 1 && finite > 1 {
            return Err(InputError::AllIdentical { count: finite });
        }
        if stats.usable_count < opts.min_points.max(1) {
            return Err(InputError::TooFewPoints {
                needed: opts.min_points,
                got: stats.usable_count,
            });
        }
        // usable_count >= 1 implies a finite point, hence a bbox.
        let Some(bbox) = stats.bbox else {
            return Err(InputError::TooFewPoints {
                needed: opts.min_points,
                got: 0,
            });
        };
        let extent = bbox.max_extent();
        if !extent.is_finite() {
            return Err(InputError::ScaleOverflow { extent });
        }
        let frame = Frame::of_bbox(&bbox);
        let usable_points = || {
            self.points
                .iter()
                .zip(&stats.usable)
                .filter(|(_, &u)| u)
                .map(|(p, _)| frame.to_local(p))
        };
        let flatness = flatness(usable_points);
        if flatness.collinear {
            return Err(InputError::Collinear {
                count: stats.usable_count,
            });
        }
        Ok(ValidationReport {
            usable: stats.usable,
            usable_count: stats.usable_count,
            non_finite: stats.non_finite,
            duplicates: stats.duplicates,
            far_outliers,
            bbox,
            frame,
            coplanar: flatness.coplanar,
        })
    }
}

impl PointCloud {
    /// Finds the far outliers among the usable points: refuses them, or (`drop`) marks them
    /// unusable and shrinks the bounding box to the rest. Returns how many were dropped.
    fn mark_far_outliers(&self, stats: &mut CloudStats, drop: bool) -> Result<usize, InputError> {
        let usable = || {
            self.points
                .iter()
                .zip(&stats.usable)
                .filter(|(_, &u)| u)
                .map(|(p, _)| p)
        };
        let mut sample = crate::outliers::StreamSample::default();
        usable().for_each(|p| sample.push(p));
        let Some(limit) = sample.far_limit() else {
            return Ok(0);
        };
        if stats.bbox.as_ref().is_none_or(|b| limit.contains(b)) {
            return Ok(0);
        }
        let far: Vec<usize> = (0..self.points.len())
            .filter(|&i| stats.usable[i] && limit.is_far(&self.points[i]))
            .collect();
        if far.is_empty() {
            return Ok(0);
        }
        if !drop {
            return Err(InputError::FarOutliers {
                count: far.len(),
                first: far[0],
                factor: crate::outliers::FAR_FACTOR,
            });
        }
        for &i in &far {
            stats.usable[i] = false;
        }
        stats.usable_count -= far.len();
        let kept = self.points.iter().zip(&stats.usable).filter(|(_, &u)| u);
        stats.bbox = Bbox::of(kept.map(|(p, _)| p));
        Ok(far.len())
    }
}

struct Flatness {
    collinear: bool,
    coplanar: bool,
}

fn norm(a: &[f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Line and plane tests on points in a unit-sized local frame, in a few linear passes:
/// a = any point, b = farthest from a, c = farthest from line ab, then distances to plane abc.
fn flatness<I: Iterator<Item = [f64; 3]>>(points: impl Fn() -> I) -> Flatness {
    let flat = Flatness {
        collinear: true,
        coplanar: true,
    };
    let Some(a) = points().next() else {
        return flat;
    };
    let farthest = |f: &dyn Fn(&[f64; 3]) -> f64| {
        points()
            .map(|p| (f(&p), p))
            .fold((0.0, a), |best, x| if x.0 > best.0 { x } else { best })
    };
    let (dab, b) = farthest(&|p| norm(&sub(p, &a)));
    if dab == 0.0 {
        return flat;
    }
    let ab = sub(&b, &a);
    let (dline, c) = farthest(&|p| norm(&cross(&sub(p, &a), &ab)) / dab);
    if dline <= FLAT_TOLERANCE {
        return flat;
    }
    let n = cross(&ab, &sub(&c, &a));
    let nn = norm(&n);
    let (dplane, _) = farthest(&|p| dot(&sub(p, &a), &n).abs() / nn);
    Flatness {
        collinear: false,
        coplanar: dplane <= FLAT_TOLERANCE,
    }
}

/// Nearest-neighbour queries used to estimate the mean spacing; more adds little precision.
const SPACING_QUERIES: usize = 50_000;

/// Mean distance from a usable point to its nearest other usable point (world units), or
/// `None` with fewer than two usable points. Computed in the normalised frame for robustness;
/// large clouds are estimated from an evenly strided subset of query points.
pub fn mean_spacing(points: &[[f64; 3]], usable: &[bool]) -> Option<f64> {
    use kiddo::{ImmutableKdTree, SquaredEuclidean};
    use rayon::prelude::*;
    let bbox = Bbox::of(
        points
            .iter()
            .zip(usable)
            .filter(|(_, &u)| u)
            .map(|(p, _)| p),
    )?;
    if !bbox.max_extent().is_finite() {
        return None;
    }
    let frame = Frame::of_bbox(&bbox);
    let local: Vec<[f64; 3]> = points
        .iter()
        .zip(usable)
        .filter(|(_, &u)| u)
        .map(|(p, _)| frame.to_local(p))
        .collect();
    if local.len() < 2 {
        return None;
    }
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&local).ok()?;
    let two = std::num::NonZeroUsize::new(2)?;
    let stride = local.len().div_ceil(SPACING_QUERIES);
    let queries: Vec<&[f64; 3]> = local.iter().step_by(stride).collect();
    let sum: f64 = queries
        .par_iter()
        .map(|p| {
            let nn = tree
                .query(p)
                .nearest_n::<SquaredEuclidean<f64>>(two)
                .execute();
            nn.iter().map(|r| r.distance).fold(0.0, f64::max).sqrt()
        })
        .sum();
    Some(sum / queries.len() as f64 * frame.scale)
}
