//! The engine's scheduling: halos first (see `plan`), then tiles detected in sweep order, their
//! candidates routed to their owner tiles (see `route`), each tile finalised as soon as its
//! soup is complete (see `finalise`) and the final faces released once no unfinished tile can
//! reach them.
//!
//! * **Schedule**: tile T is finalised, also in sweep order, once every tile whose halo region
//!   reaches T's box is detected (then T's soup is complete: a triangle predicted by point w
//!   lies in w's KNN, inside w's tile's halo region).
//! * **Release**: T's final faces are kept for the selections of later tiles until every tile
//!   two steps away from T (near a tile near T) is final.
//! * **Resume**: hooks may offer saved halos, detections and finalisations; they are replayed
//!   instead of recomputed, so a resumed run gives the same faces as an uninterrupted one.

use super::checkpoint::{DetectedTile, FinalRecord};
use super::finalise::{finalise_tile, Context, FinaliseCounts, FinaliseSeconds};
use super::fixed::Fixed;
use super::fragments::Fragments;
use super::grid::CellBox;
use super::hooks::{Hooks, TileResult, TileState};
use super::options::EngineOptions;
use super::plan::{gather, Halos, Relations, TilePlan};
use super::route::Routing;
use super::seam::SeamStats;
use super::source::TileSource;
use super::sweep_state::SweepState;
use crate::knn::{KnnIndex, PatchParams};
use crate::mesh::topo::FxMap;
use crate::mesh::{Candidate, CompleteStats, FaceSources, HoleStats};
use crate::pipeline::{detect_centres, DetectRun, MeshError};
use crate::progress::StageTimes;
use std::time::Instant;

/// Counters of a tiled run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TilingStats {
    pub tiles: usize,
    /// Times a halo had to grow because a patch reached past it.
    pub halo_growths: usize,
    /// Widest halo, in cells.
    pub max_halo_cells: u32,
    /// Most tiles detected but not yet finalised at once.
    pub max_waiting_tiles: usize,
    pub candidates: usize,
    /// Owned points run through the detector (all of them unless `--detect needed`).
    pub detected_points: usize,
    pub soup_triangles: usize,
    /// Fixed faces a selection could not seed (expected 0).
    pub fixed_refused: usize,
    pub holes: HoleStats,
    /// Completion stages of the tiles finalised in this run (resumed tiles not counted).
    pub complete: CompleteStats,
    pub faces: usize,
    /// How many of `faces` came from each source (resumed tiles included).
    pub sources: FaceSources,
    /// Most fixed faces held in memory at once (only those later tiles can reach are kept).
    pub max_fixed_faces: usize,
    /// Vertices whose fixed faces a tile read though some were not kept (expected 0).
    pub fixed_missed: usize,
    /// New faces removed to keep vertices single-fanned at seams.
    pub seam_removed: usize,
    /// Triangles a tile lost to a later tile's competitor and handed on to that tile.
    pub carried: usize,
    /// Joins whose windings contradicted earlier ones (a non-orientable surface; expected 0).
    pub winding_conflicts: usize,
    /// Tiles whose finalisation was reused from an earlier run (`--resume`).
    pub resumed_tiles: usize,
    /// The final seam pass over the loops that run through several tiles (`seam`).
    pub seam: SeamStats,
    /// Seconds of the finalisation steps, summed over the tiles finalised in this run.
    pub finalise_seconds: FinaliseSeconds,
    /// Seconds of the seam pass.
    pub seam_seconds: f64,
}

impl TilingStats {
    fn add_finalisation(&mut self, c: &FinaliseCounts) {
        self.soup_triangles += c.soup_triangles;
        self.fixed_refused += c.fixed_refused;
        self.fixed_missed += c.fixed_missed;
        self.seam_removed += c.seam_removed;
        self.finalise_seconds.add(&c.seconds);
        self.complete.add(&c.complete);
        let (acc, h) = (&mut self.holes, &c.holes);
        acc.loops += h.loops;
        acc.filled += h.filled;
        acc.partially_filled += h.partially_filled;
        acc.too_large += h.too_large;
        acc.unfillable += h.unfillable;
        acc.faces_added += h.faces_added;
    }
}

