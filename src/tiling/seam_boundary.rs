//! Where the final seam pass (`seam`) works: the boundary of the whole tiled mesh, found
//! without holding the mesh, and the cells around its loops that run through several tiles.
//!
//! Each tile's *once-used* edges (one face of that tile) are kept as the tile is finalised: an
//! edge of the whole mesh is a boundary edge exactly when one tile alone lists it (an edge used
//! once in two tiles is a seam the two share; no edge has three faces). Memory is one entry per
//! seam or boundary edge, not per face. The boundary edges are joined into components (loops);
//! a component whose vertices lie in two tiles or more is one no tile saw whole (and a short
//! one within a tile is one its hole filling could not close, to be reopened). Its vertices'
//! cells, grown by [`SEAM_GROW_CELLS`], are the *core* cells of the pass around it; components
//! are packed into batches of at most [`SEAM_BATCH_TILES`] times the largest tile's points (a
//! component that would take the current batch over starts the next one), and a component
//! whose band alone holds more is cut by tile ([`band_pieces`]).

use super::plan::TilePlan;
use super::seam_cells::{band_pieces, grow_cells};
use super::source::TileSource;
use crate::mesh::holes::loops_from_boundary_edges;
use crate::mesh::topo::ekey;

/// Cells around a loop vertex that the pass may change (a cell is a few spacings wide: the
/// two sides of a crack and the points inside it lie within this band): the points within
/// this many cell widths of the loop's vertices.
pub const SEAM_GROW_CELLS: u32 = 2;
/// The same around a short loop within one tile (reopened: its faces and their neighbours are
/// meshed again, a ring or two of spacings). Most of the pass's loops are such, and two cells
/// around each of them made the pass cover most of the mesh (873k of 1M points in one batch,
/// whose every completion stage ran over all of its faces).
pub const SHORT_GROW_CELLS: u32 = 1;
/// Within those cells, the core around a short loop: the points within this many times the
/// loop's diameter of its vertices (reopening re-meshes the faces at the loop and proposes
/// among their nearest neighbours, a few spacings away).
pub const SHORT_REACH: f64 = 8.0;

/// Largest distance between two of `pts`.
fn diameter(pts: &[[f64; 3]]) -> f64 {
    let mut d2: f64 = 0.0;
    for (i, a) in pts.iter().enumerate() {
        for b in &pts[i + 1..] {
            d2 = d2.max((0..3).map(|k| (a[k] - b[k]).powi(2)).sum());
        }
    }
    d2.sqrt()
}
/// A batch holds about as many points as this many of the largest tiles (a component larger
/// than that is cut, [`band_pieces`]). A batch point costs ~0.8 KiB above the pass's base
/// (at 20M: 815k points, peak 978 MiB over a base of ~330 MiB; the sweep's peak was 532 MiB),
/// so the seam pass, not the sweep, sets the run's peak. Fewer, larger batches close more
/// loops (a loop next to another batch's cells is not core there): on the 2M scene 2 tiles
/// gave 7 batches and 10 % more boundary edges, 3 tiles 3.4 % more than 4 (session 17).
pub const SEAM_BATCH_TILES: usize = 4;

/// Points per grid cell, from one read of each tile's own cells. Batches are sized by them:
/// a tile's points per cell of its box undercounts a scan, whose surface fills few of the
/// box's cells (the 2M scene's largest batch held 1.24M points against a cap of 400k).
pub(crate) fn cell_counts(
    plan: &TilePlan,
    source: &mut dyn TileSource,
) -> std::io::Result<Vec<u32>> {
    let mut counts = vec![0u32; plan.grid.n_cells()];
    for t in &plan.tiles {
        for p in &source.gather(&plan.grid, &t.cells)?.pts {
            counts[plan.grid.cell_index(p)] += 1;
        }
    }
    Ok(counts)
}

/// The once-used edges of every final tile (see the module docs).
#[derive(Debug, Default)]
pub struct SeamBoundary {
    /// `(edge key, tile)` of each edge used by one face of its tile.
    edges: Vec<(u64, u32)>,
    /// `(global index, coordinates)` of those edges' vertices (sorted by [`Self::close`]).
    coords: Vec<(u32, [f64; 3])>,
}

