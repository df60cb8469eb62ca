//! Every option and default of tiled meshing in one place: the caller's [`TileOptions`], the
//! engine's [`EngineOptions`] derived from the run's [`MeshOptions`], and the fixed tuning
//! constants of the grid, the selection and the final check. (The memory cost model behind
//! `--max-memory` is measured, not chosen, and lives in [`super::budget`].)

use crate::detect::Detector;
use crate::io::AttributeSelection;
use crate::mesh::AssembleOptions;
use crate::pipeline::{DetectScope, MeshOptions};
use crate::progress::{Cancel, Progress};
use std::path::PathBuf;

/// Grid cells per point: about 8 points per cell, so that a tile is made of many cells and
/// halos can be a few cells wide.
pub const POINTS_PER_CELL: usize = 8;
/// Fewest grid cells, whatever the cloud size.
pub const MIN_GRID_CELLS: usize = 64;
/// Most grid cells (the per-cell count and cell-to-tile arrays are 4 bytes per cell).
pub const MAX_GRID_CELLS: usize = 1 << 22;
/// Smallest opening angle (degrees) a tile's selection accepts between a new face and a face
/// it shares an edge with (the in-memory default is 20). A face folded onto its neighbour
/// ties their windings the wrong way round; in a tile such a tie turns whole labels inwards
/// once they are joined to earlier fragments, and the cracks between the two windings can
/// then never be closed (bench/results/cracks.md, "Windings of the sweep").
pub const TILE_MIN_DIHEDRAL_DEG: f64 = 45.0;
/// Rings of later tiles' pending triangles that compete in a tile's selection (1: those at
/// the tile's soup vertices; 2: also those at the first ring's vertices).
pub const COMPETITOR_RINGS: usize = 1;
/// Faces the final mesh check of an out-of-core run holds at once (~100 bytes each).
pub const CHECK_FACES_PER_PASS: usize = 4_000_000;

/// Options of tiled meshing.
#[derive(Debug, Clone, PartialEq)]
pub struct TileOptions {
    /// Most points owned by one tile (a single grid cell may hold more).
    pub tile_points: usize,
    /// Write each finalised tile and a manifest into this directory.
    pub stream_dir: Option<PathBuf>,
    /// [`super::mesh_file_tiled`] spills clouds of more points than this to per-tile
    /// temporary files; smaller ones are read into memory.
    pub spill_above: usize,
    /// Directory for the spill files (default: the system temporary directory).
    pub spill_dir: Option<PathBuf>,
    /// Continue the run saved in `stream_dir` (same input and options) instead of starting
    /// over: finalised tiles and saved detections are reused, not recomputed.
    pub resume: bool,
    /// Memory budget in bytes (`--max-memory`): bounds the tile size and forces spilling
    /// (see [`super::budget`]); [`super::mesh_file_tiled`] refuses, before any work, a cloud
    /// it cannot fit.
    pub max_memory: Option<u64>,
    /// Write the output in its format's text encoding (PLY, STL; `--ascii`); it does not
    /// change the mesh (nor the run key).
    pub output_ascii: bool,
    /// Which per-point attributes of the input the output's vertices carry (`--attributes`);
    /// tile files carry none. It does not change the mesh (nor the run key).
    pub output_attributes: AttributeSelection,
    /// Testing hook: abort the process (no cleanup, like a kill) right after the N-th tile
    /// this run finalised was saved, so that tests can resume a killed run. The CLI sets it
    /// from `CIRCMESH_TEST_ABORT_AFTER_TILES`; it does not change the result (nor the run key).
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
            output_ascii: false,
            output_attributes: AttributeSelection::All,
            abort_after_tiles: None,
        }
    }
}

/// Settings of the engine.
pub struct EngineOptions<'a> {
    pub detector: &'a dyn Detector,
    /// Detection threshold: the second-chance one when there is one
    /// (`assemble.confident_threshold` is then the run's threshold).
    pub threshold: f32,
    pub batch_points: usize,
    /// Which owned points of a tile are detected (`pipeline::DetectScope`).
    pub detect: DetectScope,
    pub assemble: AssembleOptions,
    /// The run's stop request, asked between tiles and detection batches.
    pub cancel: Option<Cancel>,
}

impl<'a> EngineOptions<'a> {
    /// Detection and assembly options of the tile engine, from the run's options (and the
    /// cancel flag its `progress` carries). As in memory (`pipeline::mesh_cloud`): with
    /// second-chance cells, tiles are detected at the low threshold and the assembly splits
    /// the candidates by the run's threshold.
    pub fn new(
        detector: &'a dyn Detector,
        opts: &MeshOptions,
        progress: &Progress,
    ) -> EngineOptions<'a> {
        let threshold = opts.threshold.unwrap_or(detector.model().threshold());
        let low = opts.second_chance.filter(|&t| t > 0.0 && t < threshold);
        let mut assemble = opts.assemble.clone();
        if low.is_some() {
            assemble.confident_threshold = Some(threshold);
        }
        EngineOptions {
            detector,
            threshold: low.unwrap_or(threshold),
            batch_points: opts.batch_points,
            detect: opts.detect,
            assemble,
            cancel: progress.cancel_flag(),
        }
    }

    /// Whether the run was asked to stop.
    pub fn cancelled(&self) -> bool {
        self.cancel.as_ref().is_some_and(Cancel::is_cancelled)
    }
}

/// Grid cells for a cloud of `n` points (see [`POINTS_PER_CELL`]).
pub fn target_cells(n: usize) -> usize {
    (n / POINTS_PER_CELL).clamp(MIN_GRID_CELLS, MAX_GRID_CELLS)
}
