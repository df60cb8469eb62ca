//! Orientation components of the selected faces: a union-find over faces with parity, so a
//! face whose neighbours demand contradictory windings (a twist) can be refused in O(α).

/// Union-find over faces with orientation parity: a face's winding relative to its
/// component's is its stored winding flipped iff its parity to the root is 1.
#[derive(Clone)]
pub(super) struct WindingForest {
    parent: Vec<u32>,
    parity: Vec<bool>,
    /// Per root: 0 = no fixed face in the component, 1 + b = fixed faces present, each with
    /// parity `b` to the root (they must keep their stored winding).
    fixed: Vec<u8>,
}

impl WindingForest {
    pub(super) fn with_capacity(cap: usize) -> Self {
        Self {
            parent: Vec::with_capacity(cap),
            parity: Vec::with_capacity(cap),
            fixed: Vec::with_capacity(cap),
        }
    }

    /// Root and parity-to-root of face `f` (with path compression).
    pub(super) fn find(&mut self, f: u32) -> (u32, bool) {
        let mut path = f;
        let mut parity = false;
        while self.parent[path as usize] != path {
            parity ^= self.parity[path as usize];
            path = self.parent[path as usize];
        }
        let root = path;
        // compress
        let mut x = f;
        let mut px = parity;
        while self.parent[x as usize] != x {
            let next = self.parent[x as usize];
            let pn = px ^ self.parity[x as usize];
            self.parent[x as usize] = root;
            self.parity[x as usize] = px;
            x = next;
            px = pn;
        }
        (root, parity)
    }

    /// The fixed-face code of component `root` (see `fixed`).
    pub(super) fn fixed_code(&self, root: u32) -> u8 {
        self.fixed[root as usize]
    }

    /// Whether face `f` must be flipped to be wound like its component (and like the stored
    /// winding of the component's fixed faces, when it has some).
    pub(super) fn flip(&mut self, f: u32) -> bool {
        let (root, p) = self.find(f);
        match self.fixed[root as usize] {
            0 => p,
            x => p ^ (x == 2),
        }
    }

    /// Adds the next face, joining the components `joins` (root, parity of the new face to
    /// it); the merged component gets the fixed-face code `fixed_code`.
    pub(super) fn push(&mut self, joins: &[(u32, bool)], fixed_code: u8) {
        let fid = self.parent.len() as u32;
        self.fixed.push(0);
        match joins.split_first() {
            None => {
                self.fixed[fid as usize] = fixed_code;
                self.parent.push(fid);
                self.parity.push(false);
            }
            Some((&(r1, q1), rest)) => {
                self.fixed[r1 as usize] = fixed_code;
                self.parent.push(r1);
                self.parity.push(q1);
                for &(r2, q2) in rest {
                    self.parent[r2 as usize] = r1;
                    self.parity[r2 as usize] = q1 ^ q2;
                }
            }
        }
    }

    /// Hangs root `child` under root `root` with relative parity `parity`.
    pub(super) fn link_roots(&mut self, child: u32, root: u32, parity: bool) {
        self.parent[child as usize] = root;
        self.parity[child as usize] = parity;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Parities compose along the tree: joining two components through a new face fixes the
    /// relative winding of every face in them.
    #[test]
    fn parities_compose_through_joins() {
        let mut w = WindingForest::with_capacity(4);
        w.push(&[], 0); // face 0: its own component
        w.push(&[(0, true)], 0); // face 1: flipped relative to face 0
        w.push(&[], 0); // face 2: a second component
        let (r1, p1) = w.find(1);
        let (r2, p2) = w.find(2);
        // face 3 is wound like face 1 and like face 2, so face 2 ends up wound like face 1
        w.push(&[(r1, p1), (r2, p2)], 0);
        assert_eq!(w.find(3), (r1, p1));
        assert_eq!(w.find(2).0, r1, "the components merged");
        assert_eq!([0, 1, 2, 3].map(|f| w.flip(f)), [false, true, true, true]);
    }

    /// A component holding a fixed face flips so that the fixed face keeps its winding.
    #[test]
    fn fixed_code_pins_the_component_winding() {
        let mut w = WindingForest::with_capacity(2);
        w.push(&[], 0);
        // a fixed face flipped relative to the root: code 1 + 1
        w.push(&[(0, true)], 2);
        assert_eq!(w.fixed_code(0), 2);
        assert_eq!([w.flip(0), w.flip(1)], [true, false]);
    }
}
