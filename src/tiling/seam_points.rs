//! The points of a seam batch (`seam`): those of its cells and one ring more, read from the
//! tiles that hold them, and which of them are *core* (the pass may change their faces): every
//! point of the cells around long and cross-tile loops, and the points near the short loops
//! (see `seam_boundary::SeamBatch`).

use super::plan::{gather, TilePlan};
use super::seam_boundary::SeamBatch;
use super::seam_cells::grow_cells;
use super::source::TileSource;
use crate::mesh::topo::{fx_map_with_capacity, FxMap};
use crate::pipeline::MeshError;
use bit_set::BitSet;
use kiddo::{ImmutableKdTree, SquaredEuclidean};

/// A batch's vertices: the points of its cells and one ring more, then the other vertices of
/// its faces (coordinates unknown: NaN, never core).
pub(super) struct Vertices {
    /// Global index of each local vertex (the points first, ascending).
    pub(super) global: Vec<u32>,
    pub(super) coords: Vec<[f64; 3]>,
    pub(super) core: Vec<bool>,
    pub(super) n_points: usize,
    pub(super) extra: FxMap<u32, u32>,
    /// The core points' global indices (the pass tests every final face against them, so a
    /// lookup must not cost a search).
    core_set: BitSet,
}

/// Whether a point lies within its distance of one of a batch's loop vertices (see
/// [`SeamBatch::centres`]).
struct NearCentres {
    tree: Option<ImmutableKdTree<f64, 3>>,
    pts: Vec<[f64; 3]>,
    reach2: Vec<f64>,
    max2: f64,
}

impl NearCentres {
    fn new(centres: &[([f64; 3], f64)]) -> NearCentres {
        let pts: Vec<[f64; 3]> = centres.iter().map(|c| c.0).collect();
        let reach2: Vec<f64> = centres.iter().map(|c| c.1 * c.1).collect();
        NearCentres {
            tree: match pts.len() >= 16 {
                true => ImmutableKdTree::new_from_slice(&pts).ok(),
                false => None,
            },
            pts,
            max2: reach2.iter().copied().fold(0.0, f64::max),
            reach2,
        }
    }

    fn contains(&self, p: &[f64; 3]) -> bool {
        let Some(t) = &self.tree else {
            // too few for a tree (kiddo needs a handful): every centre
            return self
                .pts
                .iter()
                .zip(&self.reach2)
                .any(|(c, r2)| (0..3).map(|k| (c[k] - p[k]).powi(2)).sum::<f64>() <= *r2);
        };
        let hits = t
            .query(p)
            .within::<SquaredEuclidean<f64>>(self.max2)
            .unsorted()
            .execute();
        hits.iter()
            .any(|n| n.distance <= self.reach2[n.item as usize])
    }
}

impl Vertices {
    /// The points of the batch's cells grown by one, read from the tiles that hold them.
    pub(super) fn read(
        plan: &TilePlan,
        source: &mut dyn TileSource,
        b: &SeamBatch,
    ) -> Result<Vertices, MeshError> {
        let grid = &plan.grid;
        let known = grow_cells(grid, &b.cells, 1);
        let mut tiles: Vec<u32> = known
            .iter()
            .map(|&c| plan.cell_tile[c as usize])
            .filter(|&t| t != u32::MAX)
            .collect();
        tiles.sort_unstable();
        tiles.dedup();
        let near = NearCentres::new(&b.centres);
        let mut pts: Vec<(u32, [f64; 3], bool)> = Vec::new();
        for &t in &tiles {
            let hp = gather(source, grid, &plan.tiles[t as usize].cells)?;
            for i in 0..hp.len() {
                let p = hp.pts[i];
                if !hp.usable[i] || !p.iter().all(|c| c.is_finite()) {
                    continue;
                }
                let c = grid.cell_index(&p) as u32;
                if known.binary_search(&c).is_ok() {
                    let core = b.full.binary_search(&c).is_ok()
                        || (b.cells.binary_search(&c).is_ok() && near.contains(&p));
                    pts.push((hp.idx[i], p, core));
                }
            }
        }
        pts.sort_unstable_by_key(|p| p.0);
        pts.dedup_by_key(|p| p.0);
        let top = pts.iter().filter(|p| p.2).map(|p| p.0 as usize + 1).max();
        let mut core_set = BitSet::with_capacity(top.unwrap_or(0));
        pts.iter()
            .filter(|p| p.2)
            .for_each(|p| _ = core_set.insert(p.0 as usize));
        Ok(Vertices {
            core_set,
            global: pts.iter().map(|p| p.0).collect(),
            coords: pts.iter().map(|p| p.1).collect(),
            core: pts.iter().map(|p| p.2).collect(),
            n_points: pts.len(),
            extra: fx_map_with_capacity(64),
        })
    }

    pub(super) fn local(&self, g: u32) -> Option<u32> {
        match self.global[..self.n_points].binary_search(&g) {
            Ok(i) => Some(i as u32),
            Err(_) => self.extra.get(&g).copied(),
        }
    }

    pub(super) fn is_core(&self, g: u32) -> bool {
        self.core_set.contains(g as usize)
    }

    pub(super) fn local_or_add(&mut self, g: u32) -> u32 {
        if let Some(l) = self.local(g) {
            return l;
        }
        let l = self.global.len() as u32;
        self.global.push(g);
        self.coords.push([f64::NAN; 3]);
        self.core.push(false);
        self.extra.insert(g, l);
        l
    }
}
