//! What the page draws of one tile: positions relative to the scene origin as f32 (display
//! precision only; the mesh files keep the exact coordinates) and faces as u32 indices, as one
//! little-endian buffer. When the page asks for fewer faces than the tile has, the tile is
//! decimated for display by vertex clustering (cheap, local, never touches the files).
//! Faces are sent ordered by their source (the stage that made them), with a count per
//! source, so the page colours by source with one draw group each.

use glam::DVec3;
use std::collections::{HashMap, HashSet};

/// Sources a face can have: `crate::mesh::complete`'s four tags, then "not recorded" (a mesh
/// file carries none).
pub const SOURCES: usize = 5;
const UNKNOWN_SOURCE: u8 = 4;

/// A tile ready to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct DisplayMesh {
    pub positions: Vec<[f32; 3]>,
    /// Ordered by source: `drawn_by_source[0]` faces of source 0 first, and so on.
    pub faces: Vec<[u32; 3]>,
    pub drawn_by_source: [u32; SOURCES],
    /// Faces of the tile before decimation, per source.
    pub full_by_source: [u32; SOURCES],
}

impl DisplayMesh {
    /// Faces of the tile before decimation.
    pub fn full_faces(&self) -> usize {
        self.full_by_source.iter().map(|&n| n as usize).sum()
    }
}

/// Builds the display mesh of faces given in global vertex ids; `vertices` are (global id,
/// position) sorted by id, as tile files hold them; `tags` the source of each face (empty:
/// not recorded).
pub fn display_mesh(
    vertices: &[(u32, [f64; 3])],
    faces: &[[u32; 3]],
    tags: &[u8],
    origin: DVec3,
    max_faces: usize,
) -> DisplayMesh {
    let source = |f: usize| {
        tags.get(f)
            .map_or(UNKNOWN_SOURCE, |&t| t.min(UNKNOWN_SOURCE))
    };
    let mut full_by_source = [0u32; SOURCES];
    (0..faces.len()).for_each(|f| full_by_source[source(f) as usize] += 1);
    let local = |g: u32| vertices.binary_search_by_key(&g, |v| v.0).ok();
    let faces_local: Vec<([usize; 3], u8)> = faces
        .iter()
        .enumerate()
        .filter_map(|(i, f)| Some(([local(f[0])?, local(f[1])?, local(f[2])?], source(i))))
        .collect();
    let rel = |i: usize| DVec3::from(vertices[i].1) - origin;
    let (positions, drawn) = if faces_local.len() <= max_faces.max(1) {
        let positions = (0..vertices.len())
            .map(|i| rel(i).as_vec3().to_array())
            .collect();
        let drawn = faces_local
            .iter()
            .map(|&(f, s)| (f.map(|i| i as u32), s))
            .collect();
        (positions, drawn)
    } else {
        decimated(&faces_local, vertices.len(), &rel, max_faces)
    };
    by_source(positions, drawn, full_by_source)
}

fn decimated(
    faces: &[([usize; 3], u8)],
    n_vertices: usize,
    rel: &impl Fn(usize) -> DVec3,
    max_faces: usize,
) -> Clustered {
    let mean_edge = mean_edge_length(faces, rel);
    // clustering with cells of side h keeps about (edge / h)^2 of the faces
    let mut h = mean_edge * (faces.len() as f64 / max_faces.max(1) as f64).sqrt();
    loop {
        let d = cluster(faces, n_vertices, rel, h);
        if d.1.len() <= max_faces || h > 1e30 {
            return d;
        }
        h *= 1.4;
    }
}

/// Positions, and faces with their source.
type Clustered = (Vec<[f32; 3]>, Vec<([u32; 3], u8)>);

fn by_source(
    positions: Vec<[f32; 3]>,
    mut drawn: Vec<([u32; 3], u8)>,
    full_by_source: [u32; SOURCES],
) -> DisplayMesh {
    drawn.sort_by_key(|d| d.1); // stable: each source keeps the tile's face order
    let mut drawn_by_source = [0u32; SOURCES];
    drawn
        .iter()
        .for_each(|d| drawn_by_source[d.1 as usize] += 1);
    DisplayMesh {
        positions,
        faces: drawn.into_iter().map(|d| d.0).collect(),
        drawn_by_source,
        full_by_source,
    }
}

fn mean_edge_length(faces: &[([usize; 3], u8)], rel: &impl Fn(usize) -> DVec3) -> f64 {
    let step = (faces.len() / 4096).max(1);
    let (mut sum, mut n) = (0.0, 0usize);
    for (f, _) in faces.iter().step_by(step) {
        for k in 0..3 {
            sum += rel(f[k]).distance(rel(f[(k + 1) % 3]));
            n += 1;
        }
    }
    (sum / n.max(1) as f64).max(f64::MIN_POSITIVE)
}

