//! Boundary and non-manifold edges of the mesh the final tiles make so far. Each tile is
//! counted once (cached by its file's size and time): only the edges used once inside the
//! tile can be seams or boundary, so only those, and those used three or more times, are
//! kept; across tiles an edge used once overall is boundary, three or more times
//! non-manifold. (An edge used twice inside one tile and again by another tile is missed: the
//! tiling never produces one, and finding it would need every edge of every tile.)

use glam::DVec3;
use std::collections::HashMap;

/// A tile's contribution.
#[derive(Debug, Clone, Default)]
pub struct TileEdges {
    /// Edges (low id, high id) used by exactly one of the tile's faces.
    pub once: Vec<(u32, u32)>,
    /// Edges used by three or more of the tile's faces.
    pub over: Vec<(u32, u32)>,
    /// Positions of the endpoints of those edges.
    pub ends: HashMap<u32, [f64; 3]>,
}

/// Counts a tile's edges.
pub fn tile_edges(vertices: &[(u32, [f64; 3])], faces: &[[u32; 3]]) -> TileEdges {
    let mut count: HashMap<(u32, u32), u32> = HashMap::with_capacity(faces.len() * 3 / 2);
    for f in faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            *count.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let mut t = TileEdges::default();
    for (e, n) in count {
        match n {
            1 => t.once.push(e),
            2 => continue,
            _ => t.over.push(e),
        }
        for g in [e.0, e.1] {
            if let Ok(i) = vertices.binary_search_by_key(&g, |v| v.0) {
                t.ends.insert(g, vertices[i].1);
            }
        }
    }
    t.once.sort_unstable();
    t.over.sort_unstable();
    t
}

/// One edge to draw: its endpoints relative to the scene origin and the tile it belongs to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub a: [f32; 3],
    pub b: [f32; 3],
    pub tile: u32,
}

/// Boundary and non-manifold segments of the union of `tiles` (tile id, its edges).
pub fn classify(tiles: &[(u32, &TileEdges)], origin: DVec3) -> (Vec<Segment>, Vec<Segment>) {
    let mut total: HashMap<(u32, u32), (u32, u32)> = HashMap::new();
    for (id, t) in tiles {
        for &e in &t.once {
            total.entry(e).or_insert((0, *id)).0 += 1;
        }
    }
    let seg = |id: u32, t: &TileEdges, e: (u32, u32)| {
        let p = |g: u32| (DVec3::from(t.ends[&g]) - origin).as_vec3().to_array();
        Segment {
            a: p(e.0),
            b: p(e.1),
            tile: id,
        }
    };
    let by_id: HashMap<u32, &TileEdges> = tiles.iter().map(|(i, t)| (*i, *t)).collect();
    let mut boundary = Vec::new();
    let mut nonmanifold = Vec::new();
    let mut keys: Vec<_> = total.into_iter().collect();
    keys.sort_unstable();
    for (e, (n, id)) in keys {
        let s = seg(id, by_id[&id], e);
        if n == 1 {
            boundary.push(s);
        } else if n > 2 {
            nonmanifold.push(s);
        }
    }
    for (id, t) in tiles {
        nonmanifold.extend(t.over.iter().map(|&e| seg(*id, t, e)));
    }
    (boundary, nonmanifold)
}

/// Every k-th segment, so that at most `max` are drawn, spread over the whole scene.
fn thinned(segments: &[Segment], max: usize) -> impl Iterator<Item = &Segment> {
    let step = segments.len().div_ceil(max.max(1)).max(1);
    segments.iter().step_by(step)
}

/// `CME1`, boundary and non-manifold counts, then the counts of segments that follow (at most
/// `max` of each kind), then per segment 6 f32 and the tile as u32, boundary first; all u32
/// little-endian.
pub fn encode(boundary: &[Segment], nonmanifold: &[Segment], max: usize) -> Vec<u8> {
    let (b_sent, n_sent): (Vec<_>, Vec<_>) = (
        thinned(boundary, max).collect(),
        thinned(nonmanifold, max).collect(),
    );
    let mut b = Vec::with_capacity(20 + 28 * (b_sent.len() + n_sent.len()));
    b.extend_from_slice(b"CME1");
    for n in [
        boundary.len(),
        nonmanifold.len(),
        b_sent.len(),
        n_sent.len(),
    ] {
        b.extend_from_slice(&(n as u32).to_le_bytes());
    }
    for s in b_sent.into_iter().chain(n_sent) {
        b.extend(s.a.iter().chain(&s.b).flat_map(|x| x.to_le_bytes()));
        b.extend_from_slice(&s.tile.to_le_bytes());
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(ids: &[u32]) -> Vec<(u32, [f64; 3])> {
        ids.iter().map(|&g| (g, [g as f64, 0.0, 0.0])).collect()
    }

    #[test]
    fn seam_between_two_tiles_is_not_boundary() {
        // a square split along the diagonal 0-2, one triangle per tile
        let a = tile_edges(&v(&[0, 1, 2]), &[[0, 1, 2]]);
        let b = tile_edges(&v(&[0, 2, 3]), &[[0, 2, 3]]);
        assert_eq!(a.once.len(), 3);
        let (bd, nm) = classify(&[(0, &a), (1, &b)], DVec3::ZERO);
        assert_eq!(bd.len(), 4, "the square's four sides");
        assert!(nm.is_empty());
        // with only the first tile, the diagonal is open for now
        let (bd, _) = classify(&[(0, &a)], DVec3::ZERO);
        assert_eq!(bd.len(), 3);
    }

    #[test]
    fn encoding_thins_segments_but_keeps_the_counts() {
        let s = |i: u32| Segment {
            a: [i as f32; 3],
            b: [0.0; 3],
            tile: i,
        };
        let boundary: Vec<_> = (0..10).map(s).collect();
        let b = encode(&boundary, &[s(7)], 3);
        let word = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap());
        assert_eq!([word(4), word(8), word(12), word(16)], [10, 1, 3, 1]);
        assert_eq!(b.len(), 20 + 28 * 4);
        // tiles of the boundary segments sent: 0, 4, 8
        assert_eq!([word(20 + 24), word(48 + 24), word(76 + 24)], [0, 4, 8]);
    }

    #[test]
    fn edge_of_three_faces_is_non_manifold_inside_and_across_tiles() {
        let fan = tile_edges(&v(&[0, 1, 2, 3, 4]), &[[0, 1, 2], [1, 0, 3], [0, 1, 4]]);
        assert_eq!(fan.over, vec![(0, 1)]);
        let (_, nm) = classify(&[(0, &fan)], DVec3::ZERO);
        assert_eq!(nm.len(), 1);
        let t = |id: u32| tile_edges(&v(&[0, 1, 2 + id]), &[[0, 1, 2 + id]]);
        let (x, y, z) = (t(0), t(1), t(2));
        let (_, nm) = classify(&[(0, &x), (1, &y), (2, &z)], DVec3::ZERO);
        assert_eq!(
            nm.len(),
            1,
            "edge 0-1 used by one face in each of three tiles"
        );
        assert_eq!(nm[0].a, [0.0, 0.0, 0.0]);
        assert_eq!(nm[0].b, [1.0, 0.0, 0.0]);
    }
}
