//! Tiled meshing of a cloud held in memory: the same engine as out of core, over a
//! [`MemorySource`], with the final faces collected in memory.

use super::engine;
use super::faces_file::{wound, MemoryFaces};
use super::grid::Grid;
use super::hooks::TileResult;
use super::identity;
use super::options::{target_cells, EngineOptions, TileOptions};
use super::plan::{check_tiles_fit, TilePlan};
use super::run_hooks::{finish_stream, RunHooks};
use super::seam::finish_sweep;
use super::source::MemorySource;
use super::stream_dir::StreamDir;
use super::summary::TiledSummary;
use crate::cloud::PointCloud;
use crate::detect::Detector;
use crate::mesh::{check_faces, Mesh};
use crate::pipeline::{MeshError, MeshOptions};
use crate::progress::{Progress, StageTimes};

/// Meshes a cloud held in memory tile by tile. The result equals [`crate::mesh_cloud`]'s up to
/// the faces near seams (see tests/it/tiling_seams.rs). Windings are consistent and closed
/// components face outwards (see `fragments`).
pub fn mesh_tiled(
    cloud: &PointCloud,
    detector: &dyn Detector,
    opts: &MeshOptions,
    topts: &TileOptions,
    progress: &Progress,
) -> Result<(Mesh, TiledSummary), MeshError> {
    let claim = StreamDir::claim_for_run(topts.stream_dir.as_deref(), None, None)?;
    mesh_tiled_claimed(cloud, detector, opts, topts, claim, progress)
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
    let eo = EngineOptions::new(detector, opts, progress);
    let mut finals = MemoryFaces::default();
    let key = identity::run_key(
        &identity::PointDigest::of(&cloud.points),
        detector,
        opts,
        topts,
    );
    let (mut stats, frags, streamer) = {
        let mut sink = |r: &TileResult| -> std::io::Result<()> {
            finals.push(r);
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
        let (stats, frags) = engine::run(&plan, &mut source, &eo, &mut times, &mut hooks)?;
        (stats, frags, hooks.end())
    };
    let mut boundary = std::mem::take(&mut finals.boundary);
    let (edits, flips) = finish_sweep(
        &plan,
        &mut source,
        &mut finals,
        &mut boundary,
        frags,
        &eo,
        &mut stats,
        &mut times,
    )?;
    finish_stream(streamer, &flips, &edits)?;
    let mut faces: Vec<[u32; 3]> =
        Vec::with_capacity(edits.faces_after(finals.faces.len() as u64) as usize);
    edits
        .scan(&mut finals, &mut |t, fr, _| {
            faces.push(wound(t, fr, &flips));
            Ok(())
        })
        .map_err(|e| MeshError::Tiling(format!("final faces: {e}")))?;
    drop(finals);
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
