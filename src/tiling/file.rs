//! Out-of-core meshing of a file: two-pass ingestion (pass 1 streams the file for the bounding
//! box and the per-cell counts, pass 2 spills each tile's points to a temporary file), tiled
//! meshing from the spill files, and a streaming writer (faces go to a temporary file as tiles
//! are finalised; the output is then written from a third pass over the input plus that file,
//! which also reads the points' attributes: they are never held for the whole cloud).
//! Clouds of at most `TileOptions::spill_above` points are read into memory instead. The
//! passes before meshing are `ingest`'s (shared with the run-directory steps).

use super::budget;
use super::engine;
use super::faces_file::FacesFile;
use super::hooks::TileResult;
use super::identity::{check_unchanged, run_key, PointDigest};
use super::ingest;
use super::memory::mesh_tiled_claimed;
use super::options::{EngineOptions, TileOptions, CHECK_FACES_PER_PASS};
use super::plan::check_tiles_fit;
use super::run_hooks::{finish_stream, RunHooks};
use super::seam::{finish_sweep, SeamEdits};
use super::spill::SpillWriter;
use super::stream_dir::StreamDir;
use super::summary::TiledSummary;
use crate::detect::Detector;
use crate::io::{self, MeshLayout, OutputError};
use crate::mesh::{check_faces_streamed, MeshReport};
use crate::pipeline::{MeshError, MeshOptions};
use crate::progress::{Progress, StageTimes};
use std::path::Path;
use std::time::Instant;

/// Meshes `input` into `output` tile by tile with bounded memory (see the module docs).
pub fn mesh_file_tiled(
    input: &Path,
    output: &Path,
    detector: &dyn Detector,
    opts: &MeshOptions,
    topts: &TileOptions,
    progress: &Progress,
) -> Result<TiledSummary, MeshError> {
    let mut times = StageTimes::default();
    let (format, fields, chosen) = chosen_attributes(input, output, topts)?;
    let claim = StreamDir::claim_for_run(topts.stream_dir.as_deref(), Some(input), Some(output))?;
    // pass 1a: count, bounding box, non-finite points
    let t = Instant::now();
    let scan = ingest::scan(input)?;
    let n = scan.n;
    let k = detector.model().config.k;
    ingest::check_finite(&scan, opts)?;
    // the memory budget decides the tile size and whether to spill
    let budgeted;
    let topts = match topts.max_memory {
        Some(b) => {
            let (tile_points, spill) =
                budget::tiled_plan(n, topts.tile_points, b).map_err(MeshError::Budget)?;
            progress.detail(&format!(
                "memory budget: tiles of at most {tile_points} points{}",
                if spill { ", spilled to files" } else { "" }
            ));
            budgeted = TileOptions {
                tile_points,
                spill_above: if spill { 0 } else { topts.spill_above },
                ..topts.clone()
            };
            &budgeted
        }
        None => topts,
    };
    let spilled = n as usize > topts.spill_above;
    let kept = ingest::far_outliers_and_checks(input, &scan, k, opts, spilled)?;
    let digest = &scan.digest;
    if !spilled {
        // small: in memory
        times.add("read", t.elapsed().as_secs_f64());
        let (cloud, attributes) = io::read_points_chosen(input, &fields, &chosen)?;
        check_unchanged(input, digest, &PointDigest::of(&cloud.points))?;
        let (mesh, mut summary) =
            mesh_tiled_claimed(&cloud, detector, opts, topts, claim, progress)?;
        let t = Instant::now();
        io::write_mesh_with(output, &mesh, format, &attributes)?;
        summary.mesh.times.add("write", t.elapsed().as_secs_f64());
        summary.mesh.times.add("read", times.total());
        return Ok(summary);
    }
    // pass 1b: per-cell counts
    let plan = ingest::plan_pass(input, &scan, &kept, topts.tile_points)?;
    check_tiles_fit(&plan, topts)?;
    times.add("read", t.elapsed().as_secs_f64());
    // pass 2: spill
    let t = Instant::now();
    let spill = SpillWriter::new(&plan, topts.spill_dir.as_deref())
        .map_err(|e| MeshError::Tiling(format!("creating spill files: {e}")))?;
    let far = kept.far.as_ref().map(|f| &f.0);
    let (mut source, again) = ingest::spill_pass(input, &plan, far, spill)?;
    check_unchanged(input, digest, &again)?;
    times.add("spill", t.elapsed().as_secs_f64());
    let usable_max = kept.usable_max;
    let exact_in_f32 = scan.exact_in_f32;
    // faces to a temporary file next to the output
    let out_err = |err| {
        MeshError::Output(OutputError::Io {
            path: output.to_path_buf(),
            err,
        })
    };
    let mut finals = FacesFile::next_to(output).map_err(out_err)?;
    let eo = EngineOptions::new(detector, opts, progress);
    let key = run_key(digest, detector, opts, topts);
    let (mut stats, frags, usable, streamer) = {
        let mut sink = |r: &TileResult| finals.push(r);
        let mut hooks = RunHooks::new(topts, claim, &plan, key, progress, usable_max as u64)?;
        hooks.sink = Some(&mut sink);
        let (stats, frags) = engine::run(&plan, &mut source, &eo, &mut times, &mut hooks)?;
        let usable = hooks.usable;
        (stats, frags, usable, hooks.end())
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
    drop(boundary);
    finish_stream(streamer, &flips, &edits)?;
    drop(source);
    // the output: header, vertices (pass 3 over the input), faces (from the temporary file)
    let t = Instant::now();
    write_streamed(
        input,
        (output, format, &chosen),
        digest,
        exact_in_f32,
        (&mut finals, &edits, &flips),
    )?;
    times.add("write", t.elapsed().as_secs_f64());
    // mesh checks over the faces (4 bytes per index; the points are not needed)
    let t = Instant::now();
    let report = check_output_faces(n as usize, (&mut finals, &edits, &flips)).map_err(out_err)?;
    times.add("check", t.elapsed().as_secs_f64());
    Ok(TiledSummary::new(
        (n as usize, usable),
        stats,
        report,
        detector,
        times,
        progress,
    ))
}

/// The final faces, the seam pass's edits and the final flips: what the output is made of.
pub(crate) type OutputFaces<'a> = (&'a mut FacesFile, &'a SeamEdits, &'a [bool]);

