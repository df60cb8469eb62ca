//! Tiled (out-of-core) meshing: a global grid over the bounding box, tiles chosen adaptively
//! (kd split of the grid-cell counts until each tile holds at most `tile_points` points),
//! halos wide enough for exact KNN, a deterministic owner rule for triangles, and seams
//! stitched by seeding each tile's manifold selection with the faces of finalised neighbours.
//! See `engine` for the rules and `stream` for `--stream DIR`.

pub mod budget;
pub mod checkpoint;
pub mod engine;
pub mod file;
pub mod fragments;
pub mod grid;
pub mod identity;
pub mod source;
pub mod spill;
pub mod stream;
pub mod stream_dir;

pub use engine::{TilePlan, TileResult, TileState, TilingStats};
pub use file::mesh_file_tiled;
pub use grid::{plan_tiles, CellBox, Grid, TileBox};
pub use source::{HaloPoints, MemorySource, TileSource};
pub use stream::{Manifest, TileStreamer};
pub use stream_dir::StreamDir;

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
    /// Continue the run saved in `stream_dir` (same input and options) instead of starting
    /// over: finalised tiles and saved detections are reused, not recomputed.
    pub resume: bool,
    /// Memory budget in bytes (`--max-memory`): bounds the tile size and forces spilling
    /// (see [`budget`]); [`mesh_file_tiled`] refuses, before any work, a cloud it cannot fit.
    pub max_memory: Option<u64>,
    /// Testing hook: abort the process (no cleanup, like a kill) right after this many tiles
    /// were finalised and saved; tests `--resume` (the CLI reads
    /// `CIRCMESH_TEST_ABORT_AFTER_TILES` into it).
    #[doc(hidden)]
    pub abort_after_tiles: Option<usize>,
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
            resume: false,
            max_memory: None,
            abort_after_tiles: None,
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

impl TiledSummary {
    /// The summary of a finished tiled run of `points.0` points (`points.1` usable); prints
    /// the counters with `-v`.
    pub(crate) fn new(
        points: (usize, usize),
        stats: TilingStats,
        report: crate::mesh::MeshReport,
        detector: &dyn Detector,
        times: StageTimes,
        progress: &Progress,
    ) -> TiledSummary {
        progress.detail(&format!("tiling: {stats:?}\n  mesh: {report:?}"));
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
    let claim = claim_stream_dir(topts, None, None)?;
    mesh_tiled_claimed(cloud, detector, opts, topts, claim, progress)
}

/// Claims `--stream DIR` (see [`stream_dir`]) before any work, after refusing an input or an
/// output that lies inside it.
pub(crate) fn claim_stream_dir(
    topts: &TileOptions,
    input: Option<&std::path::Path>,
    output: Option<&std::path::Path>,
) -> Result<Option<StreamDir>, MeshError> {
    let Some(dir) = &topts.stream_dir else {
        return Ok(None);
    };
    if let Some(p) = input {
        stream_dir::check_outside(dir, "input", p)?;
    }
    if let Some(p) = output {
        stream_dir::check_outside(dir, "output", p)?;
    }
    StreamDir::claim(dir).map(Some)
}

/// [`mesh_tiled`] with the stream directory already claimed.
pub(crate) fn mesh_tiled_claimed(
    cloud: &PointCloud,
    detector: &dyn Detector,
    opts: &MeshOptions,
    topts: &TileOptions,
    claim: Option<StreamDir>,
    progress: &Progress,
) -> Result<(Mesh, TiledSummary), MeshError> {
    let mut times = StageTimes::default();
    let validated = crate::pipeline::validate_for(cloud, detector, opts, &mut times)?;
    crate::cloud::check_tiled_scale(&validated.bbox)?;
    let t = std::time::Instant::now();
    let grid = Grid::new(&validated.bbox, target_cells(cloud.points.len()));
    let mut source = MemorySource::new(&grid, &cloud.points, &validated.usable);
    let plan = TilePlan::new(grid, &source.counts(), topts.tile_points.max(1));
    check_tiles_fit(&plan, topts)?;
    times.add("plan", t.elapsed().as_secs_f64());
    let eo = engine_options(detector, opts);
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut face_frags: Vec<u32> = Vec::new();
    let key = identity::run_key(
        &identity::PointDigest::of(&cloud.points),
        detector,
        opts,
        topts,
    );
    let (stats, flips) = {
        let mut sink = |r: &TileResult| -> std::io::Result<()> {
            faces.extend_from_slice(r.faces);
            face_frags.extend_from_slice(r.frags);
            Ok(())
        };
        let mut hooks = RunHooks::new(
            topts,
            claim,
            &plan,
            key,
            progress,
            validated.usable_count as u64,
        )?;
        hooks.sink = Some(&mut sink);
        let out = engine::run(&plan, &mut source, &eo, &mut times, &mut hooks)?;
        hooks.finish(topts, &out.1)?;
        out
    };
    for (f, &fr) in faces.iter_mut().zip(&face_frags) {
        if flips[fr as usize] {
            f.swap(1, 2);
        }
    }
    drop(face_frags);
    let report = times.time("check", || check_faces(cloud.points.len(), &faces));
    let summary = TiledSummary::new(
        (cloud.points.len(), validated.usable_count),
        stats,
        report,
        detector,
        times,
        progress,
    );
    Ok((
        Mesh {
            vertices: cloud.points.clone(),
            faces,
        },
        summary,
    ))
}

/// With a memory budget, every tile must fit it (a single dense grid cell cannot be split).
pub(crate) fn check_tiles_fit(
    plan: &engine::TilePlan,
    topts: &TileOptions,
) -> Result<(), MeshError> {
    let (Some(b), Some(t)) = (topts.max_memory, plan.tiles.iter().max_by_key(|t| t.points)) else {
        return Ok(());
    };
    if t.points > topts.tile_points {
        return Err(MeshError::Tiling(budget::tile_too_large(t.points, b)));
    }
    Ok(())
}

/// Where a run's finalised tiles go (the caller's face list or faces file).
pub(crate) type FaceSink<'a> = dyn FnMut(&TileResult) -> std::io::Result<()> + 'a;

/// The engine hooks of a run: the tile progress bar, the `--stream` writer (which also keeps
/// what `--resume` needs) and the sink of the final faces.
pub(crate) struct RunHooks<'a> {
    bar: indicatif::ProgressBar,
    n_tiles: usize,
    done_tiles: usize,
    pub usable: usize,
    streamer: Option<stream::TileStreamer>,
    pub sink: Option<&'a mut FaceSink<'a>>,
    /// [`TileOptions::abort_after_tiles`].
    abort_after: Option<usize>,
    finalised_here: usize,
}

