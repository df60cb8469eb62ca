//! The integration tests: one binary (one link of wgpu), one module per area.

#[path = "../common/mod.rs"]
mod common;

mod bad_inputs;
mod cli_json;
mod cli_mesh;
mod cloud_validate;
mod decode_synthetic;
mod detect_cpu;
mod detect_parity;
mod detect_scope;
mod far_outliers;
mod fuzz_regressions;
mod gpu_fallback;
mod gpu_parity;
mod gpu_shaders;
mod interrupt;
mod io_e57;
mod io_exact;
mod io_formats;
pub(crate) mod io_scanners;
mod io_stdin;
mod io_text_clouds;
mod io_writers;
mod knn_frame;
mod knn_patches;
mod mesh_checks;
mod mesh_cracks;
mod mesh_holes;
mod mesh_orient;
mod mesh_perf;
mod mesh_props;
mod mesh_real;
mod metrics_eval;
mod model_import;
mod output_targets;
mod process_exits;
mod reader_limits;
mod resume_identity;
mod run_entry;
mod run_points;
mod stream_ownership;
mod tiling_cli;
mod tiling_resume;
mod tiling_seams;
mod tiling_steps;
mod view;