/// The mesh checks over the output's faces, streamed (the points are not needed).
pub(crate) fn check_output_faces(
    n_points: usize,
    (finals, edits, flips): OutputFaces,
) -> std::io::Result<MeshReport> {
    let n_faces = edits.faces_after(finals.len()) as usize;
    let scratch = finals.dir().to_path_buf();
    check_faces_streamed(n_points, n_faces, CHECK_FACES_PER_PASS, &scratch, |sink| {
        finals.for_each_output(edits, flips, &mut |f| {
            sink(f);
            Ok(())
        })
    })
}

/// The output's format and the input attributes it carries, chosen by `topts` (the
/// run-directory write step chooses them the same way, so both give the same bytes).
pub(super) fn chosen_attributes(
    input: &Path,
    output: &Path,
    topts: &TileOptions,
) -> Result<
    (
        io::MeshFormat,
        Vec<io::AttributeField>,
        io::OutputAttributes,
    ),
    MeshError,
> {
    let format =
        io::MeshFormat::for_output(output, topts.output_ascii).unwrap_or(io::MeshFormat::Ply);
    let selection = &topts.output_attributes;
    let fields = match selection.wants_any() {
        true => io::attribute_fields(input)?,
        false => Vec::new(),
    };
    let chosen = io::OutputAttributes::choose(input, &fields, selection, format)?;
    Ok((format, fields, chosen))
}

/// Writes the final mesh through the one mesh writer (atomic, format by extension): vertices
/// streamed from a pass over `input`, faces from the faces file with the seam pass's edits,
/// wound by their fragment's flip. Memory stays bounded: neither is held whole.
pub(crate) fn write_streamed(
    input: &Path,
    (output, format, chosen): (&Path, io::MeshFormat, &io::OutputAttributes),
    digest: &PointDigest,
    exact_in_f32: bool,
    (finals, edits, flips): OutputFaces,
) -> Result<(), MeshError> {
    let n_faces = edits.faces_after(finals.len());
    let layout = MeshLayout::output(format, digest.points(), n_faces, !exact_in_f32)
        .with_attributes(chosen.fields.clone());
    let mut input_result = Ok(0);
    let mut again = PointDigest::default();
    let written = io::write_mesh_file(output, &layout, |enc| {
        let mut vertex_err = None;
        let mut row = Vec::new();
        let mut vertices = |chunk: &[[f64; 3]], values: &[f64]| {
            again.update(chunk);
            if vertex_err.is_some() {
                return;
            }
            let width = chosen.input_width;
            if !chosen.pick.is_empty() && values.len() != chunk.len() * width {
                // other attributes than the header named: the file was replaced meanwhile
                vertex_err = Some(std::io::Error::other("input changed while meshing"));
                return;
            }
            vertex_err = chunk
                .iter()
                .enumerate()
                .try_for_each(|(i, p)| {
                    row.clear();
                    if !chosen.pick.is_empty() {
                        io::project(
                            &values[i * width..(i + 1) * width],
                            width,
                            &chosen.pick,
                            &mut row,
                        );
                    }
                    enc.vertex_with(p, None, &row)
                })
                .err();
        };
        input_result = match chosen.pick.is_empty() {
            true => io::stream_points(input, &mut |c| vertices(c, &[])),
            false => io::stream_points_with_attributes(input, &mut vertices),
        };
        if let Some(e) = vertex_err {
            return Err(e);
        }
        if input_result.is_err() || again != *digest {
            // the vertices written are not the points meshed: keep nothing
            return Err(std::io::Error::other("input changed while meshing"));
        }
        finals.for_each_output(edits, flips, &mut |f| enc.face(f, None))
    });
    input_result?;
    check_unchanged(input, digest, &again)?;
    Ok(written?)
}
