//! Tiled meshing of a file as separate steps over one run directory (`run_dir`), so that any
//! process that sees the directory can run any step (a Dask worker, a batch job):
//!
//! 1. [`Steps::plan`]: pass 1 over the input (`ingest`: counts, bounding box, far outliers,
//!    tiles) → `plan.json`.
//! 2. [`Steps::spill`]: pass 2, every tile's points → `points/`, then the halos (planned
//!    over the spill files as one process's run plans them) → `schedule.json` with every
//!    step's exact dependencies (`schedule`).
//! 3. [`Steps::detect`] one tile → `detect/tile-N.bin` (the engine's `detect_tile`).
//! 4. [`Steps::finalise`] tile i → `final/tile-N.bin` and `sweep/after-N.bin`: the engine's
//!    sweep continued from step i - 1's saved state (`sweep_state`: fragments, handed-on
//!    triangles) with the saved detections and the final records whose faces tile i still
//!    sees, tile i finalised, the sweep stopped. Without that state (absent, damaged) the
//!    sweep replays every earlier record instead (as `--resume` does), with the same result.
//! 5. [`Steps::write`]: the output from the final records (fragment flips from their
//!    fragment logs) and a pass over the input, through `file`'s streaming writer.
//!
//! Each step checks that the plan is of the same input, model and options (the run key) and
//! skips its work when its output is already there and valid. The output is byte-identical
//! to `mesh_file_tiled`'s for the same options when it spills (the same passes, engine and
//! writer), whichever processes ran the steps and in whatever order they finished.

use super::checkpoint::{DetectedTile, FinalRecord};
use super::engine;
use super::grid::{CellBox, Grid};
use super::hooks::{Hooks, TileResult, TileState};
use super::identity::{check_unchanged_summary, run_key_of};
use super::ingest;
use super::options::{EngineOptions, TileOptions};
use super::plan::{Halos, TilePlan};
use super::route::owner;
use super::run_dir::{RunDir, RunPlan};
use super::schedule::Schedule;
use super::source::{HaloPoints, TileSource};
use super::spill::{SpillSource, SpillWriter};
use super::sweep_state::SweepState;
use super::write_records::write_final_records;
use crate::detect::Detector;
use crate::io::{self, MeshFormat, OutputError};
use crate::knn::PatchParams;
use crate::mesh::MeshReport;
use crate::pipeline::{MeshError, MeshOptions};
use crate::progress::{Progress, StageTimes};
use std::collections::{HashMap, HashSet};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The steps of one run directory with the options every step of the run takes.
pub struct Steps<'a> {
    pub dir: RunDir,
    pub detector: &'a dyn Detector,
    pub mesh: &'a MeshOptions,
    /// `tile_points` and `output_ascii` are used; the other tiling options are one
    /// process's (streaming, spilling, budgets).
    pub tiles: &'a TileOptions,
    pub progress: &'a Progress,
    /// Testing hook: the first detection that creates this file (exclusively) writes its
    /// process id into it and pauses for a minute with its record written to the temporary
    /// file but not yet renamed into place, so a test can kill the process mid-step.
    #[doc(hidden)]
    pub pause_before_publish: Option<PathBuf>,
}

/// What a detect step did.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectOutcome {
    pub tile: usize,
    pub candidates: usize,
    /// Usable points the tile owns.
    pub owned: usize,
    /// The record was already there (nothing detected).
    pub resumed: bool,
    pub seconds: f64,
}

/// What a finalise step did.
#[derive(Debug, Clone, PartialEq)]
pub struct FinaliseOutcome {
    pub tile: usize,
    pub faces: usize,
    pub resumed: bool,
    pub seconds: f64,
}

/// What the write step produced.
#[derive(Debug, Clone)]
pub struct WriteOutcome {
    pub points: u64,
    pub tiles: usize,
    pub report: MeshReport,
    pub seconds: f64,
}

/// The source of a finalisation, which reads saved detections only.
struct NoPoints;

impl TileSource for NoPoints {
    fn gather(&mut self, _: &Grid, _: &CellBox) -> std::io::Result<HaloPoints> {
        Err(std::io::Error::other("a finalisation reads no points"))
    }
}

