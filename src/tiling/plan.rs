//! Planning a tiled run before any detection: the tiles (a kd split of the grid-cell counts,
//! see `grid`), each tile's halo, and the relations between tiles that the engine schedules by.
//!
//! * **Halo**: a tile's cell box grown by `m` cells. Every owned usable point must have its K
//!   nearest neighbours strictly inside that region (the K-th neighbour distance is below the
//!   distance to the region's inner boundary); otherwise `m` grows and the check is redone.
//!   Halos are planned for every tile before detection, so the finalisation schedule is known.
//! * **Relations**: tile `u` *reaches* tile `a` when `u`'s halo region meets `a`'s box (a
//!   triangle detected at a point of `u` may then own vertices in `a`).

use super::budget;
use super::grid::{plan_tiles, CellBox, Grid, TileBox};
use super::options::TileOptions;
use super::source::{HaloPoints, TileSource};
use crate::knn::{KnnIndex, PatchParams};
use crate::pipeline::MeshError;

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
        let tiles = plan_tiles(&grid, counts, tile_points);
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

/// With a memory budget, every tile must fit it (a single dense grid cell cannot be split).
pub fn check_tiles_fit(plan: &TilePlan, topts: &TileOptions) -> Result<(), MeshError> {
    let (Some(b), Some(t)) = (topts.max_memory, plan.tiles.iter().max_by_key(|t| t.points)) else {
        return Ok(());
    };
    if t.points > topts.tile_points {
        return Err(MeshError::Budget(budget::tile_too_large(t.points, b)));
    }
    Ok(())
}

/// The halo width of every tile, in cells.
#[derive(Debug, Clone, Default)]
pub struct Halos {
    pub cells: Vec<u32>,
    /// Times a halo had to grow because a patch reached past it.
    pub growths: usize,
}

impl Halos {
    /// Plans every tile's halo, in sweep order (each search starts from the previous width,
    /// as neighbouring tiles have similar densities).
    pub fn plan(
        plan: &TilePlan,
        source: &mut dyn TileSource,
        params: PatchParams,
    ) -> Result<Halos, MeshError> {
        let mut halos = Halos::default();
        for ti in 0..plan.tiles.len() {
            let start = halos.cells.last().copied().unwrap_or(1);
            let (m, growths) = plan_halo(plan, source, ti, params, start)?;
            halos.cells.push(m);
            halos.growths += growths;
        }
        Ok(halos)
    }

    /// Halo widths saved by an earlier run of the same plan, when they fit it.
    pub fn saved(plan: &TilePlan, cells: Vec<u32>) -> Option<Halos> {
        (cells.len() == plan.tiles.len() && cells.iter().all(|&m| m >= 1))
            .then_some(Halos { cells, growths: 0 })
    }

    pub fn widest(&self) -> u32 {
        self.cells.iter().copied().max().unwrap_or(1)
    }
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

/// The points of `region` from the source, failures as one line.
pub fn gather(
    source: &mut dyn TileSource,
    grid: &Grid,
    region: &CellBox,
) -> Result<HaloPoints, MeshError> {
    source
        .gather(grid, region)
        .map_err(|e| MeshError::Tiling(format!("reading tile points: {e}")))
}

/// How tiles depend on each other once their halos are known.
pub struct Relations {
    /// Each tile's halo region (its box grown by its halo).
    pub regions: Vec<CellBox>,
    /// `reached_by[t]`: tiles whose region meets t's box. t's soup is complete once all of
    /// them are detected (a triangle predicted by point w lies in w's KNN, inside w's region).
    pub reached_by: Vec<Vec<u32>>,
    /// `reaches[u]`: the tiles u's region meets (the inverse of `reached_by`).
    pub reaches: Vec<Vec<u32>>,
    /// `near[t]`: tiles related to t either way (their pending triangles can meet t's).
    pub near: Vec<Vec<u32>>,
}

impl Relations {
    pub fn new(plan: &TilePlan, halos: &Halos) -> Relations {
        let nt = plan.tiles.len();
        let regions: Vec<CellBox> = (0..nt)
            .map(|i| plan.tiles[i].cells.grown(halos.cells[i], plan.grid.dims))
            .collect();
        let mut reached_by: Vec<Vec<u32>> = vec![Vec::new(); nt];
        let mut reaches: Vec<Vec<u32>> = vec![Vec::new(); nt];
        let mut near: Vec<Vec<u32>> = vec![Vec::new(); nt];
        for a in 0..nt {
            for u in 0..nt {
                let u_reaches_a = regions[u].intersects(&plan.tiles[a].cells);
                if u_reaches_a {
                    reached_by[a].push(u as u32);
                    reaches[u].push(a as u32);
                }
                if u_reaches_a || regions[a].intersects(&plan.tiles[u].cells) {
                    near[a].push(u as u32);
                }
            }
        }
        Relations {
            regions,
            reached_by,
            reaches,
            near,
        }
    }
}
