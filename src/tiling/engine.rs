//! The tiled meshing engine: halo planning, detection in sweep order, routing of candidate
//! triangles to their owner tile, and finalisation (manifold selection around the faces fixed
//! by earlier tiles, hole filling of settled loops).
//!
//! * **Halo**: a tile's cell box grown by `m` cells. Every owned usable point must have its K
//!   nearest neighbours strictly inside that region (the K-th neighbour distance is below the
//!   distance to the region's inner boundary); otherwise `m` grows and the check is redone.
//!   Halos are planned for every tile before detection, so the finalisation schedule is known.
//! * **Owner rule**: a candidate triangle belongs to the tile owning its smallest-index vertex.
//! * **Schedule**: tiles are detected in sweep order; tile T is finalised, also in sweep order,
//!   once every tile whose halo region reaches T's box is detected (then T's soup is complete:
//!   a triangle predicted by point w lies in w's KNN, inside w's tile's halo region).
//! * **Stitching**: T's manifold selection is seeded with the final faces of earlier tiles at
//!   the vertices of T's soup (and their neighbours), which are never removed nor re-wound.
//!   Hole filling sees them too and closes only loops whose vertices are *settled*: no pending
//!   triangle of a later tile touches them, and all candidates that could are known.

use super::checkpoint::{Carried, DetectedTile, FinalRecord};
use super::fragments::Fragments;
use super::grid::{CellBox, Grid, TileBox};
use super::source::{HaloPoints, TileSource};
use crate::detect::{candidates, Detector};
use crate::knn::{KnnIndex, PatchParams};
use crate::mesh::topo::{ekey, fx_map_with_capacity, FxMap};
use crate::mesh::{
    enforce_manifold_keep, fill_holes_where, select_manifold_free_winding, AssembleOptions,
    Candidate, HoleOptions, HoleStats, ManifoldOptions, SoupTriangle, TriangleSoup,
};
use crate::pipeline::MeshError;
use crate::progress::StageTimes;
use std::time::Instant;

/// Rings of later tiles' pending triangles that compete in a tile's selection (1: those at
/// the tile's soup vertices; 2: also those at the first ring's vertices).
const COMPETITOR_RINGS: usize = 1;

/// The grid, the tiles (in sweep order) and the cell-to-tile map.
#[derive(Debug, Clone)]
pub struct TilePlan {
    pub grid: Grid,
    pub tiles: Vec<TileBox>,
    /// Tile of each cell (`u32::MAX`: an empty cell outside every tile).
    pub cell_tile: Vec<u32>,
}

impl TilePlan {
    pub fn new(grid: Grid, counts: &[u32], tile_points: usize) -> TilePlan {
        let tiles = super::grid::plan_tiles(&grid, counts, tile_points);
        let mut cell_tile = vec![u32::MAX; grid.n_cells()];
        for (t, tb) in tiles.iter().enumerate() {
            grid.for_each_cell(&tb.cells, |c| cell_tile[c] = t as u32);
        }
        TilePlan {
            grid,
            tiles,
            cell_tile,
        }
    }

    /// Owner tile of a finite point.
    pub fn tile_of(&self, p: &[f64; 3]) -> u32 {
        self.cell_tile[self.grid.cell_index(p)]
    }
}

/// Where a tile is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TileState {
    Pending,
    Detected,
    Final,
}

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
    pub soup_triangles: usize,
    /// Fixed faces a selection could not seed (expected 0).
    pub fixed_refused: usize,
    pub holes: HoleStats,
    pub faces: usize,
    /// Most fixed faces held in memory at once.
    pub max_fixed_faces: usize,
    /// New faces removed to keep vertices single-fanned at seams.
    pub seam_removed: usize,
    /// Triangles a tile lost to a later tile's competitor and handed on to that tile.
    pub carried: usize,
    /// Joins whose windings contradicted earlier ones (a non-orientable surface; expected 0).
    pub winding_conflicts: usize,
    /// Tiles whose finalisation was reused from an earlier run (`--resume`).
    pub resumed_tiles: usize,
}

/// One finalised tile: its faces (global vertex indices) and the coordinates of their vertices.
pub struct TileResult<'a> {
    pub tile: usize,
    pub faces: &'a [[u32; 3]],
    /// Winding fragment of each face (see [`Fragments`]; flips come at the end of the run).
    pub frags: &'a [u32],
    /// `(global index, coordinates)` of every vertex of `faces`, ascending.
    pub vertices: &'a [(u32, [f64; 3])],
}