/// Runs tiled meshing over `source`, reporting to `hooks` (and reusing the saved work they
/// offer). Returns the counters and the winding fragments (their final flips come after the
/// seam pass, `seam`, which adds fragments of its own).
pub fn run(
    plan: &TilePlan,
    source: &mut dyn TileSource,
    eo: &EngineOptions,
    times: &mut StageTimes,
    hooks: &mut dyn Hooks,
) -> Result<(TilingStats, Fragments), MeshError> {
    let params = PatchParams::from_config(&eo.detector.model().config);
    let t = Instant::now();
    let saved = hooks.saved_halos().and_then(|h| Halos::saved(plan, h));
    let halos = match saved {
        Some(h) => h,
        None => Halos::plan(plan, source, params)?,
    };
    let relations = Relations::new(plan, &halos);
    times.add("halo", t.elapsed().as_secs_f64());
    let mut sweep = Sweep::new(plan, &halos, &relations);
    if let Some(saved) = hooks.saved_sweep() {
        sweep.frags = saved.frags;
        sweep.routing.hand_on(&saved.carried);
    }
    'sweep: for ti in 0..plan.tiles.len() {
        sweep.detect(ti, source, params, eo, times, hooks)?;
        while let Some(tf) = sweep.next_ready() {
            if eo.cancelled() {
                return Err(MeshError::Cancelled);
            }
            sweep.finalise(tf, eo, times, hooks)?;
            sweep.release(tf, hooks)?;
            if hooks.stop_after(tf) {
                let state = SweepState {
                    frags: sweep.frags.clone(),
                    carried: sweep.routing.carried_after(tf),
                };
                hooks
                    .stopped(tf, state)
                    .map_err(|e| hook_err("saving the sweep after", tf, e))?;
                break 'sweep;
            }
        }
    }
    sweep.stats.winding_conflicts = sweep.frags.conflicts;
    Ok((sweep.stats, sweep.frags))
}

fn hook_err(what: &str, tile: usize, e: std::io::Error) -> MeshError {
    MeshError::Tiling(format!("{what} tile {tile}: {e}"))
}

/// The state of a run between tiles.
struct Sweep<'a> {
    plan: &'a TilePlan,
    halo_cells: &'a [u32],
    rel: &'a Relations,
    state: Vec<TileState>,
    /// Per tile, the tiles reaching it that are not detected yet.
    undetected: Vec<u32>,
    next_final: usize,
    routing: Routing,
    fixed: Fixed,
    frags: Fragments,
    /// Final tiles whose faces are still held.
    unreleased: Vec<usize>,
    /// Detections reported as no longer needed.
    consumed: Vec<bool>,
    stats: TilingStats,
}

