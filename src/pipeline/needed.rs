//! Which points are run through the detector (`--detect all|needed`).
//!
//! Every triangle is predicted by up to three of its vertices, so detecting every point mostly
//! re-detects triangles a neighbour already found. With [`DetectScope::Needed`]:
//!
//! 1. a greedy independent set of the [`RING`]-nearest-neighbour graph (in centre order) of the
//!    points not yet settled is detected;
//! 2. a point whose *fan* is closed by the confident triangles found so far (their edges
//!    opposite the point form one cycle, every link vertex on exactly two of them) is settled
//!    without detection: the closed fan counts as its own prediction (same triangles, same
//!    confidences), so the soup's votes stay what a full run would give where the detector
//!    agrees;
//! 3. steps 1 and 2 repeat [`ROUNDS`] times; the points still open are then all detected.
//!
//! Skipped points contribute no second-chance (below-threshold) cells; their fans are closed
//! by confident triangles, which is where second-chance cells are not needed.

use super::MeshError;
use crate::detect::{candidates, Detector};
use crate::knn::KnnIndex;
use crate::mesh::Candidate;
use crate::progress::{Cancel, StageTimes};
use rayon::prelude::*;
use std::time::Instant;

/// Neighbours that define the independent sets: about one ring of a surface sample.
pub const RING: usize = 6;
/// Rounds of (independent set, closed fans) before the points still open are all detected.
pub const ROUNDS: usize = 3;

/// Which points' patches go through the detector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DetectScope {
    /// Every usable point (the reference).
    All,
    /// Only points whose fan is not already closed by confident triangles (module docs): the
    /// default since the v2 model, whose confident triangles close most fans (F1 within 0.1 %
    /// of `All` on every benchmark kind: bench/results/detect-needed.md).
    #[default]
    Needed,
}

/// Candidates of a set of centres and how they were obtained.
#[derive(Debug, Default)]
pub struct CentreDetections {
    pub candidates: Vec<Candidate>,
    /// Centres run through the detector.
    pub detected: usize,
    /// Centres whose closed fan stood in for their detection.
    pub inferred: usize,
}

/// Detection settings shared by the in-memory pipeline and the tile engine.
#[derive(Clone)]
pub struct DetectRun<'a> {
    pub detector: &'a dyn Detector,
    /// Cells above this are candidates (the second-chance threshold when there is one).
    pub threshold: f32,
    /// Candidates at or above this are confident (they may close a fan).
    pub confident: f32,
    pub scope: DetectScope,
    pub batch_points: usize,
    /// Checked before each batch: a set flag ends the run with [`MeshError::Cancelled`].
    pub cancel: Option<Cancel>,
}

/// Detects `centres` (point indices of `index`) in batches; `done` is told how many centres
/// each batch settled. Times go to "knn" and "detect" ("knn" includes the ring queries).
pub fn detect_centres(
    index: &KnnIndex,
    centres: &[u32],
    run: &DetectRun,
    times: &mut StageTimes,
    done: &mut dyn FnMut(usize),
) -> Result<CentreDetections, MeshError> {
    let mut out = CentreDetections::default();
    if run.scope == DetectScope::All {
        detect_batches(index, centres, run, times, done, &mut out)?;
        return Ok(out);
    }
    let t = Instant::now();
    let rings = Rings::new(index, centres);
    times.add("knn", t.elapsed().as_secs_f64());
    let mut pending = centres.to_vec();
    for _ in 0..ROUNDS {
        if pending.is_empty() {
            break;
        }
        let chosen_mask = rings.independent_set(&pending);
        let (chosen, rest): (Vec<u32>, Vec<u32>) =
            pending.iter().partition(|&&c| chosen_mask[c as usize]);
        detect_batches(index, &chosen, run, times, done, &mut out)?;
        let t = Instant::now();
        let fans = closed_fans(&out.candidates, &rest, index.points_len(), run.confident);
        times.add("detect", t.elapsed().as_secs_f64());
        pending = rest
            .iter()
            .copied()
            .filter(|c| !fans.closed[*c as usize])
            .collect();
        out.inferred += rest.len() - pending.len();
        done(rest.len() - pending.len());
        out.candidates.extend(fans.inferred);
    }
    detect_batches(index, &pending, run, times, done, &mut out)?;
    Ok(out)
}

