//! Validation of a cloud before meshing: NaN/Inf, exact duplicates, far outliers, too few
//! points, degenerate (collinear) clouds. Produces the `usable` mask (points are never removed).

use super::{Bbox, CloudError, Frame, PointCloud, MIN_POINTS};
use glam::DVec3;
use std::collections::HashSet;
use std::hash::{BuildHasherDefault, Hasher};

/// Relative distance (to the largest bbox extent) under which points count as on a line/plane.
/// Loose enough to catch lines stored in f32 (relative rounding ~6e-8).
const FLAT_TOLERANCE: f64 = 1e-6;

/// Options for [`PointCloud::validate`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ValidateOptions {
    /// Mark NaN/Inf points unusable instead of failing.
    pub drop_invalid: bool,
    /// Fewest distinct usable points accepted (K + 1).
    pub min_points: usize,
    /// Mark far outliers ([`super::outliers`]) unusable instead of failing.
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
    pub fn validate(&self, opts: &ValidateOptions) -> Result<ValidationReport, CloudError> {
        let mut stats = self.stats();
        let far_outliers = self.mark_far_outliers(&mut stats, opts.drop_outliers)?;
        if let (false, Some(first)) = (opts.drop_invalid, stats.first_non_finite) {
            return Err(CloudError::NonFinite {
                count: stats.non_finite,
                first,
            });
        }
        let finite = self.points.len() - stats.non_finite;
        if stats.usable_count == 1 && finite > 1 {
            return Err(CloudError::AllIdentical { count: finite });
        }
        if stats.usable_count < opts.min_points.max(1) {
            return Err(CloudError::TooFewPoints {
                needed: opts.min_points,
                got: stats.usable_count,
            });
        }
        // usable_count >= 1 implies a finite point, hence a bbox.
        let Some(bbox) = stats.bbox else {
            return Err(CloudError::TooFewPoints {
                needed: opts.min_points,
                got: 0,
            });
        };
        let extent = bbox.max_extent();
        if !extent.is_finite() {
            return Err(CloudError::ScaleOverflow { extent });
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
            return Err(CloudError::Collinear {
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
    fn mark_far_outliers(&self, stats: &mut CloudStats, drop: bool) -> Result<usize, CloudError> {
        let usable = || {
            self.points
                .iter()
                .zip(&stats.usable)
                .filter(|(_, &u)| u)
                .map(|(p, _)| p)
        };
        let mut sample = super::outliers::StreamSample::default();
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
            return Err(CloudError::FarOutliers {
                count: far.len(),
                first: far[0],
                factor: super::outliers::FAR_FACTOR,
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

/// Line and plane tests on points in a unit-sized local frame, in a few linear passes:
/// a = any point, b = farthest from a, c = farthest from line ab, then distances to plane abc.
fn flatness<I: Iterator<Item = [f64; 3]>>(points: impl Fn() -> I) -> Flatness {
    let flat = Flatness {
        collinear: true,
        coplanar: true,
    };
    let points = || points().map(DVec3::from_array);
    let Some(a) = points().next() else {
        return flat;
    };
    let farthest = |f: &dyn Fn(DVec3) -> f64| {
        points()
            .map(|p| (f(p), p))
            .fold((0.0, a), |best, x| if x.0 > best.0 { x } else { best })
    };
    let (dab, b) = farthest(&|p| (p - a).length());
    if dab == 0.0 {
        return flat;
    }
    let ab = b - a;
    let (dline, c) = farthest(&|p| (p - a).cross(ab).length() / dab);
    if dline <= FLAT_TOLERANCE {
        return flat;
    }
    let n = ab.cross(c - a);
    let nn = n.length();
    let (dplane, _) = farthest(&|p| (p - a).dot(n).abs() / nn);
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
