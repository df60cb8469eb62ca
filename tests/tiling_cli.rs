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