fn detect_batches(
    index: &KnnIndex,
    centres: &[u32],
    run: &DetectRun,
    times: &mut StageTimes,
    done: &mut dyn FnMut(usize),
    out: &mut CentreDetections,
) -> Result<(), MeshError> {
    for batch in centres.chunks(run.batch_points.max(1)) {
        if run.cancel.as_ref().is_some_and(Cancel::is_cancelled) {
            return Err(MeshError::Cancelled);
        }
        let t = Instant::now();
        let patches = index.patches(batch)?;
        times.add("knn", t.elapsed().as_secs_f64());
        let t = Instant::now();
        let found = candidates(run.detector, &patches, run.threshold)?;
        let mut found = crate::mesh::soup::merge_per_point(found);
        times.add("detect", t.elapsed().as_secs_f64());
        out.candidates.append(&mut found);
        out.detected += patches.len();
        done(batch.len());
    }
    Ok(())
}

/// The [`RING`] nearest neighbours of every centre.
pub struct Rings {
    /// Position of each point in `centres` (`u32::MAX`: not a centre).
    pos: Vec<u32>,
    rings: Vec<[u32; RING]>,
}

impl Rings {
    pub fn new(index: &KnnIndex, centres: &[u32]) -> Rings {
        let mut pos = vec![u32::MAX; index.points_len()];
        centres
            .iter()
            .enumerate()
            .for_each(|(i, &c)| pos[c as usize] = i as u32);
        let rings = centres
            .par_iter()
            .with_min_len(256)
            .map_init(Vec::new, |nb, &c| {
                index.nearest_into(c, RING, nb);
                let mut r = [u32::MAX; RING];
                r.iter_mut().zip(nb.iter()).for_each(|(r, n)| *r = n.1);
                r
            })
            .collect();
        Rings { pos, rings }
    }

    /// A greedy independent set of the ring graph (edges both ways) among `active`, in their
    /// order: one is chosen unless a chosen one has it in its ring or it has a chosen one in
    /// its own. Returned as a mask over the points.
    pub fn independent_set(&self, active: &[u32]) -> Vec<bool> {
        // 0 free, 1 chosen, 2 blocked by a chosen neighbour
        let mut state = vec![0u8; self.pos.len()];
        for &c in active {
            if state[c as usize] != 0 {
                continue;
            }
            let ring = self.rings[self.pos[c as usize] as usize];
            let ring = ring.iter().filter(|&&q| q != u32::MAX);
            if ring.clone().any(|&q| state[q as usize] == 1) {
                state[c as usize] = 2;
                continue;
            }
            state[c as usize] = 1;
            for &q in ring {
                if state[q as usize] == 0 {
                    state[q as usize] = 2;
                }
            }
        }
        state.iter().map(|&s| s == 1).collect()
    }
}

/// Fans closed by the confident candidates: a mask over points and, for each closed centre,
/// its fan as that centre's own candidates.
pub struct ClosedFans {
    pub closed: Vec<bool>,
    pub inferred: Vec<Candidate>,
}

/// Which of `centres` have a closed fan among the candidates with confidence >= `confident`.
pub fn closed_fans(
    cands: &[Candidate],
    centres: &[u32],
    n_points: usize,
    confident: f32,
) -> ClosedFans {
    let mut wanted = vec![false; n_points];
    centres.iter().for_each(|&c| wanted[c as usize] = true);
    // distinct confident triangles, best confidence each
    let mut tris: Vec<([u32; 3], f32)> = cands
        .iter()
        .filter(|c| c.confidence >= confident)
        .filter_map(|c| {
            let mut k = c.tri;
            k.sort_unstable();
            (k[0] != k[1] && k[1] != k[2]).then_some((k, c.confidence))
        })
        .collect();
    tris.par_sort_unstable_by(|a, b| a.0.cmp(&b.0).then(b.1.total_cmp(&a.1)));
    tris.dedup_by(|a, b| a.0 == b.0);
    // (centre, link edge, confidence) for every wanted vertex of every triangle
    let mut links: Vec<(u32, [u32; 2], f32)> = Vec::new();
    for &(k, conf) in &tris {
        for j in 0..3 {
            if wanted[k[j] as usize] {
                links.push((k[j], [k[(j + 1) % 3], k[(j + 2) % 3]], conf));
            }
        }
    }
    links.par_sort_unstable_by_key(|l| l.0);
    let mut out = ClosedFans {
        closed: vec![false; n_points],
        inferred: Vec::new(),
    };
    for fan in links.chunk_by(|a, b| a.0 == b.0) {
        let edges: Vec<[u32; 2]> = fan.iter().map(|l| l.1).collect();
        if is_single_cycle(&edges) {
            let c = fan[0].0;
            out.closed[c as usize] = true;
            out.inferred.extend(fan.iter().map(|l| Candidate {
                tri: [c, l.1[0], l.1[1]],
                confidence: l.2,
            }));
        }
    }
    out
}

