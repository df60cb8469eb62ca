//! The points of a seam batch (`seam`): those of its cells and one ring more, read from the
//! tiles that hold them, and which of them are *core* (the pass may change their faces): every
//! point of the cells around long and cross-tile loops, and the points near the short loops
//! (see `seam_boundary::SeamBatch`). Of the points read, a batch keeps the core and the other
//! vertices of the faces at the core ([`Vertices::keep_referenced`]).

use super::plan::{gather, TilePlan};
use super::seam_boundary::SeamBatch;
use super::seam_cells::grow_cells;
use super::source::TileSource;
use crate::mesh::topo::{fx_map_with_capacity, FxMap};
use crate::pipeline::MeshError;
use bit_set::BitSet;
use kiddo::{ImmutableKdTree, SquaredEuclidean};

/// A batch's vertices: the points read from its cells and one ring more (after
/// [`Vertices::keep_referenced`], the core and its faces' vertices among them), then the other
/// vertices of its faces (coordinates unknown: NaN, never core).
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

    /// Keeps only the points that are core or a vertex of `faces` (the faces at core
    /// vertices, before any [`Vertices::local_or_add`]): no stage adds a face on any other
    /// point, and the ring read for the faces' coordinates held a third of a batch's points at
    /// 20M (1.23M read for a core of at most 800k), each costing the stages ~0.8 KiB.
    pub(super) fn keep_referenced(&mut self, faces: &[[u32; 3]]) {
        debug_assert!(self.extra.is_empty());
        let mut keep = self.core.clone();
        for &g in faces.iter().flatten() {
            if let Ok(i) = self.global.binary_search(&g) {
                keep[i] = true;
            }
        }
        retain_marked(&mut self.global, &keep);
        retain_marked(&mut self.coords, &keep);
        retain_marked(&mut self.core, &keep);
        self.n_points = self.global.len();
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

/// Keeps the elements of `v` whose mark is set, in order, and frees the rest of its buffer.
fn retain_marked<T>(v: &mut Vec<T>, keep: &[bool]) {
    let mut k = keep.iter();
    v.retain(|_| *k.next().unwrap_or(&false));
    v.shrink_to_fit();
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Five points, 20 and 30 core; faces at the core reach 10 and 50 but not 40: the batch
    /// keeps 10, 20, 30, 50 in order, and every kept global index maps back to its coordinates.
    #[test]
    fn only_core_points_and_the_vertices_of_their_faces_are_kept() {
        let global = vec![10, 20, 30, 40, 50];
        let core = vec![false, true, true, false, false];
        let mut core_set = BitSet::new();
        core_set.insert(20);
        core_set.insert(30);
        let mut vs = Vertices {
            coords: global.iter().map(|&g| [g as f64, 0.0, 0.0]).collect(),
            n_points: global.len(),
            global,
            core,
            extra: fx_map_with_capacity(4),
            core_set,
        };
        // 99 is a vertex no cell of the batch holds: it stays outside the points
        vs.keep_referenced(&[[10, 20, 30], [30, 50, 99]]);
        assert_eq!(vs.global, vec![10, 20, 30, 50]);
        assert_eq!(vs.core, vec![false, true, true, false]);
        assert_eq!(vs.n_points, 4);
        for g in [10, 20, 30, 50] {
            let l = vs.local(g).unwrap() as usize;
            assert_eq!(vs.coords[l][0], g as f64);
        }
        assert_eq!(vs.local(40), None);
        assert!(vs.is_core(20) && !vs.is_core(50));
        assert_eq!(vs.local_or_add(99), 4);
    }
}
