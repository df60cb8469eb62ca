//! Winding fragments of a tiled run. A tile winds each of its components on its own; when a
//! later tile connects two fragments whose windings disagree, the disagreement is recorded
//! here (a union-find with parity) instead of being refused, so the selection never leaves a
//! crack for the sake of winding. The final mesh applies one flip per fragment: consistent
//! windings everywhere, each closed component turned outwards (positive signed volume).

use crate::mesh::topo::{ekey, fx_map_with_capacity, FxMap, FxSet};

/// One change to [`Fragments`], as logged for `--resume` (replaying the log of a tile gives
/// the same state, bit for bit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FragOp {
    Add,
    Union(u32, u32, bool),
    Volume(u32, f64),
}

/// Union-find over fragments with orientation parity and signed volume per fragment.
#[derive(Debug, Clone, Default)]
pub struct Fragments {
    /// Changes since [`Fragments::take_log`] was last called.
    log: Vec<FragOp>,
    parent: Vec<u32>,
    /// Parity to the parent: the fragment's stored windings are flipped relative to it.
    par: Vec<bool>,
    /// Signed volume (times 6) of the fragment's faces in their stored windings.
    vol: Vec<f64>,
    /// Windings that contradicted an earlier union (a non-orientable join; expected 0).
    pub conflicts: usize,
}

impl Fragments {
    pub fn len(&self) -> usize {
        self.parent.len()
    }

    pub fn is_empty(&self) -> bool {
        self.parent.is_empty()
    }

    /// The union-find without its log: parent, parity to the parent and signed volume of
    /// every fragment (what a sweep snapshot saves; see `sweep_state`).
    pub fn parts(&self) -> (&[u32], &[bool], &[f64]) {
        (&self.parent, &self.par, &self.vol)
    }

    /// The union-find of [`Fragments::parts`], `None` when a parent is out of range.
    pub fn from_parts(
        parent: Vec<u32>,
        par: Vec<bool>,
        vol: Vec<f64>,
        conflicts: usize,
    ) -> Option<Fragments> {
        let n = parent.len();
        let in_range = parent.iter().all(|&p| (p as usize) < n);
        (in_range && par.len() == n && vol.len() == n).then_some(Fragments {
            log: Vec::new(),
            parent,
            par,
            vol,
            conflicts,
        })
    }

    /// A new fragment.
    pub fn add(&mut self) -> u32 {
        self.log.push(FragOp::Add);
        let id = self.parent.len() as u32;
        self.parent.push(id);
        self.par.push(false);
        self.vol.push(0.0);
        id
    }

    /// Adds a face (stored winding) to fragment `f`'s signed volume.
    pub fn add_volume(&mut self, f: u32, p: [[f64; 3]; 3]) {
        let [a, b, c] = p;
        let det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
            + a[2] * (b[0] * c[1] - b[1] * c[0]);
        if det.is_finite() {
            self.add_det(f, det);
        }
    }

    fn add_det(&mut self, f: u32, det: f64) {
        self.log.push(FragOp::Volume(f, det));
        self.vol[f as usize] += det;
    }

    /// The changes since the last call.
    pub fn take_log(&mut self) -> Vec<FragOp> {
        std::mem::take(&mut self.log)
    }

    /// Applies logged changes (out of range ones are ignored: a corrupt log cannot panic).
    pub fn replay(&mut self, ops: &[FragOp]) {
        for &op in ops {
            let n = self.len() as u32;
            match op {
                FragOp::Add => {
                    self.add();
                }
                FragOp::Union(a, b, flip) if a < n && b < n => self.union(a, b, flip),
                FragOp::Volume(f, det) if f < n => self.add_det(f, det),
                _ => {}
            }
        }
    }

    /// Root and parity to the root (path halving keeps it near-constant).
    pub fn find(&mut self, f: u32) -> (u32, bool) {
        let mut x = f;
        let mut p = false;
        while self.parent[x as usize] != x {
            let up = self.parent[x as usize];
            let gp = self.parent[up as usize];
            // point x at its grandparent, folding the parities
            let pxu = self.par[x as usize];
            let pug = self.par[up as usize];
            self.parent[x as usize] = gp;
            self.par[x as usize] = pxu ^ pug;
            p ^= pxu ^ pug;
            x = gp;
            if self.parent[x as usize] == x {
                break;
            }
        }
        (x, p)
    }