/// Whether the edges form exactly one cycle of at least three vertices, each on two edges.
pub fn is_single_cycle(edges: &[[u32; 2]]) -> bool {
    if edges.len() < 3 {
        return false;
    }
    let mut ends: Vec<(u32, usize)> = edges
        .iter()
        .enumerate()
        .flat_map(|(i, e)| [(e[0], i), (e[1], i)])
        .collect();
    ends.sort_unstable();
    // every vertex on exactly two edges
    let groups: Vec<&[(u32, usize)]> = ends.chunk_by(|a, b| a.0 == b.0).collect();
    if groups.iter().any(|g| g.len() != 2) {
        return false;
    }
    // walk from edge 0; a single cycle visits every edge before it returns
    let other = |v: u32, from: usize| -> usize {
        let g = groups[groups.partition_point(|g| g[0].0 < v)];
        if g[0].1 == from {
            g[1].1
        } else {
            g[0].1
        }
    };
    let (start, mut v, mut e) = (edges[0][0], edges[0][1], 0usize);
    let mut steps = 1;
    while v != start {
        e = other(v, e);
        let [a, b] = edges[e];
        v = if a == v { b } else { a };
        steps += 1;
        if steps > edges.len() {
            return false;
        }
    }
    steps == edges.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cycles() {
        assert!(is_single_cycle(&[[1, 2], [2, 3], [3, 1]]));
        assert!(is_single_cycle(&[[1, 2], [3, 4], [2, 3], [4, 1]]));
        // open chain: 1 and 4 on one edge each
        assert!(!is_single_cycle(&[[1, 2], [2, 3], [3, 4]]));
        // two triangles: every vertex on two edges, but two cycles
        assert!(!is_single_cycle(&[
            [1, 2],
            [2, 3],
            [3, 1],
            [4, 5],
            [5, 6],
            [6, 4]
        ]));
        // a vertex on three edges
        assert!(!is_single_cycle(&[[1, 2], [2, 3], [3, 1], [1, 4], [4, 2]]));
        assert!(!is_single_cycle(&[[1, 2], [2, 1]]));
    }

    #[test]
    fn closed_fan_becomes_the_centres_candidates() {
        // centre 0 with a closed hexagon fan 1..6; centre 7 with an open fan (two triangles)
        let mut cands: Vec<Candidate> = (0..6)
            .map(|i| Candidate {
                tri: [1 + i, 0, 1 + (i + 1) % 6],
                confidence: 0.9,
            })
            .collect();
        cands.push(Candidate {
            tri: [7, 1, 2],
            confidence: 0.95,
        });
        cands.push(Candidate {
            tri: [7, 2, 3],
            confidence: 0.95,
        });
        // a low-confidence triangle at 0 does not count
        cands.push(Candidate {
            tri: [0, 1, 4],
            confidence: 0.5,
        });
        let fans = closed_fans(&cands, &[0, 7], 8, 0.8);
        assert!(fans.closed[0] && !fans.closed[7]);
        assert_eq!(fans.inferred.len(), 6);
        assert!(fans
            .inferred
            .iter()
            .all(|c| c.tri[0] == 0 && c.confidence == 0.9));
        // the same fan with a confident extra triangle is not closed
        cands.last_mut().unwrap().confidence = 0.85;
        assert!(!closed_fans(&cands, &[0], 8, 0.8).closed[0]);
    }
}
