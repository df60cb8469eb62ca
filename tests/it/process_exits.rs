//! How the process ends: a closed stdout or stderr ends a command quietly (no panic, the exit
//! code of the work itself); every usage error, values out of range included, exits 2.

use crate::common::cli::command as circmesh;
use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};

fn kitten() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply")
}

/// A pipe whose reading end is already closed: every write to it fails with EPIPE.
fn dead_pipe() -> Stdio {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    Stdio::from(writer)
}

#[test]
fn closed_stdout_ends_quietly() {
    for args in [
        vec!["info".to_string(), kitten().display().to_string()],
        vec![
            "eval".to_string(),
            kitten().display().to_string(),
            "--json".into(),
        ],
    ] {
        let run = circmesh()
            .args(&args)
            .stdout(dead_pipe())
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(0), "{args:?}: {err}");
        assert!(err.is_empty(), "{args:?}: {err}");
    }
}

#[test]
fn closed_stderr_does_not_panic() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("k.ply");
    // success: the summary line goes nowhere, the mesh is written
    let run = circmesh()
        .args([
            "mesh",
            kitten().to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ])
        .args(["--backend", "cpu", "-v"])
        .stderr(dead_pipe())
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(0));
    assert!(circmesh::io::read_mesh(&out).is_ok());
    // failure: still exit 1 (a panic would be 101)
    let run = circmesh()
        .args(["mesh", "missing.ply", "-o", out.to_str().unwrap()])
        .stderr(dead_pipe())
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(1));
}

#[test]
fn values_out_of_range_are_usage_errors() {
    let k = kitten();
    let k = k.to_str().unwrap();
    let cases: [&[&str]; 7] = [
        &["mesh", k, "-o", "x.ply", "--threshold", "2"],
        &["mesh", k, "-o", "x.ply", "--threshold", "0"],
        &["mesh", k, "-o", "x.ply", "--threshold", "nan"],
        &["mesh", k, "-o", "x.ply", "--threads", "0"],
        &["mesh", k, "-o", "x.ply", "--max-memory", "lots"],
        &["mesh", k, "-o", "x.ply", "--resume"],
        &["eval", k, "--samples", "0"],
    ];
    for args in cases {
        let run: Output = circmesh().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("error"), "{args:?}: {err}");
        assert!(!Path::new("x.ply").exists());
    }
}