    /// Records that fragment `a`'s stored windings equal `b`'s, flipped iff `flip`.
    pub fn union(&mut self, a: u32, b: u32, flip: bool) {
        self.log.push(FragOp::Union(a, b, flip));
        let (ra, pa) = self.find(a);
        let (rb, pb) = self.find(b);
        if ra == rb {
            if pa ^ pb != flip {
                self.conflicts += 1;
            }
            return;
        }
        self.parent[ra as usize] = rb;
        self.par[ra as usize] = pa ^ pb ^ flip;
    }

    /// Final flip of every fragment: the parity to its root, and the root turned so that its
    /// component's signed volume is not negative.
    pub fn final_flips(&mut self) -> Vec<bool> {
        let n = self.parent.len();
        let mut root_vol = vec![0.0f64; n];
        let rp: Vec<(u32, bool)> = (0..n as u32).map(|f| self.find(f)).collect();
        for (f, &(r, p)) in rp.iter().enumerate() {
            root_vol[r as usize] += if p { -self.vol[f] } else { self.vol[f] };
        }
        rp.iter()
            .map(|&(r, p)| p ^ (root_vol[r as usize] < 0.0))
            .collect()
    }

    /// Ties the fragments of faces that share an edge (hole fills join components): their
    /// windings agree when they traverse the edge in opposite directions. Returns the edges
    /// `(x, y)` whose tie contradicted earlier ones (each counted in `conflicts`).
    pub fn join_shared_edges(&mut self, faces: &[[u32; 3]], frag: &[u32]) -> Vec<(u32, u32)> {
        let mut first: FxMap<u64, (u32, bool)> = fx_map_with_capacity(faces.len() * 2);
        let mut contradicted = Vec::new();
        for (f, t) in faces.iter().enumerate() {
            for i in 0..3 {
                let (x, y) = (t[i], t[(i + 1) % 3]);
                match first.entry(ekey(x, y)) {
                    std::collections::hash_map::Entry::Vacant(e) => {
                        e.insert((f as u32, x < y));
                    }
                    std::collections::hash_map::Entry::Occupied(e) => {
                        let (g, fwd) = *e.get();
                        let (a, b) = (frag[f], frag[g as usize]);
                        let before = self.conflicts;
                        if a != b {
                            self.union(a, b, fwd == (x < y));
                        }
                        if self.conflicts > before {
                            contradicted.push((x, y));
                        }
                    }
                }
            }
        }
        contradicted
    }
}

/// The edges where joining `new` faces (a fragment each) to `kept` ones would record a winding
/// conflict, each kept face wound as its root `root` is and one fragment per root (the faces
/// of a root are wound consistently): each closes an odd cycle of windings, a patch no flip
/// makes orientable. The parity of a cycle does not depend on how each new face is wound, so
/// `new` may be wound either way. Edges as `(x, y)` vertex pairs.
pub fn join_conflicts(kept: &[[u32; 3]], root: &[u32], new: &[[u32; 3]]) -> Vec<(u32, u32)> {
    let mut trial = Fragments::default();
    let mut of_root: FxMap<u32, u32> = fx_map_with_capacity(64);
    let mut frag: Vec<u32> = Vec::with_capacity(kept.len() + new.len());
    for &r in root.iter().take(kept.len()) {
        frag.push(*of_root.entry(r).or_insert_with(|| trial.add()));
    }
    for _ in new {
        frag.push(trial.add());
    }
    let faces: Vec<[u32; 3]> = kept.iter().chain(new).copied().collect();
    trial.join_shared_edges(&faces, &frag)
}