impl<'a> Sweep<'a> {
    fn new(plan: &'a TilePlan, halos: &'a Halos, rel: &'a Relations) -> Sweep<'a> {
        let nt = plan.tiles.len();
        Sweep {
            plan,
            halo_cells: &halos.cells,
            rel,
            state: vec![TileState::Pending; nt],
            undetected: rel.reached_by.iter().map(|p| p.len() as u32).collect(),
            next_final: 0,
            routing: Routing::new(nt),
            fixed: Fixed::default(),
            frags: Fragments::default(),
            unreleased: Vec::new(),
            consumed: vec![false; nt],
            stats: TilingStats {
                tiles: nt,
                halo_growths: halos.growths,
                max_halo_cells: halos.widest(),
                ..Default::default()
            },
        }
    }

    /// Detects tile `ti` (or reuses a saved detection; none is needed when every tile that
    /// could own its candidates was finalised before) and routes its candidates.
    fn detect(
        &mut self,
        ti: usize,
        source: &mut dyn TileSource,
        params: PatchParams,
        eo: &EngineOptions,
        times: &mut StageTimes,
        hooks: &mut dyn Hooks,
    ) -> Result<(), MeshError> {
        let (det, resumed) = match hooks.saved_detection(ti) {
            Some(d) => (d, true),
            None if self.rel.near[ti]
                .iter()
                .all(|&u| hooks.has_saved_final(u as usize)) =>
            {
                (DetectedTile::default(), true)
            }
            None => {
                let region = &self.rel.regions[ti];
                let (det, detected) =
                    detect_tile(self.plan, source, ti, region, params, eo, times)?;
                self.stats.detected_points += detected;
                (det, false)
            }
        };
        self.stats.candidates += det.cands.len();
        self.routing.route(self.plan, &det);
        self.state[ti] = TileState::Detected;
        for &a in &self.rel.reaches[ti] {
            self.undetected[a as usize] -= 1;
        }
        hooks
            .detected(ti, &det, resumed)
            .map_err(|e| hook_err("saving", ti, e))?;
        let waiting = self.count(TileState::Detected);
        self.stats.max_waiting_tiles = self.stats.max_waiting_tiles.max(waiting);
        Ok(())
    }

    fn count(&self, s: TileState) -> usize {
        self.state.iter().filter(|&&x| x == s).count()
    }

    /// The next tile in sweep order whose soup is complete.
    fn next_ready(&mut self) -> Option<usize> {
        let tf = self.next_final;
        if tf < self.state.len() && self.undetected[tf] == 0 {
            self.next_final += 1;
            return Some(tf);
        }
        None
    }

    /// Finalises tile `tf` (or replays a saved finalisation), reports it and keeps its faces
    /// for later tiles.
    fn finalise(
        &mut self,
        tf: usize,
        eo: &EngineOptions,
        times: &mut StageTimes,
        hooks: &mut dyn Hooks,
    ) -> Result<(), MeshError> {
        let t = Instant::now();
        let saved = hooks
            .saved_final(tf)
            .map_err(|e| hook_err("reading the saved", tf, e))?;
        let resumed = saved.is_some();
        let rec = match saved {
            Some(rec) => {
                self.routing.take(tf);
                self.frags.replay(&rec.ops);
                self.frags.take_log();
                rec
            }
            None => {
                let ctx = Context {
                    plan: self.plan,
                    eo,
                    fixed: &self.fixed,
                    undetected: &self.undetected,
                };
                let (rec, counts) = finalise_tile(&ctx, tf, &mut self.routing, &mut self.frags);
                self.stats.add_finalisation(&counts);
                rec
            }
        };
        self.routing.hand_on(&rec.carried);
        self.stats.carried += rec.carried.len();
        times.add("assemble", t.elapsed().as_secs_f64());
        self.state[tf] = TileState::Final;
        self.stats.faces += rec.faces.len();
        self.stats.sources.add(&rec.sources());
        self.stats.resumed_tiles += resumed as usize;
        let t = Instant::now();
        self.report(tf, &rec, resumed, hooks)?;
        times.add("write", t.elapsed().as_secs_f64());
        let vmap: FxMap<u32, [f64; 3]> = rec.vertices.iter().copied().collect();
        let (plan, rel, state, routing) = (self.plan, self.rel, &self.state, &self.routing);
        // a vertex a later tile's soup may hold: a pending triangle's, or a point in the halo
        // region of a tile not detected yet (its candidates). A replayed tile keeps every
        // face: the later replayed records were made from soups a replay does not route
        // again (the Dask steps and `--resume` pass over detections no computed tile needs),
        // so their vertices need not look pending here, yet a computed tile may read there.
        let may_be_soup = |v: u32, p: &[f64; 3]| {
            if resumed || routing.is_pending(v) || !p.iter().all(|x| x.is_finite()) {
                return true;
            }
            let c = plan.grid.cell_of(p);
            rel.reached_by[plan.tile_of(p) as usize].iter().any(|&d| {
                state[d as usize] == TileState::Pending && rel.regions[d as usize].contains(c)
            })
        };
        self.fixed
            .add(tf, rec.faces, rec.frags, |v| vmap[&v], may_be_soup);
        self.stats.max_fixed_faces = self.stats.max_fixed_faces.max(self.fixed.live);
        Ok(())
    }

    fn report(
        &self,
        tf: usize,
        rec: &FinalRecord,
        resumed: bool,
        hooks: &mut dyn Hooks,
    ) -> Result<(), MeshError> {
        let result = TileResult {
            tile: tf,
            faces: &rec.faces,
            frags: &rec.frags,
            tags: &rec.tags,
            vertices: &rec.vertices,
        };
        hooks
            .finalised(&result, rec, &self.state, self.halo_cells, resumed)
            .map_err(|e| hook_err("writing", tf, e))
    }

    /// After `tf` became final: releases the fixed faces no later tile can reach (all tiles
    /// two steps away are final; any final tile may have become releasable, not only tf's
    /// neighbours) and reports the detections whose candidates all went to final tiles.
    fn release(&mut self, tf: usize, hooks: &mut dyn Hooks) -> Result<(), MeshError> {
        let (near, state) = (&self.rel.near, &self.state);
        let all_final = |t: usize| {
            near[t]
                .iter()
                .all(|&u| state[u as usize] == TileState::Final)
        };
        self.unreleased.push(tf);
        let fixed = &mut self.fixed;
        self.unreleased.retain(|&f| {
            let done = near[f].iter().all(|&g| all_final(g as usize));
            if done {
                fixed.release(f);
            }
            !done
        });
        for &d in &near[tf] {
            let d = d as usize;
            if !self.consumed[d] && state[d] != TileState::Pending && all_final(d) {
                self.consumed[d] = true;
                hooks
                    .detection_consumed(d)
                    .map_err(|e| hook_err("cleaning up", d, e))?;
            }
        }
        Ok(())
    }
}

/// Detects the owned points of tile `ti` with their halo: candidates in global indices, and
/// how many owned points went through the detector.
pub(crate) fn detect_tile(
    plan: &TilePlan,
    source: &mut dyn TileSource,
    ti: usize,
    region: &CellBox,
    params: PatchParams,
    eo: &EngineOptions,
    times: &mut StageTimes,
) -> Result<(DetectedTile, usize), MeshError> {
    let t = Instant::now();
    let halo = gather(source, &plan.grid, region)?;
    let centres: Vec<u32> = (0..halo.len() as u32)
        .filter(|&i| halo.usable[i as usize] && plan.tile_of(&halo.pts[i as usize]) as usize == ti)
        .collect();
    times.add("read", t.elapsed().as_secs_f64());
    let mut det = DetectedTile {
        owned: centres.len(),
        ..Default::default()
    };
    if centres.is_empty() {
        return Ok((det, 0));
    }
    let t = Instant::now();
    let index = KnnIndex::new(&halo.pts, Some(&halo.usable), params)?;
    times.add("index", t.elapsed().as_secs_f64());
    let mut used = vec![false; halo.len()];
    let run = DetectRun {
        detector: eo.detector,
        threshold: eo.threshold,
        // with second-chance cells only the run's own threshold makes a triangle confident
        confident: eo.assemble.confident_threshold.unwrap_or(eo.threshold),
        scope: eo.detect,
        batch_points: eo.batch_points,
        cancel: eo.cancel.clone(),
    };
    let found = detect_centres(&index, &centres, &run, times, &mut |_| {})?;
    for c in found.candidates {
        c.tri.iter().for_each(|&v| used[v as usize] = true);
        det.cands.push(Candidate {
            tri: c.tri.map(|v| halo.idx[v as usize]),
            confidence: c.confidence,
        });
    }
    det.coords = (0..halo.len())
        .filter(|&i| used[i])
        .map(|i| (halo.idx[i], halo.pts[i]))
        .collect();
    det.coords.sort_unstable_by_key(|c| c.0);
    Ok((det, found.detected))
}
