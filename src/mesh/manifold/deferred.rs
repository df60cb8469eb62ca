//! Smooth faces first: faces that fold sharply against the accepted ones wait, and the ones
//! among them that join two orientation components are decided by vote.
//!
//! The greedy pass accepts faces in priority order, and a face's winding follows its accepted
//! neighbours for good. A face that folds back over its neighbour (two overlapping triangles of
//! white noise, a flap; the opening angle above the fold limit but sharp) lies on the surface
//! with the wrong side up, and everything that grows from it does too: a whole region wound
//! inwards whose border with the rest can never close, every face across it being refused as
//! a twist. The first face that joins two orientation components likewise fixes their relative
//! winding, a coin toss where it folds. On white-noise anchors (10k points) such regions held
//! 5,166 of 19,512 faces, with a crack of 712 edges around them.
//!
//! So the greedy pass defers every face whose opening angle against an accepted neighbour is
//! below `defer_dihedral_deg` (see [`super::ManifoldOptions`]): the smooth faces claim the
//! edges first. Then the deferred faces are offered, in rounds: one that joins two components
//! is offered only when its relative winding is the one most deferred faces joining that pair
//! give (ties: the best-ranked face's), since a crease of the surface joins its two sides
//! through many faces that agree and a fold through a few; the others in rank order.

use super::builder::{Builder, JoinParity, Mode};
use crate::mesh::soup::SoupTriangle;
use crate::mesh::topo::{fx_map_with_capacity, FxMap};

/// Rounds of voting: each round's joins merge components, so the next round votes again
/// (a few rounds settle every case measured; the cap bounds pathological inputs).
const MAX_ROUNDS: usize = 16;

/// Votes of the deferred faces joining one pair of components.
#[derive(Clone, Copy)]
struct Tally {
    /// Faces giving relative parity false / true.
    count: [u32; 2],
    /// Parity of the best-ranked face (the deferred list is in rank order).
    first: bool,
}

impl Tally {
    fn winner(&self) -> bool {
        match self.count[0].cmp(&self.count[1]) {
            std::cmp::Ordering::Less => true,
            std::cmp::Ordering::Greater => false,
            std::cmp::Ordering::Equal => self.first,
        }
    }
}

/// Offers the faces a pass deferred (`deferred`: ranks into `order`, ascending) in `mode`, with
/// the deferral off, in rounds of votes. Faces that join no two components are offered as they
/// come; faces that disagree with their pair's majority wait for the next round, when the pair
/// has usually merged and they are refused as twists. Returns the faces accepted.
pub(super) fn offer_deferred(
    b: &mut Builder,
    mut deferred: Vec<u32>,
    order: &[u32],
    tris: &[SoupTriangle],
    mode: Mode,
) -> usize {
    let defer = b.cos_defer.take();
    let mut accepted = 0;
    for _ in 0..MAX_ROUNDS {
        if deferred.is_empty() {
            break;
        }
        let mut tally: FxMap<(u32, u32), Tally> = fx_map_with_capacity(deferred.len());
        let keyed: Vec<(u32, Option<JoinParity>)> = deferred
            .iter()
            .map(|&r| {
                let jp = b.join_parity(tris[order[r as usize] as usize].key);
                if let Some((r1, r2, q)) = jp {
                    tally
                        .entry((r1, r2))
                        .or_insert(Tally {
                            count: [0; 2],
                            first: q,
                        })
                        .count[q as usize] += 1;
                }
                (r, jp)
            })
            .collect();
        let mut waiting = Vec::new();
        let mut added = 0usize;
        for (r, jp) in keyed {
            if let Some((r1, r2, q)) = jp {
                if q != tally[&(r1, r2)].winner() {
                    waiting.push(r);
                    continue;
                }
            }
            let t = &tris[order[r as usize] as usize];
            if b.try_add(t.key, r, t.votes, mode).is_ok() {
                added += 1;
            }
        }
        accepted += added;
        deferred = waiting;
        if added == 0 {
            break;
        }
    }
    b.cos_defer = defer;
    accepted
}
