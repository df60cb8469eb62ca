//! Topology helpers: edge keys, a fast hasher for integer keys, and fan counting at a vertex.

use std::collections::{HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};

/// Undirected edge key: (min << 32) | max.
#[inline]
pub(crate) fn ekey(a: u32, b: u32) -> u64 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    ((lo as u64) << 32) | hi as u64
}

/// Multiply-rotate hasher for integer keys (FxHash style) with a final mix.
#[derive(Default, Clone, Copy)]
pub(crate) struct FxHasher {
    hash: u64,
}

const K: u64 = 0x517c_c1b7_2722_0a95;

impl Hasher for FxHasher {
    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.hash = (self.hash.rotate_left(5) ^ b as u64).wrapping_mul(K);
        }
    }
    #[inline]
    fn write_u64(&mut self, i: u64) {
        self.hash = (self.hash.rotate_left(5) ^ i).wrapping_mul(K);
    }
    #[inline]
    fn write_u32(&mut self, i: u32) {
        self.write_u64(i as u64);
    }
    #[inline]
    fn write_usize(&mut self, i: usize) {
        self.write_u64(i as u64);
    }
    #[inline]
    fn finish(&self) -> u64 {
        let h = self.hash;
        h ^ (h >> 31)
    }
}

pub(crate) type FxMap<K, V> = HashMap<K, V, BuildHasherDefault<FxHasher>>;
pub(crate) type FxSet<K> = HashSet<K, BuildHasherDefault<FxHasher>>;

pub(crate) fn fx_map_with_capacity<K, V>(n: usize) -> FxMap<K, V> {
    HashMap::with_capacity_and_hasher(n, BuildHasherDefault::default())
}

/// Fans at one vertex from its link edges (for each incident face, the edge opposite the
/// vertex). Returns `(number_of_fans, max_multiplicity)` where the multiplicity of a link
/// vertex `w` is the number of incident faces on edge `(v, w)` (> 2 means a non-manifold edge).
/// `comp[i]` receives the fan id (0..fans) of link edge `i`.
pub(crate) fn fans(
    link: &[[u32; 2]],
    comp: &mut Vec<u32>,
    scratch: &mut Vec<u32>,
) -> (usize, usize) {
    comp.clear();
    if link.is_empty() {
        return (0, 0);
    }
    scratch.clear();
    for e in link {
        scratch.push(e[0]);
        scratch.push(e[1]);
    }
    scratch.sort_unstable();
    let mut max_mult = 0usize;
    let mut run = 0usize;
    for i in 0..scratch.len() {
        if i > 0 && scratch[i] == scratch[i - 1] {
            run += 1;
        } else {
            run = 1;
        }
        max_mult = max_mult.max(run);
    }
    scratch.dedup();
    let n = scratch.len();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            let g = p[p[x as usize] as usize];
            p[x as usize] = g;
            x = g;
        }
        x
    }
    let idx = |s: &[u32], v: u32| s.binary_search(&v).unwrap_or(0) as u32;
    for e in link {
        let a = find(&mut parent, idx(scratch, e[0]));
        let b = find(&mut parent, idx(scratch, e[1]));
        if a != b {
            parent[a.max(b) as usize] = a.min(b);
        }
    }
    // compact root ids
    let mut root_id = vec![u32::MAX; n];
    let mut nf = 0u32;
    for e in link {
        let r = find(&mut parent, idx(scratch, e[0])) as usize;
        if root_id[r] == u32::MAX {
            root_id[r] = nf;
            nf += 1;
        }
        comp.push(root_id[r]);
    }
    (nf as usize, max_mult)
}

/// Disjoint-set forest over `n` elements.
#[derive(Clone)]
pub(crate) struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    pub(crate) fn new(n: usize) -> Self {
        Self {
            parent: (0..n as u32).collect(),
        }
    }
    /// Adds singletons up to `n` elements.
    pub(crate) fn grow(&mut self, n: usize) {
        let m = self.parent.len();
        self.parent.extend(m as u32..n.max(m) as u32);
    }
    pub(crate) fn len(&self) -> usize {
        self.parent.len()
    }
    pub(crate) fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let g = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = g;
            x = g;
        }
        x
    }
    pub(crate) fn union(&mut self, a: u32, b: u32) {
        let ra = self.find(a);
        let rb = self.find(b);
        if ra != rb {
            self.parent[ra.max(rb) as usize] = ra.min(rb);
        }
    }
}
