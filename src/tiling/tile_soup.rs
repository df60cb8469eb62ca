//! A tile's soup at its finalisation: its own triangles (confident and second chance) and,
//! as competitors, the pending triangles of later tiles at its vertices.

use super::options::COMPETITOR_RINGS;
use super::route::{Pending, Routing};
use crate::mesh::assemble::split_soups;
use crate::mesh::topo::{fx_map_with_capacity, FxMap, FxSet};
use crate::mesh::{SoupTriangle, TriangleSoup};

/// A tile's own triangles and its competitors.
pub(super) struct TileSoup {
    /// Own triangles, sorted by key (the confident ones when there are second-chance ones).
    pub(super) own: Vec<SoupTriangle>,
    /// Own second-chance triangles (below the confident threshold, not in `own`).
    pub(super) low: Vec<SoupTriangle>,
    pub(super) own_coords: FxMap<u32, [f64; 3]>,
    pub(super) competitors: Vec<SoupTriangle>,
    /// Keys of the competitors (sorted triples).
    pub(super) tentative: FxSet<[u32; 3]>,
    /// Owner tile of each competitor (where a triangle lost to it is handed on).
    pub(super) owner: FxMap<[u32; 3], u32>,
    pub(super) comp_coords: FxMap<u32, [f64; 3]>,
}

impl TileSoup {
    pub(super) fn gather(routing: &mut Routing, tf: usize, confident: Option<f32>) -> TileSoup {
        let Pending {
            cands,
            mut carried,
            coords,
        } = routing.take(tf);
        let (own, low) = split_soups(&cands, confident);
        let mut own = own.triangles;
        let low = low.map_or_else(Vec::new, |l| l.triangles);
        drop(cands);
        // carried triangles are owned by finalised tiles, so their keys are never in `own`
        own.append(&mut carried);
        own.sort_unstable_by_key(|t| t.key);
        let mut own_verts: Vec<u32> = own.iter().flat_map(|t| t.key).collect();
        own_verts.sort_unstable();
        own_verts.dedup();
        let mut soup = TileSoup {
            own,
            low,
            own_coords: coords,
            competitors: Vec::new(),
            tentative: FxSet::default(),
            owner: fx_map_with_capacity(1024),
            comp_coords: fx_map_with_capacity(1024),
        };
        soup.gather_competitors(routing, tf, own_verts, confident);
        soup
    }

    /// The pending triangles of other tiles within [`COMPETITOR_RINGS`] rings of `reach`
    /// (the tile's vertices). Their votes may still be incomplete.
    /// Competitors below `confident` are left out (their own tiles offer them as second
    /// chance).
    fn gather_competitors(
        &mut self,
        routing: &Routing,
        tf: usize,
        mut reach: Vec<u32>,
        confident: Option<f32>,
    ) {
        let mut cands = Vec::new();
        let mut carried: Vec<SoupTriangle> = Vec::new();
        let mut taken: Vec<Vec<bool>> = routing
            .tiles
            .iter()
            .map(|q| vec![false; q.cands.len() + q.carried.len()])
            .collect();
        for _ in 0..COMPETITOR_RINGS {
            // membership by global index: the scan below tests every pending triangle of every
            // other tile (millions), a binary search per vertex cost seconds per tile at 1M points
            let mut in_reach = vec![false; reach.last().map_or(0, |&v| v as usize + 1)];
            for &v in &reach {
                in_reach[v as usize] = true;
            }
            let reached = |v: &u32| in_reach.get(*v as usize).copied().unwrap_or(false);
            let mut next: Vec<u32> = Vec::new();
            for (o, q) in routing.tiles.iter().enumerate() {
                if o == tf {
                    continue;
                }
                for (i, tri) in q.keys().enumerate() {
                    if taken[o][i] || !tri.iter().any(reached) {
                        continue;
                    }
                    taken[o][i] = true;
                    match q.cands.get(i) {
                        Some(c) => cands.push(*c),
                        None => carried.push(q.carried[i - q.cands.len()]),
                    }
                    let mut k = tri;
                    k.sort_unstable();
                    self.owner.entry(k).or_insert(o as u32);
                    for v in tri {
                        self.comp_coords.entry(v).or_insert_with(|| q.coords[&v]);
                        next.push(v);
                    }
                }
            }
            reach.extend(next);
            reach.sort_unstable();
            reach.dedup();
        }
        self.competitors = split_soups(&cands, confident).0.triangles;
        self.competitors.append(&mut carried);
        self.tentative = self.competitors.iter().map(|t| t.key).collect();
    }

    /// Own triangles and competitors together, sorted by key.
    pub(super) fn all(&self) -> TriangleSoup {
        let mut triangles = self.own.clone();
        triangles.extend_from_slice(&self.competitors);
        triangles.sort_unstable_by_key(|t| t.key);
        TriangleSoup {
            triangles,
            dropped: 0,
        }
    }
}