impl Steps<'_> {
    fn key_of(&self, digest: &str) -> String {
        run_key_of(digest, self.detector, self.mesh, self.tiles)
    }

    /// The plan, checked against this run's model and options.
    fn run_plan(&self) -> Result<RunPlan, MeshError> {
        let p = match self.dir.plan()? {
            Some(p) => p,
            None => return Err(self.dir.err("no plan.json (run the plan step first)")),
        };
        self.dir.plan_of(&self.key_of(&p.digest))
    }

    /// The plan and the schedule of this run.
    fn loaded(&self, tile: Option<usize>) -> Result<(RunPlan, Schedule), MeshError> {
        let p = self.run_plan()?;
        let s = self.dir.schedule_of(&p)?;
        if let Some(t) = tile.filter(|&t| t >= s.tiles()) {
            return Err(self.dir.err(format!(
                "tile {t} is not a tile of this plan (0..{})",
                s.tiles()
            )));
        }
        Ok((p, s))
    }

    fn engine_options(&self) -> EngineOptions<'_> {
        EngineOptions::new(self.detector, self.mesh, self.progress)
    }

    /// Pass 1 (see the module docs); with `output`, its path is checked first, before any
    /// work. An existing plan of the same run is kept (resume); one of another run is an
    /// error.
    pub fn plan(&self, input: &Path, output: Option<&Path>) -> Result<RunPlan, MeshError> {
        if let Some(out) = output {
            self.check_output(input, out)?;
        }
        let scan = ingest::scan(input)?;
        ingest::check_finite(&scan, self.mesh)?;
        let k = self.detector.model().config.k;
        let kept = ingest::far_outliers_and_checks(input, &scan, k, self.mesh, true)?;
        let digest = scan.digest.summary();
        let key = self.key_of(&digest);
        if self.dir.plan()?.is_some() {
            return self.dir.plan_of(&key);
        }
        for sub in ["points", "detect", "final"] {
            if self.dir.root().join(sub).exists() {
                return Err(self.dir.err(format!("holds {sub}/ but no plan.json")));
            }
        }
        let plan = ingest::plan_pass(input, &scan, &kept, self.tiles.tile_points)?;
        let rp = RunPlan {
            key,
            digest,
            points: scan.n,
            usable_max: kept.usable_max as u64,
            exact_in_f32: scan.exact_in_f32,
            far: kept.far.map(|(l, n)| (l, n as u64)),
            plan,
        };
        self.dir.write_plan(&rp)?;
        Ok(rp)
    }

    /// Pass 2 and the halos (see the module docs). Returns the schedule and whether it was
    /// already there.
    pub fn spill(&self, input: &Path) -> Result<(Schedule, bool), MeshError> {
        let rp = self.run_plan()?;
        let points = self.dir.points_dir();
        if points.is_dir() {
            if let Some(s) = self.dir.schedule(&rp)? {
                return Ok((s, true));
            }
        } else {
            self.spill_files(input, &rp, &points)?;
        }
        let mut source = SpillSource::open_kept(&rp.plan, &points);
        let params = PatchParams::from_config(&self.detector.model().config);
        let halos = Halos::plan(&rp.plan, &mut source, params)?;
        let s = Schedule::new(&rp.plan, halos.cells);
        self.dir.write_schedule(&rp, &s)?;
        Ok((s, false))
    }

    /// The spill files, written into a temporary directory beside `points` and renamed into
    /// place whole (another process that published them first wins; its files are the same).
    fn spill_files(&self, input: &Path, rp: &RunPlan, points: &Path) -> Result<(), MeshError> {
        let tmp = tempfile::Builder::new()
            .prefix(".points-")
            .tempdir_in(self.dir.root())
            .map_err(|e| self.dir.err(format!("creating spill files: {e}")))?;
        let writer = SpillWriter::kept(&rp.plan, tmp.path())
            .map_err(|e| self.dir.err(format!("creating spill files: {e}")))?;
        let far = rp.far.map(|f| f.0);
        let (source, again) = ingest::spill_pass(input, &rp.plan, far.as_ref(), writer)?;
        drop(source);
        check_unchanged_summary(input, (&rp.digest, rp.points), &again)?;
        match std::fs::rename(tmp.path(), points) {
            Ok(()) => {
                let _ = tmp.keep();
                crate::io::atomic::sync_dir(self.dir.root())
                    .map_err(|e| self.dir.err(format!("syncing: {e}")))
            }
            Err(_) if points.is_dir() => Ok(()),
            Err(e) => Err(self.dir.err(format!("publishing points/: {e}"))),
        }
    }

    /// Detects tile `tile` (see the module docs).
    pub fn detect(&self, tile: usize) -> Result<DetectOutcome, MeshError> {
        let t = Instant::now();
        let (rp, s) = self.loaded(Some(tile))?;
        let outcome = |det: &DetectedTile, resumed: bool| DetectOutcome {
            tile,
            candidates: det.cands.len(),
            owned: det.owned,
            resumed,
            seconds: t.elapsed().as_secs_f64(),
        };
        if let Some(det) = self.dir.detection(tile)? {
            return Ok(outcome(&det, true));
        }
        let mut source = SpillSource::open_kept(&rp.plan, &self.dir.points_dir());
        let params = PatchParams::from_config(&self.detector.model().config);
        let eo = self.engine_options();
        let mut times = StageTimes::default();
        let region = &s.regions[tile];
        let (det, _) =
            engine::detect_tile(&rp.plan, &mut source, tile, region, params, &eo, &mut times)?;
        self.dir
            .write_detection(tile, &det, &|| self.pause_for_tests())?;
        Ok(outcome(&det, false))
    }

    fn pause_for_tests(&self) {
        let Some(marker) = &self.pause_before_publish else {
            return;
        };
        let created = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(marker);
        if let Ok(mut f) = created {
            let _ = write!(f, "{}", std::process::id());
            let _ = f.sync_all();
            std::thread::sleep(std::time::Duration::from_secs(60));
        }
    }

    /// Finalises tile `tile` (see the module docs). Its detections and every earlier final
    /// record must be there.
    pub fn finalise(&self, tile: usize) -> Result<FinaliseOutcome, MeshError> {
        let t = Instant::now();
        let (rp, s) = self.loaded(Some(tile))?;
        let outcome = |faces: usize, resumed: bool| FinaliseOutcome {
            tile,
            faces,
            resumed,
            seconds: t.elapsed().as_secs_f64(),
        };
        if let Some(rec) = self.dir.final_record(tile)? {
            return Ok(outcome(rec.faces.len(), true));
        }
        let mut detections = HashMap::new();
        for &j in &s.detections[tile] {
            let Some(det) = self.dir.detection(j as usize)? else {
                return Err(self.dir.err(format!(
                    "finalising tile {tile} needs the detection of tile {j}, which is missing"
                )));
            };
            detections.insert(j as usize, owned_from(&rp.plan, det, tile));
        }
        // the previous step's sweep state spares replaying every earlier record (the chain
        // would be quadratic); without it (absent, damaged) the full replay gives the same
        let state = match tile.checked_sub(1) {
            Some(prev) => self.dir.sweep_state(prev)?,
            None => None,
        };
        let mut hooks = Replay {
            dir: &self.dir,
            tile,
            halos: s.halo_cells.clone(),
            detections,
            continued: state.is_some(),
            state,
            fixed: s.fixed[tile].iter().map(|&f| f as usize).collect(),
            record: None,
            written: None,
        };
        let eo = self.engine_options();
        let mut times = StageTimes::default();
        engine::run(&rp.plan, &mut NoPoints, &eo, &mut times, &mut hooks)?;
        match hooks.written {
            Some(faces) => Ok(outcome(faces, false)),
            None => Err(self.dir.err(format!("tile {tile} was not finalised"))),
        }
    }

    fn check_output(&self, input: &Path, output: &Path) -> Result<MeshFormat, MeshError> {
        let format = MeshFormat::for_output(output, self.tiles.output_ascii).ok_or_else(|| {
            OutputError::UnknownFormat {
                path: output.to_path_buf(),
            }
        })?;
        io::check_output_path(output)?;
        io::check_output_is_not_input(input, output)?;
        Ok(format)
    }

    /// Writes the output (see the module docs); every tile must be final.
    pub fn write(&self, input: &Path, output: &Path) -> Result<WriteOutcome, MeshError> {
        let t = Instant::now();
        self.check_output(input, output)?;
        let (rp, s) = self.loaded(None)?;
        let eo = self.engine_options();
        let io_paths = (input, output);
        let report = write_final_records(&self.dir, &rp, s.tiles(), io_paths, &eo, self.tiles)?;
        Ok(WriteOutcome {
            points: rp.points,
            tiles: s.tiles(),
            report,
            seconds: t.elapsed().as_secs_f64(),
        })
    }
}

