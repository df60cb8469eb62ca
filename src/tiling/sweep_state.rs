//! What a run directory's finalise step i + 1 takes over from step i instead of replaying
//! every earlier final record (which made the chain of finalisations quadratic): the winding
//! fragments after tile i and the triangles handed on to tiles after i. With it, step i + 1
//! reads only the final records whose faces its selection still sees (`schedule`'s `fixed`).
//! Sealed like the checkpoints (`checkpoint`): a damaged snapshot does not decode and the
//! step falls back to the full replay, which gives the same result.

use super::checkpoint::{invalid, seal, unseal, Carried, Dec, Enc, CARRIED_BYTES};
use super::fragments::Fragments;
use std::io;

const SWEEP_MAGIC: &[u8; 8] = b"CMSWP\x00\x01\x00";

/// The sweep's state right after one tile was finalised.
#[derive(Debug, Clone, Default)]
pub struct SweepState {
    pub frags: Fragments,
    /// Triangles handed on to later tiles, per destination in the order they were handed on.
    pub carried: Vec<Carried>,
}

impl SweepState {
    pub fn encode(&self) -> Vec<u8> {
        let mut e = Enc(SWEEP_MAGIC.to_vec());
        let (parent, par, vol) = self.frags.parts();
        e.u64(self.frags.conflicts as u64);
        e.u64(parent.len() as u64);
        for ((&p, &flip), &v) in parent.iter().zip(par).zip(vol) {
            e.u32(p);
            e.u32(flip as u32);
            e.f64(v);
        }
        e.u64(self.carried.len() as u64);
        self.carried.iter().for_each(|c| e.carried(c));
        seal(e.0)
    }

    pub fn decode(b: &[u8]) -> io::Result<SweepState> {
        let mut d = Dec(unseal(b)?);
        d.magic(SWEEP_MAGIC)?;
        let conflicts = d.u64()? as usize;
        let n = d.count(16)?;
        let (mut parent, mut par, mut vol) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for _ in 0..n {
            parent.push(d.u32()?);
            par.push(match d.u32()? {
                0 => false,
                1 => true,
                _ => return Err(invalid("sweep parity")),
            });
            vol.push(d.f64()?);
        }
        let frags = Fragments::from_parts(parent, par, vol, conflicts)
            .ok_or_else(|| invalid("sweep fragments"))?;
        let n = d.count(CARRIED_BYTES)?;
        let carried = (0..n).map(|_| d.carried()).collect::<io::Result<_>>()?;
        if !d.0.is_empty() {
            return Err(invalid("trailing bytes"));
        }
        Ok(SweepState { frags, carried })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::SoupTriangle;

    fn sample() -> SweepState {
        let mut frags = Fragments::default();
        let (a, b, c) = (frags.add(), frags.add(), frags.add());
        frags.union(a, b, true);
        frags.union(c, b, false);
        frags.add_volume(a, [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.25]]);
        let carried = vec![Carried {
            dest: 7,
            tri: SoupTriangle {
                key: [3, 9, 12],
                votes: 2,
                confidence: 0.625,
            },
            coords: [[0.1, 0.2, 0.3], [1.0, 2.0, 3.0], [-1.0, 1e-300, 5.5]],
        }];
        SweepState { frags, carried }
    }

    #[test]
    fn a_snapshot_reads_back_to_the_same_roots_and_carried_triangles() {
        let s = sample();
        let mut back = SweepState::decode(&s.encode()).unwrap();
        let mut orig = s.clone();
        for f in 0..3 {
            assert_eq!(back.frags.find(f), orig.frags.find(f));
        }
        assert_eq!(back.frags.final_flips(), orig.frags.final_flips());
        assert_eq!(back.carried, s.carried);
        assert!(
            back.frags.take_log().is_empty(),
            "a snapshot starts a new log"
        );
    }

    #[test]
    fn damaged_or_truncated_snapshots_are_refused() {
        let b = sample().encode();
        for i in [0, 9, 20, b.len() / 2, b.len() - 1] {
            let mut bad = b.clone();
            bad[i] ^= 0x40;
            assert!(SweepState::decode(&bad).is_err(), "flipped byte {i}");
        }
        assert!(SweepState::decode(&b[..b.len() - 5]).is_err());
    }
}
