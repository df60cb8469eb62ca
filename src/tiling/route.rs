//! The triangles waiting for their owner tile to be finalised. **Owner rule**: a candidate
//! triangle belongs to the tile owning its smallest-index vertex. A finalised tile may also hand
//! triangles on to a later tile ([`carry_lost`]).

use super::checkpoint::{Carried, DetectedTile};
use super::plan::TilePlan;
use crate::mesh::topo::{fx_map_with_capacity, FxMap};
use crate::mesh::{Candidate, SoupTriangle};
use std::collections::HashSet;

fn coord_of(det: &DetectedTile, v: u32) -> [f64; 3] {
    det.coords
        .binary_search_by_key(&v, |c| c.0)
        .map_or([f64::NAN; 3], |i| det.coords[i].1)
}

/// The tile owning candidate `c` of `det` (the owner rule), `None` when its smallest vertex
/// has no finite coordinates (such a candidate is never routed).
pub fn owner(plan: &TilePlan, det: &DetectedTile, c: &Candidate) -> Option<usize> {
    let min = c.tri.iter().copied().min().unwrap_or(0);
    let p = coord_of(det, min);
    p.iter()
        .all(|x| x.is_finite())
        .then(|| plan.tile_of(&p) as usize)
}

/// The triangles one tile owns that wait for its finalisation.
#[derive(Default)]
pub struct Pending {
    pub cands: Vec<Candidate>,
    /// Triangles of finalised tiles handed on to this tile.
    pub carried: Vec<SoupTriangle>,
    pub coords: FxMap<u32, [f64; 3]>,
}

impl Pending {
    /// Keys of every waiting triangle: the candidates', then the carried ones'.
    pub fn keys(&self) -> impl Iterator<Item = [u32; 3]> + '_ {
        let carried = self.carried.iter().map(|t| t.key);
        self.cands.iter().map(|c| c.tri).chain(carried)
    }
}

/// The pending triangles of every tile, and how many of them use each vertex (a vertex no
/// pending triangle uses is settled: no later tile can add a face at it).
pub struct Routing {
    pub tiles: Vec<Pending>,
    uses: FxMap<u32, u32>,
}

impl Routing {
    pub fn new(n_tiles: usize) -> Routing {
        Routing {
            tiles: (0..n_tiles).map(|_| Pending::default()).collect(),
            uses: fx_map_with_capacity(1024),
        }
    }

    /// Whether some pending triangle uses vertex `v`.
    pub fn is_pending(&self, v: u32) -> bool {
        self.uses.contains_key(&v)
    }

    /// Routes a tile's candidates to the tiles that own them, in detection order.
    pub fn route(&mut self, plan: &TilePlan, det: &DetectedTile) {
        let coord = |v: u32| coord_of(det, v);
        for c in &det.cands {
            let Some(q) = owner(plan, det, c).and_then(|o| self.tiles.get_mut(o)) else {
                continue;
            };
            for &v in &c.tri {
                q.coords.entry(v).or_insert_with(|| coord(v));
                *self.uses.entry(v).or_insert(0) += 1;
            }
            q.cands.push(*c);
        }
    }

    /// Takes a tile's pending triangles out, and out of the vertex counts.
    pub fn take(&mut self, tile: usize) -> Pending {
        let p = std::mem::take(&mut self.tiles[tile]);
        for v in p.keys().flatten() {
            if let Some(n) = self.uses.get_mut(&v) {
                *n -= 1;
                if *n == 0 {
                    self.uses.remove(&v);
                }
            }
        }
        p
    }

    /// Hands triangles of a finalised tile on to later tiles.
    pub fn hand_on(&mut self, items: &[Carried]) {
        for c in items {
            let Some(q) = self.tiles.get_mut(c.dest as usize) else {
                continue;
            };
            for (v, p) in c.tri.key.into_iter().zip(c.coords) {
                q.coords.entry(v).or_insert(p);
                *self.uses.entry(v).or_insert(0) += 1;
            }
            q.carried.push(c.tri);
        }
    }
}

impl Routing {
    /// The triangles handed on to tiles after `tile` and still waiting there, per
    /// destination in the order they were handed on (a sweep snapshot, `sweep_state`).
    pub fn carried_after(&self, tile: usize) -> Vec<Carried> {
        let mut items = Vec::new();
        for (dest, q) in self.tiles.iter().enumerate().skip(tile + 1) {
            for t in &q.carried {
                items.push(Carried {
                    dest: dest as u32,
                    tri: *t,
                    coords: t
                        .key
                        .map(|v| q.coords.get(&v).copied().unwrap_or([f64::NAN; 3])),
                });
            }
        }
        items
    }
}

/// Hands on the tile's own triangles (`own`) that are not in its output (`out`) and touch a
/// competitor it accepted (`won`), to that competitor's tile (`verts`, `coords`: the tile's
/// local vertices): if the competitor's own tile refuses it (a conflict this tile could not
/// see), the lost triangle can still close the seam there instead of leaving a crack. Each
/// triangle still ends in at most one tile's output.
pub fn carry_lost(
    own: &[SoupTriangle],
    out: &[[u32; 3]],
    won: &[[u32; 3]],
    comp_owner: &FxMap<[u32; 3], u32>,
    verts: &[u32],
    coords: &[[f64; 3]],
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
    let kept: HashSet<[u32; 3]> = out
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
        items.push(Carried {
            dest: o,
            tri: *t,
            coords: t
                .key
                .map(|v| verts.binary_search(&v).map_or([f64::NAN; 3], |i| coords[i])),
        });
    }
    items
}
