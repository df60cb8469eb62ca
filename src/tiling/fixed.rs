//! The final faces kept for the selections of later tiles: of each finalised tile only the faces
//! a later tile can reach are kept (a band along its borders, see [`Fixed::add`]), and they are
//! released when no tile that could still reach them is unfinished.

use crate::mesh::topo::{fx_map_with_capacity, FxMap};
use bit_set::BitSet;

/// Final faces kept for the selections of later tiles.
#[derive(Default)]
pub struct Fixed {
    /// Kept faces per finalising tile (released when no later tile can reach them).
    pub faces: Vec<Vec<[u32; 3]>>,
    /// Winding fragment of each kept face, per tile.
    pub frags: Vec<Vec<u32>>,
    /// Vertex -> face codes (tile << 32 | index among the tile's kept faces).
    pub vfaces: FxMap<u32, Vec<u64>>,
    /// Vertex coordinates with the number of fixed faces using them.
    pub coords: FxMap<u32, ([f64; 3], u32)>,
    /// Faces held now.
    pub live: usize,
    /// Global vertices with a face that was not kept. A later tile reading the fixed faces at
    /// such a vertex would miss faces (see [`Fixed::missed`]; never expected).
    dropped: BitSet,
}

impl Fixed {
    /// Keeps the faces of `tile` that a later tile can reach and returns how many it dropped.
    ///
    /// A later tile reads the fixed faces at the vertices of its soup (the pending triangles,
    /// and the candidates of tiles not yet detected, which lie in their halo regions: what
    /// `may_be_soup` says of a vertex and its coordinates) and at their neighbours through
    /// fixed faces, and adds faces only at such vertices. So a face is kept when a vertex of
    /// it may be a soup vertex, shares a face of this tile with one, or has a face of an earlier
    /// tile that touches one; faces a later tile adds bring no new reach (their vertices are of
    /// its soup or neighbours of it). The rest lies deep inside the tile: the band kept is a
    /// few spacings wide along the tile's borders and the pending triangles.
    pub fn add(
        &mut self,
        tile: usize,
        faces: Vec<[u32; 3]>,
        frags: Vec<u32>,
        coord: impl Fn(u32) -> [f64; 3],
        may_be_soup: impl Fn(u32, &[f64; 3]) -> bool,
    ) -> usize {
        if self.faces.len() <= tile {
            self.faces.resize_with(tile + 1, Vec::new);
            self.frags.resize_with(tile + 1, Vec::new);
        }
        // per vertex of the tile's faces: may be a soup vertex, then: is within reach
        let mut soup: FxMap<u32, bool> = fx_map_with_capacity(faces.len());
        for &v in faces.iter().flatten() {
            soup.entry(v).or_insert_with(|| may_be_soup(v, &coord(v)));
        }
        let mut reach: FxMap<u32, ()> = fx_map_with_capacity(faces.len() / 4);
        for f in faces.iter().filter(|f| f.iter().any(|v| soup[v])) {
            f.iter().for_each(|&v| _ = reach.insert(v, ()));
        }
        let rest: Vec<u32> = soup
            .keys()
            .filter(|v| !reach.contains_key(v))
            .copied()
            .collect();
        for v in rest {
            let touches = |code: &u64| {
                self.face(*code).iter().any(|w| match soup.get(w) {
                    Some(&s) => s,
                    None => self.coords.get(w).is_none_or(|c| may_be_soup(*w, &c.0)),
                })
            };
            if self.vfaces.get(&v).into_iter().flatten().any(touches) {
                reach.insert(v, ());
            }
        }
        let mut kept = Vec::with_capacity(reach.len() * 2);
        let mut kept_frags = Vec::with_capacity(reach.len() * 2);
        for (f, fr) in faces.iter().zip(&frags) {
            if !f.iter().any(|v| reach.contains_key(v)) {
                f.iter().for_each(|&v| _ = self.dropped.insert(v as usize));
                continue;
            }
            let i = kept.len() as u64;
            for &v in f {
                self.vfaces
                    .entry(v)
                    .or_default()
                    .push(((tile as u64) << 32) | i);
                self.coords.entry(v).or_insert_with(|| (coord(v), 0)).1 += 1;
            }
            kept.push(*f);
            kept_frags.push(*fr);
        }
        self.live += kept.len();
        let dropped = faces.len() - kept.len();
        self.faces[tile] = kept;
        self.frags[tile] = kept_frags;
        dropped
    }