/// `det` without the candidates of tiles before `tile`: the replayed sweep would route them
/// to their owners and take them out again, unread, when it replays those tiles' records.
fn owned_from(plan: &TilePlan, mut det: DetectedTile, tile: usize) -> DetectedTile {
    let cands = std::mem::take(&mut det.cands);
    det.cands = cands
        .into_iter()
        .filter(|c| owner(plan, &det, c).is_some_and(|o| o >= tile))
        .collect();
    det
}

/// The engine hooks of a finalise step: the sweep up to tile `tile` replayed from the run
/// directory (halos, detections, earlier final records), tile `tile` computed and saved.
struct Replay<'a> {
    dir: &'a RunDir,
    tile: usize,
    halos: Vec<u32>,
    /// The detections the schedule says tile `tile` reads; every other one is not needed
    /// (every tile near it is final before `tile`, so the engine passes it by).
    detections: HashMap<usize, DetectedTile>,
    /// The previous step's sweep state, until the engine takes it.
    state: Option<SweepState>,
    /// Whether the sweep continues from that state: then earlier records are offered
    /// without fragment logs and handed-on triangles, and with faces only when they are in
    /// `fixed`.
    continued: bool,
    /// The earlier tiles whose final faces tile `tile`'s selection still sees.
    fixed: HashSet<usize>,
    /// Tile `tile`'s record, saved once the sweep's state after it is.
    record: Option<FinalRecord>,
    /// Faces of tile `tile`, once saved.
    written: Option<usize>,
}