impl<'a> RunHooks<'a> {
    pub(crate) fn new(
        topts: &TileOptions,
        claim: Option<StreamDir>,
        plan: &engine::TilePlan,
        key: String,
        progress: &Progress,
        usable: u64,
    ) -> Result<RunHooks<'a>, MeshError> {
        let streamer = match claim {
            Some(c) => {
                let d = c.path().to_path_buf();
                Some(
                    stream::TileStreamer::new(c, plan, key, topts.resume)
                        .map_err(|e| stream_err(&d, e))?,
                )
            }
            None => None,
        };
        if let Some(s) = &streamer {
            if s.resumed_tiles() > 0 {
                progress.note(&format!(
                    "resuming: {} of {} tiles already final",
                    s.resumed_tiles(),
                    plan.tiles.len()
                ));
            }
        }
        Ok(RunHooks {
            bar: progress.tile_bar(usable, plan.tiles.len()),
            n_tiles: plan.tiles.len(),
            done_tiles: 0,
            usable: 0,
            streamer,
            sink: None,
            abort_after: topts.abort_after_tiles,
            finalised_here: 0,
        })
    }

    /// Ends the bar and the stream (fragment flips applied to the tiles, manifest done).
    pub(crate) fn finish(&mut self, topts: &TileOptions, flips: &[bool]) -> Result<(), MeshError> {
        self.bar.finish_and_clear();
        if let (Some(s), Some(d)) = (self.streamer.as_mut(), &topts.stream_dir) {
            s.finish(flips).map_err(|e| stream_err(d, e))?;
        }
        Ok(())
    }
}

impl engine::Hooks for RunHooks<'_> {
    fn detected(
        &mut self,
        tile: usize,
        det: &checkpoint::DetectedTile,
        resumed: bool,
    ) -> std::io::Result<()> {
        self.done_tiles += 1;
        self.usable += det.owned;
        self.bar.inc(det.owned as u64);
        self.bar
            .set_message(format!("tile {}/{}", self.done_tiles, self.n_tiles));
        match self.streamer.as_mut() {
            Some(s) => s
                .detected(tile, det, resumed)
                .map_err(|e| naming_dir(s.dir(), e)),
            None => Ok(()),
        }
    }

    fn finalised(
        &mut self,
        r: &TileResult,
        rec: &checkpoint::FinalRecord,
        _states: &[TileState],
        halo: &[u32],
        resumed: bool,
    ) -> std::io::Result<()> {
        if let Some(sink) = self.sink.as_mut() {
            sink(r)?;
        }
        if let Some(s) = self.streamer.as_mut() {
            s.finalised(r, rec, halo, resumed)
                .map_err(|e| naming_dir(s.dir(), e))?;
        }
        if !resumed {
            self.finalised_here += 1;
            if self.abort_after == Some(self.finalised_here) {
                std::process::abort();
            }
        }
        Ok(())
    }

    fn saved_halos(&mut self) -> Option<Vec<u32>> {
        self.streamer.as_ref().and_then(|s| s.saved_halos())
    }

    fn saved_detection(&mut self, tile: usize) -> Option<checkpoint::DetectedTile> {
        self.streamer.as_ref().and_then(|s| s.saved_detection(tile))
    }

    fn has_saved_final(&mut self, tile: usize) -> bool {
        self.streamer
            .as_ref()
            .is_some_and(|s| s.has_saved_final(tile))
    }

    fn saved_final(&mut self, tile: usize) -> std::io::Result<Option<checkpoint::FinalRecord>> {
        match self.streamer.as_ref() {
            Some(s) => s.saved_final(tile),
            None => Ok(None),
        }
    }

    fn detection_consumed(&mut self, tile: usize) -> std::io::Result<()> {
        match self.streamer.as_mut() {
            Some(s) => s.detection_consumed(tile),
            None => Ok(()),
        }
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

/// `e` with the stream directory in its message (a file that vanished names no path itself).
fn naming_dir(dir: &std::path::Path, e: std::io::Error) -> std::io::Error {
    let shown = dir.display().to_string();
    if e.to_string().contains(&shown) {
        return e;
    }
    std::io::Error::new(e.kind(), format!("--stream {shown}: {e}"))
}

pub(crate) fn stream_err(dir: &std::path::Path, e: std::io::Error) -> MeshError {
    MeshError::Stream(format!("--stream {}: {e}", dir.display()))
}