    /// How many of `verts` had a face that was not kept: a later tile reads the fixed faces
    /// there, so it would miss faces (the rule of [`Fixed::add`] broken; expected 0).
    pub fn missed(&self, verts: &[u32]) -> usize {
        verts
            .iter()
            .filter(|&&v| self.dropped.contains(v as usize))
            .count()
    }

    pub fn release(&mut self, tile: usize) {
        let faces = std::mem::take(&mut self.faces[tile]);
        self.frags[tile] = Vec::new();
        self.live -= faces.len();
        for f in &faces {
            for &v in f {
                if let Some(list) = self.vfaces.get_mut(&v) {
                    list.retain(|&x| (x >> 32) as usize != tile);
                    if list.is_empty() {
                        self.vfaces.remove(&v);
                    }
                }
                if let Some(c) = self.coords.get_mut(&v) {
                    c.1 -= 1;
                    if c.1 == 0 {
                        self.coords.remove(&v);
                    }
                }
            }
        }
    }

    pub fn face(&self, code: u64) -> [u32; 3] {
        self.faces[(code >> 32) as usize][(code & 0xffff_ffff) as usize]
    }

    pub fn frag(&self, code: u64) -> u32 {
        self.frags[(code >> 32) as usize][(code & 0xffff_ffff) as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A strip of `n` x 2 squares, two faces each, on the line y = 0..2; vertex `x * 3 + y`.
    fn strip(n: u32) -> Vec<[u32; 3]> {
        let id = |x: u32, y: u32| x * 3 + y;
        let mut faces = Vec::new();
        for x in 0..n {
            for y in 0..2 {
                let (a, b, c, d) = (id(x, y), id(x + 1, y), id(x + 1, y + 1), id(x, y + 1));
                faces.extend([[a, b, c], [a, c, d]]);
            }
        }
        faces
    }

    fn coord(v: u32) -> [f64; 3] {
        [(v / 3) as f64, (v % 3) as f64, 0.0]
    }

    #[test]
    fn only_faces_within_reach_of_a_soup_vertex_are_kept() {
        let faces = strip(20);
        let frags: Vec<u32> = (0..faces.len() as u32).collect();
        let mut fixed = Fixed::default();
        // later soups may only hold the points at x >= 18 (the tile's border)
        let border = |_: u32, p: &[f64; 3]| p[0] >= 18.0;
        let dropped = fixed.add(0, faces.clone(), frags, coord, border);
        assert_eq!(fixed.live + dropped, faces.len());
        // faces at x >= 18 and those sharing a vertex with them (x >= 17), nothing deeper
        let at = |f: &[u32; 3], x: u32| f.iter().any(|&v| v / 3 >= x);
        let expected = faces.iter().filter(|f| at(f, 17)).count();
        assert_eq!(fixed.live, expected);
        assert!(fixed.faces[0].iter().all(|f| at(f, 17)));
        // every fixed face at a reachable vertex or its neighbours is there ...
        let reachable: Vec<u32> = (17 * 3..21 * 3).collect();
        assert_eq!(fixed.missed(&reachable), 0);
        for v in 17 * 3..21 * 3 {
            let all = faces.iter().filter(|f| f.contains(&v)).count();
            assert_eq!(fixed.vfaces.get(&v).map_or(0, Vec::len), all, "vertex {v}");
        }
        // ... and reading deeper is reported
        assert_eq!(fixed.missed(&[0, 3 * 10]), 2);
    }

    #[test]
    fn faces_of_earlier_tiles_extend_the_reach() {
        // tile 0 holds the strip's faces at x >= 17 (soups may reach x >= 18); tile 1's faces
        // share the vertices x = 17 with them: those touch the reach through tile 0's faces
        let faces = strip(20);
        let (near, far): (Vec<[u32; 3]>, Vec<[u32; 3]>) =
            faces.iter().partition(|f| f.iter().all(|&v| v / 3 >= 17));
        let mut fixed = Fixed::default();
        let n_near = near.len();
        let border = |_: u32, p: &[f64; 3]| p[0] >= 18.0;
        assert_eq!(fixed.add(0, near, vec![0; n_near], coord, border), 0);
        let dropped = fixed.add(1, far.clone(), vec![1; far.len()], coord, border);
        let kept = &fixed.faces[1];
        assert_eq!(kept.len() + dropped, far.len());
        assert!(kept.iter().all(|f| f.iter().any(|&v| v / 3 == 17)));
        assert_eq!(
            kept.len(),
            far.iter()
                .filter(|f| f.iter().any(|&v| v / 3 == 17))
                .count()
        );
        assert!(dropped > 0);
    }
}