/// One batch of the pass: its core cells (linear indices, ascending) and how many
/// cross-tile boundary components they cover.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SeamBatch {
    pub cells: Vec<u32>,
    pub components: usize,
    /// Cells whose every point is core: those around the long and the cross-tile components.
    pub full: Vec<u32>,
    /// The short components' vertices with the distance around them that is core: there the
    /// core is the points of `cells` within that distance of one of them.
    pub centres: Vec<([f64; 3], f64)>,
}

impl SeamBoundary {
    /// Adds the once-used edges of a final tile's faces; `vertices` (ascending by index) holds
    /// the coordinates of every vertex of `faces`.
    pub fn add_tile(&mut self, tile: usize, faces: &[[u32; 3]], vertices: &[(u32, [f64; 3])]) {
        let mut keys: Vec<u64> = faces
            .iter()
            .flat_map(|t| (0..3).map(move |i| ekey(t[i], t[(i + 1) % 3])))
            .collect();
        keys.sort_unstable();
        let mut i = 0;
        while i < keys.len() {
            let mut j = i + 1;
            while j < keys.len() && keys[j] == keys[i] {
                j += 1;
            }
            if j - i == 1 {
                self.edges.push((keys[i], tile as u32));
                for v in [(keys[i] >> 32) as u32, keys[i] as u32] {
                    if let Ok(k) = vertices.binary_search_by_key(&v, |c| c.0) {
                        self.coords.push(vertices[k]);
                    }
                }
            }
            i = j;
        }
    }

    /// The boundary edges of the whole mesh (keys, ascending).
    pub fn boundary_edges(&mut self) -> Vec<u64> {
        self.edges.sort_unstable();
        let mut out = Vec::new();
        let mut i = 0;
        while i < self.edges.len() {
            let mut j = i + 1;
            while j < self.edges.len() && self.edges[j].0 == self.edges[i].0 {
                j += 1;
            }
            if j - i == 1 {
                out.push(self.edges[i].0);
            }
            i = j;
        }
        out
    }

    fn close(&mut self) {
        self.coords.sort_unstable_by_key(|c| c.0);
        self.coords.dedup_by_key(|c| c.0);
    }

    /// The boundary loops of the whole mesh longer than `min_len` edges, each with its
    /// vertices' coordinates (loops with a vertex of unknown coordinates are left out).
    pub fn long_loops(&mut self, min_len: usize) -> Vec<(Vec<u32>, Vec<glam::DVec3>)> {
        let boundary = self.boundary_edges();
        self.close();
        let loops = loops_from_boundary_edges(usize::MAX, boundary.into_iter());
        loops
            .into_iter()
            .filter(|lp| lp.len() > min_len)
            .filter_map(|lp| {
                let pts: Option<Vec<glam::DVec3>> = lp
                    .iter()
                    .map(|&v| self.coord(v).map(glam::DVec3::from_array))
                    .collect();
                pts.map(|p| (lp, p))
            })
            .collect()
    }

    fn coord(&self, v: u32) -> Option<[f64; 3]> {
        self.coords
            .binary_search_by_key(&v, |c| c.0)
            .ok()
            .map(|k| self.coords[k].1)
            .filter(|p| p.iter().all(|c| c.is_finite()))
    }