impl Hooks for Replay<'_> {
    fn detected(&mut self, _: usize, _: &DetectedTile, _: bool) -> std::io::Result<()> {
        Ok(())
    }

    fn finalised(
        &mut self,
        r: &TileResult,
        rec: &FinalRecord,
        _: &[TileState],
        _: &[u32],
        resumed: bool,
    ) -> std::io::Result<()> {
        if r.tile == self.tile && !resumed {
            self.record = Some(rec.clone());
        }
        Ok(())
    }

    fn saved_sweep(&mut self) -> Option<SweepState> {
        self.state.take()
    }

    fn stopped(&mut self, tile: usize, state: SweepState) -> std::io::Result<()> {
        let Some(rec) = self.record.take().filter(|_| tile == self.tile) else {
            return Ok(());
        };
        let io_err = |e: MeshError| std::io::Error::other(e.to_string());
        // the state first: a final record on disk always has the state after it
        self.dir.write_sweep_state(tile, &state).map_err(io_err)?;
        self.dir.write_final(tile, &rec).map_err(io_err)?;
        self.written = Some(rec.faces.len());
        Ok(())
    }

    fn saved_halos(&mut self) -> Option<Vec<u32>> {
        Some(self.halos.clone())
    }

    fn saved_detection(&mut self, tile: usize) -> Option<DetectedTile> {
        self.detections.remove(&tile)
    }

    fn has_saved_final(&mut self, tile: usize) -> bool {
        tile < self.tile
    }

    fn saved_final(&mut self, tile: usize) -> std::io::Result<Option<FinalRecord>> {
        if tile >= self.tile {
            return Ok(None);
        }
        if self.continued && !self.fixed.contains(&tile) {
            return Ok(Some(FinalRecord::default()));
        }
        match self.dir.final_record(tile) {
            Ok(Some(rec)) if self.continued => Ok(Some(FinalRecord {
                ops: Vec::new(),
                carried: Vec::new(),
                ..rec
            })),
            Ok(Some(rec)) => Ok(Some(rec)),
            Ok(None) => Err(std::io::Error::other(format!(
                "the final record of tile {tile} is missing or damaged (finalise it first)"
            ))),
            Err(e) => Err(std::io::Error::other(e.to_string())),
        }
    }

    fn stop_after(&mut self, tile: usize) -> bool {
        tile == self.tile
    }
}
