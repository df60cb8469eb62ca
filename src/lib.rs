//! circmesh: point cloud to triangle mesh by circumcenter detection (CircNet).
//!
//! The library is the product; `main.rs` is a thin clap front end over it.
//! Data flow: io → cloud validation → knn patches → detect (cpu | gpu) → decode →
//! mesh soup → manifold selection → hole filling → orientation → writer.

pub mod cloud;
pub mod decode;
pub mod detect;
pub mod io;
pub mod knn;
pub mod mesh;
pub mod metrics;
pub mod model;
