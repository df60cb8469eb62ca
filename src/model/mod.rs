//! ONNX model import, typed weights, anchor grid.
//!
//! `Model::load` reads a circmesh model file (docs/model-contract.md), checks it against the
//! `circnet-star-v1` architecture exactly and returns typed weights plus the anchor grid.

pub mod anchors;
pub mod config;
pub mod import;
pub mod onnx;
pub mod shipped;
pub mod synthetic;
pub mod weights;

pub use anchors::AnchorGrid;
pub use config::{DecodeConfig, ModelConfig, MAX_DECODE_CANDIDATES};
pub use import::{Model, ModelError};
pub use weights::{Dense, Weights};
