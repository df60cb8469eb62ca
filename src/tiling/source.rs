//! Where a tile's points come from: the cloud in memory, or per-tile spill files on disk.

use super::grid::{CellBox, Grid};
use std::io;

/// The points of a box of cells: global indices (ascending), coordinates and usability.
#[derive(Debug, Clone, Default)]
pub struct HaloPoints {
    pub idx: Vec<u32>,
    pub pts: Vec<[f64; 3]>,
    pub usable: Vec<bool>,
}

impl HaloPoints {
    pub fn len(&self) -> usize {
        self.idx.len()
    }

    pub fn is_empty(&self) -> bool {
        self.idx.is_empty()
    }

    /// Sorts by global index (so that KNN ties break as in the whole cloud).
    pub(crate) fn sort(&mut self) {
        if self.idx.windows(2).all(|w| w[0] < w[1]) {
            return;
        }
        let mut order: Vec<u32> = (0..self.idx.len() as u32).collect();
        order.sort_unstable_by_key(|&i| self.idx[i as usize]);
        self.idx = order.iter().map(|&i| self.idx[i as usize]).collect();
        self.pts = order.iter().map(|&i| self.pts[i as usize]).collect();
        self.usable = order.iter().map(|&i| self.usable[i as usize]).collect();
    }

    /// Marks exact duplicates of a point with a smaller index unusable (the whole-cloud rule;
    /// equal points share a cell, so a halo sees all copies of its points).
    pub(crate) fn mark_duplicates(&mut self) {
        let key = |p: &[f64; 3]| p.map(|c| if c == 0.0 { 0u64 } else { c.to_bits() });
        let mut order: Vec<u32> = (0..self.idx.len() as u32).collect();
        order.sort_unstable_by_key(|&i| (key(&self.pts[i as usize]), self.idx[i as usize]));
        for w in order.windows(2) {
            if key(&self.pts[w[0] as usize]) == key(&self.pts[w[1] as usize]) {
                self.usable[w[1] as usize] = false;
            }
        }
    }
}

/// A source of tile points.
pub trait TileSource {
    /// The points of the cells of `b` (all of them, usable or not), sorted by global index.
    fn gather(&mut self, grid: &Grid, b: &CellBox) -> io::Result<HaloPoints>;
}

/// A cloud held in memory, bucketed by cell (CSR).
pub struct MemorySource<'a> {
    points: &'a [[f64; 3]],
    usable: &'a [bool],
    start: Vec<u32>,
    items: Vec<u32>,
}

impl<'a> MemorySource<'a> {
    /// Buckets the finite points of `points` by cell. `usable` is the whole-cloud mask.
    pub fn new(grid: &Grid, points: &'a [[f64; 3]], usable: &'a [bool]) -> Self {
        let n = grid.n_cells();
        let cell: Vec<u32> = points
            .iter()
            .map(|p| {
                if p.iter().all(|c| c.is_finite()) {
                    grid.cell_index(p) as u32
                } else {
                    u32::MAX
                }
            })
            .collect();
        let mut start = vec![0u32; n + 1];
        for &c in &cell {
            if c != u32::MAX {
                start[c as usize + 1] += 1;
            }
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut items = vec![0u32; start[n] as usize];
        for (i, &c) in cell.iter().enumerate() {
            if c != u32::MAX {
                items[fill[c as usize] as usize] = i as u32;
                fill[c as usize] += 1;
            }
        }
        MemorySource {
            points,
            usable,
            start,
            items,
        }
    }

    /// Points per cell.
    pub fn counts(&self) -> Vec<u32> {
        self.start.windows(2).map(|w| w[1] - w[0]).collect()
    }
}

impl TileSource for MemorySource<'_> {
    fn gather(&mut self, grid: &Grid, b: &CellBox) -> io::Result<HaloPoints> {
        let mut idx = Vec::new();
        grid.for_each_cell(b, |c| {
            idx.extend_from_slice(&self.items[self.start[c] as usize..self.start[c + 1] as usize])
        });
        idx.sort_unstable();
        Ok(HaloPoints {
            pts: idx.iter().map(|&i| self.points[i as usize]).collect(),
            usable: idx.iter().map(|&i| self.usable[i as usize]).collect(),
            idx,
        })
    }
}
