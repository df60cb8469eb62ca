//! The fan state of one vertex during the greedy selection. A vertex's link (the edges
//! opposite it in its faces) must stay a disjoint union of paths or one single cycle; a path
//! is kept as its two end vertices, which is all a new face needs to know.

use smallvec::SmallVec;

/// The fans around one vertex, and the most votes among its faces, in 32 bytes and no
/// allocation for up to two fans: the selection reads three of these for every face offered.
#[derive(Default, Clone)]
pub(super) struct VertexFans {
    /// Open fans as (end, end) link vertices.
    pub(super) paths: SmallVec<[[u32; 2]; 2]>,
    /// One closed fan (the link is a cycle): the vertex takes no more faces.
    pub(super) closed: bool,
    /// Most votes among the faces at the vertex (drives the second-fan rule).
    pub(super) max_votes: u8,
}

/// How a new face with link edge (x, y) changes the fans at its vertex.
#[derive(Clone, Copy)]
pub(super) enum FanPlan {
    /// Starts a new fan.
    New(u32, u32),
    /// Extends the fan `path` at its end `old`, which becomes `new`.
    Extend { path: usize, old: u32, new: u32 },
    /// Joins fan `pa` (at its end `a`) and fan `pb` (at its end `b`) into one.
    Merge {
        pa: usize,
        a: u32,
        pb: usize,
        b: u32,
    },
    /// Joins the two ends of the only fan: it becomes closed.
    Close,
}

impl VertexFans {
    /// More than one open fan: the vertex is pinched.
    pub(super) fn is_pinched(&self) -> bool {
        self.paths.len() > 1
    }

    fn find_path(&self, x: u32) -> Option<usize> {
        self.paths.iter().position(|p| p[0] == x || p[1] == x)
    }

    /// The change a face with link edge (x, y) makes here, or `None` when it would break the
    /// link into something other than paths or one cycle. `dx`, `dy`: faces already on the
    /// edges to `x` and `y`; `second_fan_ok`: whether a face touching no fan may start another.
    pub(super) fn plan(
        &self,
        x: u32,
        y: u32,
        dx: u8,
        dy: u8,
        second_fan_ok: bool,
    ) -> Option<FanPlan> {
        if self.closed {
            return None;
        }
        match (dx, dy) {
            (0, 0) => (self.paths.is_empty() || second_fan_ok).then_some(FanPlan::New(x, y)),
            (1, 0) => self.find_path(x).map(|p| FanPlan::Extend {
                path: p,
                old: x,
                new: y,
            }),
            (0, 1) => self.find_path(y).map(|p| FanPlan::Extend {
                path: p,
                old: y,
                new: x,
            }),
            _ => {
                let pa = self.find_path(x)?;
                let pb = self.find_path(y)?;
                if pa == pb {
                    (self.paths.len() == 1).then_some(FanPlan::Close)
                } else {
                    Some(FanPlan::Merge { pa, a: x, pb, b: y })
                }
            }
        }
    }

    pub(super) fn apply(&mut self, plan: FanPlan) {
        match plan {
            FanPlan::New(x, y) => self.paths.push([x, y]),
            FanPlan::Extend { path, old, new } => {
                let p = &mut self.paths[path];
                if p[0] == old {
                    p[0] = new;
                } else {
                    p[1] = new;
                }
            }
            FanPlan::Merge { pa, a, pb, b } => {
                let qa = self.paths[pa];
                let qb = self.paths[pb];
                let oa = if qa[0] == a { qa[1] } else { qa[0] };
                let ob = if qb[0] == b { qb[1] } else { qb[0] };
                self.paths[pa] = [oa, ob];
                self.paths.swap_remove(pb);
            }
            FanPlan::Close => {
                self.paths.clear();
                self.closed = true;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The layout the selection relies on: one vertex's state fits half a cache line.
    #[test]
    fn vertex_state_is_32_bytes() {
        assert_eq!(std::mem::size_of::<VertexFans>(), 32);
    }

    /// Walks one vertex through the four plans: two fans, a merge, then a closing face.
    #[test]
    fn fans_grow_merge_and_close() {
        let mut v = VertexFans::default();
        let new = v.plan(1, 2, 0, 0, false).expect("first fan");
        v.apply(new);
        // a face touching no fan is refused unless a second fan is allowed
        assert!(v.plan(3, 4, 0, 0, false).is_none());
        let second = v.plan(3, 4, 0, 0, true).expect("second fan");
        v.apply(second);
        assert!(v.is_pinched());
        let extend = v
            .plan(2, 5, 1, 0, false)
            .expect("extends the first fan at 2");
        v.apply(extend);
        assert_eq!(v.paths.as_slice(), [[1, 5], [3, 4]]);
        let merge = v.plan(5, 3, 1, 1, false).expect("joins the fans");
        v.apply(merge);
        assert_eq!((v.paths.to_vec(), v.is_pinched()), (vec![[1, 4]], false));
        let close = v.plan(4, 1, 1, 1, false).expect("closes the only fan");
        v.apply(close);
        assert!(v.closed && v.paths.is_empty());
        assert!(
            v.plan(6, 7, 0, 0, true).is_none(),
            "a closed fan takes nothing"
        );
    }

    /// Both ends on one fan while another fan exists: closing would leave a second fan.
    #[test]
    fn closing_one_of_two_fans_is_refused() {
        let mut v = VertexFans::default();
        v.apply(FanPlan::New(1, 2));
        v.apply(FanPlan::New(3, 4));
        assert!(v.plan(2, 1, 1, 1, true).is_none());
    }
}