    /// The batches of the pass (see the module docs), in a fixed order: components by their
    /// smallest vertex; and how many boundary edges the whole mesh has. Components within one
    /// tile are included when they have at most `short_max` vertices (0: none) or when their
    /// smallest vertex is in `also` (ascending: the shadows, `mesh::shadows`).
    pub fn batches(
        &mut self,
        plan: &TilePlan,
        counts: &[u32],
        short_max: usize,
        also: &[u32],
    ) -> (Vec<SeamBatch>, usize) {
        let boundary = self.boundary_edges();
        self.close();
        let coord = |v: u32| self.coord(v);
        // components of the boundary graph over its vertices
        let mut verts: Vec<u32> = boundary
            .iter()
            .flat_map(|&k| [(k >> 32) as u32, k as u32])
            .collect();
        verts.sort_unstable();
        verts.dedup();
        let at = |v: u32| verts.binary_search(&v).unwrap_or(0) as u32;
        let mut uf = crate::mesh::topo::UnionFind::new(verts.len());
        for &k in &boundary {
            uf.union(at((k >> 32) as u32), at(k as u32));
        }
        let mut members: Vec<(u32, u32)> = (0..verts.len())
            .map(|i| (uf.find(i as u32), verts[i]))
            .collect();
        members.sort_unstable();
        let mut comps: Vec<Vec<u32>> = Vec::new();
        let mut i = 0;
        while i < members.len() {
            let mut j = i;
            let mut comp = Vec::new();
            while j < members.len() && members[j].0 == members[i].0 {
                comp.push(members[j].1);
                j += 1;
            }
            comps.push(comp);
            i = j;
        }
        // components ordered by their smallest vertex (each is sorted)
        comps.sort_unstable_by_key(|c| c[0]);
        let grid = &plan.grid;
        let cell_points = |c: u32| counts.get(c as usize).copied().unwrap_or(0) as f64;
        let cap =
            SEAM_BATCH_TILES as f64 * plan.tiles.iter().map(|t| t.points).max().unwrap_or(0) as f64;
        let mut batches: Vec<SeamBatch> = Vec::new();
        let mut current = SeamBatch::default();
        // the current batch's cells (bit 0) and full cells (bit 1), and its points: each
        // component adds only its new cells (a re-sort and re-count of the whole batch per
        // component grew with the square of the loops)
        let mut marks = vec![0u8; grid.n_cells()];
        let mut points = 0.0;
        let close = |current: &mut SeamBatch, marks: &mut [u8]| {
            current.cells.iter().for_each(|&c| marks[c as usize] = 0);
            current.cells.sort_unstable();
            current.full.sort_unstable();
            std::mem::take(current)
        };
        for comp in comps {
            let mut tiles: Vec<u32> = comp
                .iter()
                .filter_map(|&v| coord(v))
                .map(|p| plan.tile_of(&p))
                .collect();
            tiles.sort_unstable();
            tiles.dedup();
            // within one tile: only short loops its hole filling left (see `mesh::reopen`)
            if tiles.len() < 2 && comp.len() > short_max && also.binary_search(&comp[0]).is_err() {
                continue;
            }
            let mut cells: Vec<u32> = comp
                .iter()
                .filter_map(|&v| coord(v))
                .map(|p| grid.cell_index(&p) as u32)
                .collect();
            cells.sort_unstable();
            cells.dedup();
            let short = tiles.len() < 2 && comp.len() <= short_max;
            // a short loop's vertices with their reach, for the batch it joins
            let mut centres: Vec<([f64; 3], f64)> = Vec::new();
            let pieces = match short {
                true => {
                    let at: Vec<[f64; 3]> = comp.iter().filter_map(|&v| coord(v)).collect();
                    let cap = SHORT_GROW_CELLS as f64 * grid.cell;
                    let reach = (SHORT_REACH * diameter(&at)).min(cap);
                    centres.extend(at.iter().map(|&p| (p, reach)));
                    vec![grow_cells(grid, &cells, SHORT_GROW_CELLS)]
                }
                false => band_pieces(plan, &cells, cap, cell_points),
            };
            for (k, cells) in pieces.into_iter().enumerate() {
                // a component (or a cut one's piece) starts a batch of its own unless it fits
                // beside what the batch holds: one added to a nearly full batch took it to
                // nearly twice the cap (1.41M points against 800k at 20M, session 16)
                let more = || -> f64 {
                    cells
                        .iter()
                        .filter(|&&c| marks[c as usize] & 1 == 0)
                        .map(|&c| cell_points(c))
                        .sum()
                };
                if !current.cells.is_empty() && points + more() > cap {
                    batches.push(close(&mut current, &mut marks));
                    points = 0.0;
                }
                if k == 0 {
                    current.components += 1;
                    current.centres.append(&mut centres);
                }
                for &c in &cells {
                    let m = &mut marks[c as usize];
                    if *m & 1 == 0 {
                        current.cells.push(c);
                        points += cell_points(c);
                    }
                    if !short && *m & 2 == 0 {
                        current.full.push(c);
                    }
                    *m |= if short { 1 } else { 3 };
                }
                if points >= cap {
                    batches.push(close(&mut current, &mut marks));
                    points = 0.0;
                }
            }
        }
        if !current.cells.is_empty() || current.components > 0 {
            batches.push(close(&mut current, &mut marks));
        }
        (batches, boundary.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::Bbox;
    use crate::tiling::grid::Grid;

    /// Two tiles side by side over an 8-unit cube of 512 cells (cells 1 unit wide).
    fn two_tiles() -> TilePlan {
        let bbox = Bbox {
            min: [0.0, 0.0, 0.0],
            max: [8.0, 8.0, 8.0],
        };
        let grid = Grid::new(&bbox, 512);
        let d = grid.dims;
        let half = |lo: u32, hi: u32| crate::tiling::grid::TileBox {
            cells: crate::tiling::grid::CellBox {
                lo: [lo, 0, 0],
                hi: [hi, d[1], d[2]],
            },
            points: 100,
        };
        TilePlan::of_tiles(grid, vec![half(0, d[0] / 2), half(d[0] / 2, d[0])])
    }

    /// Two tiles side by side, a square of two triangles across them: the diagonal they share
    /// is no boundary, the four sides are, and the one loop runs through both tiles; a square
    /// inside one tile gives no batch.
    #[test]
    fn seams_are_not_boundary_and_loops_span_tiles() {
        let plan = two_tiles();
        let (x0, x1) = (0.5, 7.5);
        let v: Vec<(u32, [f64; 3])> = vec![
            (0, [x0, 1.0, 1.0]),
            (1, [x1, 1.0, 1.0]),
            (2, [x0, 2.0, 1.0]),
            (3, [x1, 2.0, 1.0]),
        ];
        assert_ne!(plan.tile_of(&v[0].1), plan.tile_of(&v[1].1));
        let mut b = SeamBoundary::default();
        b.add_tile(0, &[[0, 1, 2]], &v);
        b.add_tile(1, &[[1, 3, 2]], &v);
        assert!(!b.boundary_edges().contains(&ekey(1, 2)));
        let (batches, n) = b.batches(&plan, &[], 0, &[]);
        assert_eq!(n, 4);
        assert_eq!(batches.len(), 1, "{batches:?}");
        assert_eq!(batches[0].components, 1);
        let cell = plan.grid.cell_index(&v[0].1) as u32;
        assert!(batches[0].cells.binary_search(&cell).is_ok());
        // the same square inside the first tile
        let w: Vec<(u32, [f64; 3])> = v
            .iter()
            .map(|&(i, p)| (i, [p[0].min(1.5), p[1], p[2]]))
            .collect();
        let mut b = SeamBoundary::default();
        b.add_tile(0, &[[0, 1, 2], [1, 3, 2]], &w);
        let (batches, n) = b.batches(&plan, &[], 0, &[]);
        assert_eq!((batches.len(), n), (0, 4));
    }

    /// A short loop within one tile (reopened by the pass): its core is the points within
    /// `SHORT_REACH` times its diameter, not whole cells; a loop across tiles gets whole cells.
    #[test]
    fn short_loops_get_a_ball_of_core_and_cross_tile_loops_whole_cells() {
        let plan = two_tiles();
        let s = 0.05;
        let square = |x0: f64, x1: f64| -> Vec<(u32, [f64; 3])> {
            vec![
                (0, [x0, 1.0, 1.0]),
                (1, [x1, 1.0, 1.0]),
                (2, [x0, 1.0 + s, 1.0]),
                (3, [x1, 1.0 + s, 1.0]),
            ]
        };
        let mut b = SeamBoundary::default();
        let w = square(1.0, 1.0 + s);
        b.add_tile(0, &[[0, 1, 2], [1, 3, 2]], &w);
        let (batches, _) = b.batches(&plan, &[], 4, &[]);
        assert_eq!(batches.len(), 1, "{batches:?}");
        let want = SHORT_REACH * 2f64.sqrt() * s;
        assert!(batches[0].full.is_empty());
        assert_eq!(batches[0].centres.len(), 4);
        assert!(batches[0]
            .centres
            .iter()
            .all(|c| (c.1 - want).abs() < 1e-12));
        // across the two tiles
        let v = square(0.5, 7.5);
        let mut b = SeamBoundary::default();
        b.add_tile(0, &[[0, 1, 2]], &v);
        b.add_tile(1, &[[1, 3, 2]], &v);
        let (batches, _) = b.batches(&plan, &[], 4, &[]);
        assert_eq!(batches.len(), 1, "{batches:?}");
        assert!(batches[0].centres.is_empty());
        let cell = plan.grid.cell_index(&v[0].1) as u32;
        assert!(batches[0].full.binary_search(&cell).is_ok());
        assert_eq!(batches[0].full, batches[0].cells);
    }

    /// Three squares of side `s` in the first tile, at y = 1.5, 4.5 and 7.5: short loops.
    fn three_short_loops(s: f64) -> SeamBoundary {
        let mut b = SeamBoundary::default();
        for (k, y) in [1.5, 4.5, 7.5].into_iter().enumerate() {
            let i = 4 * k as u32;
            let v: Vec<(u32, [f64; 3])> = vec![
                (i, [1.0, y, 1.0]),
                (i + 1, [1.0 + s, y, 1.0]),
                (i + 2, [1.0, y + s, 1.0]),
                (i + 3, [1.0 + s, y + s, 1.0]),
            ];
            b.add_tile(0, &[[i, i + 1, i + 2], [i + 1, i + 3, i + 2]], &v);
        }
        b
    }

    /// Batches are sized by the points their cells hold (`cell_counts`), not by the tiles' box
    /// densities: three short loops far apart in one tile are one batch over empty cells and
    /// three batches over cells that hold more than the cap (4 tiles of 100 points).
    #[test]
    fn batches_are_bounded_by_the_points_their_cells_hold() {
        let plan = two_tiles();
        let s = 0.05;
        let mut b = three_short_loops(s);
        let empty = vec![0u32; plan.grid.n_cells()];
        let (batches, _) = b.batches(&plan, &empty, 4, &[]);
        assert_eq!(batches.len(), 1, "{batches:?}");
        assert_eq!(batches[0].components, 3);
        assert!(batches[0].cells.windows(2).all(|w| w[0] < w[1]));
        // 18 or 27 grown cells of 30 points each: 540 points or more per loop, over the cap
        let full = vec![30u32; plan.grid.n_cells()];
        let (split, _) = b.batches(&plan, &full, 4, &[]);
        assert_eq!(split.len(), 3, "{split:?}");
        assert!(split.iter().all(|b| b.components == 1));
        let mut union: Vec<u32> = split.iter().flat_map(|b| b.cells.clone()).collect();
        union.sort_unstable();
        assert_eq!(union, batches[0].cells);
    }

    /// A component joins the current batch only if its band fits beside what the batch holds:
    /// three short loops whose bands hold 216 or 324 points each (cap 400) make three batches,
    /// each within the cap and with its own loop's centres (two side by side were 540+).
    #[test]
    fn a_component_does_not_take_a_batch_over_the_cap() {
        let plan = two_tiles();
        let s = 0.05;
        let mut b = three_short_loops(s);
        let counts = vec![12u32; plan.grid.n_cells()];
        let (batches, _) = b.batches(&plan, &counts, 4, &[]);
        assert_eq!(batches.len(), 3, "{batches:?}");
        for (bt, y) in batches.iter().zip([1.5, 4.5, 7.5]) {
            assert!(bt.cells.len() * 12 <= 400, "{} cells", bt.cells.len());
            assert_eq!(bt.components, 1);
            assert_eq!(bt.centres.len(), 4);
            assert!(bt.centres.iter().all(|c| (c.0[1] - y).abs() <= 1.5 * s));
        }
    }

    /// A strip of triangles along x through both tiles: one loop whose band holds
    /// more than the cap is cut into one piece per tile's share, each within its tile and two
    /// cells beyond, together the whole band; over empty cells it stays one batch.
    /// Adds a strip of 7 quads along x at height 1.5 (vertices `base..base + 16`), each quad
    /// in the tile of its first vertex; returns its vertices.
    fn add_strip(plan: &TilePlan, b: &mut SeamBoundary, base: u32) -> Vec<(u32, [f64; 3])> {
        let v: Vec<(u32, [f64; 3])> = (0..16u32)
            .map(|i| (base + i, [0.5 + (i / 2) as f64, 1.5 + (i % 2) as f64, 1.5]))
            .collect();
        for k in 0..7u32 {
            let (a, c) = (base + 2 * k, base + 2 * k + 2);
            let tile = plan.tile_of(&v[(a - base) as usize].1) as usize;
            b.add_tile(tile, &[[a, c, a + 1], [c, c + 1, a + 1]], &v);
        }
        v
    }

    #[test]
    fn a_band_over_the_cap_is_cut_by_tile() {
        let plan = two_tiles();
        let mut b = SeamBoundary::default();
        let v = add_strip(&plan, &mut b, 0);
        let empty = vec![0u32; plan.grid.n_cells()];
        let (whole, n) = b.batches(&plan, &empty, 0, &[]);
        assert_eq!((whole.len(), n), (1, 16), "{whole:?}");
        let own: Vec<u32> = {
            let mut c: Vec<u32> = v
                .iter()
                .map(|p| plan.grid.cell_index(&p.1) as u32)
                .collect();
            c.sort_unstable();
            c.dedup();
            c
        };
        assert_eq!(
            whole[0].cells,
            grow_cells(&plan.grid, &own, SEAM_GROW_CELLS)
        );
        let full = vec![30u32; plan.grid.n_cells()];
        let (split, _) = b.batches(&plan, &full, 0, &[]);
        assert_eq!(split.len(), 2, "{split:?}");
        assert_eq!(split.iter().map(|b| b.components).sum::<usize>(), 1);
        let x_of = |c: u32| c % plan.grid.dims[0];
        for (k, piece) in split.iter().enumerate() {
            assert_eq!(piece.full, piece.cells);
            assert!(piece.cells.len() < whole[0].cells.len());
            // tile 1 starts at this cell column; a piece reaches two columns past its tile
            let split = plan.grid.dims[0] / 2;
            let (lo, hi) = if k == 0 {
                (0, split + 1)
            } else {
                (split - 2, u32::MAX)
            };
            assert!(piece.cells.iter().all(|&c| (lo..=hi).contains(&x_of(c))));
        }
        let mut union: Vec<u32> = split.iter().flat_map(|b| b.cells.clone()).collect();
        union.sort_unstable();
        union.dedup();
        assert_eq!(union, whole[0].cells);
    }

    /// A cut component's piece does not join a batch it would take over the cap: a loop across
    /// the tiles whose band holds no points comes first (smaller vertices), then the strip's
    /// two pieces; three batches, not the loop and the first piece together.
    #[test]
    fn a_cut_piece_starts_its_own_batch() {
        let plan = two_tiles();
        let mut b = SeamBoundary::default();
        let high: Vec<(u32, [f64; 3])> = [[0.5, 5.0], [7.5, 5.0], [0.5, 6.0], [7.5, 6.0]]
            .iter()
            .enumerate()
            .map(|(i, xy)| (i as u32, [xy[0], xy[1], 6.5]))
            .collect();
        b.add_tile(0, &[[0, 1, 2]], &high);
        b.add_tile(1, &[[1, 3, 2]], &high);
        add_strip(&plan, &mut b, 10);
        // points only below z = 4, where the strip's band is; none around the high loop
        let d = plan.grid.dims;
        let counts: Vec<u32> = (0..plan.grid.n_cells() as u32)
            .map(|c| if c / (d[0] * d[1]) < 4 { 30 } else { 0 })
            .collect();
        let (batches, _) = b.batches(&plan, &counts, 0, &[]);
        assert_eq!(batches.len(), 3, "{batches:?}");
        assert_eq!(
            batches.iter().map(|b| b.components).collect::<Vec<_>>(),
            [1, 1, 0]
        );
        let high_cell = plan.grid.cell_index(&high[0].1) as u32;
        assert!(batches[0].cells.binary_search(&high_cell).is_ok());
        assert!(batches[1..]
            .iter()
            .all(|b| b.cells.binary_search(&high_cell).is_err()));
    }
}
