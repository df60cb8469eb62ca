//! The passes over an input file before out-of-core meshing, shared by the one-process run
//! (`file`) and the run-directory steps (`steps`), so both plan and spill the same tiles:
//!
//! * [`scan`] (pass 1a): count, bounding box, non-finite points, a digest of the points and
//!   a sample for the far-outlier limit;
//! * [`far_outliers_and_checks`]: far outliers refused or dropped (only when spilled: in memory
//!   the cloud's validation handles them), too few points, the tiled scale, the u32 range;
//! * [`plan_pass`] (pass 1b): per-cell counts and the tile plan;
//! * [`spill_pass`] (pass 2): each tile's points to its spill file.

use super::grid::Grid;
use super::identity::{check_unchanged, PointDigest};
use super::options::target_cells;
use super::plan::TilePlan;
use super::spill::{SpillSource, SpillWriter};
use crate::cloud::outliers::{FarLimit, StreamSample};
use crate::cloud::{Bbox, CloudError};
use crate::io;
use crate::pipeline::{MeshError, MeshOptions};
use std::path::Path;

/// What pass 1a learns about the input.
pub(crate) struct Scan {
    pub n: u64,
    /// Of the finite points.
    pub bbox: Option<Bbox>,
    pub non_finite: usize,
    pub first_non_finite: Option<usize>,
    /// Every coordinate is a float32 exactly (the output can store `float`).
    pub exact_in_f32: bool,
    pub digest: PointDigest,
    pub sample: StreamSample,
}

/// Pass 1a over `input`.
pub(crate) fn scan(input: &Path) -> Result<Scan, MeshError> {
    let mut s = Scan {
        n: 0,
        bbox: None,
        non_finite: 0,
        first_non_finite: None,
        exact_in_f32: true,
        digest: PointDigest::default(),
        sample: StreamSample::default(),
    };
    io::stream_points(input, &mut |chunk| {
        s.digest.update(chunk);
        for p in chunk {
            if p.iter().all(|c| c.is_finite()) {
                s.sample.push(p);
                Bbox::grow(&mut s.bbox, p);
                s.exact_in_f32 &= p.iter().all(|&c| io::exact_in_f32(c));
            } else {
                s.non_finite += 1;
                s.first_non_finite.get_or_insert(s.n as usize);
            }
            s.n += 1;
        }
    })?;
    Ok(s)
}

/// Refuses non-finite points unless the options drop them.
pub(crate) fn check_finite(s: &Scan, opts: &MeshOptions) -> Result<(), MeshError> {
    match (opts.drop_invalid, s.first_non_finite) {
        (false, Some(first)) => Err(CloudError::NonFinite {
            count: s.non_finite,
            first,
        }
        .into()),
        _ => Ok(()),
    }
}

/// A pass counting the far outliers beyond `limit`: their number, the first one's index, and
/// the bounding box of the other finite points.
fn far_outliers(
    input: &Path,
    limit: &FarLimit,
    digest: &PointDigest,
) -> Result<(usize, usize, Option<Bbox>), MeshError> {
    let (mut count, mut first, mut i) = (0usize, 0usize, 0usize);
    let mut again = PointDigest::default();
    let mut rest: Option<Bbox> = None;
    io::stream_points(input, &mut |chunk| {
        again.update(chunk);
        for p in chunk {
            if p.iter().all(|c| c.is_finite()) {
                if limit.is_far(p) {
                    first = if count == 0 { i } else { first };
                    count += 1;
                } else {
                    Bbox::grow(&mut rest, p);
                }
            }
            i += 1;
        }
    })?;
    check_unchanged(input, digest, &again)?;
    Ok((count, first, rest))
}

/// The points an out-of-core run meshes: the far-outlier limit with the count beyond it
/// (spilled runs only), the bounding box of the rest and the most usable points.
pub(crate) struct Kept {
    pub far: Option<(FarLimit, usize)>,
    pub bbox: Bbox,
    pub usable_max: usize,
}