#[derive(Default)]
struct Pending {
    cands: Vec<Candidate>,
    /// Triangles of finalised tiles handed on to this tile (see [`finalise_tile`]).
    carried: Vec<SoupTriangle>,
    coords: FxMap<u32, [f64; 3]>,
}

/// Final faces kept for the selections of later tiles.
#[derive(Default)]
struct Fixed {
    /// Faces per finalising tile (released when no later tile can reach them).
    faces: Vec<Vec<[u32; 3]>>,
    /// Winding fragment of each face, per tile.
    frags: Vec<Vec<u32>>,
    /// Vertex -> (tile << 32 | face index in tile).
    vfaces: FxMap<u32, Vec<u64>>,
    /// Vertex coordinates with the number of fixed faces using them.
    coords: FxMap<u32, ([f64; 3], u32)>,
    live: usize,
}

impl Fixed {
    fn add(
        &mut self,
        tile: usize,
        faces: Vec<[u32; 3]>,
        frags: Vec<u32>,
        coord: impl Fn(u32) -> [f64; 3],
    ) {
        if self.faces.len() <= tile {
            self.faces.resize_with(tile + 1, Vec::new);
            self.frags.resize_with(tile + 1, Vec::new);
        }
        self.frags[tile] = frags;
        for (i, f) in faces.iter().enumerate() {
            for &v in f {
                self.vfaces
                    .entry(v)
                    .or_default()
                    .push(((tile as u64) << 32) | i as u64);
                self.coords.entry(v).or_insert_with(|| (coord(v), 0)).1 += 1;
            }
        }
        self.live += faces.len();
        self.faces[tile] = faces;
    }

    fn release(&mut self, tile: usize) {
        let faces = std::mem::take(&mut self.faces[tile]);
        self.frags[tile] = Vec::new();
        self.live -= faces.len();
        for f in &faces {
            for &v in f {
                if let Some(list) = self.vfaces.get_mut(&v) {
                    list.retain(|&x| (x >> 32) as usize != tile);
                    if list.is_empty() {
                        self.vfaces.remove(&v);
                    }
                }
                if let Some(c) = self.coords.get_mut(&v) {
                    c.1 -= 1;
                    if c.1 == 0 {
                        self.coords.remove(&v);
                    }
                }
            }
        }
    }

    fn face(&self, code: u64) -> [u32; 3] {
        self.faces[(code >> 32) as usize][(code & 0xffff_ffff) as usize]
    }

    fn frag(&self, code: u64) -> u32 {
        self.frags[(code >> 32) as usize][(code & 0xffff_ffff) as usize]
    }
}

/// What a run reports as it goes, and where it finds the work of an earlier, killed run.
pub trait Hooks {
    /// After each detection (or reuse of a saved one).
    fn detected(&mut self, tile: usize, det: &DetectedTile, resumed: bool) -> std::io::Result<()>;
    /// After each finalisation (or reuse of a saved one), in sweep order, with every tile's
    /// state and the halo widths.
    fn finalised(
        &mut self,
        r: &TileResult,
        rec: &FinalRecord,
        states: &[TileState],
        halo: &[u32],
        resumed: bool,
    ) -> std::io::Result<()>;
    /// Halo widths of an earlier run of the same plan.
    fn saved_halos(&mut self) -> Option<Vec<u32>> {
        None
    }
    /// A saved detection of `tile`.
    fn saved_detection(&mut self, _tile: usize) -> Option<DetectedTile> {
        None
    }
    /// Whether a finalisation of `tile` was saved.
    fn has_saved_final(&mut self, _tile: usize) -> bool {
        false
    }
    /// A saved finalisation of `tile`.
    fn saved_final(&mut self, _tile: usize) -> std::io::Result<Option<FinalRecord>> {
        Ok(None)
    }
    /// A tile's detection is no longer needed (every tile that owns its candidates is final).
    fn detection_consumed(&mut self, _tile: usize) -> std::io::Result<()> {
        Ok(())
    }
}

/// Settings of the engine.
pub struct EngineOptions<'a> {
    pub detector: &'a dyn Detector,
    pub threshold: f32,
    pub batch_points: usize,
    pub assemble: AssembleOptions,
}

