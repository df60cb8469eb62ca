//! Runs of the `circmesh` binary built with these tests.

use std::path::Path;
use std::process::{Command, Output};

/// A `circmesh` command with a writable runtime directory (wgpu's Vulkan loader wants one).
pub fn command() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_circmesh"));
    c.env("XDG_RUNTIME_DIR", "/tmp");
    c
}

/// Runs `circmesh ARGS` to completion.
pub fn run(args: &[&str]) -> Output {
    command().args(args).output().expect("run circmesh")
}

/// Runs `circmesh mesh INPUT -o OUTPUT --backend cpu -q EXTRA...` to completion.
pub fn mesh_cpu(input: &Path, output: &Path, extra: &[&str]) -> Output {
    command()
        .args([
            "mesh",
            input.to_str().unwrap(),
            "-o",
            output.to_str().unwrap(),
        ])
        .args(["--backend", "cpu", "-q"])
        .args(extra)
        .output()
        .expect("run circmesh")
}
