//! What the page draws of one tile: positions relative to the scene origin as f32 (display
//! precision only; the mesh files keep the exact coordinates) and faces as u32 indices, as one
//! little-endian buffer. When the page asks for fewer faces than the tile has, the tile is
//! decimated for display by vertex clustering (cheap, local, never touches the files).

use glam::DVec3;
use std::collections::{HashMap, HashSet};

/// A tile ready to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct DisplayMesh {
    pub positions: Vec<[f32; 3]>,
    pub faces: Vec<[u32; 3]>,
    /// Faces of the tile before decimation.
    pub full_faces: usize,
}

/// Builds the display mesh of faces given in global vertex ids; `vertices` are (global id,
/// position) sorted by id, as tile files hold them.
pub fn display_mesh(
    vertices: &[(u32, [f64; 3])],
    faces: &[[u32; 3]],
    origin: DVec3,
    max_faces: usize,
) -> DisplayMesh {
    let local = |g: u32| vertices.binary_search_by_key(&g, |v| v.0).ok();
    let faces_local: Vec<[usize; 3]> = faces
        .iter()
        .filter_map(|f| Some([local(f[0])?, local(f[1])?, local(f[2])?]))
        .collect();
    let rel = |i: usize| DVec3::from(vertices[i].1) - origin;
    if faces_local.len() <= max_faces.max(1) {
        return DisplayMesh {
            positions: (0..vertices.len())
                .map(|i| rel(i).as_vec3().to_array())
                .collect(),
            faces: faces_local.iter().map(|f| f.map(|i| i as u32)).collect(),
            full_faces: faces.len(),
        };
    }
    let mean_edge = mean_edge_length(&faces_local, &rel);
    // clustering with cells of side h keeps about (edge / h)^2 of the faces
    let mut h = mean_edge * (faces_local.len() as f64 / max_faces.max(1) as f64).sqrt();
    loop {
        let d = cluster(&faces_local, vertices.len(), &rel, h);
        if d.faces.len() <= max_faces || h > 1e30 {
            return DisplayMesh {
                full_faces: faces.len(),
                ..d
            };
        }
        h *= 1.4;
    }
}

fn mean_edge_length(faces: &[[usize; 3]], rel: &impl Fn(usize) -> DVec3) -> f64 {
    let step = (faces.len() / 4096).max(1);
    let (mut sum, mut n) = (0.0, 0usize);
    for f in faces.iter().step_by(step) {
        for k in 0..3 {
            sum += rel(f[k]).distance(rel(f[(k + 1) % 3]));
            n += 1;
        }
    }
    (sum / n.max(1) as f64).max(f64::MIN_POSITIVE)
}

/// Vertex clustering: one representative point per grid cell of side `h`; faces whose
/// corners fall into fewer than three cells vanish, duplicates are drawn once.
fn cluster(
    faces: &[[usize; 3]],
    n_vertices: usize,
    rel: &impl Fn(usize) -> DVec3,
    h: f64,
) -> DisplayMesh {
    let mut cell_of: HashMap<[i64; 3], u32> = HashMap::new();
    let mut remap = vec![u32::MAX; n_vertices];
    let mut positions = Vec::new();
    let mut out = Vec::new();
    let mut seen = HashSet::new();
    for f in faces {
        let c = f.map(|v| {
            if remap[v] == u32::MAX {
                let p = rel(v);
                let key = (p / h).floor().as_i64vec3().to_array();
                remap[v] = *cell_of.entry(key).or_insert_with(|| {
                    positions.push(p.as_vec3().to_array());
                    (positions.len() - 1) as u32
                });
            }
            remap[v]
        });
        if c[0] == c[1] || c[1] == c[2] || c[0] == c[2] {
            continue;
        }
        let mut key = c;
        key.sort_unstable();
        if seen.insert(key) {
            out.push(c);
        }
    }
    DisplayMesh {
        positions,
        faces: out,
        full_faces: faces.len(),
    }
}

/// `CMV1`, vertex count, face count, faces before decimation (u32 each), then the positions
/// (3 f32 per vertex) and the faces (3 u32 each), all little-endian.
pub fn encode(m: &DisplayMesh) -> Vec<u8> {
    let mut b = Vec::with_capacity(16 + m.positions.len() * 12 + m.faces.len() * 12);
    b.extend_from_slice(b"CMV1");
    for n in [m.positions.len(), m.faces.len(), m.full_faces] {
        b.extend_from_slice(&(n as u32).to_le_bytes());
    }
    b.extend(m.positions.iter().flatten().flat_map(|x| x.to_le_bytes()));
    b.extend(m.faces.iter().flatten().flat_map(|x| x.to_le_bytes()));
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    type Tile = (Vec<(u32, [f64; 3])>, Vec<[u32; 3]>);

    /// A flat grid of n x n points, two faces per square, global ids offset by 100.
    fn grid(n: u32) -> Tile {
        let id = |i: u32, j: u32| 100 + i * n + j;
        let vertices = (0..n)
            .flat_map(|i| (0..n).map(move |j| (id(i, j), [i as f64, j as f64, 0.0])))
            .collect();
        let faces = (0..n - 1)
            .flat_map(|i| {
                (0..n - 1).flat_map(move |j| {
                    [
                        [id(i, j), id(i + 1, j), id(i + 1, j + 1)],
                        [id(i, j), id(i + 1, j + 1), id(i, j + 1)],
                    ]
                })
            })
            .collect();
        (vertices, faces)
    }

    #[test]
    fn full_tile_keeps_every_face_in_local_indices() {
        let (v, f) = grid(5);
        let d = display_mesh(&v, &f, DVec3::new(1.0, 1.0, 0.0), 1000);
        assert_eq!(d.faces.len(), f.len());
        assert_eq!(d.positions.len(), v.len());
        assert_eq!(d.positions[0], [-1.0, -1.0, 0.0]);
        // face 0 is (0,0) (1,0) (1,1) = local 0, 5, 6
        assert_eq!(d.faces[0], [0, 5, 6]);
    }

    #[test]
    fn decimation_meets_the_budget_with_valid_faces() {
        let (v, f) = grid(101);
        let d = display_mesh(&v, &f, DVec3::ZERO, 2000);
        assert!(d.faces.len() <= 2000, "{} faces", d.faces.len());
        assert!(d.faces.len() >= 500, "too coarse: {} faces", d.faces.len());
        assert_eq!(d.full_faces, f.len());
        let n = d.positions.len() as u32;
        for t in &d.faces {
            assert!(t.iter().all(|&i| i < n));
            assert!(t[0] != t[1] && t[1] != t[2] && t[0] != t[2]);
        }
        // every representative is one of the tile's points
        for p in &d.positions {
            assert!(p.iter().all(|x| x.fract() == 0.0));
        }
    }

    #[test]
    fn encoding_has_the_declared_length() {
        let (v, f) = grid(4);
        let d = display_mesh(&v, &f, DVec3::ZERO, 1000);
        let b = encode(&d);
        assert_eq!(&b[..4], b"CMV1");
        assert_eq!(b.len(), 16 + 12 * d.positions.len() + 12 * d.faces.len());
        assert_eq!(u32::from_le_bytes(b[8..12].try_into().unwrap()), 18);
    }
}