/// Runs tiled meshing over `source`, reporting to `hooks` (and reusing the saved work they
/// offer: a resumed run gives the same faces as an uninterrupted one). Returns the counters and
/// the final flip of every winding fragment.
pub fn run(
    plan: &TilePlan,
    source: &mut dyn TileSource,
    eo: &EngineOptions,
    times: &mut StageTimes,
    hooks: &mut dyn Hooks,
) -> Result<(TilingStats, Vec<bool>), MeshError> {
    let params = PatchParams::from_config(&eo.detector.model().config);
    let nt = plan.tiles.len();
    let mut stats = TilingStats {
        tiles: nt,
        ..Default::default()
    };
    // 1. halos
    let t = Instant::now();
    let mut halo = vec![1u32; nt];
    match hooks
        .saved_halos()
        .filter(|h| h.len() == nt && h.iter().all(|&m| m >= 1))
    {
        Some(h) => {
            halo = h;
            stats.max_halo_cells = halo.iter().copied().max().unwrap_or(1);
        }
        None => {
            for ti in 0..nt {
                let (m, growths) = plan_halo(plan, source, ti, params, halo[ti.saturating_sub(1)])?;
                halo[ti] = m;
                stats.halo_growths += growths;
                stats.max_halo_cells = stats.max_halo_cells.max(m);
            }
        }
    }
    let regions: Vec<CellBox> = (0..nt)
        .map(|i| plan.tiles[i].cells.grown(halo[i], plan.grid.dims))
        .collect();
    // pred[t]: tiles whose halo region reaches t's box (t's soup is complete when all are
    // detected); near[t]: tiles related to t either way.
    let mut pred: Vec<Vec<u32>> = vec![Vec::new(); nt];
    let mut near: Vec<Vec<u32>> = vec![Vec::new(); nt];
    for a in 0..nt {
        for u in 0..nt {
            let ab = &plan.tiles[a].cells;
            let ub = &plan.tiles[u].cells;
            if regions[u].intersects(ab) {
                pred[a].push(u as u32);
            }
            if regions[u].intersects(ab) || regions[a].intersects(ub) {
                near[a].push(u as u32);
            }
        }
    }
    times.add("halo", t.elapsed().as_secs_f64());
    let mut undetected_pred: Vec<u32> = pred.iter().map(|p| p.len() as u32).collect();
    let mut succ: Vec<Vec<u32>> = vec![Vec::new(); nt];
    for (a, p) in pred.iter().enumerate() {
        for &u in p {
            succ[u as usize].push(a as u32);
        }
    }
    let mut state = vec![TileState::Pending; nt];
    let mut frags = Fragments::default();
    let mut pending: Vec<Pending> = (0..nt).map(|_| Pending::default()).collect();
    let mut pend_count: FxMap<u32, u32> = fx_map_with_capacity(1024);
    let mut fixed = Fixed::default();
    let mut unreleased: Vec<usize> = Vec::new();
    let mut next_final = 0usize;
    let mut consumed = vec![false; nt];
    let hook_err = |what: &str, tile: usize, e: std::io::Error| {
        MeshError::Tiling(format!("{what} tile {tile}: {e}"))
    };
    for ti in 0..nt {
        // 2. detect tile ti (or reuse a saved detection; none is needed when every tile that
        // could own its candidates was finalised before)
        let (det, resumed) = match hooks.saved_detection(ti) {
            Some(d) => (d, true),
            None if near[ti].iter().all(|&u| hooks.has_saved_final(u as usize)) => {
                (DetectedTile::default(), true)
            }
            None => (
                detect_tile(plan, source, ti, &regions[ti], params, eo, times)?,
                false,
            ),
        };
        stats.candidates += det.cands.len();
        route(plan, &det, &mut pending, &mut pend_count);
        state[ti] = TileState::Detected;
        for &a in &succ[ti] {
            undetected_pred[a as usize] -= 1;
        }
        hooks
            .detected(ti, &det, resumed)
            .map_err(|e| hook_err("saving", ti, e))?;
        drop(det);
        let waiting = state.iter().filter(|&&s| s == TileState::Detected).count();
        stats.max_waiting_tiles = stats.max_waiting_tiles.max(waiting);
        // 3. finalise what is ready, in sweep order (or replay a saved finalisation)
        while next_final < nt && undetected_pred[next_final] == 0 {
            let tf = next_final;
            next_final += 1;
            let t = Instant::now();
            let saved = hooks
                .saved_final(tf)
                .map_err(|e| hook_err("reading the saved", tf, e))?;
            let (rec, resumed) = match saved {
                Some(rec) => {
                    take_pending(&mut pending[tf], &mut pend_count);
                    frags.replay(&rec.ops);
                    frags.take_log();
                    (rec, true)
                }
                None => {
                    let rec = finalise_tile(
                        plan,
                        tf,
                        eo,
                        &mut pending,
                        &mut pend_count,
                        &fixed,
                        &mut frags,
                        &undetected_pred,
                        &mut stats,
                    );
                    (rec, false)
                }
            };
            apply_carried(&rec.carried, &mut pending, &mut pend_count);
            stats.carried += rec.carried.len();
            times.add("assemble", t.elapsed().as_secs_f64());
            state[tf] = TileState::Final;
            stats.faces += rec.faces.len();
            stats.resumed_tiles += resumed as usize;
            let t = Instant::now();
            hooks
                .finalised(
                    &TileResult {
                        tile: tf,
                        faces: &rec.faces,
                        frags: &rec.frags,
                        vertices: &rec.vertices,
                    },
                    &rec,
                    &state,
                    &halo,
                    resumed,
                )
                .map_err(|e| hook_err("writing", tf, e))?;
            times.add("write", t.elapsed().as_secs_f64());
            let vmap: FxMap<u32, [f64; 3]> = rec.vertices.iter().copied().collect();
            fixed.add(tf, rec.faces, rec.frags, |v| vmap[&v]);
            stats.max_fixed_faces = stats.max_fixed_faces.max(fixed.live);
            // release fixed faces no later tile can reach (all tiles two steps away are final);
            // any final tile may have become releasable, not only tf's neighbours
            unreleased.push(tf);
            unreleased.retain(|&f| {
                let done = near[f].iter().all(|&g| {
                    near[g as usize]
                        .iter()
                        .all(|&h| state[h as usize] == TileState::Final)
                });
                if done {
                    fixed.release(f);
                }
                !done
            });
            // detections whose candidates all went to final tiles
            for &d in &near[tf] {
                let d = d as usize;
                if !consumed[d]
                    && state[d] != TileState::Pending
                    && near[d]
                        .iter()
                        .all(|&u| state[u as usize] == TileState::Final)
                {
                    consumed[d] = true;
                    hooks
                        .detection_consumed(d)
                        .map_err(|e| hook_err("cleaning up", d, e))?;
                }
            }
        }
    }
    stats.winding_conflicts = frags.conflicts;
    Ok((stats, frags.final_flips()))
}

