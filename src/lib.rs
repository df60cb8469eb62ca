//! circmesh: point cloud to triangle mesh by circumcenter detection (CircNet).
//!
//! The library is the product; `main.rs` is a thin clap front end over it.
//! Data flow: io → cloud validation → knn patches → detect (cpu | gpu) → decode →
//! mesh soup → manifold selection → hole filling → orientation → writer.

pub mod cleanup;
pub mod cloud;
pub mod detect;
pub mod io;
pub mod knn;
pub mod mesh;
pub mod metrics;
pub mod model;
pub mod pipeline;
pub mod progress;
pub mod run;
pub mod tiling;
pub mod view;

pub use pipeline::{mesh_cloud, MeshError, MeshOptions, MeshSummary};
pub use run::{mesh_file, mesh_points, Decomposition, RunOptions, RunSummary};
pub use tiling::{mesh_file_tiled, mesh_tiled, TileOptions, TiledSummary};

/// A few lines describing a model file (`circmesh info model.onnx`).
pub fn model_summary(model: &model::Model) -> String {
    let c = &model.config;
    let w = &model.weights;
    let params: usize = w
        .point
        .iter()
        .chain(&w.global)
        .chain([&w.star, &w.logit, &w.offset])
        .map(|d| d.w.len() + d.b.len())
        .sum();
    format!(
        "circmesh model: architecture {} (format {}), opset {}\n\
         K = {}, eta0 = {}, positional levels L = {}, S = {} centres per cell\n\
         anchor cells: {} (rho {} x theta {} x phi {})\n\
         widths: point {:?}, star beta {}, global {:?}; {} parameters\n\
         default threshold {}, decoding: {} candidate rows, centre tolerance {}, empty margin {}",
        c.architecture,
        c.format_version,
        model.opset,
        c.k,
        c.eta0,
        c.pe_levels,
        c.s,
        c.n_cells(),
        c.anchors.n_rho,
        c.anchors.n_theta,
        c.anchors.n_phi,
        c.widths.point,
        c.widths.star_beta,
        c.widths.global,
        params,
        c.threshold,
        c.decode.candidates,
        c.decode.centre_tol,
        c.decode.empty_margin
    )
}
