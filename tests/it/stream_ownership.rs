//! `--stream DIR` touches only what circmesh created: a foreign non-empty directory is refused
//! before any work, files a user put into a circmesh directory survive a rerun, a second run on
//! a locked directory fails in one line, and an input or output inside the directory is refused.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const MARKER: &str = "circmesh-stream.lock";

fn kitten() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply")
}

fn mesh(input: &Path, out: &Path, stream: &Path) -> Output {
    mesh_tiles(input, out, stream, "2000")
}

fn mesh_tiles(input: &Path, out: &Path, stream: &Path, tile_points: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_circmesh"))
        .args(["mesh", input.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args(["--tile-points", tile_points, "--backend", "cpu", "-q"])
        .args(["--stream", stream.to_str().unwrap()])
        .env("XDG_RUNTIME_DIR", "/tmp")
        .output()
        .unwrap()
}

/// A streamed run of the kitten that must succeed.
fn mesh_ok(out: &Path, stream: &Path) {
    let run = mesh(&kitten(), out, stream);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

/// Exit 1, one line naming the directory and `needle`, nothing written to `out`.
fn assert_refused(run: &Output, stream: &Path, out: &Path, needle: &str) {
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("circmesh: error: stream directory "),
        "{err}"
    );
    assert!(err.contains(stream.to_str().unwrap()), "{err}");
    assert!(err.contains(needle), "{err}");
    assert!(!out.exists(), "no output after a refusal");
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn foreign_non_empty_directory_is_refused_and_left_alone() {
    let dir = tempfile::tempdir().unwrap();
    let stream = dir.path().join("scans");
    fs::create_dir_all(stream.join(".state")).unwrap();
    // files that the old code removed: a tile-*.ply of the user's and a .state directory
    fs::write(stream.join("tile-scan.ply"), b"user data").unwrap();
    fs::write(stream.join(".state/notes.txt"), b"user notes").unwrap();
    fs::write(stream.join("manifest.json"), b"{\"mine\": true}").unwrap();
    let out = dir.path().join("out.ply");
    let run = mesh(&kitten(), &out, &stream);
    assert_refused(&run, &stream, &out, "not created by circmesh");
    assert_eq!(
        names(&stream),
        [".state", "manifest.json", "tile-scan.ply"],
        "no marker, nothing removed"
    );
    assert_eq!(
        fs::read(stream.join("tile-scan.ply")).unwrap(),
        b"user data"
    );
    assert_eq!(
        fs::read(stream.join(".state/notes.txt")).unwrap(),
        b"user notes"
    );
    assert_eq!(
        fs::read(stream.join("manifest.json")).unwrap(),
        b"{\"mine\": true}"
    );
}

#[test]
fn empty_directory_is_claimed_and_rerun_keeps_user_files() {
    let dir = tempfile::tempdir().unwrap();
    let stream = dir.path().join("tiles");
    fs::create_dir(&stream).unwrap();
    let out = dir.path().join("out.ply");
    mesh_ok(&out, &stream);
    assert!(stream.join(MARKER).is_file(), "the marker makes it ours");
    let first = names(&stream);
    assert!(first.iter().any(|n| n == "tile-00000.ply"), "{first:?}");
    // The user drops files into circmesh's directory; a rerun (another tile size, so fewer
    // tiles) replaces circmesh's tiles and leaves the user's files.
    fs::write(stream.join("tile-scan.ply"), b"user data").unwrap();
    fs::create_dir_all(stream.join(".state")).unwrap();
    fs::write(stream.join(".state/keep.txt"), b"keep").unwrap();
    let run = mesh_tiles(&kitten(), &out, &stream, "4000");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert_eq!(
        fs::read(stream.join("tile-scan.ply")).unwrap(),
        b"user data"
    );
    assert_eq!(fs::read(stream.join(".state/keep.txt")).unwrap(), b"keep");
    let manifest: serde_json::Value =
        serde_json::from_slice(&fs::read(stream.join("manifest.json")).unwrap()).unwrap();
    let listed: Vec<String> = manifest["tiles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["file"].as_str().unwrap().to_string())
        .collect();
    let tiles_on_disk: Vec<String> = names(&stream)
        .into_iter()
        .filter(|n| n.starts_with("tile-0"))
        .collect();
    assert_eq!(
        tiles_on_disk, listed,
        "the first run's extra tiles are gone"
    );
    assert!(listed.len() < first.iter().filter(|n| n.starts_with("tile-0")).count());
}

#[test]
fn second_run_on_a_locked_directory_fails_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let stream = dir.path().join("tiles");
    let out = dir.path().join("out.ply");
    mesh_ok(&out, &stream);
    let before: Vec<(String, Vec<u8>)> = names(&stream)
        .into_iter()
        .map(|n| (n.clone(), fs::read(stream.join(&n)).unwrap()))
        .collect();
    fs::remove_file(&out).unwrap();
    // hold the lock as a running circmesh does
    let marker = fs::File::open(stream.join(MARKER)).unwrap();
    marker.lock().unwrap();
    let run = mesh(&kitten(), &out, &stream);
    assert_refused(&run, &stream, &out, "another circmesh run");
    let after: Vec<(String, Vec<u8>)> = names(&stream)
        .into_iter()
        .map(|n| (n.clone(), fs::read(stream.join(&n)).unwrap()))
        .collect();
    assert_eq!(before, after, "the locked directory is untouched");
    marker.unlock().unwrap();
    let run = mesh(&kitten(), &out, &stream);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

#[test]
fn input_or_output_inside_the_stream_directory_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let stream = dir.path().join("tiles");
    let out = dir.path().join("out.ply");
    assert!(mesh(&kitten(), &out, &stream).status.success());
    fs::remove_file(&out).unwrap();
    // an input that a later run could have replaced or removed
    let input = stream.join("tile-00000.ply");
    let tile = fs::read(&input).unwrap();
    let run = mesh(&input, &out, &stream);
    assert_refused(&run, &stream, &out, "the input");
    assert_eq!(fs::read(&input).unwrap(), tile);
    let inner_out = stream.join("mesh.ply");
    let run = mesh(&kitten(), &inner_out, &stream);
    assert_refused(&run, &stream, &inner_out, "the output");
}

#[test]
fn marker_that_is_not_a_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let stream = dir.path().join("tiles");
    fs::create_dir_all(stream.join(MARKER)).unwrap();
    let out = dir.path().join("out.ply");
    let run = mesh(&kitten(), &out, &stream);
    assert_refused(&run, &stream, &out, "not a regular file");
}
