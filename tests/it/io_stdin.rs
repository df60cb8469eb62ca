//! Standard input (`-`, with `--input-format` for text): copied once to a temporary file, so
//! every reader and the out-of-core path's second pass work on it; the copy is gone after the
//! run, and errors name standard input, not the copy.

use crate::common::cli::command;
use circmesh::io::{read_mesh, read_points};
use std::io::Write;
use std::path::Path;
use std::process::{Output, Stdio};

fn kitten() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/kitten.ply"))
}

/// Runs circmesh with `stdin` on standard input and TMPDIR set to `tmp`.
fn with_stdin(args: &[&str], stdin: &[u8], tmp: &Path) -> Output {
    let mut child = command()
        .args(args)
        .env("TMPDIR", tmp)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut input = child.stdin.take().unwrap();
    // a run that fails early may close its end first
    let _ = input.write_all(stdin);
    drop(input);
    child.wait_with_output().unwrap()
}

fn no_leftovers(tmp: &Path) {
    let left: Vec<_> = std::fs::read_dir(tmp).unwrap().collect();
    assert!(left.is_empty(), "left in TMPDIR: {left:?}");
}

#[test]
fn stdin_ply_by_content_and_xyz_by_name_mesh_exactly_in_memory_and_out_of_core() {
    let dir = tempfile::tempdir().unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let pts = read_points(kitten()).unwrap().points;
    let ply = std::fs::read(kitten()).unwrap();
    // shortest round-trip decimals: the text holds the same doubles
    let xyz: String = pts
        .iter()
        .map(|p| format!("{} {} {}\n", p[0], p[1], p[2]))
        .collect();
    for (name, bytes, extra) in [
        ("ply_whole.ply", &ply[..], vec![]),
        (
            "xyz_whole.ply",
            xyz.as_bytes(),
            vec!["--input-format", "xyz"],
        ),
        (
            "xyz_spilled.ply",
            xyz.as_bytes(),
            vec![
                "--input-format",
                "xyz",
                "--tile-points",
                "1500",
                "--spill-above",
                "0",
            ],
        ),
    ] {
        let out = dir.path().join(name);
        let mut args = vec![
            "mesh",
            "-",
            "-o",
            out.to_str().unwrap(),
            "--backend",
            "cpu",
            "-q",
        ];
        args.extend(extra);
        let r = with_stdin(&args, bytes, tmp.path());
        assert!(
            r.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
        let mesh = read_mesh(&out).unwrap();
        assert_eq!(mesh.vertices, pts, "{name}");
        assert!(mesh.faces.len() > pts.len(), "{name}");
        no_leftovers(tmp.path());
    }
    let r = with_stdin(&["info", "-", "--json"], &ply, tmp.path());
    assert!(r.status.success());
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(v["points"], pts.len());
    assert_eq!(v["file"], "-");
    no_leftovers(tmp.path());
}

#[test]
fn stdin_errors_name_standard_input_and_leave_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.ply");
    let o = out.to_str().unwrap();
    for (args, stdin, want) in [
        // text without a format
        (
            vec!["mesh", "-", "-o", o],
            &b"0 0 0\n1 0 0\n0 1 0\n"[..],
            "standard input: unsupported input format '(no extension)' (expected .ply, .xyz, .csv, .txt, .pts, .off, .obj, .las, .laz, .pcd or .e57, optionally gzip-compressed as .gz); --input-format names it",
        ),
        // a bad line
        (
            vec!["mesh", "-", "-o", o, "--input-format", "csv"],
            &b"x,y,z\n0,0,0\n1,zero,0\n"[..],
            "standard input: bad value at line 3",
        ),
        (
            vec!["info", "-", "--input-format", "pts"],
            &b"5\n1 2 3\n"[..],
            "PTS scan 1",
        ),
    ] {
        let r = with_stdin(&args, stdin, tmp.path());
        assert_eq!(r.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!err.contains(".circmesh-stdin"), "{err}");
        assert!(!out.exists());
        no_leftovers(tmp.path());
    }
    // --input-format is for standard input only; an unknown one is a usage error
    let k = kitten().to_str().unwrap();
    let r = with_stdin(
        &["mesh", k, "-o", o, "--input-format", "ply"],
        b"",
        tmp.path(),
    );
    assert_eq!(r.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&r.stderr).contains("standard input (-)"));
    let r = with_stdin(
        &["mesh", "-", "-o", o, "--input-format", "docx"],
        b"",
        tmp.path(),
    );
    assert_eq!(r.status.code(), Some(2));
}
