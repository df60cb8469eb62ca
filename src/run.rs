//! One file-to-file meshing run, the library's entry for what the CLI's `mesh` does: it checks
//! the output first, then picks how to hold the cloud (in memory in one piece, in memory in
//! tiles, or out of core with two passes over the file) from [`RunOptions::decomposition`], as
//! splashsurf's `SpatialDecomposition` does, and writes the mesh atomically.

use crate::detect::Detector;
use crate::pipeline::{mesh_cloud, MeshError, MeshOptions, MeshSummary};
use crate::progress::Progress;
use crate::tiling::{budget, mesh_file_tiled, mesh_tiled, TileOptions, TiledSummary};
use std::fmt;
use std::path::Path;
use std::time::Instant;

/// How a run holds the cloud and the mesh.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Decomposition {
    /// Chosen from the input: out of core when the file declares more than
    /// [`TileOptions::spill_above`] points, when it would not fit
    /// [`TileOptions::max_memory`] in one piece, or when tiles are streamed
    /// ([`TileOptions::stream_dir`]); otherwise in memory, in tiles of
    /// [`TileOptions::tile_points`] when the cloud has more points than that.
    #[default]
    Auto,
    /// The whole cloud in memory, meshed in one piece (refused when it does not fit
    /// `max_memory`). Scales outside the tiled range are meshed exactly this way.
    Whole,
    /// Tiles of [`TileOptions::tile_points`] read from the file in two passes (spilled to
    /// files above `spill_above` points), the mesh streamed to the output.
    Tiles,
}

/// Everything a run needs besides the detector: meshing, tiling and the decomposition.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunOptions {
    pub mesh: MeshOptions,
    pub tiles: TileOptions,
    pub decomposition: Decomposition,
}

/// What a run produced: the summary line of the path it took.
// one value per run, returned once: boxing the tiled summary would buy nothing
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum RunSummary {
    Whole(MeshSummary),
    Tiled(TiledSummary),
}

impl fmt::Display for RunSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunSummary::Whole(s) => s.fmt(f),
            RunSummary::Tiled(s) => s.fmt(f),
        }
    }
}

/// The path [`mesh_file`] takes for an input, decided before any meshing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// Read whole; one piece, or in-memory tiles when it has more than `tile_points` points.
    InMemory { tiles_allowed: bool },
    /// Two passes over the file, spilled tiles when large, streamed output.
    OutOfCore,
}

/// Decides the route of `input` from its header (and, with a memory budget, from a counting
/// pass), before the cloud is read: a cloud too large to read whole must never be read whole.
pub fn route(input: &Path, opts: &RunOptions) -> Result<Route, MeshError> {
    let topts = &opts.tiles;
    // the header check also refuses a cloud beyond the u32 index range at once
    let declared = crate::io::declared_points(input)?;
    let large = declared.is_some_and(|n| n > topts.spill_above as u64);
    let over_budget = match topts.max_memory {
        Some(budget) => {
            let n = crate::io::stream_points(input, &mut |_| {})?;
            let fits = budget::fits_in_memory(n, budget);
            if !fits && opts.decomposition == Decomposition::Whole {
                return Err(MeshError::OverBudget {
                    points: n,
                    needed: budget::BASE_BYTES + n * budget::IN_MEMORY_BYTES_PER_POINT,
                    budget,
                });
            }
            !fits
        }
        None => false,
    };
    let streamed = topts.stream_dir.is_some();
    Ok(match opts.decomposition {
        Decomposition::Tiles => Route::OutOfCore,
        // a stream directory only exists for tiles: it asks for them
        Decomposition::Whole if streamed => Route::OutOfCore,
        Decomposition::Whole => Route::InMemory {
            tiles_allowed: false,
        },
        Decomposition::Auto if large || over_budget || streamed => Route::OutOfCore,
        Decomposition::Auto => Route::InMemory {
            tiles_allowed: true,
        },
    })
}

/// Meshes the cloud in `input` and writes the mesh to `output` (binary PLY, or OBJ by
/// extension), atomically: on any error nothing is left at `output`. The output's vertices are
/// the input points, in input order.
pub fn mesh_file(
    input: &Path,
    output: &Path,
    detector: &dyn Detector,
    opts: &RunOptions,
    progress: &Progress,
) -> Result<RunSummary, MeshError> {
    // fail on an unwritable destination before the (long) meshing, not after it
    crate::io::check_output_path(output)?;
    crate::io::check_output_is_not_input(input, output)?;
    let tiles_allowed = match route(input, opts)? {
        Route::OutOfCore => {
            let summary =
                mesh_file_tiled(input, output, detector, &opts.mesh, &opts.tiles, progress)?;
            return Ok(RunSummary::Tiled(summary));
        }
        Route::InMemory { tiles_allowed } => tiles_allowed,
    };
    let t = Instant::now();
    let cloud = crate::io::read_points(input)?;
    let read_s = t.elapsed().as_secs_f64();
    let (mesh, mut summary) = if tiles_allowed && cloud.len() > opts.tiles.tile_points {
        let (mesh, summary) = mesh_tiled(&cloud, detector, &opts.mesh, &opts.tiles, progress)?;
        (mesh, RunSummary::Tiled(summary))
    } else {
        let (mesh, summary) = mesh_cloud(&cloud, detector, &opts.mesh, progress)?;
        (mesh, RunSummary::Whole(summary))
    };
    let t = Instant::now();
    crate::io::write_mesh(output, &mesh)?;
    let times = match &mut summary {
        RunSummary::Whole(s) => &mut s.times,
        RunSummary::Tiled(s) => &mut s.mesh.times,
    };
    times.add("write", t.elapsed().as_secs_f64());
    times.add("read", read_s);
    Ok(summary)
}
