//! Mesh assembly: triangle soup with votes, manifold selection, hole filling, orientation,
//! and mesh checks.

/// A triangle mesh whose vertices are the input points, in input order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    pub vertices: Vec<[f64; 3]>,
    pub faces: Vec<[u32; 3]>,
}

/// One triangle predicted by one point's detector output.
/// `tri[0]` is the predicting point; `confidence` is the cell's sigmoid probability.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    pub tri: [u32; 3],
    pub confidence: f32,
}

pub mod assemble;
pub mod checks;
pub mod complete;
pub mod cracks;
pub(crate) mod edges;
pub mod extend;
mod geom;
pub mod holes;
pub mod manifold;
pub mod orient;
pub mod proposals;
pub(crate) mod remesh;
pub mod reopen;
pub mod shadows;
pub mod soup;
pub(crate) mod topo;

pub use assemble::{assemble, AssembleOptions, AssembleStats, FaceSources, StageSeconds};
pub use checks::{check_faces, check_faces_streamed, check_mesh, MeshReport};
pub use complete::{CompleteOptions, CompleteStats};
pub use holes::{boundary_loops, fill_holes, fill_holes_where, HoleOptions, HoleStats};
pub use manifold::{
    enforce_manifold, enforce_manifold_keep, select_manifold, select_manifold_free_winding,
    select_manifold_with_fixed, Crowding, FreeWinding, LabelledFace, ManifoldOptions,
    ManifoldStats,
};
pub use orient::{orient_faces, OrientStats};
pub use soup::{SoupTriangle, TriangleSoup};
