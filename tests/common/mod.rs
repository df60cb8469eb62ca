//! Helpers shared by the integration tests: the test data, the `circmesh` binary, meshes.
#![allow(dead_code)]

pub mod cli;
pub mod detect;
pub mod mesh;
pub mod python;
