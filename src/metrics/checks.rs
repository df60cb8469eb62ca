//! Topology checks on an evaluated mesh: non-manifold and boundary edges, non-manifold
//! vertices, and how many input points ended up in the mesh. Sort-based, O(F log F).

use crate::mesh::Mesh;
use serde::Serialize;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeshChecks {
    pub vertices: usize,
    pub faces: usize,
    /// Faces with a repeated or out-of-range vertex index; left out of all other counts.
    pub invalid_faces: usize,
    /// Distinct undirected edges.
    pub edges: usize,
    /// Edges shared by more than two faces.
    pub non_manifold_edges: usize,
    pub non_manifold_edges_pct: f64,
    /// Edges with exactly one face.
    pub boundary_edges: usize,
    pub boundary_edges_pct: f64,
    /// Vertices whose incident faces form more than one fan (e.g. two cones touching at a tip).
    pub non_manifold_vertices: usize,
    /// Vertices referenced by at least one valid face.
    pub vertices_used: usize,
    pub vertices_used_pct: f64,
}

impl std::fmt::Display for MeshChecks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let row = |f: &mut std::fmt::Formatter<'_>, name: &str, pct: f64, n: usize, of: usize| {
            writeln!(f, "{name:<24}{pct:.3} % ({n} of {of})")
        };
        writeln!(
            f,
            "{:<24}{} vertices, {} faces",
            "mesh", self.vertices, self.faces
        )?;
        row(
            f,
            "non-manifold edges",
            self.non_manifold_edges_pct,
            self.non_manifold_edges,
            self.edges,
        )?;
        row(
            f,
            "boundary edges",
            self.boundary_edges_pct,
            self.boundary_edges,
            self.edges,
        )?;
        writeln!(
            f,
            "{:<24}{}",
            "non-manifold vertices", self.non_manifold_vertices
        )?;
        write!(
            f,
            "{:<24}{:.2} % ({} of {})",
            "input points used", self.vertices_used_pct, self.vertices_used, self.vertices
        )?;
        if self.invalid_faces > 0 {
            write!(f, "\n{:<24}{}", "invalid faces", self.invalid_faces)?;
        }
        Ok(())
    }
}

fn pct(part: usize, whole: usize) -> f64 {
    if whole == 0 {
        0.0
    } else {
        100.0 * part as f64 / whole as f64
    }
}

fn valid(tri: &[u32; 3], n: usize) -> bool {
    tri.iter().all(|&v| (v as usize) < n)
        && tri[0] != tri[1]
        && tri[1] != tri[2]
        && tri[0] != tri[2]
}

pub fn mesh_checks(mesh: &Mesh) -> MeshChecks {
    let n = mesh.vertices.len();
    let faces: Vec<[u32; 3]> = mesh.faces.iter().copied().filter(|t| valid(t, n)).collect();
    let mut edges: Vec<(u32, u32)> = faces
        .iter()
        .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
        .map(|(a, b)| (a.min(b), a.max(b)))
        .collect();
    edges.sort_unstable();
    let (mut distinct, mut boundary, mut non_manifold) = (0, 0, 0);
    for run in edges.chunk_by(|a, b| a == b) {
        distinct += 1;
        boundary += (run.len() == 1) as usize;
        non_manifold += (run.len() > 2) as usize;
    }
    let mut used = vec![false; n];
    for &v in faces.iter().flatten() {
        used[v as usize] = true;
    }
    let vertices_used = used.iter().filter(|&&u| u).count();
    MeshChecks {
        vertices: n,
        faces: mesh.faces.len(),
        invalid_faces: mesh.faces.len() - faces.len(),
        edges: distinct,
        non_manifold_edges: non_manifold,
        non_manifold_edges_pct: pct(non_manifold, distinct),
        boundary_edges: boundary,
        boundary_edges_pct: pct(boundary, distinct),
        non_manifold_vertices: non_manifold_vertices(&faces, n),
        vertices_used,
        vertices_used_pct: pct(vertices_used, n),
    }
}

/// Counts vertices whose incident faces split into several groups, where two faces are in
/// the same group when they share an edge at that vertex.
fn non_manifold_vertices(faces: &[[u32; 3]], n: usize) -> usize {
    // Compressed vertex → incident face lists.
    let mut start = vec![0usize; n + 1];
    for &v in faces.iter().flatten() {
        start[v as usize + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut incident = vec![0u32; start[n]];
    for (f, tri) in faces.iter().enumerate() {
        for &v in tri {
            incident[fill[v as usize]] = f as u32;
            fill[v as usize] += 1;
        }
    }
    let mut count = 0;
    let mut links: Vec<(u32, usize)> = Vec::new();
    let mut parent: Vec<usize> = Vec::new();
    for v in 0..n {
        let around = &incident[start[v]..start[v + 1]];
        if around.len() < 2 {
            continue;
        }
        // (other vertex, local face) pairs: faces sharing an other vertex share an edge at v.
        links.clear();
        for (local, &f) in around.iter().enumerate() {
            for &w in &faces[f as usize] {
                if w as usize != v {
                    links.push((w, local));
                }
            }
        }
        links.sort_unstable();
        parent.clear();
        parent.extend(0..around.len());
        for pair in links.windows(2) {
            if pair[0].0 == pair[1].0 {
                union(&mut parent, pair[0].1, pair[1].1);
            }
        }
        let roots = (0..around.len())
            .filter(|&i| find(&mut parent, i) == i)
            .count();
        count += (roots > 1) as usize;
    }
    count
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

fn union(parent: &mut [usize], a: usize, b: usize) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        parent[ra] = rb;
    }
}
