//! The meshing pipeline for a cloud held in memory: validation → KNN patches → detect →
//! decode → mesh assembly. Patches are built and detected in batches so that memory for the
//! network's activations stays bounded whatever the cloud size.

use crate::cloud::{CloudError, PointCloud, ValidateOptions};
use crate::detect::{DetectError, Detector};
use crate::io::InputError;
use crate::knn::{KnnError, KnnIndex, PatchParams};
use crate::mesh::{assemble, AssembleOptions, Mesh, MeshReport};
use crate::progress::{Progress, StageTimes};
use std::fmt;

pub mod needed;
pub use needed::{detect_centres, CentreDetections, DetectRun, DetectScope};

/// Options of one meshing run.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshOptions {
    /// Cell confidence threshold; `None` uses the model's default.
    pub threshold: Option<f32>,
    /// Cells down to this confidence (below `threshold`) are kept as second-chance candidates,
    /// offered to the selection after the confident ones, where the mesh is still open.
    /// `None` keeps only the confident cells.
    pub second_chance: Option<f32>,
    /// Points whose patches are detected together (bounds activation memory).
    pub batch_points: usize,
    /// Detect every point, or only where the fans are not yet closed ([`DetectScope`]).
    pub detect: DetectScope,
    /// Mark NaN/Inf points unusable instead of refusing the cloud.
    pub drop_invalid: bool,
    /// Leave far outliers ([`crate::cloud::outliers`]) out of meshing instead of refusing the cloud.
    pub drop_outliers: bool,
    /// Mesh assembly (manifold selection, hole filling, orientation).
    pub assemble: AssembleOptions,
}

impl MeshOptions {
    /// Default detection batch: ~8k patches keep the CPU backend's buffers near 100 MB.
    pub const DEFAULT_BATCH_POINTS: usize = 8192;
    /// Lowest confidence of a second-chance cell (see bench/results/cracks.md).
    pub const DEFAULT_SECOND_CHANCE: f32 = 0.6;
}

impl Default for MeshOptions {
    fn default() -> Self {
        MeshOptions {
            threshold: None,
            second_chance: Some(Self::DEFAULT_SECOND_CHANCE),
            batch_points: Self::DEFAULT_BATCH_POINTS,
            detect: DetectScope::Needed,
            drop_invalid: false,
            drop_outliers: false,
            assemble: AssembleOptions::default(),
        }
    }
}

/// Why a run failed; each variant prints as one line.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("{0}")]
    Input(#[from] InputError),
    #[error("{0}")]
    Cloud(#[from] CloudError),
    #[error("{0}")]
    Knn(#[from] KnnError),
    #[error("{0}")]
    Detect(#[from] DetectError),
    #[error("tiling: {0}")]
    Tiling(String),
    /// A stream directory problem; the message names the directory.
    #[error("{0}")]
    Stream(String),
    #[error("{0}")]
    Output(#[from] crate::io::OutputError),
    /// The memory budget cannot hold the run (too small for any tile, or a tile too dense).
    #[error("{0}")]
    Budget(String),
    /// Meshing in one piece was asked for, but the cloud does not fit the memory budget.
    #[error(
        "meshing {points} points in one piece needs about {} MB, more than the {} MB budget",
        needed >> 20,
        budget >> 20
    )]
    OverBudget {
        points: u64,
        needed: u64,
        budget: u64,
    },
    /// The run's [`crate::progress::Cancel`] flag was set; nothing was written.
    #[error("interrupted")]
    Cancelled,
}

/// What a run produced, for the end-of-run summary line.
#[derive(Debug, Clone)]
pub struct MeshSummary {
    pub points: usize,
    pub usable_points: usize,
    pub candidates: usize,
    pub report: MeshReport,
    pub filled_holes: usize,
    pub backend: String,
    pub times: StageTimes,
}

impl fmt::Display for MeshSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let r = &self.report;
        write!(
            f,
            "{} points ({} used), {} triangles, {} non-manifold edges, {} boundary edges, \
             {} holes filled, backend {}; {} (total {:.2}s)",
            self.points,
            self.points - r.unused_vertices,
            r.faces,
            r.non_manifold_edges,
            r.boundary_edges,
            self.filled_holes,
            self.backend,
            self.times,
            self.times.total()
        )
    }
}

