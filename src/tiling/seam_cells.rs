//! The cells of the seam pass (`seam_boundary`): a band of cells around a loop's cells, and a
//! band too large for one batch cut into pieces by the tiles that hold its cells.

use super::grid::Grid;
use super::plan::TilePlan;
use super::seam_boundary::SEAM_GROW_CELLS;

/// The band of a long or cross-tile component (its vertices' `cells`, ascending, grown by
/// [`SEAM_GROW_CELLS`]) in pieces of at most `cap` points each (a single tile's share may hold
/// more): the whole band when it fits, else the cells cut by the tile that holds them, whole
/// tiles' shares in tile order. One boundary network can run through most tiles: at 20M
/// points one batch over such a band took the pass to 1.75 GB, past the sweep's peak.
/// Pieces overlap by the growth; a loop that leaves a piece's core by more than that is not
/// filled whole there (proposals still close what they reach).
pub(super) fn band_pieces(
    plan: &TilePlan,
    cells: &[u32],
    cap: f64,
    cell_points: impl Fn(u32) -> f64,
) -> Vec<Vec<u32>> {
    let grid = &plan.grid;
    let band = grow_cells(grid, cells, SEAM_GROW_CELLS);
    if band.iter().map(|&c| cell_points(c)).sum::<f64>() <= cap {
        return vec![band];
    }
    let mut by_tile: Vec<(u32, u32)> = cells
        .iter()
        .map(|&c| (plan.cell_tile[c as usize], c))
        .collect();
    by_tile.sort_unstable();
    // the current piece's cells, as a set over the grid's cells
    let mut taken = bit_set::BitSet::with_capacity(grid.n_cells());
    let (mut pieces, mut piece, mut points) = (Vec::new(), Vec::new(), 0.0);
    for share in by_tile.chunk_by(|a, b| a.0 == b.0) {
        let own: Vec<u32> = share.iter().map(|s| s.1).collect();
        let grown = grow_cells(grid, &own, SEAM_GROW_CELLS);
        let more: f64 = grown
            .iter()
            .filter(|&&c| !taken.contains(c as usize))
            .map(|&c| cell_points(c))
            .sum();
        // a piece ends before the share that would take it over the cap
        if !piece.is_empty() && points + more > cap {
            piece.sort_unstable();
            taken.make_empty();
            pieces.push(std::mem::take(&mut piece));
            points = 0.0;
        }
        for c in grown {
            if taken.insert(c as usize) {
                piece.push(c);
                points += cell_points(c);
            }
        }
    }
    if !piece.is_empty() {
        piece.sort_unstable();
        pieces.push(piece);
    }
    pieces
}

/// The cells within `m` cells (in each axis) of `cells` (linear indices, ascending), ascending.
pub fn grow_cells(grid: &Grid, cells: &[u32], m: u32) -> Vec<u32> {
    let d = grid.dims;
    let mut out: Vec<u32> = Vec::with_capacity(cells.len() * 8);
    for &c in cells {
        let c = c as usize;
        let (x, y, z) = (
            (c % d[0] as usize) as u32,
            ((c / d[0] as usize) % d[1] as usize) as u32,
            (c / (d[0] as usize * d[1] as usize)) as u32,
        );
        let lo = |v: u32| v.saturating_sub(m);
        let hi = |v: u32, k: usize| (v + m).min(d[k] - 1);
        for zz in lo(z)..=hi(z, 2) {
            for yy in lo(y)..=hi(y, 1) {
                for xx in lo(x)..=hi(x, 0) {
                    out.push(grid.index([xx, yy, zz]) as u32);
                }
            }
        }
    }
    out.sort_unstable();
    out.dedup();
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::Bbox;

    #[test]
    fn grown_cells_stay_in_the_grid() {
        let bbox = Bbox {
            min: [0.0, 0.0, 0.0],
            max: [10.0, 10.0, 10.0],
        };
        let grid = Grid::new(&bbox, 1000);
        let grown = grow_cells(&grid, &[0], 1);
        assert_eq!(grown.len(), 8);
        let n = grid.n_cells() as u32;
        assert!(grown.iter().all(|&c| c < n));
    }
}
