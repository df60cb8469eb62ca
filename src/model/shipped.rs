//! The default model shipped with circmesh, embedded in the binary so meshing works out of the
//! box: `models/circmesh-v2.onnx`, trained by `training/` on scanner-like sampling (see
//! training/REPORT.md, "Shipped v2"); `models/circmesh-v1.onnx` stays loadable with `--model`.

use super::{Model, ModelError};
use std::path::Path;

/// Bytes of the shipped ONNX model.
pub const SHIPPED_MODEL: &[u8] = include_bytes!("../../models/circmesh-v2.onnx");

/// Name used for the shipped model in messages.
pub const SHIPPED_MODEL_NAME: &str = "circmesh-v2 (shipped)";

/// Loads and checks the shipped model.
pub fn shipped_model() -> Result<Model, ModelError> {
    Model::from_bytes(SHIPPED_MODEL, SHIPPED_MODEL_NAME)
}

/// The model at `path`, or the shipped one when no path is given.
pub fn load_or_shipped(path: Option<&Path>) -> Result<Model, ModelError> {
    match path {
        Some(p) => Model::load(p),
        None => shipped_model(),
    }
}