/// Smallest halo (in cells, starting from `start`) in which every owned usable point of tile
/// `ti` finds its K nearest neighbours exactly. Returns it with the number of growths.
pub fn plan_halo(
    plan: &TilePlan,
    source: &mut dyn TileSource,
    ti: usize,
    params: PatchParams,
    start: u32,
) -> Result<(u32, usize), MeshError> {
    let grid = &plan.grid;
    let own = plan.tiles[ti].cells;
    let mut m = start.max(1);
    let mut growths = 0;
    let whole = grid.whole();
    loop {
        let region = own.grown(m, grid.dims);
        let halo = gather(source, grid, &region)?;
        let usable = halo.usable.iter().filter(|&&u| u).count();
        if usable <= params.k {
            if region == whole {
                return Ok((m, growths));
            }
            m = m.saturating_mul(2);
            growths += 1;
            continue;
        }
        let index = KnnIndex::new(&halo.pts, Some(&halo.usable), params)?;
        let mut nb = Vec::new();
        let mut excess = 0.0f64;
        for i in 0..halo.len() {
            if !halo.usable[i] || plan.tile_of(&halo.pts[i]) as usize != ti {
                continue;
            }
            index.neighbours_into(i as u32, &mut nb);
            let dk = nb.last().map_or(0.0, |x| x.0.sqrt());
            let bd = grid.inner_boundary_distance(&region, &halo.pts[i]) - 1e-9 * grid.cell;
            if dk >= bd {
                excess = excess.max(dk - bd);
            }
        }
        if excess == 0.0 || region == whole {
            return Ok((m, growths));
        }
        m += ((excess / grid.cell).ceil() as u32).max(1);
        growths += 1;
    }
}

fn gather(
    source: &mut dyn TileSource,
    grid: &Grid,
    region: &CellBox,
) -> Result<HaloPoints, MeshError> {
    source
        .gather(grid, region)
        .map_err(|e| MeshError::Tiling(format!("reading tile points: {e}")))
}

