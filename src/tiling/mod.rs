//! Tiled (out-of-core) meshing: a global grid over the bounding box, tiles chosen adaptively
//! (kd split of the grid-cell counts until each tile holds at most `tile_points` points),
//! halos wide enough for exact KNN, a deterministic owner rule for triangles, and seams
//! stitched by seeding each tile's manifold selection with the faces of finalised neighbours.
//!
//! By stage: `options` (every option and default), `grid` and `plan` (tiles, halos, how tiles
//! reach each other), `engine` (scheduling: detect, when to finalise, release) with `route`
//! (pending triangles per owner tile), `fixed` (final faces kept for later tiles) and
//! `finalise` (one tile's selection around fixed faces, completion, hole filling, carried
//! triangles) with `tile_soup` (its own triangles and competitors),
//! `fragments` (windings across tiles); after the sweep, `seam` with `seam_boundary` and
//! `seam_points` (the final seam pass over the loops that run through several tiles). Where
//! points come from:
//! `source`, `spill`; where results go: `hooks`, `run_hooks`, `stream` with `tile_file`,
//! `checkpoint` and `stream_dir` (`--stream DIR`, `--resume`), `faces_file` (the final faces
//! of an out-of-core run). Entries: `memory` ([`mesh_tiled`]) and `file`
//! ([`mesh_file_tiled`]), whose passes over the input are `ingest`'s; `budget` is the cost
//! model of `--max-memory`. The same work as separate steps over one run directory, for
//! distributed runs: `steps` ([`Steps`]) with `run_dir` (its files), `schedule` (each step's
//! exact dependencies) and `write_records` (the write step's output).
//!
//! This file only declares and re-exports: submodules import from each other, never from here.

pub mod budget;
pub mod checkpoint;
pub mod engine;
mod faces_file;
pub mod file;
mod finalise;
mod fixed;
pub mod fragments;
pub mod grid;
mod heap;
pub mod hooks;
pub mod identity;
mod ingest;
pub mod memory;
pub mod options;
pub mod plan;
mod route;
pub mod run_dir;
mod run_hooks;
pub mod schedule;
pub mod seam;
mod seam_boundary;
mod seam_cells;
mod seam_points;
pub mod source;
pub mod spill;
pub mod spill_owner;
pub mod steps;
pub mod stream;
pub mod stream_dir;
pub mod summary;
pub mod sweep_state;
pub mod tile_file;
mod tile_soup;
mod write_records;

pub use engine::TilingStats;
pub use file::mesh_file_tiled;
pub use grid::{plan_tiles, CellBox, Grid, TileBox};
pub use hooks::{TileResult, TileState};
pub use memory::mesh_tiled;
pub use options::{target_cells, EngineOptions, TileOptions};
pub use plan::{plan_halo, TilePlan};
pub use source::{HaloPoints, MemorySource, TileSource};
pub use steps::{DetectOutcome, FinaliseOutcome, Steps, WriteOutcome};
pub use stream::{Manifest, TileStreamer};
pub use stream_dir::StreamDir;
pub use summary::TiledSummary;
pub use tile_file::{read_tile_ply, TileData};