/// Vertex clustering: one representative point per grid cell of side `h`; faces whose
/// corners fall into fewer than three cells vanish, duplicates are drawn once (with the source
/// of the first).
fn cluster(
    faces: &[([usize; 3], u8)],
    n_vertices: usize,
    rel: &impl Fn(usize) -> DVec3,
    h: f64,
) -> Clustered {
    let mut cell_of: HashMap<[i64; 3], u32> = HashMap::new();
    let mut remap = vec![u32::MAX; n_vertices];
    let mut positions = Vec::new();
    let mut out = Vec::new();
    let mut seen = HashSet::new();
    for &(f, source) in faces {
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
            out.push((c, source));
        }
    }
    (positions, out)
}

/// Bytes before the positions in [`encode`]'s buffer.
pub const HEADER: usize = 12 + 8 * SOURCES;

/// `CMV2`, vertex count, face count, drawn faces per source (5), faces before decimation per
/// source (5) (u32 each), then the positions (3 f32 per vertex) and the faces (3 u32 each,
/// ordered by source), all little-endian.
pub fn encode(m: &DisplayMesh) -> Vec<u8> {
    let mut b = Vec::with_capacity(HEADER + m.positions.len() * 12 + m.faces.len() * 12);
    b.extend_from_slice(b"CMV2");
    let counts = m.drawn_by_source.iter().chain(&m.full_by_source);
    for n in [m.positions.len() as u32, m.faces.len() as u32]
        .iter()
        .chain(counts)
    {
        b.extend_from_slice(&n.to_le_bytes());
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
        let d = display_mesh(&v, &f, &[], DVec3::new(1.0, 1.0, 0.0), 1000);
        assert_eq!(d.faces.len(), f.len());
        assert_eq!(
            d.drawn_by_source,
            [0, 0, 0, 0, f.len() as u32],
            "not recorded"
        );
        assert_eq!(d.positions.len(), v.len());
        assert_eq!(d.positions[0], [-1.0, -1.0, 0.0]);
        // face 0 is (0,0) (1,0) (1,1) = local 0, 5, 6
        assert_eq!(d.faces[0], [0, 5, 6]);
    }

    #[test]
    fn decimation_meets_the_budget_with_valid_faces() {
        let (v, f) = grid(101);
        let d = display_mesh(&v, &f, &[], DVec3::ZERO, 2000);
        assert!(d.faces.len() <= 2000, "{} faces", d.faces.len());
        assert!(d.faces.len() >= 500, "too coarse: {} faces", d.faces.len());
        assert_eq!(d.full_faces(), f.len());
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
        let d = display_mesh(&v, &f, &[], DVec3::ZERO, 1000);
        let b = encode(&d);
        assert_eq!(&b[..4], b"CMV2");
        assert_eq!(
            b.len(),
            HEADER + 12 * d.positions.len() + 12 * d.faces.len()
        );
        assert_eq!(u32::from_le_bytes(b[8..12].try_into().unwrap()), 18);
    }

    #[test]
    fn faces_come_grouped_by_source_full_and_decimated() {
        let (v, f) = grid(41);
        // sources by row band: 0 at the bottom, 2 in the middle, 3 at the top; one unknown tag
        let row = |t: &[u32; 3]| (t[0] - 100) / 41;
        let mut tags: Vec<u8> = f
            .iter()
            .map(|t| match row(t) {
                0..=9 => 0,
                10..=29 => 2,
                _ => 3,
            })
            .collect();
        tags[0] = 9;
        let expect_full = [
            tags.iter().filter(|&&t| t == 0).count() as u32,
            0,
            tags.iter().filter(|&&t| t == 2).count() as u32,
            tags.iter().filter(|&&t| t == 3).count() as u32,
            1,
        ];
        for budget in [10_000, 600] {
            let d = display_mesh(&v, &f, &tags, DVec3::ZERO, budget);
            assert_eq!(d.full_by_source, expect_full);
            assert_eq!(
                d.drawn_by_source.iter().sum::<u32>() as usize,
                d.faces.len()
            );
            // each group lies in its band of rows (decimation moves corners by a cell at most)
            for (source, band) in [(0, 0.0..12.0), (2, 12.0..28.0), (3, 28.0..41.0)] {
                let start = d.drawn_by_source[..source].iter().sum::<u32>() as usize;
                let group = &d.faces[start..start + d.drawn_by_source[source] as usize];
                assert!(!group.is_empty(), "source {source} at budget {budget}");
                let rows: f32 = group
                    .iter()
                    .flat_map(|t| t.map(|i| d.positions[i as usize][0]))
                    .sum();
                let mean = rows / (3 * group.len()) as f32;
                assert!(band.contains(&mean), "source {source}: mean row {mean}");
            }
        }
    }
}