/// Winds the faces `faces[from..]` (hole fills) consistently with their already wound
/// neighbours; the faces before `from` keep their winding.
pub fn orient_added(faces: &mut [[u32; 3]], from: usize) {
    if from >= faces.len() {
        return;
    }
    let directed = |t: &[u32; 3], i: usize| (t[i], t[(i + 1) % 3]);
    // only the edges of the added faces are ever asked: the wound faces' other edges (most of
    // a tile) stay out of the map
    let asked: FxSet<u64> = faces[from..]
        .iter()
        .flat_map(|t| (0..3).map(move |i| directed(t, i)))
        .map(|(x, y)| ekey(x, y))
        .collect();
    let mut dir: FxMap<u64, bool> = fx_map_with_capacity(asked.len());
    let put = |dir: &mut FxMap<u64, bool>, t: &[u32; 3]| {
        for i in 0..3 {
            let (x, y) = directed(t, i);
            dir.insert(ekey(x, y), x < y);
        }
    };
    for t in &faces[..from] {
        for i in 0..3 {
            let (x, y) = directed(t, i);
            let k = ekey(x, y);
            if asked.contains(&k) {
                dir.insert(k, x < y);
            }
        }
    }
    let mut todo: Vec<usize> = (from..faces.len()).collect();
    loop {
        let before = todo.len();
        todo.retain(|&f| {
            let t = faces[f];
            for i in 0..3 {
                let (x, y) = directed(&t, i);
                if let Some(&fwd) = dir.get(&ekey(x, y)) {
                    // a neighbour traverses (x, y) as `fwd`; this face must go the other way
                    if fwd == (x < y) {
                        faces[f].swap(1, 2);
                    }
                    put(&mut dir, &faces[f]);
                    return false;
                }
            }
            true
        });
        if todo.is_empty() || todo.len() == before {
            break;
        }
    }
    for f in todo {
        put(&mut dir, &faces[f]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Added faces take the winding of the wound faces they touch, also through other added
    /// faces (the last added face touches only added ones), and wound faces keep theirs: a
    /// closed fan of six comes out with every edge traversed once each way.
    #[test]
    fn added_faces_follow_their_wound_neighbours() {
        // fan around vertex 0 over the rim 1..=6, wound (0, i, i+1)
        let fan: Vec<[u32; 3]> = (1..=6u32).map(|i| [0, i, i % 6 + 1]).collect();
        // faces 0..2 wound; the others added flipped or not, farthest first
        let mut faces = vec![fan[0], fan[1], fan[2], [0, 6, 5], fan[3], [0, 1, 6]];
        orient_added(&mut faces, 3);
        assert_eq!(&faces[..3], &fan[..3], "wound faces keep their winding");
        let mut directed: Vec<(u32, u32)> = faces
            .iter()
            .flat_map(|t| (0..3).map(move |i| (t[i], t[(i + 1) % 3])))
            .collect();
        directed.sort_unstable();
        let n = directed.len();
        directed.dedup();
        assert_eq!(directed.len(), n, "no edge traversed twice the same way");
        for &(x, y) in &directed {
            if x == 0 || y == 0 {
                assert!(
                    directed.contains(&(y, x)),
                    "spoke ({x}, {y}) used one way only"
                );
            }
        }
    }

    /// A strip of four triangles whose two end faces are kept, of one root, and the middle two
    /// new: the root ties the ends, so the strip is a cycle. Wound consistently it has no
    /// conflict, whatever the new faces' windings; with one end wound against the other (a
    /// Moebius band) it has one, and with the ends of two roots (no cycle) none.
    #[test]
    fn join_conflicts_are_the_odd_cycles() {
        // a strip of triangles 0..6 along a row of vertices: (0,1,2), (2,1,3), (2,3,4), (4,3,5)
        let strip = [[0, 1, 2], [2, 1, 3], [2, 3, 4], [4, 3, 5]];
        let kept = [strip[0], strip[3]];
        let new = [strip[1], strip[2]];
        assert!(join_conflicts(&kept, &[7, 7], &new).is_empty());
        let flipped_new = [[2, 3, 1], [4, 3, 2]];
        assert!(join_conflicts(&kept, &[7, 7], &flipped_new).is_empty());
        // the last kept face wound against the first although both are of root 7
        let twisted = [strip[0], [4, 5, 3]];
        assert_eq!(join_conflicts(&twisted, &[7, 7], &new).len(), 1);
        assert!(join_conflicts(&twisted, &[7, 8], &new).is_empty());
    }

    #[test]
    fn parity_composes_through_unions() {
        let mut fr = Fragments::default();
        let (a, b, c) = (fr.add(), fr.add(), fr.add());
        fr.union(a, b, true);
        fr.union(b, c, true);
        let (ra, pa) = fr.find(a);
        let (rc, pc) = fr.find(c);
        assert_eq!(ra, rc);
        assert!(!(pa ^ pc), "a = b flipped, b = c flipped => a = c");
        fr.union(a, c, true);
        assert_eq!(fr.conflicts, 1);
    }

    #[test]
    fn closed_component_turns_outwards() {
        // a tetrahedron wound inwards, split over two fragments of opposite stored windings
        let p = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let outward = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
        let mut fr = Fragments::default();
        let (a, b) = (fr.add(), fr.add());
        // fragment a holds faces 0, 1 wound inwards; b holds faces 2, 3 wound outwards
        for (i, f) in outward.iter().enumerate() {
            let (frag, t) = if i < 2 {
                (a, [f[0], f[2], f[1]])
            } else {
                (b, *f)
            };
            fr.add_volume(frag, t.map(|v| p[v]));
        }
        fr.union(a, b, true);
        let flips = fr.final_flips();
        assert_eq!(flips, vec![true, false]);
    }
}
