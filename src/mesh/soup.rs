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

/// A sorted triple packed into an integer whose order is the triples' lexicographic order.
trait Key: Ord + Copy + Send + Sync {
    fn pack(k: [u32; 3]) -> Self;
    fn unpack(self) -> [u32; 3];
}

impl Key for u128 {
    #[inline]
    fn pack(k: [u32; 3]) -> u128 {
        ((k[0] as u128) << 64) | ((k[1] as u128) << 32) | k[2] as u128
    }
    #[inline]
    fn unpack(self) -> [u32; 3] {
        [(self >> 64) as u32, (self >> 32) as u32, self as u32]
    }
}

/// 21 bits per index: records half the size of `u128`'s, for clouds under 2^21 points (the
/// sort of millions of candidates is most of the soup's time).
impl Key for u64 {
    #[inline]
    fn pack(k: [u32; 3]) -> u64 {
        ((k[0] as u64) << 42) | ((k[1] as u64) << 21) | k[2] as u64
    }
    #[inline]
    fn unpack(self) -> [u32; 3] {
        const M: u64 = (1 << 21) - 1;
        [
            (self >> 42) as u32,
            ((self >> 21) & M) as u32,
            (self & M) as u32,
        ]
    }
}

impl TriangleSoup {
    /// Merges candidates: key = sorted vertex indices; `votes` = distinct predicting vertices
    /// (`tri[0]`) among the merged candidates; `confidence` = max. Parallel sort-based merge.
    pub fn from_candidates(candidates: &[Candidate]) -> TriangleSoup {
        let max = candidates
            .par_iter()
            .map(|c| c.tri.iter().copied().max().unwrap_or(0))
            .max()
            .unwrap_or(0);
        match max < 1 << 21 {
            true => merge::<u64>(candidates),
            false => merge::<u128>(candidates),
        }
    }

    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }
}

/// Keeps one candidate per triangle among the consecutive candidates of each predicting
/// vertex (`tri[0]`): the first, with the largest confidence of them (NaN counts as 0, as in
/// [`TriangleSoup::from_candidates`]), in their order. Any soup made of them is the same, split
/// by a threshold or not: votes count predicting vertices, confidence is the maximum. The
/// decoder finds most triangles in several neighbouring cells (at 1M white-noise points with
/// the second chance: 22M candidates for 2M triangles), and each copy costs memory and sorting
/// downstream. Candidates with a repeated vertex are left as they are (the soup counts them).
pub fn merge_per_point(candidates: Vec<Candidate>) -> Vec<Candidate> {
    let conf = |c: &Candidate| match c.confidence.is_nan() {
        true => 0.0,
        false => c.confidence,
    };
    let runs: Vec<Vec<Candidate>> = candidates
        .par_chunk_by(|a, b| a.tri[0] == b.tri[0])
        .map(|run| {
            // (key, position) sorted: each key's first occurrence leads its group
            let mut order: Vec<([u32; 3], usize)> = run
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    let mut k = c.tri;
                    k.sort_unstable();
                    (k, i)
                })
                .collect();
            order.sort_unstable();
            let mut keep: Vec<(usize, f32)> = Vec::with_capacity(order.len());
            let mut g = 0;
            while g < order.len() {
                let (key, first) = order[g];
                let mut h = g;
                let mut best = f32::NEG_INFINITY;
                while h < order.len() && order[h].0 == key {
                    best = best.max(conf(&run[order[h].1]));
                    h += 1;
                }
                match key[0] == key[1] || key[1] == key[2] {
                    true => keep.extend(order[g..h].iter().map(|&(_, i)| (i, run[i].confidence))),
                    false => keep.push((first, best)),
                }
                g = h;
            }
            keep.sort_unstable_by_key(|k| k.0);
            keep.iter()
                .map(|&(i, c)| Candidate {
                    tri: run[i].tri,
                    confidence: c,
                })
                .collect()
        })
        .collect();
    runs.into_iter().flatten().collect()
}

/// [`TriangleSoup::from_candidates`] with keys of type `K`.
fn merge<K: Key>(candidates: &[Candidate]) -> TriangleSoup {
    let mut recs: Vec<(K, u32, f32)> = candidates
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
            Some((K::pack(k), a, conf))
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
            key: key.unpack(),
            votes: votes.min(3),
            confidence: conf,
        });
        i = j;
    }
    TriangleSoup { triangles, dropped }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A number below `n` from a xorshift generator.
    fn xorshift(state: &mut u64, n: u32) -> u32 {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        (*state % n as u64) as u32
    }

    /// The small keys merge exactly as the wide ones: same triangles, votes and confidences,
    /// in the same order (indices up to the 21-bit limit, repeated predictors, a degenerate).
    #[test]
    fn small_keys_merge_as_wide_ones() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = |n: u32| xorshift(&mut state, n);
        let top = (1 << 21) - 1;
        let mut cands: Vec<Candidate> = (0..5000)
            .map(|_| Candidate {
                tri: [next(40), next(40), next(40)].map(|v| if v == 39 { top } else { v }),
                confidence: next(1000) as f32 / 1000.0,
            })
            .collect();
        cands.push(Candidate {
            tri: [3, 3, 7],
            confidence: 0.9,
        });
        let (small, wide) = (merge::<u64>(&cands), merge::<u128>(&cands));
        assert_eq!(small, wide);
        assert!(small
            .triangles
            .iter()
            .any(|t| t.key[2] == top && t.votes > 1));
        assert!(small.dropped > 0);
        assert_eq!(TriangleSoup::from_candidates(&cands), wide);
    }

    /// Merging each point's copies changes no soup (whole, or split into confident and second
    /// chance), and leaves one copy per point and triangle.
    #[test]
    fn per_point_merge_keeps_every_soup() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = |n: u32| xorshift(&mut state, n);
        let mut cands = Vec::new();
        for p in 0..300u32 {
            for _ in 0..next(30) {
                let (u, v) = (next(4), next(4));
                let confidence = match next(50) {
                    0 => f32::NAN,
                    x => x as f32 / 50.0,
                };
                cands.push(Candidate {
                    tri: [p, p + 1 + u, if v == 0 { p } else { p + 1 + v }],
                    confidence,
                });
            }
        }
        let merged = merge_per_point(cands.clone());
        assert!(
            merged.len() * 4 < cands.len() * 3,
            "{} of {}",
            merged.len(),
            cands.len()
        );
        assert_eq!(
            TriangleSoup::from_candidates(&merged),
            TriangleSoup::from_candidates(&cands)
        );
        for t in [0.3, 0.8] {
            assert_eq!(
                crate::mesh::assemble::split_soups(&merged, Some(t)),
                crate::mesh::assemble::split_soups(&cands, Some(t))
            );
        }
        let mut seen = std::collections::HashSet::new();
        for c in &merged {
            let mut k = c.tri;
            k.sort_unstable();
            if k[0] == k[1] || k[1] == k[2] {
                continue;
            }
            assert!(
                seen.insert((c.tri[0], k)),
                "two copies of {k:?} from {}",
                c.tri[0]
            );
        }
    }
}
