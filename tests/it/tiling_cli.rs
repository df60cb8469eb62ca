//! `circmesh mesh --tile-points N --stream DIR` end to end with the shipped model.

use circmesh::io::{read_mesh, read_points};
use circmesh::mesh::check_mesh;
use std::path::Path;
use std::process::Command;

#[test]
fn tiled_cli_run_streams_tiles_and_writes_a_manifold_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply");
    let out = dir.path().join("kitten.ply");
    let tiles = dir.path().join("tiles");
    let run = Command::new(env!("CARGO_BIN_EXE_circmesh"))
        .args(["mesh", input.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args(["--tile-points", "2000", "--stream", tiles.to_str().unwrap()])
        .args(["--backend", "cpu"])
        .env("XDG_RUNTIME_DIR", "/tmp")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    assert!(err.contains(" tiles"), "summary names the tiles: {err}");
    assert!(err.contains("peak memory"), "{err}");
    let mesh = read_mesh(&out).unwrap();
    assert_eq!(mesh.vertices.len(), read_points(&input).unwrap().len());
    let rep = check_mesh(&mesh);
    assert!(rep.is_manifold(), "{rep:?}");
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tiles.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["done"], true);
    assert_eq!(
        manifest["total_faces"].as_u64().unwrap() as usize,
        mesh.faces.len()
    );
    let n = manifest["total_tiles"].as_u64().unwrap();
    assert!(n >= 3, "{n} tiles");
    for t in manifest["tiles"].as_array().unwrap() {
        assert!(tiles.join(t["file"].as_str().unwrap()).is_file());
    }
    // nothing temporary is left next to the output
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

#[test]
fn tile_points_zero_means_in_memory() {
    let dir = tempfile::tempdir().unwrap();
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply");
    let out = dir.path().join("k.ply");
    let run = Command::new(env!("CARGO_BIN_EXE_circmesh"))
        .args(["mesh", input.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args(["--tile-points", "0", "--backend", "cpu"])
        .env("XDG_RUNTIME_DIR", "/tmp")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    assert!(!err.contains(" tiles"), "{err}");
}

fn kitten_run(out: &Path, extra: &[&str]) -> std::process::Output {
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply");
    Command::new(env!("CARGO_BIN_EXE_circmesh"))
        .args(["mesh", input.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args(["--backend", "cpu"])
        .args(extra)
        .env("XDG_RUNTIME_DIR", "/tmp")
        .output()
        .unwrap()
}

/// `--max-memory`: a budget that cannot hold a useful tile is refused in one line before any
/// work; one that cannot hold the cloud in memory makes the run tiled, with tiles sized to it.
#[test]
fn max_memory_bounds_the_tile_size_or_refuses_early() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.ply");
    let t = std::time::Instant::now();
    let run = kitten_run(&out, &["--max-memory", "100M"]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("--max-memory") && err.contains("at least"),
        "{err}"
    );
    assert!(t.elapsed().as_secs_f64() < 10.0, "refused before the work");
    assert!(!out.exists());
    // in memory forced but over the budget
    let run = kitten_run(&out, &["--max-memory", "132M", "--tile-points", "0"]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{err}");
    assert!(err.contains("drop --tile-points 0"), "{err}");
    assert!(!out.exists());
    // tiles asked for, 140 MB: tiles of ~2,400 points, not 3,000 (130 MB fixed + 4 KB per
    // tile point); a cloud this small would fit in memory, which is cheaper still
    let run = kitten_run(
        &out,
        &["--max-memory", "140M", "--tile-points", "3000", "-v"],
    );
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    let line = err
        .lines()
        .find(|l| l.starts_with("memory budget: tiles of at most"))
        .unwrap_or_else(|| panic!("{err}"));
    let tile: usize = line.split_whitespace().nth(6).unwrap().parse().unwrap();
    assert!((2_000..=2_600).contains(&tile), "{line}");
    assert!(err.contains(" tiles, peak memory"), "{err}");
    let mesh = read_mesh(&out).unwrap();
    assert!(check_mesh(&mesh).is_manifold());
    // a generous budget changes nothing: in memory, same mesh as without it
    let plain = dir.path().join("plain.ply");
    assert!(kitten_run(&plain, &[]).status.success());
    let run = kitten_run(&out, &["--max-memory", "4G"]);
    assert!(run.status.success());
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&plain).unwrap());
}
