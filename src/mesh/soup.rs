//! Triangle soup: candidates merged by their sorted vertex indices, with votes and confidence.

use super::Candidate;
use rayon::prelude::*;

/// One distinct triangle of the soup.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoupTriangle {
    /// Sorted vertex indices (`key[0] < key[1] < key[2]`).
    pub key: [u32; 3],
    /// Number of distinct vertices of the triangle whose detector predicted it (1..=3).
    pub votes: u8,
    /// Best confidence among the merged candidates (NaN confidences count as 0).
    pub confidence: f32,
}

/// Distinct candidate triangles, sorted by `key`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriangleSoup {
    pub triangles: Vec<SoupTriangle>,
    /// Candidates dropped because two of their vertices were equal.
    pub dropped: usize,
}

#[inline]
fn pack(k: [u32; 3]) -> u128 {
    ((k[0] as u128) << 64) | ((k[1] as u128) << 32) | k[2] as u128
}

#[inline]
fn unpack(p: u128) -> [u32; 3] {
    [(p >> 64) as u32, (p >> 32) as u32, p as u32]
}

impl TriangleSoup {
    /// Merges candidates: key = sorted vertex indices; `votes` = distinct predicting vertices
    /// (`tri[0]`) among the merged candidates; `confidence` = max. Parallel sort-based merge.
    pub fn from_candidates(candidates: &[Candidate]) -> TriangleSoup {
        let mut recs: Vec<(u128, u32, f32)> = candidates
            .par_iter()
            .filter_map(|c| {
                let [a, b, d] = c.tri;
                if a == b || b == d || a == d {
                    return None;
                }
                let mut k = [a, b, d];
                k.sort_unstable();
                let conf = if c.confidence.is_nan() {
                    0.0
                } else {
                    c.confidence
                };
                Some((pack(k), a, conf))
            })
            .collect();
        let dropped = candidates.len() - recs.len();
        recs.par_sort_unstable_by(|x, y| (x.0, x.1).cmp(&(y.0, y.1)));
        let mut triangles = Vec::with_capacity(recs.len() / 2 + 1);
        let mut i = 0;
        while i < recs.len() {
            let key = recs[i].0;
            let mut votes = 0u8;
            let mut conf = f32::NEG_INFINITY;
            let mut last_pred = None;
            let mut j = i;
            while j < recs.len() && recs[j].0 == key {
                if last_pred != Some(recs[j].1) {
                    votes = votes.saturating_add(1);
                    last_pred = Some(recs[j].1);
                }
                conf = conf.max(recs[j].2);
                j += 1;
            }
            triangles.push(SoupTriangle {
                key: unpack(key),
                votes: votes.min(3),
                confidence: conf,
            });
            i = j;
        }
        TriangleSoup { triangles, dropped }
    }

    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }
}
