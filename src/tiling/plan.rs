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
use rayon::prelude::*;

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
        TilePlan::of_tiles(grid, tiles)
    }

    /// The plan of tiles already chosen (read back from a run directory).
    pub fn of_tiles(grid: Grid, tiles: Vec<TileBox>) -> TilePlan {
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
        let counts = CellCounts::new(grid, &region, &halo);
        // The owned points' K-th neighbour distances, in parallel (a max: order-independent).
        // A point whose cell-count bound already lies inside the region needs no query: its
        // K-th distance is below the bound, so it adds no excess either way.
        let excess = (0..halo.len())
            .into_par_iter()
            .with_min_len(256)
            .filter(|&i| halo.usable[i] && plan.tile_of(&halo.pts[i]) as usize == ti)
            .map_init(Vec::new, |nb, i| {
                let bd = grid.inner_boundary_distance(&region, &halo.pts[i]) - 1e-9 * grid.cell;
                if counts.kth_bound(grid, &halo.pts[i], params.k) < bd {
                    return 0.0;
                }
                index.neighbours_into(i as u32, nb);
                let dk = nb.last().map_or(0.0, |x| x.0.sqrt());
                if dk >= bd {
                    dk - bd
                } else {
                    0.0
                }
            })
            .reduce(|| 0.0f64, f64::max);
        if excess == 0.0 || region == whole {
            return Ok((m, growths));
        }
        m += ((excess / grid.cell).ceil() as u32).max(1);
        growths += 1;
    }
}

/// Usable points per cell of a region, as a summed-volume table: any box of cells holding K + 1
/// of them bounds a point's K-th neighbour distance by the box's farthest corner.
pub struct CellCounts {
    lo: [u32; 3],
    /// Region size in cells, per axis.
    dims: [usize; 3],
    /// `sums[(z*(dy+1) + y)*(dx+1) + x]`: usable points in cells `[0, x) x [0, y) x [0, z)`.
    sums: Vec<u32>,
}

/// Rings of cells tried around a point's cell before giving up on a bound.
const BOUND_RINGS: usize = 3;

impl CellCounts {
    pub fn new(grid: &Grid, region: &CellBox, halo: &HaloPoints) -> CellCounts {
        let dims: [usize; 3] = std::array::from_fn(|k| (region.hi[k] - region.lo[k]) as usize);
        let (sx, sy) = (dims[0] + 1, dims[1] + 1);
        let mut sums = vec![0u32; sx * sy * (dims[2] + 1)];
        for (p, _) in halo.pts.iter().zip(&halo.usable).filter(|(_, &u)| u) {
            let c = grid.cell_of(p);
            let r: [usize; 3] = std::array::from_fn(|k| {
                (c[k].saturating_sub(region.lo[k]) as usize).min(dims[k].saturating_sub(1))
            });
            sums[((r[2] + 1) * sy + r[1] + 1) * sx + r[0] + 1] += 1;
        }
        // prefix sums along x, then y, then z
        for z in 0..=dims[2] {
            for y in 0..=dims[1] {
                for x in 1..=dims[0] {
                    sums[(z * sy + y) * sx + x] += sums[(z * sy + y) * sx + x - 1];
                }
            }
        }
        for z in 0..=dims[2] {
            for y in 1..=dims[1] {
                for x in 0..=dims[0] {
                    sums[(z * sy + y) * sx + x] += sums[(z * sy + y - 1) * sx + x];
                }
            }
        }
        for z in 1..=dims[2] {
            for i in 0..sy * sx {
                sums[z * sy * sx + i] += sums[(z - 1) * sy * sx + i];
            }
        }
        CellCounts {
            lo: region.lo,
            dims,
            sums,
        }
    }

    /// Usable points in the relative cells `[a, b)`.
    fn count(&self, a: [usize; 3], b: [usize; 3]) -> u32 {
        let (sx, sy) = (self.dims[0] + 1, self.dims[1] + 1);
        let s = |x: usize, y: usize, z: usize| self.sums[(z * sy + y) * sx + x] as i64;
        let v =
            s(b[0], b[1], b[2]) - s(a[0], b[1], b[2]) - s(b[0], a[1], b[2]) - s(b[0], b[1], a[2])
                + s(a[0], a[1], b[2])
                + s(a[0], b[1], a[2])
                + s(b[0], a[1], a[2])
                - s(a[0], a[1], a[2]);
        v as u32
    }

    /// An upper bound of the distance from usable point `p` of the region to its `k`-th nearest
    /// other usable point of the region (infinite when no small box around it holds `k + 1`).
    pub fn kth_bound(&self, grid: &Grid, p: &[f64; 3], k: usize) -> f64 {
        let c = grid.cell_of(p);
        let rel: [usize; 3] = std::array::from_fn(|i| {
            (c[i].saturating_sub(self.lo[i]) as usize).min(self.dims[i].saturating_sub(1))
        });
        for r in 1..=BOUND_RINGS {
            let a: [usize; 3] = std::array::from_fn(|i| rel[i].saturating_sub(r));
            let b: [usize; 3] = std::array::from_fn(|i| (rel[i] + r + 1).min(self.dims[i]));
            if self.count(a, b) as usize > k {
                let far2: f64 = (0..3)
                    .map(|i| {
                        let lo = grid.origin[i] + (self.lo[i] as usize + a[i]) as f64 * grid.cell;
                        let hi = grid.origin[i] + (self.lo[i] as usize + b[i]) as f64 * grid.cell;
                        let d = (p[i] - lo).max(hi - p[i]);
                        d * d
                    })
                    .sum();
                // margin for the rounding of cell assignment and of these sums
                return far2.sqrt() + 1e-6 * grid.cell;
            }
        }
        f64::INFINITY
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::Bbox;
    use crate::tiling::options::target_cells;
    use crate::tiling::source::MemorySource;

    /// The cell-count bound is never below the true K-th neighbour distance (points on a
    /// sphere, random order, a region that is part of the grid).
    #[test]
    fn kth_bound_is_an_upper_bound() {
        let mut x: u64 = 7;
        let mut rnd = move || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let pts: Vec<[f64; 3]> = (0..20_000)
            .map(|_| {
                let (z, t) = (2.0 * rnd() - 1.0, std::f64::consts::TAU * rnd());
                let r = (1.0 - z * z).sqrt();
                [r * t.cos(), r * t.sin(), z]
            })
            .collect();
        let usable = vec![true; pts.len()];
        let grid = Grid::new(&Bbox::of(&pts).unwrap(), target_cells(pts.len()));
        let mut src = MemorySource::new(&grid, &pts, &usable);
        let whole = grid.whole();
        let mut region = whole;
        region.hi[0] = whole.hi[0] / 2 + 1;
        let halo = gather(&mut src, &grid, &region).unwrap();
        let params = PatchParams { k: 50, eta0: 0.01 };
        let index = KnnIndex::new(&halo.pts, Some(&halo.usable), params).unwrap();
        let counts = CellCounts::new(&grid, &region, &halo);
        let mut nb = Vec::new();
        let mut bounded = 0;
        for i in 0..halo.len() {
            index.neighbours_into(i as u32, &mut nb);
            let dk = nb.last().unwrap().0.sqrt();
            let b = counts.kth_bound(&grid, &halo.pts[i], params.k);
            assert!(dk <= b, "point {i}: K-th distance {dk} above the bound {b}");
            bounded += b.is_finite() as usize;
        }
        // the bound is useful: most points get a finite one
        assert!(bounded * 10 > halo.len() * 9, "{bounded} of {}", halo.len());
    }
}
