//! The topology part of `circmesh eval`: the counts of [`check_mesh`] (the one mesh check,
//! which assembly's reports use too, so `eval` and `mesh` never disagree) with the shares of
//! edges and input points that the report prints.

use crate::mesh::{check_mesh, Mesh};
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
    /// Vertices whose faces do not form a single fan (see
    /// [`crate::mesh::MeshReport::non_manifold_vertices`]): two cones touching at a tip, or
    /// the ends of an edge with more than two faces.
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

/// Topology of `mesh` as `circmesh eval` reports it.
pub fn mesh_checks(mesh: &Mesh) -> MeshChecks {
    let report = check_mesh(mesh);
    let vertices_used = report.vertices - report.unused_vertices;
    MeshChecks {
        vertices: report.vertices,
        faces: report.faces,
        invalid_faces: report.degenerate_faces,
        edges: report.edges,
        non_manifold_edges: report.non_manifold_edges,
        non_manifold_edges_pct: pct(report.non_manifold_edges, report.edges),
        boundary_edges: report.boundary_edges,
        boundary_edges_pct: pct(report.boundary_edges, report.edges),
        non_manifold_vertices: report.non_manifold_vertices,
        vertices_used,
        vertices_used_pct: pct(vertices_used, report.vertices),
    }
}
