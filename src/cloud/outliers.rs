//! Far outliers: points so far from the rest of the cloud (a stray return, a bad GPS fix, a
//! 0/0/0 sentinel beside georeferenced data) that the bounding box they make would wreck the
//! geometry checks, the normalised frame and the tile grid. "Far" is measured against a box
//! that one outlier cannot move: per-axis 1 % and 99 % quantiles of a deterministic sample of
//! the cloud; a point is far when it lies more than [`FAR_FACTOR`] times that box's diagonal
//! outside it. Far outliers are refused with their count and first index, or, with
//! `--drop-outliers`, left out of meshing (they are still written, unused, like NaN points).

use crate::cloud::Bbox;

/// How many robust diagonals outside the robust box a point must lie to be a far outlier:
/// generous enough that scans with long-range returns (a window, a corridor) keep them.
pub const FAR_FACTOR: f64 = 100.0;
/// Quantile cut per axis and side of the robust box.
const QUANTILE: f64 = 0.01;
/// Points a sample keeps at most.
const SAMPLE_CAP: usize = 1 << 16;

/// A deterministic sample of a stream of points: every `stride`-th point, the stride doubling
/// (and every other kept point dropped) whenever the sample is full.
#[derive(Debug, Clone)]
pub struct StreamSample {
    points: Vec<[f64; 3]>,
    stride: u64,
    seen: u64,
}

impl Default for StreamSample {
    fn default() -> Self {
        StreamSample {
            points: Vec::new(),
            stride: 1,
            seen: 0,
        }
    }
}

impl StreamSample {
    pub fn push(&mut self, p: &[f64; 3]) {
        if self.seen.is_multiple_of(self.stride) {
            if self.points.len() == SAMPLE_CAP {
                let mut i = 0;
                self.points.retain(|_| {
                    i += 1;
                    i % 2 == 1
                });
                self.stride *= 2;
            }
            if self.seen.is_multiple_of(self.stride) {
                self.points.push(*p);
            }
        }
        self.seen += 1;
    }

    /// The far-outlier limit of the sampled cloud (see [`FarLimit::of`]).
    pub fn far_limit(mut self) -> Option<FarLimit> {
        FarLimit::of(&mut self.points)
    }
}

/// Everything within this box is not a far outlier.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FarLimit {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl FarLimit {
    /// The limit of a cloud from (a sample of) its finite points; `None` when the robust box
    /// is a single point (then nothing can be measured against it) or there are too few.
    pub fn of(points: &mut [[f64; 3]]) -> Option<FarLimit> {
        if points.len() < 2 {
            return None;
        }
        let lo_i = ((points.len() - 1) as f64 * QUANTILE).floor() as usize;
        let hi_i = ((points.len() - 1) as f64 * (1.0 - QUANTILE)).ceil() as usize;
        let quantile = |points: &mut [[f64; 3]], i: usize, k: usize| {
            points
                .select_nth_unstable_by(i, |a, b| a[k].total_cmp(&b[k]))
                .1[k]
        };
        let lo: [f64; 3] = std::array::from_fn(|k| quantile(points, lo_i, k));
        let hi: [f64; 3] = std::array::from_fn(|k| quantile(points, hi_i, k));
        let diagonal = (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f64>().sqrt();
        if !(diagonal > 0.0 && diagonal.is_finite()) {
            return None;
        }
        let margin = FAR_FACTOR * diagonal;
        Some(FarLimit {
            min: std::array::from_fn(|k| lo[k] - margin),
            max: std::array::from_fn(|k| hi[k] + margin),
        })
    }

    pub fn is_far(&self, p: &[f64; 3]) -> bool {
        (0..3).any(|k| p[k] < self.min[k] || p[k] > self.max[k])
    }

    /// Whether a bounding box lies within the limit (then no point in it is far).
    pub fn contains(&self, b: &Bbox) -> bool {
        (0..3).all(|k| b.min[k] >= self.min[k] && b.max[k] <= self.max[k])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize) -> Vec<[f64; 3]> {
        (0..n * n)
            .map(|i| [(i % n) as f64, (i / n) as f64, 0.1 * ((i % 7) as f64)])
            .collect()
    }

    #[test]
    fn one_far_point_cannot_move_the_limit() {
        let mut pts = grid(40);
        let clean = FarLimit::of(&mut pts.clone()).unwrap();
        pts.push([4e8, 0.0, 0.0]);
        let with = FarLimit::of(&mut pts).unwrap();
        assert!(with.is_far(&[4e8, 0.0, 0.0]));
        assert!(!with.is_far(&[39.0, 39.0, 0.6]));
        // the limit hardly moves (the far point would have stretched it a million times)
        for k in 0..3 {
            let size = clean.max[k] - clean.min[k];
            assert!((with.max[k] - clean.max[k]).abs() < 0.02 * size, "axis {k}");
            assert!((with.min[k] - clean.min[k]).abs() < 0.02 * size, "axis {k}");
        }
    }

    #[test]
    fn long_range_returns_are_not_far() {
        let mut pts = grid(40);
        // a few points 50 object sizes away (a window's view): kept
        pts.extend((0..5).map(|i| [2000.0 + i as f64, 0.0, 0.0]));
        let lim = FarLimit::of(&mut pts).unwrap();
        assert!(!lim.is_far(&[2004.0, 0.0, 0.0]));
    }

    #[test]
    fn sample_is_bounded_and_spread_over_the_stream() {
        let mut s = StreamSample::default();
        for i in 0..1_000_000u64 {
            s.push(&[i as f64, 0.0, 0.0]);
        }
        assert!(s.points.len() <= SAMPLE_CAP);
        assert!(s.points.len() > SAMPLE_CAP / 4);
        let last = s.points.last().unwrap()[0];
        assert!(last > 900_000.0, "the end of the stream is sampled: {last}");
    }
}
