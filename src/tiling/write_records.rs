//! The output of a run directory (`steps`' write step) from its final records, as
//! `file::mesh_file_tiled` writes it: the records' faces in tile order into a faces file, the
//! fragment flips from replaying their logs, the seam pass (`seam`) over the spill files, and
//! `file`'s streaming writer and checks. Same bytes as the one-process run.

use super::engine::TilingStats;
use super::faces_file::FacesFile;
use super::file::{check_output_faces, chosen_attributes, write_streamed};
use super::fragments::Fragments;
use super::hooks::TileResult;
use super::identity::{check_unchanged_summary, PointDigest};
use super::options::{EngineOptions, TileOptions};
use super::run_dir::{RunDir, RunPlan};
use super::seam::finish_sweep;
use super::seam_boundary::SeamBoundary;
use super::spill::SpillSource;
use crate::io::{self, OutputError};
use crate::mesh::MeshReport;
use crate::pipeline::MeshError;
use crate::progress::StageTimes;
use std::path::Path;

/// Writes `output` from the final records of the `tiles` tiles of `dir` (every one must be
/// there); returns the mesh checks.
pub(crate) fn write_final_records(
    dir: &RunDir,
    rp: &RunPlan,
    tiles: usize,
    (input, output): (&Path, &Path),
    eo: &EngineOptions,
    topts: &TileOptions,
) -> Result<MeshReport, MeshError> {
    let out_err = |err| {
        MeshError::Output(OutputError::Io {
            path: output.to_path_buf(),
            err,
        })
    };
    let mut finals = FacesFile::next_to(output).map_err(out_err)?;
    let mut frags = Fragments::default();
    let mut stats = TilingStats::default();
    for tile in 0..tiles {
        let Some(rec) = dir.final_record(tile)? else {
            return Err(dir.err(format!("tile {tile} is not final (finalise it first)")));
        };
        frags.replay(&rec.ops);
        frags.take_log();
        let r = TileResult {
            tile,
            faces: &rec.faces,
            frags: &rec.frags,
            tags: &rec.tags,
            vertices: &rec.vertices,
        };
        finals.push(&r).map_err(out_err)?;
        stats.faces += rec.faces.len();
    }
    let mut boundary: SeamBoundary = std::mem::take(&mut finals.boundary);
    let mut source = SpillSource::open_kept(&rp.plan, &dir.points_dir());
    let (edits, flips) = finish_sweep(
        &rp.plan,
        &mut source,
        &mut finals,
        &mut boundary,
        frags,
        eo,
        &mut stats,
        &mut StageTimes::default(),
    )?;
    drop((boundary, source));
    // the writer compares its pass with a digest of the points planned
    let mut digest = PointDigest::default();
    io::stream_points(input, &mut |chunk| digest.update(chunk))?;
    check_unchanged_summary(input, (&rp.digest, rp.points), &digest)?;
    // the attributes chosen as `mesh_file_tiled` chooses them (same options, same bytes)
    let (format, _, chosen) = chosen_attributes(input, output, topts)?;
    write_streamed(
        input,
        (output, format, &chosen),
        &digest,
        rp.exact_in_f32,
        (&mut finals, &edits, &flips),
    )?;
    check_output_faces(rp.points as usize, (&mut finals, &edits, &flips)).map_err(out_err)
}
