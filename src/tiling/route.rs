//! The triangles waiting for their owner tile to be finalised. **Owner rule**: a candidate
//! triangle belongs to the tile owning its smallest-index vertex. A finalised tile may also hand
//! triangles on to a later tile ([`carry_lost`]).

use super::checkpoint::{Carried, DetectedTile};
use super::plan::TilePlan;
use crate::mesh::topo::{fx_map_with_capacity, FxMap, FxSet};
use crate::mesh::{Candidate, SoupTriangle};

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

/// Slots of [`CornerCounts`]: a patch's candidates share a few dozen vertices.
const CORNER_SLOTS: usize = 1024;

/// Counts of (tile, vertex) corners summed before they reach the hash maps: consecutive
/// candidates come from one patch and repeat its vertices, so one map update per run of a
/// vertex replaces one per corner. Direct-mapped; an evicted or flushed slot is handed to
/// the caller's `apply(tile, vertex, count)`. The maps end the same whatever the slots do.
struct CornerCounts {
    slots: Vec<(u32, u32, u32)>,
}

impl Default for CornerCounts {
    fn default() -> Self {
        Self {
            slots: vec![(u32::MAX, u32::MAX, 0); CORNER_SLOTS],
        }
    }
}

impl CornerCounts {
    #[inline]
    fn add(&mut self, tile: u32, v: u32, n: u32, mut apply: impl FnMut(u32, u32, u32)) {
        let s = &mut self.slots[v as usize % CORNER_SLOTS];
        if (s.0, s.1) == (tile, v) {
            s.2 += n;
            return;
        }
        let old = std::mem::replace(s, (tile, v, n));
        if old.2 > 0 {
            apply(old.0, old.1, old.2);
        }
    }

    fn flush(self, mut apply: impl FnMut(u32, u32, u32)) {
        for (t, v, n) in self.slots {
            if n > 0 {
                apply(t, v, n);
            }
        }
    }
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
        let mut counts = CornerCounts::default();
        for c in &det.cands {
            let Some(o) = owner(plan, det, c).filter(|&o| o < self.tiles.len()) else {
                continue;
            };
            for &v in &c.tri {
                counts.add(o as u32, v, 1, |o, v, n| self.count(o, v, n, det));
            }
            self.tiles[o].cands.push(*c);
        }
        counts.flush(|o, v, n| self.count(o, v, n, det));
    }

    /// `n` more corners of tile `o`'s pending triangles at vertex `v` (its coordinates from
    /// `det` when the tile has none yet).
    fn count(&mut self, o: u32, v: u32, n: u32, det: &DetectedTile) {
        let q = &mut self.tiles[o as usize];
        q.coords.entry(v).or_insert_with(|| coord_of(det, v));
        *self.uses.entry(v).or_insert(0) += n;
    }

    /// Takes a tile's pending triangles out, and out of the vertex counts.
    pub fn take(&mut self, tile: usize) -> Pending {
        let p = std::mem::take(&mut self.tiles[tile]);
        let mut counts = CornerCounts::default();
        let mut release = |_: u32, v: u32, n: u32| {
            if let Some(c) = self.uses.get_mut(&v) {
                *c = c.saturating_sub(n);
                if *c == 0 {
                    self.uses.remove(&v);
                }
            }
        };
        for v in p.keys().flatten() {
            counts.add(0, v, 1, &mut release);
        }
        counts.flush(&mut release);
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
    let kept: FxSet<[u32; 3]> = out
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Whatever evicts whom, the counts handed on sum to the corners added, per (tile,
    /// vertex): runs, vertices that share a slot, and the same vertex in two tiles.
    #[test]
    fn corner_counts_sum_to_the_corners_added() {
        let mut want: FxMap<(u32, u32), u32> = fx_map_with_capacity(64);
        let mut got: FxMap<(u32, u32), u32> = fx_map_with_capacity(64);
        let mut counts = CornerCounts::default();
        let slots = CORNER_SLOTS as u32;
        let mut x = 12345u64;
        for _ in 0..20_000 {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            // few vertices, many of them on one slot, in two tiles
            let v = ((x >> 33) % 7) as u32 * slots + ((x >> 20) % 3) as u32;
            let tile = ((x >> 40) % 2) as u32;
            *want.entry((tile, v)).or_insert(0) += 1;
            counts.add(tile, v, 1, |t, v, n| *got.entry((t, v)).or_insert(0) += n);
        }
        counts.flush(|t, v, n| *got.entry((t, v)).or_insert(0) += n);
        assert_eq!(got, want);
    }
}