/// Detects the owned points of tile `ti` with their halo: candidates in global indices.
fn detect_tile(
    plan: &TilePlan,
    source: &mut dyn TileSource,
    ti: usize,
    region: &CellBox,
    params: PatchParams,
    eo: &EngineOptions,
    times: &mut StageTimes,
) -> Result<DetectedTile, MeshError> {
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
        return Ok(det);
    }
    let t = Instant::now();
    let index = KnnIndex::new(&halo.pts, Some(&halo.usable), params)?;
    times.add("index", t.elapsed().as_secs_f64());
    let mut used = vec![false; halo.len()];
    for batch in centres.chunks(eo.batch_points.max(1)) {
        let t = Instant::now();
        let patches = index.patches(batch)?;
        times.add("knn", t.elapsed().as_secs_f64());
        let t = Instant::now();
        let found = candidates(eo.detector, &patches, eo.threshold)?;
        times.add("detect", t.elapsed().as_secs_f64());
        for c in found {
            c.tri.iter().for_each(|&v| used[v as usize] = true);
            det.cands.push(Candidate {
                tri: c.tri.map(|v| halo.idx[v as usize]),
                confidence: c.confidence,
            });
        }
    }
    det.coords = (0..halo.len())
        .filter(|&i| used[i])
        .map(|i| (halo.idx[i], halo.pts[i]))
        .collect();
    det.coords.sort_unstable_by_key(|c| c.0);
    Ok(det)
}

/// Routes a tile's candidates to the tiles that own them (the owner of the smallest global
/// vertex index), in detection order.
fn route(
    plan: &TilePlan,
    det: &DetectedTile,
    pending: &mut [Pending],
    pend_count: &mut FxMap<u32, u32>,
) {
    let coord = |v: u32| {
        det.coords
            .binary_search_by_key(&v, |c| c.0)
            .map_or([f64::NAN; 3], |i| det.coords[i].1)
    };
    for c in &det.cands {
        let min = c.tri.iter().copied().min().unwrap_or(0);
        let p = coord(min);
        if !p.iter().all(|x| x.is_finite()) {
            continue;
        }
        let Some(q) = pending.get_mut(plan.tile_of(&p) as usize) else {
            continue;
        };
        for &v in &c.tri {
            q.coords.entry(v).or_insert_with(|| coord(v));
            *pend_count.entry(v).or_insert(0) += 1;
        }
        q.cands.push(*c);
    }
}

/// Takes a tile's pending triangles out, and out of the vertex counts.
fn take_pending(p: &mut Pending, pend_count: &mut FxMap<u32, u32>) -> Pending {
    let p = std::mem::take(p);
    let carried_keys = p.carried.iter().map(|t| t.key);
    for tri in p.cands.iter().map(|c| c.tri).chain(carried_keys) {
        for v in tri {
            if let Some(n) = pend_count.get_mut(&v) {
                *n -= 1;
                if *n == 0 {
                    pend_count.remove(&v);
                }
            }
        }
    }
    p
}

/// Hands triangles on to later tiles (see [`carry_lost`]).
fn apply_carried(items: &[Carried], pending: &mut [Pending], pend_count: &mut FxMap<u32, u32>) {
    for c in items {
        let Some(q) = pending.get_mut(c.dest as usize) else {
            continue;
        };
        for (v, p) in c.tri.key.into_iter().zip(c.coords) {
            q.coords.entry(v).or_insert(p);
            *pend_count.entry(v).or_insert(0) += 1;
        }
        q.carried.push(c.tri);
    }
}