/// Detects the candidate triangles of the usable points of `points` (all of them, or only
/// where needed: `run.scope`).
pub fn detect_candidates(
    points: &[[f64; 3]],
    usable: &[bool],
    run: &DetectRun,
    progress: &Progress,
    times: &mut StageTimes,
) -> Result<CentreDetections, MeshError> {
    let params = PatchParams::from_config(&run.detector.model().config);
    let index = times.time("index", || KnnIndex::new(points, Some(usable), params))?;
    let centres: Vec<u32> = (0..points.len() as u32)
        .filter(|&i| usable[i as usize])
        .collect();
    let bar = progress.bar("detect", centres.len() as u64, "points");
    let found = detect_centres(&index, &centres, run, times, &mut |n| bar.inc(n as u64))?;
    bar.finish_and_clear();
    progress.detail(&format!(
        "detection: {} of {} points detected, {} fans closed by their neighbours' triangles",
        found.detected,
        centres.len(),
        found.inferred
    ));
    Ok(found)
}

/// Validates `cloud` for `detector`'s model (at least K + 1 distinct usable points), timed as
/// stage "validate".
pub fn validate_for(
    cloud: &PointCloud,
    detector: &dyn Detector,
    opts: &MeshOptions,
    times: &mut StageTimes,
) -> Result<crate::cloud::ValidationReport, MeshError> {
    let k = detector.model().config.k;
    let report = times.time("validate", || {
        cloud.validate(&ValidateOptions {
            drop_invalid: opts.drop_invalid,
            min_points: k + 1,
            drop_outliers: opts.drop_outliers,
        })
    })?;
    Ok(report)
}

/// Meshes a cloud held in memory. The output's vertices are the input points, in input order.
pub fn mesh_cloud(
    cloud: &PointCloud,
    detector: &dyn Detector,
    opts: &MeshOptions,
    progress: &Progress,
) -> Result<(Mesh, MeshSummary), MeshError> {
    let mut times = StageTimes::default();
    let validated = validate_for(cloud, detector, opts, &mut times)?;
    let threshold = opts.threshold.unwrap_or(detector.model().threshold());
    // 1e-200 or 1e200 scales would under/overflow squared distances: mesh an exactly rescaled
    // copy (same faces as at unit scale) and write the input points.
    let rescaled = crate::cloud::rescaled_pow2(&cloud.points, &validated.bbox);
    let points = rescaled.as_deref().unwrap_or(&cloud.points);
    // second-chance cells: detected with the lower threshold, split again by confidence
    let low = opts.second_chance.filter(|&t| t > 0.0 && t < threshold);
    let run = DetectRun {
        detector,
        threshold: low.unwrap_or(threshold),
        confident: threshold,
        scope: opts.detect,
        batch_points: opts.batch_points,
        cancel: progress.cancel_flag(),
    };
    let found =
        detect_candidates(points, &validated.usable, &run, progress, &mut times)?.candidates;
    if progress.cancelled() {
        return Err(MeshError::Cancelled);
    }
    let mut aopts = opts.assemble.clone();
    if low.is_some() {
        aopts.confident_threshold = Some(threshold);
    }
    let (mut mesh, stats) = times.time("assemble", || assemble(points, &found, &aopts));
    if rescaled.is_some() {
        mesh.vertices.clone_from(&cloud.points);
    }
    progress.detail(&format!(
        "assembly: {} candidates, {} soup triangles\n  faces by source: {}\n  selection: {:?}\n  \
         completion: {:?}\n  holes: {:?}\n  crack holes: {:?}\n  shadow holes: {:?}\n  \
         seconds: {:?}",
        stats.candidates,
        stats.soup_triangles,
        stats.sources,
        stats.manifold,
        stats.complete,
        stats.holes,
        stats.crack_holes,
        stats.shadow_holes,
        stats.seconds
    ));
    let summary = MeshSummary {
        points: cloud.points.len(),
        usable_points: validated.usable_count,
        candidates: found.iter().filter(|c| c.confidence >= threshold).count(),
        report: stats.report.clone(),
        filled_holes: stats.holes.filled,
        backend: detector.name().to_string(),
        times,
    };
    Ok((mesh, summary))
}
