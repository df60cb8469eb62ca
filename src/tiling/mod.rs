//! Tiled (out-of-core) meshing: a global grid over the bounding box, tiles chosen adaptively
//! (kd split of the grid-cell counts until each tile holds at most `tile_points` points),
//! halos wide enough for exact KNN, a deterministic owner rule for triangles, and seams
//! stitched by seeding each tile's manifold selection with the faces of finalised neighbours.
//! See `engine` for the rules and `stream` for `--stream DIR`.

pub mod engine;
pub mod file;
pub mod fragments;
pub mod grid;
pub mod source;
pub mod spill;
pub mod stream;

pub use engine::{TilePlan, TileResult, TileState, TilingStats};
pub use file::mesh_file_tiled;
pub use grid::{plan_tiles, CellBox, Grid, TileBox};
pub use source::{HaloPoints, MemorySource, TileSource};
pub use stream::{Manifest, TileStreamer};

use crate::cloud::PointCloud;
use crate::detect::Detector;
use crate::mesh::{check_faces, Mesh};
use crate::pipeline::{MeshError, MeshOptions, MeshSummary};
use crate::progress::{Progress, StageTimes};
use std::fmt;
use std::path::PathBuf;

/// Options of tiled meshing.
#[derive(Debug, Clone, PartialEq)]
pub struct TileOptions {
    /// Most points owned by one tile (a single grid cell may hold more).
    pub tile_points: usize,
    /// Write each finalised tile and a manifest into this directory.
    pub stream_dir: Option<PathBuf>,
    /// [`mesh_file_tiled`] spills clouds of more points than this to per-tile temporary
    /// files; smaller ones are read into memory.
    pub spill_above: usize,
    /// Directory for the spill files (default: the system temporary directory).
    pub spill_dir: Option<PathBuf>,
}

impl TileOptions {
    /// Default tile size: see bench/tiling_bench.py (memory per tile ~ 1 KB per point for the
    /// KNN index, patches and candidates; larger tiles give fewer seams and halo points).
    pub const DEFAULT_TILE_POINTS: usize = 200_000;
    /// Clouds up to this size are held in memory (~100 bytes per point in all).
    pub const DEFAULT_SPILL_ABOVE: usize = 1_000_000;
}

impl Default for TileOptions {
    fn default() -> Self {
        TileOptions {
            tile_points: Self::DEFAULT_TILE_POINTS,
            stream_dir: None,
            spill_above: Self::DEFAULT_SPILL_ABOVE,
            spill_dir: None,
        }
    }
}

/// Grid cells for a cloud of `n` points: about 8 points per cell, so that a tile is made of
/// many cells and halos can be a few cells wide.
pub fn target_cells(n: usize) -> usize {
    (n / 8).clamp(64, grid::MAX_CELLS)
}

/// Summary of a tiled run: the usual summary plus tiles and peak memory.
#[derive(Debug, Clone)]
pub struct TiledSummary {
    pub mesh: MeshSummary,
    pub tiling: TilingStats,
    /// Peak resident memory of the process (VmHWM), bytes, when known.
    pub peak_rss: Option<u64>,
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

/// Meshes a cloud held in memory tile by tile. The result equals [`crate::mesh_cloud`]'s up to
/// the faces near seams (see tests/tiling_*.rs). Windings are consistent and closed components
/// face outwards (see [`fragments`]).
pub fn mesh_tiled(
    cloud: &PointCloud,
    detector: &dyn Detector,
    opts: &MeshOptions,
    topts: &TileOptions,
    progress: &Progress,
) -> Result<(Mesh, TiledSummary), MeshError> {
    let mut times = StageTimes::default();
    let validated = crate::pipeline::validate_for(cloud, detector, opts, &mut times)?;
    crate::cloud::check_tiled_scale(&validated.bbox)?;
    let t = std::time::Instant::now();
    let grid = Grid::new(&validated.bbox, target_cells(cloud.points.len()));
    let mut source = MemorySource::new(&grid, &cloud.points, &validated.usable);
    let plan = TilePlan::new(grid, &source.counts(), topts.tile_points.max(1));
    times.add("plan", t.elapsed().as_secs_f64());
    let streamer = std::cell::RefCell::new(open_streamer(topts, &plan)?);
    let eo = engine_options(detector, opts);
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut face_frags: Vec<u32> = Vec::new();
    let bar = progress.tile_bar(validated.usable_count as u64, plan.tiles.len());
    let mut stream_error: Option<std::io::Error> = None;
    let n_tiles = plan.tiles.len();
    let mut done_tiles = 0usize;
    let (stats, flips) = engine::run(
        &plan,
        &mut source,
        &eo,
        &mut times,
        &mut |_tile, owned| {
            done_tiles += 1;
            bar.inc(owned as u64);
            bar.set_message(format!("tile {done_tiles}/{n_tiles}"));
            if let Some(s) = streamer.borrow_mut().as_mut() {
                if let Err(e) = s.detected(_tile) {
                    stream_error.get_or_insert(e);
                }
            }
        },
        &mut |r, _states, halo| {
            faces.extend_from_slice(r.faces);
            face_frags.extend_from_slice(r.frags);
            if let Some(s) = streamer.borrow_mut().as_mut() {
                s.finalised(r, halo)?;
            }
            Ok(())
        },
    )?;
    bar.finish_and_clear();
    if let (Some(e), Some(d)) = (stream_error, &topts.stream_dir) {
        return Err(stream_err(d, e));
    }
    if let (Some(s), Some(d)) = (streamer.borrow_mut().as_mut(), &topts.stream_dir) {
        s.finish(&flips).map_err(|e| stream_err(d, e))?;
    }
    for (f, &fr) in faces.iter_mut().zip(&face_frags) {
        if flips[fr as usize] {
            f.swap(1, 2);
        }
    }
    drop(face_frags);
    let report = times.time("check", || check_faces(cloud.points.len(), &faces));
    progress.detail(&format!("tiling: {stats:?}\n  mesh: {report:?}"));
    let summary = TiledSummary {
        mesh: MeshSummary {
            points: cloud.points.len(),
            usable_points: validated.usable_count,
            candidates: stats.candidates,
            report,
            filled_holes: stats.holes.filled,
            backend: detector.name().to_string(),
            times,
        },
        tiling: stats,
        peak_rss: crate::progress::peak_rss_bytes(),
    };
    Ok((
        Mesh {
            vertices: cloud.points.clone(),
            faces,
        },
        summary,
    ))
}

/// The `--stream` writer of a run, when one was asked for.
pub(crate) fn open_streamer(
    topts: &TileOptions,
    plan: &engine::TilePlan,
) -> Result<Option<stream::TileStreamer>, MeshError> {
    match &topts.stream_dir {
        Some(d) => Ok(Some(
            stream::TileStreamer::new(d, plan).map_err(|e| stream_err(d, e))?,
        )),
        None => Ok(None),
    }
}

/// Detection and assembly options of the tile engine, from the run's options.
pub(crate) fn engine_options<'a>(
    detector: &'a dyn Detector,
    opts: &MeshOptions,
) -> engine::EngineOptions<'a> {
    engine::EngineOptions {
        detector,
        threshold: opts.threshold.unwrap_or(detector.model().threshold()),
        batch_points: opts.batch_points,
        assemble: opts.assemble.clone(),
    }
}

pub(crate) fn stream_err(dir: &std::path::Path, e: std::io::Error) -> MeshError {
    MeshError::Tiling(format!("--stream {}: {e}", dir.display()))
}