#[allow(clippy::too_many_arguments)]
fn finalise_tile(
    plan: &TilePlan,
    tf: usize,
    eo: &EngineOptions,
    pending: &mut [Pending],
    pend_count: &mut FxMap<u32, u32>,
    fixed: &Fixed,
    frags: &mut Fragments,
    undetected_pred: &[u32],
    stats: &mut TilingStats,
) -> FinalRecord {
    let mut p = take_pending(&mut pending[tf], pend_count);
    let mut own = TriangleSoup::from_candidates(&p.cands);
    p.cands = Vec::new();
    // carried triangles are owned by finalised tiles, so their keys are never in `own`
    own.triangles.append(&mut p.carried);
    own.triangles.sort_unstable_by_key(|t| t.key);
    stats.soup_triangles += own.len();
    // Competitors: the triangles of later tiles at this tile's vertices take part in the
    // selection (as in a selection over the whole cloud) but are not kept: their tiles decide
    // them. Their votes may still be incomplete.
    let mut own_verts: Vec<u32> = own.triangles.iter().flat_map(|t| t.key).collect();
    own_verts.sort_unstable();
    own_verts.dedup();
    let mut comp_cands = Vec::new();
    let mut comp_carried: Vec<SoupTriangle> = Vec::new();
    // owner tile of each competitor (where a triangle lost to it is handed on)
    let mut comp_owner: FxMap<[u32; 3], u32> = fx_map_with_capacity(1024);
    let mut comp_coords: FxMap<u32, [f64; 3]> = fx_map_with_capacity(1024);
    // COMPETITOR_RINGS rings: the triangles at the tile's vertices, then those at theirs
    let mut reach = own_verts.clone();
    let mut taken: Vec<Vec<bool>> = pending
        .iter()
        .map(|q| vec![false; q.cands.len() + q.carried.len()])
        .collect();
    for _ in 0..COMPETITOR_RINGS {
        let mut next: Vec<u32> = Vec::new();
        for (o, q) in pending.iter().enumerate() {
            if o == tf {
                continue;
            }
            let carried = q.carried.iter().map(|t| t.key);
            for (i, tri) in q.cands.iter().map(|c| c.tri).chain(carried).enumerate() {
                if !taken[o][i] && tri.iter().any(|v| reach.binary_search(v).is_ok()) {
                    taken[o][i] = true;
                    match q.cands.get(i) {
                        Some(c) => comp_cands.push(*c),
                        None => comp_carried.push(q.carried[i - q.cands.len()]),
                    }
                    let mut k = tri;
                    k.sort_unstable();
                    comp_owner.entry(k).or_insert(o as u32);
                    for v in tri {
                        comp_coords.entry(v).or_insert_with(|| q.coords[&v]);
                        next.push(v);
                    }
                }
            }
        }
        reach.extend(next);
        reach.sort_unstable();
        reach.dedup();
    }
    let mut comp = TriangleSoup::from_candidates(&comp_cands);
    drop(comp_cands);
    comp.triangles.append(&mut comp_carried);
    let tentative: std::collections::HashSet<[u32; 3]> =
        comp.triangles.iter().map(|t| t.key).collect();
    let own_tris = own.triangles.clone();
    let mut soup = TriangleSoup {
        triangles: own.triangles,
        dropped: 0,
    };
    soup.triangles.extend_from_slice(&comp.triangles);
    soup.triangles.sort_unstable_by_key(|t| t.key);
    // local vertices: the soup's, the fixed faces at them and at their fixed neighbours
    let mut soup_verts: Vec<u32> = soup.triangles.iter().flat_map(|t| t.key).collect();
    soup_verts.sort_unstable();
    soup_verts.dedup();
    let mut face_codes: Vec<u64> = Vec::new();
    let mut ring1: Vec<u32> = Vec::new();
    for v in &soup_verts {
        if let Some(list) = fixed.vfaces.get(v) {
            for &code in list {
                face_codes.push(code);
                ring1.extend(fixed.face(code));
            }
        }
    }
    ring1.sort_unstable();
    ring1.dedup();
    for v in &ring1 {
        if let Some(list) = fixed.vfaces.get(v) {
            face_codes.extend_from_slice(list);
        }
    }
    face_codes.sort_unstable();
    face_codes.dedup();
    let fixed_global: Vec<[u32; 3]> = face_codes.iter().map(|&c| fixed.face(c)).collect();
    let fixed_frag: Vec<u32> = face_codes.iter().map(|&c| fixed.frag(c)).collect();
    let mut verts: Vec<u32> = soup_verts.clone();
    verts.extend(fixed_global.iter().flatten());
    verts.sort_unstable();
    verts.dedup();
    let coord = |v: u32| -> [f64; 3] {
        p.coords
            .get(&v)
            .or_else(|| comp_coords.get(&v))
            .copied()
            .or_else(|| fixed.coords.get(&v).map(|c| c.0))
            .unwrap_or([f64::NAN; 3])
    };
    let lv: Vec<[f64; 3]> = verts.iter().map(|&v| coord(v)).collect();
    let local = |v: u32| verts.binary_search(&v).map_or(u32::MAX, |i| i as u32);
    let mut soup_local = soup;
    for t in &mut soup_local.triangles {
        t.key = t.key.map(local);
    }
    let fixed_local: Vec<[u32; 3]> = fixed_global.iter().map(|f| f.map(local)).collect();
    let a = &eo.assemble;
    let mopts = ManifoldOptions {
        min_dihedral_deg: a.min_dihedral_deg,
        min_quality: a.min_quality,
        repair_pinches: a.repair_pinches,
        ..Default::default()
    };
    // vertices whose fixed faces are all here (soup vertices and their fixed neighbours)
    let complete: Vec<bool> = verts
        .iter()
        .map(|v| soup_verts.binary_search(v).is_ok() || ring1.binary_search(v).is_ok())
        .collect();
    let frozen: Vec<bool> = complete.iter().map(|&c| !c).collect();
    // fixed faces in their fragment root's winding, grouped by root: relations between
    // fragments known from earlier tiles bind, unknown ones are free (see `fragments`)
    let mut fixed_local = fixed_local;
    let mut fixed_group: Vec<u32> = Vec::with_capacity(fixed_local.len());
    let mut fixed_par: Vec<bool> = Vec::with_capacity(fixed_local.len());
    for (t, &fr) in fixed_local.iter_mut().zip(&fixed_frag) {
        let (root, p) = frags.find(fr);
        if p {
            t.swap(1, 2);
        }
        fixed_group.push(root);
        fixed_par.push(p);
    }
    let (sel, ms) = select_manifold_free_winding(
        &lv,
        &soup_local,
        &fixed_local,
        &fixed_group,
        &frozen,
        &mopts,
    );
    drop(soup_local);
    stats.fixed_refused += ms.fixed_refused;
    // every face in its component's winding, with a fragment per component; the fixed faces
    // tie their fragments to it (see `fragments`)
    let mut label_frag: FxMap<u32, u32> = fx_map_with_capacity(64);
    let mut all: Vec<[u32; 3]> = Vec::with_capacity(sel.faces.len());
    let mut all_frag: Vec<u32> = Vec::with_capacity(sel.faces.len());
    for f in sel.faces.iter().filter(|f| f.fixed.is_some()) {
        let nf = *label_frag.entry(f.label).or_insert_with(|| frags.add());
        let i = f.fixed.unwrap_or(0) as usize;
        frags.union(nf, fixed_frag[i], f.flipped ^ fixed_par[i]);
        all.push(f.tri);
        all_frag.push(nf);
    }
    let n_fixed = all.len();
    // competitors accepted here: their tiles decide them
    let mut won: Vec<[u32; 3]> = Vec::new();
    for f in sel.faces.iter().filter(|f| f.fixed.is_none()) {
        let mut k = f.tri.map(|l| verts[l as usize]);
        k.sort_unstable();
        if tentative.contains(&k) {
            won.push(k);
            continue;
        }
        all.push(f.tri);
        all_frag.push(*label_frag.entry(f.label).or_insert_with(|| frags.add()));
    }
    drop(sel);
    // hole filling over fixed + new faces, loops of settled vertices with complete stars
    let n_sel = all.len();
    let settled = |lp: &[u32]| {
        lp.iter().all(|&l| {
            let g = verts[l as usize];
            complete[l as usize]
                && !pend_count.contains_key(&g)
                && lv[l as usize].iter().all(|c| c.is_finite())
                && undetected_pred[plan.tile_of(&lv[l as usize]) as usize] == 0
        })
    };
    let hopts = HoleOptions {
        max_hole: a.max_hole,
        min_dihedral_deg: a.min_dihedral_deg,
        ..Default::default()
    };
    let hs = fill_holes_where(&lv, &mut all, &hopts, settled);
    add_holes(&mut stats.holes, &hs);
    orient_added(&mut all, n_sel);
    all_frag.extend((n_sel..all.len()).map(|_| frags.add()));
    join_fragments(&all, &all_frag, frags);
    // Dropping the competitors can split a vertex's fan (the face joining two fans belongs to a
    // later tile): keep the fan with the fixed faces (else the largest), so that the final
    // faces stay vertex-manifold whatever later tiles do.
    let keep: Vec<bool> = (0..all.len()).map(|f| f < n_fixed).collect();
    let rank: Vec<u32> = (0..all.len() as u32).collect();
    let mut alive = vec![true; all.len()];
    let removed = enforce_manifold_keep(lv.len(), &all, &rank, &mut alive, &keep);
    stats.seam_removed += removed;
    let mut out: Vec<[u32; 3]> = Vec::with_capacity(all.len() - n_fixed);
    let mut out_frag: Vec<u32> = Vec::with_capacity(all.len() - n_fixed);
    for f in n_fixed..all.len() {
        if alive[f] {
            frags.add_volume(all_frag[f], all[f].map(|l| lv[l as usize]));
            out.push(all[f].map(|l| verts[l as usize]));
            out_frag.push(all_frag[f]);
        }
    }
    let carried = carry_lost(&own_tris, &out, &won, &comp_owner, &lv, &verts);
    let mut used: Vec<u32> = out.iter().flatten().copied().collect();
    used.sort_unstable();
    used.dedup();
    let vout = used
        .iter()
        .map(|&g| (g, lv[verts.binary_search(&g).unwrap_or(0)]))
        .collect();
    FinalRecord {
        faces: out,
        frags: out_frag,
        vertices: vout,
        ops: frags.take_log(),
        carried,
    }
}

