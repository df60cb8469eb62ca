//! An edge index of a growing face list: how many faces lie on each edge and the
//! edge-connected components of the faces, kept up to date as faces are appended, so the
//! completion rounds (each adding faces to a mesh of hundreds of thousands) do not sort every
//! edge of the mesh again for each question.

use super::topo::{ekey, fx_map_with_capacity, FxMap, UnionFind};

/// One edge: faces on it (every face listed, valid or not) and the first face on it whose
/// vertices are all in range (`u32::MAX`: none).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct EdgeFaces {
    n: u32,
    first_valid: u32,
}

/// The edges of `faces[..len]` for a face list that only grows (windings may flip: they do not
/// change edges); after faces are removed or replaced, [`FaceEdges::rebuild`].
#[derive(Clone)]
pub struct FaceEdges {
    n_vertices: usize,
    len: usize,
    edges: FxMap<u64, EdgeFaces>,
    /// Faces joined across shared edges (valid faces only); each root is the smallest face of
    /// its component.
    components: UnionFind,
}

impl FaceEdges {
    pub fn new(n_vertices: usize, faces: &[[u32; 3]]) -> Self {
        let mut e = FaceEdges {
            n_vertices,
            len: 0,
            edges: fx_map_with_capacity(faces.len() * 3 / 2 + 16),
            components: UnionFind::new(0),
        };
        e.append(faces);
        e
    }

    /// Indexes the faces appended since the last call (`faces[..self.len()]` must be the
    /// faces indexed, windings aside).
    pub fn append(&mut self, faces: &[[u32; 3]]) {
        debug_assert!(faces.len() >= self.len);
        self.components.grow(faces.len());
        for (f, t) in faces.iter().enumerate().skip(self.len) {
            let valid = t.iter().all(|&v| (v as usize) < self.n_vertices);
            for i in 0..3 {
                let e = self
                    .edges
                    .entry(ekey(t[i], t[(i + 1) % 3]))
                    .or_insert(EdgeFaces {
                        n: 0,
                        first_valid: u32::MAX,
                    });
                e.n += 1;
                if valid {
                    if e.first_valid == u32::MAX {
                        e.first_valid = f as u32;
                    } else {
                        self.components.union(e.first_valid, f as u32);
                    }
                }
            }
        }
        self.len = faces.len();
    }

    /// Indexes `faces` from scratch (after removals), in the map's allocation: a new index
    /// beside the old one would hold two maps of a seam batch's edges at once.
    pub fn rebuild(&mut self, faces: &[[u32; 3]]) {
        self.edges.clear();
        self.components = UnionFind::new(0);
        self.len = 0;
        self.append(faces);
    }

    /// Whether an edge of the indexed faces has more than two faces.
    pub fn has_crowded_edge(&self) -> bool {
        self.edges.values().any(|e| e.n > 2)
    }

    /// Faces indexed.
    pub fn len(&self) -> usize {
        self.len
    }

    /// The edge-connected components of the valid faces (a copy the caller may join further):
    /// `find(f)` is the smallest face of `f`'s component.
    pub fn components(&self) -> UnionFind {
        self.components.clone()
    }

    /// `true` for every vertex that has no face or an edge with a single face (see
    /// [`super::extend::open_vertices`]).
    pub fn open_vertices(&self, faces: &[[u32; 3]]) -> Vec<bool> {
        let mut open = vec![true; self.n_vertices];
        for t in &faces[..self.len] {
            for &v in t {
                if let Some(o) = open.get_mut(v as usize) {
                    *o = false;
                }
            }
        }
        for k in self.boundary_edges() {
            for v in [(k >> 32) as usize, k as u32 as usize] {
                if let Some(o) = open.get_mut(v) {
                    *o = true;
                }
            }
        }
        open
    }

    /// Edges with exactly one face (unordered).
    pub fn boundary_edges(&self) -> impl Iterator<Item = u64> + '_ {
        self.edges.iter().filter(|(_, e)| e.n == 1).map(|(&k, _)| k)
    }

    /// Number of edges with exactly one face.
    pub fn boundary_edge_count(&self) -> usize {
        self.boundary_edges().count()
    }
}

#[cfg(test)]
mod tests {
    use super::super::extend::open_vertices;
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The edge-connected components by sorting every edge (what the index replaces).
    fn sorted_components(nv: usize, faces: &[[u32; 3]]) -> Vec<u32> {
        let valid = |t: &[u32; 3]| t.iter().all(|&v| (v as usize) < nv);
        let mut edges: Vec<(u64, u32)> = faces
            .iter()
            .enumerate()
            .filter(|(_, t)| valid(t))
            .flat_map(|(f, t)| (0..3).map(move |i| (ekey(t[i], t[(i + 1) % 3]), f as u32)))
            .collect();
        edges.sort_unstable();
        let mut uf = UnionFind::new(faces.len());
        for w in edges.windows(2) {
            if w[0].0 == w[1].0 {
                uf.union(w[0].1, w[1].1);
            }
        }
        (0..faces.len() as u32).map(|f| uf.find(f)).collect()
    }

    /// After a random sequence of appends, flips and removals (followed by a rebuild), the
    /// index agrees with a full rebuild and with the sorted-edge answers: components (the
    /// same smallest-face roots), open vertices and boundary edges.
    #[test]
    fn incremental_index_agrees_with_a_full_rebuild() {
        let nv = 60;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let mut faces: Vec<[u32; 3]> = Vec::new();
        let mut index = FaceEdges::new(nv, &faces);
        let (mut removals, mut merged) = (0, 0);
        for step in 0..400 {
            match rng.random_range(0..10) {
                0 if !faces.is_empty() => {
                    let keep = rng.random_range(0..faces.len());
                    faces.remove(keep);
                    index.rebuild(&faces);
                    removals += 1;
                }
                1 if !faces.is_empty() => {
                    let f = rng.random_range(0..faces.len());
                    faces[f].swap(1, 2);
                }
                _ => {
                    for _ in 0..rng.random_range(1..4) {
                        // an out-of-range vertex now and then (such faces join nothing)
                        let hi = if rng.random_range(0..20) == 0 {
                            nv + 3
                        } else {
                            nv
                        };
                        let t = [0, 1, 2].map(|_| rng.random_range(0..hi) as u32);
                        faces.push(t);
                    }
                    index.append(&faces);
                }
            }
            let fresh = FaceEdges::new(nv, &faces);
            let mut uf = index.components();
            let roots: Vec<u32> = (0..faces.len() as u32).map(|f| uf.find(f)).collect();
            assert_eq!(roots, sorted_components(nv, &faces), "step {step}");
            merged += roots
                .iter()
                .enumerate()
                .filter(|(f, &r)| r as usize != *f)
                .count();
            assert_eq!(index.open_vertices(&faces), open_vertices(nv, &faces));
            let mut b1: Vec<u64> = index.boundary_edges().collect();
            let mut b2: Vec<u64> = fresh.boundary_edges().collect();
            b1.sort_unstable();
            b2.sort_unstable();
            assert_eq!(b1, b2, "step {step}");
            assert_eq!(index.len(), faces.len());
        }
        assert!(removals > 10 && merged > 100, "{removals} {merged}");
    }
}
