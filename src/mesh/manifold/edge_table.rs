//! The selection's edge table: the faces on each edge, looked up three times for every
//! triangle offered. Written here rather than taken from a hash-map crate because the greedy
//! loop is bound by the latency of these lookups, not by their count: the table lets the loop
//! prefetch the slots of the triangles it will offer next ([`EdgeTable::prefetch`]), which no
//! map's API allows, and each slot carries what the rules need of its first face (third vertex,
//! direction) so that the face itself need not be read.

use crate::mesh::topo::ekey;

/// One edge with one or two faces, in 16 bytes (four to a cache line). Only the first face
/// is kept: a second one makes the edge full, and the rules ask nothing of a full edge's
/// faces.
#[derive(Clone, Copy)]
#[repr(C, align(16))]
pub(super) struct EdgeSlot {
    /// The edge as the first face traverses it; `from == to`: an empty slot.
    from: u32,
    to: u32,
    /// The first face; `u32::MAX` once a second face came (the edge is full).
    first: u32,
    /// The vertex of the first face opposite the edge.
    pub(super) w: u32,
}

impl EdgeSlot {
    /// Faces on the edge (1 or 2).
    pub(super) fn n(&self) -> u8 {
        1 + (self.first == u32::MAX) as u8
    }

    /// The first face on the edge (meaningful while `n() == 1`).
    pub(super) fn first(&self) -> u32 {
        self.first
    }

    /// Whether the first face traverses the edge from `x` to `y` (the edge's two vertices).
    pub(super) fn first_runs(&self, x: u32, y: u32) -> bool {
        debug_assert!((self.from, self.to) == (x, y) || (self.from, self.to) == (y, x));
        self.from == x
    }

    #[inline]
    fn is(&self, x: u32, y: u32) -> bool {
        (self.from == x && self.to == y) || (self.from == y && self.to == x)
    }

    fn is_empty(&self) -> bool {
        self.from == self.to
    }
}

const EMPTY: EdgeSlot = EdgeSlot {
    from: 0,
    to: 0,
    first: u32::MAX,
    w: u32::MAX,
};

const _: () = assert!(std::mem::size_of::<EdgeSlot>() == 16);

/// Open addressing with linear probing over a power-of-two array, at most half full.
#[derive(Clone)]
pub(super) struct EdgeTable {
    slots: Vec<EdgeSlot>,
    /// `64 - log2(slots.len())`: the slot of a key is the top bits of its multiplied hash.
    shift: u32,
    len: usize,
}

/// Odd multiplier of Fibonacci hashing (2^64 / golden ratio).
const MUL: u64 = 0x9e37_79b9_7f4a_7c15;

impl EdgeTable {
    /// A table that holds `edges` edges without growing.
    pub(super) fn with_capacity(edges: usize) -> Self {
        let size = (edges.max(8) * 2).next_power_of_two();
        Self {
            slots: vec![EMPTY; size],
            shift: 64 - size.trailing_zeros(),
            len: 0,
        }
    }

    #[inline]
    fn home(&self, key: u64) -> usize {
        (key.wrapping_mul(MUL) >> self.shift) as usize
    }

    /// The slot of edge `(x, y)`, if a face was added on it.
    #[inline]
    pub(super) fn get(&self, x: u32, y: u32) -> Option<EdgeSlot> {
        let mask = self.slots.len() - 1;
        let mut i = self.home(ekey(x, y));
        loop {
            let s = &self.slots[i];
            if s.is(x, y) {
                return Some(*s);
            }
            if s.is_empty() {
                return None;
            }
            i = (i + 1) & mask;
        }
    }

    /// Records face `fid` = `(x, y, w)` (in its winding order) on its edge `(x, y)`, which
    /// has at most one face yet.
    pub(super) fn add(&mut self, x: u32, y: u32, w: u32, fid: u32) {
        debug_assert!(fid != u32::MAX && x != y);
        if (self.len + 1) * 2 > self.slots.len() {
            self.grow();
        }
        let mask = self.slots.len() - 1;
        let mut i = self.home(ekey(x, y));
        loop {
            let s = &mut self.slots[i];
            if s.is(x, y) {
                debug_assert!(s.n() == 1, "a third face on an edge");
                s.first = u32::MAX;
                return;
            }
            if s.is_empty() {
                *s = EdgeSlot {
                    from: x,
                    to: y,
                    first: fid,
                    w,
                };
                self.len += 1;
                return;
            }
            i = (i + 1) & mask;
        }
    }

    fn grow(&mut self) {
        let old = std::mem::take(&mut self.slots);
        let size = old.len() * 2;
        self.slots = vec![EMPTY; size];
        self.shift = 64 - size.trailing_zeros();
        let mask = size - 1;
        for s in old.into_iter().filter(|s| !s.is_empty()) {
            let mut i = self.home(ekey(s.from, s.to));
            while !self.slots[i].is_empty() {
                i = (i + 1) & mask;
            }
            self.slots[i] = s;
        }
    }

    /// Asks the CPU to fetch the home slot of edge `(x, y)` into the cache.
    #[inline]
    pub(super) fn prefetch(&self, x: u32, y: u32) {
        prefetch_item(&self.slots, self.home(ekey(x, y)));
    }
}

/// Asks the CPU to fetch `items[i]` into the cache (a hint: no effect on results; nothing
/// where `i` is out of range or the target has no prefetch instruction here).
#[inline]
pub(super) fn prefetch_item<T>(items: &[T], i: usize) {
    #[cfg(target_arch = "x86_64")]
    if let Some(item) = items.get(i) {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: a prefetch reads nothing architecturally and cannot fault; the address is
        // that of a live element anyway.
        unsafe { _mm_prefetch::<_MM_HINT_T0>((item as *const T).cast::<i8>()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (items, i);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every edge added is found, full after a second face and otherwise with its first
    /// face, that face's third vertex and direction, across growths, whichever order its two
    /// vertices are asked in; edges never added are not found.
    #[test]
    fn edges_are_found_with_their_first_face_across_growths() {
        let mut t = EdgeTable::with_capacity(4);
        let n = 5000u32;
        for v in 0..n {
            // face 2v on (v, v+1) forwards, face 2v+1 on (v+1, v) backwards
            t.add(v, v + 1, v + 7, 2 * v);
            if v % 3 == 0 {
                t.add(v + 1, v, v + 9, 2 * v + 1);
            }
        }
        assert_eq!(t.len, n as usize);
        for v in 0..n {
            let s = t.get(v + 1, v).expect("added edge");
            if v % 3 == 0 {
                assert_eq!(s.n(), 2, "full edge");
            } else {
                assert_eq!((s.n(), s.first(), s.w), (1, 2 * v, v + 7));
                assert!(s.first_runs(v, v + 1) && !s.first_runs(v + 1, v));
            }
            assert!(t.get(v, v + 2).is_none());
        }
    }
}