/// Ties the fragments of faces that share an edge (hole fills join components): their
/// windings agree when they traverse the edge in opposite directions.
fn join_fragments(faces: &[[u32; 3]], frag: &[u32], frags: &mut Fragments) {
    let mut first: FxMap<u64, (u32, bool)> = fx_map_with_capacity(faces.len() * 2);
    for (f, t) in faces.iter().enumerate() {
        for i in 0..3 {
            let (x, y) = (t[i], t[(i + 1) % 3]);
            match first.entry(ekey(x, y)) {
                std::collections::hash_map::Entry::Vacant(e) => {
                    e.insert((f as u32, x < y));
                }
                std::collections::hash_map::Entry::Occupied(e) => {
                    let (g, fwd) = *e.get();
                    let (a, b) = (frag[f], frag[g as usize]);
                    if a != b {
                        frags.union(a, b, fwd == (x < y));
                    }
                }
            }
        }
    }
}

/// Hands on the tile's own triangles that are not in its output and touch a competitor it
/// accepted, to that competitor's tile: if the competitor's own tile refuses it (a conflict this
/// tile could not see), the lost triangle can still close the seam there instead of leaving a
/// crack. Each triangle still ends in at most one tile's output.
fn carry_lost(
    own: &[SoupTriangle],
    out: &[[u32; 3]],
    won: &[[u32; 3]],
    comp_owner: &FxMap<[u32; 3], u32>,
    lv: &[[f64; 3]],
    verts: &[u32],
) -> Vec<Carried> {
    let mut items = Vec::new();
    if won.is_empty() {
        return items;
    }
    // vertex -> earliest tile among the accepted competitors at it
    let mut dest: FxMap<u32, u32> = fx_map_with_capacity(won.len() * 3);
    for k in won {
        let o = comp_owner[k];
        for &v in k {
            let d = dest.entry(v).or_insert(o);
            *d = (*d).min(o);
        }
    }
    let kept: std::collections::HashSet<[u32; 3]> = out
        .iter()
        .map(|f| {
            let mut k = *f;
            k.sort_unstable();
            k
        })
        .collect();
    for t in own {
        if kept.contains(&t.key) {
            continue;
        }
        let Some(o) = t.key.iter().filter_map(|v| dest.get(v)).min().copied() else {
            continue;
        };
        let coords = t
            .key
            .map(|v| verts.binary_search(&v).map_or([f64::NAN; 3], |i| lv[i]));
        items.push(Carried {
            dest: o,
            tri: *t,
            coords,
        });
    }
    items
}

