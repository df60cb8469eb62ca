//! The global grid over the bounding box and the adaptive tile plan (a kd split of grid-cell
//! counts). Tiles are boxes of whole cells that partition the grid; a point belongs to the tile
//! of its cell, so each point belongs to exactly one tile.

use super::options::MAX_GRID_CELLS;
use crate::cloud::Bbox;

/// A regular grid of cubic cells over a bounding box.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Grid {
    pub origin: [f64; 3],
    /// Cell edge length.
    pub cell: f64,
    pub dims: [u32; 3],
}

/// A box of cells `lo..hi` (exclusive upper corner).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct CellBox {
    pub lo: [u32; 3],
    pub hi: [u32; 3],
}

impl CellBox {
    pub fn cells(&self) -> usize {
        (0..3).map(|k| (self.hi[k] - self.lo[k]) as usize).product()
    }

    pub fn intersects(&self, o: &CellBox) -> bool {
        (0..3).all(|k| self.lo[k] < o.hi[k] && o.lo[k] < self.hi[k])
    }

    pub fn contains(&self, c: [u32; 3]) -> bool {
        (0..3).all(|k| self.lo[k] <= c[k] && c[k] < self.hi[k])
    }

    /// Grown by `m` cells on every side, clamped to the grid.
    pub fn grown(&self, m: u32, dims: [u32; 3]) -> CellBox {
        CellBox {
            lo: std::array::from_fn(|k| self.lo[k].saturating_sub(m)),
            hi: std::array::from_fn(|k| (self.hi[k].saturating_add(m)).min(dims[k])),
        }
    }
}

impl Grid {
    /// A grid over `bbox` with about `target_cells` cells (at most [`MAX_GRID_CELLS`]).
    pub fn new(bbox: &Bbox, target_cells: usize) -> Grid {
        let target = target_cells.clamp(1, MAX_GRID_CELLS) as f64;
        let ext = bbox.extent();
        let m = bbox.max_extent();
        let m = if m > 0.0 && m.is_finite() { m } else { 1.0 };
        // flat or linear clouds: thin axes count as 1/1000 of the largest for the cell size
        let e: [f64; 3] = std::array::from_fn(|k| ext[k].max(m * 1e-3));
        let mut cell = (e[0] * e[1] * e[2] / target).cbrt();
        loop {
            let dims: [u32; 3] =
                std::array::from_fn(|k| ((ext[k] / cell).floor() as u64 + 1).min(1 << 20) as u32);
            let n: u64 = dims.iter().map(|&d| d as u64).product();
            if n as usize <= MAX_GRID_CELLS {
                return Grid {
                    origin: bbox.min,
                    cell,
                    dims,
                };
            }
            cell *= 1.1;
        }
    }

    pub fn n_cells(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }

    /// Cell coordinates of a finite point (clamped to the grid).
    pub fn cell_of(&self, p: &[f64; 3]) -> [u32; 3] {
        std::array::from_fn(|k| {
            let c = ((p[k] - self.origin[k]) / self.cell).floor();
            if c <= 0.0 {
                0
            } else {
                (c as u64).min(self.dims[k] as u64 - 1) as u32
            }
        })
    }

    pub fn index(&self, c: [u32; 3]) -> usize {
        c[0] as usize
            + self.dims[0] as usize * (c[1] as usize + self.dims[1] as usize * c[2] as usize)
    }

    /// Linear cell index of a finite point.
    pub fn cell_index(&self, p: &[f64; 3]) -> usize {
        self.index(self.cell_of(p))
    }

    /// World bounds of a cell box.
    pub fn bounds(&self, b: &CellBox) -> ([f64; 3], [f64; 3]) {
        (
            std::array::from_fn(|k| self.origin[k] + b.lo[k] as f64 * self.cell),
            std::array::from_fn(|k| self.origin[k] + b.hi[k] as f64 * self.cell),
        )
    }

    /// Distance from `p` (inside `b`) to the part of `b`'s boundary that is not the grid's
    /// boundary (nothing lies beyond the grid); infinite when `b` is the whole grid.
    pub fn inner_boundary_distance(&self, b: &CellBox, p: &[f64; 3]) -> f64 {
        let (lo, hi) = self.bounds(b);
        let mut d = f64::INFINITY;
        for k in 0..3 {
            if b.lo[k] > 0 {
                d = d.min(p[k] - lo[k]);
            }
            if b.hi[k] < self.dims[k] {
                d = d.min(hi[k] - p[k]);
            }
        }
        d
    }

    /// Iterates the linear indices of the cells of `b`, x fastest.
    pub fn for_each_cell(&self, b: &CellBox, mut f: impl FnMut(usize)) {
        for z in b.lo[2]..b.hi[2] {
            for y in b.lo[1]..b.hi[1] {
                let row = self.index([b.lo[0], y, z]);
                for x in 0..(b.hi[0] - b.lo[0]) as usize {
                    f(row + x);
                }
            }
        }
    }

    pub fn whole(&self) -> CellBox {
        CellBox {
            lo: [0; 3],
            hi: self.dims,
        }
    }
}

/// One tile of the plan: a box of cells and its point count.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TileBox {
    pub cells: CellBox,
    pub points: usize,
}

/// Splits the grid (kd: longest axis in cells, at the count median) until each tile holds at
/// most `tile_points` points or is a single cell. Empty tiles are dropped. The order of the
/// result (depth-first, lower half first) is the sweep order: consecutive tiles are close in
/// space, so few tiles wait between detection and finalisation.
pub fn plan_tiles(grid: &Grid, counts: &[u32], tile_points: usize) -> Vec<TileBox> {
    let mut out = Vec::new();
    let whole = grid.whole();
    let total: usize = counts.iter().map(|&c| c as usize).sum();
    let mut stack = vec![(whole, total)];
    let mut slab: Vec<usize> = Vec::new();
    while let Some((b, n)) = stack.pop() {
        if n == 0 {
            continue;
        }
        if n <= tile_points.max(1) || b.cells() == 1 {
            out.push(TileBox {
                cells: b,
                points: n,
            });
            continue;
        }
        let axis = (0..3)
            .max_by_key(|&k| (b.hi[k] - b.lo[k], std::cmp::Reverse(k)))
            .unwrap_or(0);
        let len = (b.hi[axis] - b.lo[axis]) as usize;
        slab.clear();
        slab.resize(len, 0);
        for z in b.lo[2]..b.hi[2] {
            for y in b.lo[1]..b.hi[1] {
                for x in b.lo[0]..b.hi[0] {
                    let c = [x, y, z];
                    slab[(c[axis] - b.lo[axis]) as usize] += counts[grid.index(c)] as usize;
                }
            }
        }
        let mut acc = 0usize;
        let mut s = 1usize;
        for (i, &c) in slab.iter().enumerate() {
            acc += c;
            if acc * 2 >= n {
                s = i + 1;
                break;
            }
        }
        let s = s.clamp(1, len - 1) as u32 + b.lo[axis];
        let mut lo_box = b;
        lo_box.hi[axis] = s;
        let mut hi_box = b;
        hi_box.lo[axis] = s;
        let n_lo: usize = slab[..(s - b.lo[axis]) as usize].iter().sum();
        // depth-first, lower half first: push the upper half first
        stack.push((hi_box, n - n_lo));
        stack.push((lo_box, n_lo));
    }
    out
}