/// Far outliers: they would stretch the grid, so a spilled run refuses them, or drops them
/// from pass 1b on (the box of the rest). Then the checks every tiled run makes: more than K
/// usable points, a tiled scale, indices within u32.
pub(crate) fn far_outliers_and_checks(
    input: &Path,
    s: &Scan,
    k: usize,
    opts: &MeshOptions,
    spilled: bool,
) -> Result<Kept, MeshError> {
    let mut far = None;
    let mut bbox = s.bbox;
    if let (true, Some(limit), Some(b)) = (spilled, s.sample.clone().far_limit(), &bbox) {
        if !limit.contains(b) {
            let (count, first, rest) = far_outliers(input, &limit, &s.digest)?;
            if count > 0 && !opts.drop_outliers {
                return Err(CloudError::FarOutliers {
                    count,
                    first,
                    factor: crate::cloud::outliers::FAR_FACTOR,
                }
                .into());
            }
            far = Some((limit, count));
            bbox = rest;
        }
    }
    let usable_max = s.n as usize - s.non_finite - far.map_or(0, |f| f.1);
    let Some(bbox) = bbox.filter(|_| usable_max > k) else {
        return Err(CloudError::TooFewPoints {
            needed: k + 1,
            got: usable_max,
        }
        .into());
    };
    crate::cloud::check_tiled_scale(&bbox)?;
    if s.n > u32::MAX as u64 {
        return Err(MeshError::Tiling(format!(
            "{} points exceed the u32 index range",
            s.n
        )));
    }
    Ok(Kept {
        far,
        bbox,
        usable_max,
    })
}

/// Whether `p` is a far outlier left out of the run.
pub(crate) fn is_far(far: Option<&FarLimit>, p: &[f64; 3]) -> bool {
    far.is_some_and(|l| l.is_far(p))
}

/// Pass 1b: the per-cell counts of the kept points and the tile plan over them.
pub(crate) fn plan_pass(
    input: &Path,
    s: &Scan,
    kept: &Kept,
    tile_points: usize,
) -> Result<TilePlan, MeshError> {
    let far = kept.far.as_ref().map(|f| &f.0);
    let grid = Grid::new(&kept.bbox, target_cells(s.n as usize));
    let mut counts = vec![0u32; grid.n_cells()];
    let mut again = PointDigest::default();
    io::stream_points(input, &mut |chunk| {
        again.update(chunk);
        for p in chunk
            .iter()
            .filter(|p| p.iter().all(|c| c.is_finite()) && !is_far(far, p))
        {
            counts[grid.cell_index(p)] += 1;
        }
    })?;
    check_unchanged(input, &s.digest, &again)?;
    Ok(TilePlan::new(grid, &counts, tile_points.max(1)))
}

/// Pass 2: every kept point of `input` into the spill file of its tile. Returns the files
/// and the digest of the points this pass read (the caller compares it with pass 1's).
pub(crate) fn spill_pass(
    input: &Path,
    plan: &TilePlan,
    far: Option<&FarLimit>,
    mut spill: SpillWriter,
) -> Result<(SpillSource, PointDigest), MeshError> {
    let mut gid = 0u32;
    let mut spill_err = None;
    let mut again = PointDigest::default();
    io::stream_points(input, &mut |chunk| {
        again.update(chunk);
        for p in chunk {
            if spill_err.is_none() && !is_far(far, p) {
                if let Err(e) = spill.push(&plan.grid, gid, p) {
                    spill_err = Some(e);
                }
            }
            gid += 1;
        }
    })?;
    if let Some(e) = spill_err {
        return Err(MeshError::Tiling(format!("writing spill files: {e}")));
    }
    let source = spill
        .finish()
        .map_err(|e| MeshError::Tiling(format!("writing spill files: {e}")))?;
    Ok((source, again))
}
