//! The final faces kept for the selections of later tiles: a tile's faces are added when it is
//! finalised and released when no tile that could still reach them is unfinished.

use crate::mesh::topo::FxMap;

/// Final faces kept for the selections of later tiles.
#[derive(Default)]
pub struct Fixed {
    /// Faces per finalising tile (released when no later tile can reach them).
    pub faces: Vec<Vec<[u32; 3]>>,
    /// Winding fragment of each face, per tile.
    pub frags: Vec<Vec<u32>>,
    /// Vertex -> face codes (tile << 32 | face index in tile).
    pub vfaces: FxMap<u32, Vec<u64>>,
    /// Vertex coordinates with the number of fixed faces using them.
    pub coords: FxMap<u32, ([f64; 3], u32)>,
    /// Faces held now.
    pub live: usize,
}

impl Fixed {
    pub fn add(
        &mut self,
        tile: usize,
        faces: Vec<[u32; 3]>,
        frags: Vec<u32>,
        coord: impl Fn(u32) -> [f64; 3],
    ) {
        if self.faces.len() <= tile {
            self.faces.resize_with(tile + 1, Vec::new);
            self.frags.resize_with(tile + 1, Vec::new);
        }
        self.frags[tile] = frags;
        for (i, f) in faces.iter().enumerate() {
            for &v in f {
                self.vfaces
                    .entry(v)
                    .or_default()
                    .push(((tile as u64) << 32) | i as u64);
                self.coords.entry(v).or_insert_with(|| (coord(v), 0)).1 += 1;
            }
        }
        self.live += faces.len();
        self.faces[tile] = faces;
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
