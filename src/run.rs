//! One file-to-file meshing run, the library's entry for what the CLI's `mesh` does: it checks
//! the output first, then picks how to hold the cloud (in memory in one piece, in memory in
//! tiles, or out of core with two passes over the file) from [`RunOptions::decomposition`], as
//! splashsurf's `SpatialDecomposition` does, and writes the mesh atomically.

use crate::cloud::PointCloud;
use crate::detect::Detector;
use crate::io::{MeshFormat, OutputAttributes, OutputError};
use crate::mesh::Mesh;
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

impl RunOptions {
    /// Sets the decomposition and tile size the way `--tile-points` does: `None` lets the
    /// run choose (tiles of [`TileOptions::DEFAULT_TILE_POINTS`] above that many points),
    /// `Some(0)` meshes in one piece, `Some(n)` meshes in tiles of `n`.
    pub fn set_tile_points(&mut self, tile_points: Option<u64>) {
        self.tiles.tile_points = match tile_points {
            Some(n) if n > 0 => usize::try_from(n).unwrap_or(usize::MAX),
            _ => TileOptions::DEFAULT_TILE_POINTS,
        };
        self.decomposition = match tile_points {
            Some(0) => Decomposition::Whole,
            Some(_) => Decomposition::Tiles,
            None => Decomposition::Auto,
        };
    }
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

impl RunSummary {
    /// The summary as one JSON object (`circmesh mesh --json`): the counts of the summary
    /// line, the mesh checks, the stage times in seconds and, for a tiled run, the tiling
    /// counters and the peak memory.
    pub fn to_json(&self) -> serde_json::Value {
        let (mesh, tiled) = match self {
            RunSummary::Whole(s) => (s, None),
            RunSummary::Tiled(s) => (&s.mesh, Some(s)),
        };
        let r = &mesh.report;
        let times: serde_json::Map<String, serde_json::Value> = mesh
            .times
            .stages()
            .iter()
            .map(|(name, s)| (name.to_string(), (*s).into()))
            .collect();
        let mut out = serde_json::json!({
            "decomposition": if tiled.is_some() { "tiled" } else { "whole" },
            "points": mesh.points,
            "usable_points": mesh.usable_points,
            "used_points": mesh.points - r.unused_vertices,
            "candidates": mesh.candidates,
            "triangles": r.faces,
            "edges": r.edges,
            "boundary_edges": r.boundary_edges,
            "non_manifold_edges": r.non_manifold_edges,
            "non_manifold_vertices": r.non_manifold_vertices,
            "inconsistent_edges": r.inconsistent_edges,
            "components": r.components,
            "filled_holes": mesh.filled_holes,
            "backend": mesh.backend,
            "seconds": times,
            "total_seconds": mesh.times.total(),
        });
        if let Some(t) = tiled {
            out["tiles"] = t.tiling.tiles.into();
            out["resumed_tiles"] = t.tiling.resumed_tiles.into();
            out["peak_memory_bytes"] = t.peak_rss.into();
        }
        out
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
            // read whole, the cloud comes with every attribute of the input when any is kept
            let attribute_bytes = match topts.output_attributes.wants_any() {
                true => 8 * crate::io::attribute_fields(input)?.len() as u64,
                false => 0,
            };
            let fits = budget::fits_in_memory(n, attribute_bytes, budget);
            if !fits && opts.decomposition == Decomposition::Whole {
                return Err(MeshError::OverBudget {
                    points: n,
                    needed: budget::in_memory_bytes(n, attribute_bytes),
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

/// Meshes the cloud in `input` and writes the mesh to `output` in the format of its extension
/// ([`MeshFormat::for_output`]; an unknown one is refused before any work), atomically: on any
/// error nothing is left at `output`. The output's vertices are the input points, in input
/// order, bit for bit, except in STL, which stores float32 (a warning says how many moved),
/// and carry the input's attributes chosen by [`TileOptions::output_attributes`] (a name the
/// input lacks is refused before any work; a warning names those the format cannot store).
pub fn mesh_file(
    input: &Path,
    output: &Path,
    detector: &dyn Detector,
    opts: &RunOptions,
    progress: &Progress,
) -> Result<RunSummary, MeshError> {
    // fail on an unwritable destination before the (long) meshing, not after it
    let format = MeshFormat::for_output(output, opts.tiles.output_ascii).ok_or_else(|| {
        OutputError::UnknownFormat {
            path: output.to_path_buf(),
        }
    })?;
    crate::io::check_output_path(output)?;
    crate::io::check_output_is_not_input(input, output)?;
    let (fields, chosen) = output_attributes(input, format, opts)?;
    if let Some(note) = chosen.dropped_note(format) {
        progress.note(&note);
    }
    let tiles_allowed = match route(input, opts)? {
        Route::OutOfCore => {
            if format.is_float32() {
                // one extra pass, only for a float32 output, so the warning comes first
                let mut rounded = 0;
                let n = crate::io::stream_points(input, &mut |c| {
                    rounded += crate::io::rounded_in_f32(c);
                })?;
                warn_rounded(rounded, n, progress);
            }
            let summary =
                mesh_file_tiled(input, output, detector, &opts.mesh, &opts.tiles, progress)?;
            return Ok(RunSummary::Tiled(summary));
        }
        Route::InMemory { tiles_allowed } => tiles_allowed,
    };
    let t = Instant::now();
    let (cloud, attributes) = crate::io::read_points_chosen(input, &fields, &chosen)?;
    let read_s = t.elapsed().as_secs_f64();
    let tiled = tiles_allowed && cloud.len() > opts.tiles.tile_points;
    let (mesh, mut summary) = mesh_held(&cloud, tiled, detector, opts, progress)?;
    if format.is_float32() {
        warn_rounded(
            crate::io::rounded_in_f32(&mesh.vertices),
            mesh.vertices.len() as u64,
            progress,
        );
    }
    let t = Instant::now();
    crate::io::write_mesh_with(output, &mesh, format, &attributes)?;
    let times = match &mut summary {
        RunSummary::Whole(s) => &mut s.times,
        RunSummary::Tiled(s) => &mut s.mesh.times,
    };
    times.add("write", t.elapsed().as_secs_f64());
    times.add("read", read_s);
    Ok(summary)
}

/// The input's attribute fields (read only when some are wanted) and those the run writes.
pub fn output_attributes(
    input: &Path,
    format: MeshFormat,
    opts: &RunOptions,
) -> Result<(Vec<crate::io::AttributeField>, OutputAttributes), MeshError> {
    let selection = &opts.tiles.output_attributes;
    let fields = match selection.wants_any() {
        true => crate::io::attribute_fields(input)?,
        false => Vec::new(),
    };
    let chosen = OutputAttributes::choose(input, &fields, selection, format)?;
    Ok((fields, chosen))
}

/// Meshes a cloud the caller already holds (an array from Python, points made in memory), on
/// the route [`mesh_file`] takes for a file of the same points read whole: `Auto` tiles it in
/// memory when it has more than [`TileOptions::tile_points`] points, `Tiles` always tiles it,
/// `Whole` meshes it in one piece. (Out of core has no meaning for points already in memory;
/// a file of more than [`TileOptions::spill_above`] points goes there, with the same tiles.)
/// The mesh's vertices are `cloud`'s points, in order.
pub fn mesh_points(
    cloud: &PointCloud,
    detector: &dyn Detector,
    opts: &RunOptions,
    progress: &Progress,
) -> Result<(Mesh, RunSummary), MeshError> {
    let tiled = match opts.decomposition {
        Decomposition::Whole => false,
        Decomposition::Tiles => true,
        Decomposition::Auto => cloud.len() > opts.tiles.tile_points,
    };
    mesh_held(cloud, tiled, detector, opts, progress)
}

/// One in-memory run, tiled or in one piece.
fn mesh_held(
    cloud: &PointCloud,
    tiled: bool,
    detector: &dyn Detector,
    opts: &RunOptions,
    progress: &Progress,
) -> Result<(Mesh, RunSummary), MeshError> {
    if tiled {
        let (mesh, summary) = mesh_tiled(cloud, detector, &opts.mesh, &opts.tiles, progress)?;
        Ok((mesh, RunSummary::Tiled(summary)))
    } else {
        let (mesh, summary) = mesh_cloud(cloud, detector, &opts.mesh, progress)?;
        Ok((mesh, RunSummary::Whole(summary)))
    }
}

/// STL stores float32 whatever the input: says, unless quiet, how many vertices it rounds.
fn warn_rounded(rounded: u64, points: u64, progress: &Progress) {
    if rounded > 0 {
        progress.note(&format!(
            "warning: STL stores float32 coordinates: {rounded} of {points} vertices are \
             rounded (.ply, .obj and .off keep the input points exactly)"
        ));
    }
}
