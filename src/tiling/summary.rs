//! The summary of a tiled run: the usual mesh summary plus the tiling counters and peak memory.

use super::engine::TilingStats;
use crate::detect::Detector;
use crate::mesh::MeshReport;
use crate::pipeline::MeshSummary;
use crate::progress::{Progress, StageTimes};
use std::fmt;

/// Summary of a tiled run: the usual summary plus tiles and peak memory.
#[derive(Debug, Clone)]
pub struct TiledSummary {
    pub mesh: MeshSummary,
    pub tiling: TilingStats,
    /// Peak resident memory of the process (VmHWM), bytes, when known.
    pub peak_rss: Option<u64>,
}

impl TiledSummary {
    /// The summary of a finished tiled run of `points.0` points (`points.1` usable); prints
    /// the counters with `-v`.
    pub(crate) fn new(
        points: (usize, usize),
        stats: TilingStats,
        report: MeshReport,
        detector: &dyn Detector,
        times: StageTimes,
        progress: &Progress,
    ) -> TiledSummary {
        progress.detail(&format!(
            "tiling: {stats:?}\n  faces by source: {}\n  mesh: {report:?}",
            stats.sources
        ));
        TiledSummary {
            mesh: MeshSummary {
                points: points.0,
                usable_points: points.1,
                candidates: stats.candidates,
                report,
                filled_holes: stats.holes.filled,
                backend: detector.name().to_string(),
                times,
            },
            tiling: stats,
            peak_rss: crate::progress::peak_rss_bytes(),
        }
    }
}

impl fmt::Display for TiledSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}; {} tiles", self.mesh, self.tiling.tiles)?;
        if let Some(b) = self.peak_rss {
            write!(f, ", peak memory {:.0} MB", b as f64 / 1e6)?;
        }
        Ok(())
    }
}