fn add_holes(acc: &mut HoleStats, h: &HoleStats) {
    acc.loops += h.loops;
    acc.filled += h.filled;
    acc.partially_filled += h.partially_filled;
    acc.too_large += h.too_large;
    acc.unfillable += h.unfillable;
    acc.faces_added += h.faces_added;
}

/// Winds the faces `faces[from..]` (hole fills) consistently with their already wound
/// neighbours; the faces before `from` keep their winding.
fn orient_added(faces: &mut [[u32; 3]], from: usize) {
    if from >= faces.len() {
        return;
    }
    let mut dir: FxMap<u64, bool> = fx_map_with_capacity(faces.len() * 3);
    let directed = |t: &[u32; 3], i: usize| (t[i], t[(i + 1) % 3]);
    let put = |dir: &mut FxMap<u64, bool>, t: &[u32; 3]| {
        for i in 0..3 {
            let (x, y) = directed(t, i);
            dir.insert(ekey(x, y), x < y);
        }
    };
    for t in &faces[..from] {
        put(&mut dir, t);
    }
    let mut todo: Vec<usize> = (from..faces.len()).collect();
    loop {
        let before = todo.len();
        todo.retain(|&f| {
            let t = faces[f];
            for i in 0..3 {
                let (x, y) = directed(&t, i);
                if let Some(&fwd) = dir.get(&ekey(x, y)) {
                    // a neighbour traverses (x, y) as `fwd`; this face must go the other way
                    if fwd == (x < y) {
                        faces[f].swap(1, 2);
                    }
                    put(&mut dir, &faces[f]);
                    return false;
                }
            }
            true
        });
        if todo.is_empty() || todo.len() == before {
            break;
        }
    }
    for f in todo {
        put(&mut dir, &faces[f]);
    }
}
