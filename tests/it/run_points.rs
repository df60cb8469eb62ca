//! The in-memory library entry `circmesh::mesh_points` (what the Python package calls) and the
//! cancel flag: the same faces as `mesh_file` on the same points, the `--tile-points` mapping,
//! and a cancelled run that stops with `MeshError::Cancelled` and leaves no output.

use crate::common::detect::repo;
use circmesh::detect::CpuDetector;
use circmesh::model::shipped::shipped_model;
use circmesh::progress::{Cancel, Progress};
use circmesh::{mesh_file, mesh_points, Decomposition, MeshError, RunOptions, RunSummary};

fn kitten() -> std::path::PathBuf {
    repo("examples/kitten.ply")
}

fn options(tile_points: Option<u64>) -> RunOptions {
    let mut opts = RunOptions::default();
    opts.set_tile_points(tile_points);
    opts
}

#[test]
fn tile_points_maps_like_the_cli_flag() {
    let auto = options(None);
    assert_eq!(auto.decomposition, Decomposition::Auto);
    assert_eq!(auto.tiles.tile_points, 200_000);
    let whole = options(Some(0));
    assert_eq!(whole.decomposition, Decomposition::Whole);
    assert_eq!(whole.tiles.tile_points, 200_000);
    let tiles = options(Some(1_500));
    assert_eq!(tiles.decomposition, Decomposition::Tiles);
    assert_eq!(tiles.tiles.tile_points, 1_500);
}

#[test]
fn mesh_points_gives_mesh_files_faces_on_its_route() {
    let dir = tempfile::tempdir().unwrap();
    let det = CpuDetector::new(shipped_model().unwrap());
    let cloud = circmesh::io::read_points(&kitten()).unwrap();
    // Auto with 2,000-point tiles (the kitten has 5,210): tiled in memory, as mesh_file does
    let mut auto = options(None);
    auto.tiles.tile_points = 2_000;
    for (opts, tiled) in [(auto, true), (options(Some(0)), false)] {
        let (mesh, summary) = mesh_points(&cloud, &det, &opts, &Progress::hidden()).unwrap();
        assert_eq!(matches!(summary, RunSummary::Tiled(_)), tiled);
        assert_eq!(mesh.vertices, cloud.points);
        assert!(mesh.faces.len() > 9_000, "{} faces", mesh.faces.len());
        let out = dir.path().join(format!("tiled-{tiled}.ply"));
        mesh_file(&kitten(), &out, &det, &opts, &Progress::hidden()).unwrap();
        assert_eq!(circmesh::io::read_mesh(&out).unwrap().faces, mesh.faces);
    }
}

#[test]
fn a_cancelled_run_stops_on_every_path_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let det = CpuDetector::new(shipped_model().unwrap());
    let cloud = circmesh::io::read_points(&kitten()).unwrap();
    let cancel = Cancel::new();
    let progress = Progress::hidden().with_cancel(cancel.clone());
    // not yet cancelled: the flag changes nothing
    let whole = options(Some(0));
    assert!(mesh_points(&cloud, &det, &whole, &progress).is_ok());
    cancel.cancel();
    let tiles = options(Some(2_000));
    for opts in [&whole, &tiles] {
        let err = mesh_points(&cloud, &det, opts, &progress).unwrap_err();
        assert!(matches!(err, MeshError::Cancelled), "{err}");
        // the file entry: in memory (Whole) and out of core (Tiles)
        let out = dir.path().join("out.ply");
        let err = mesh_file(&kitten(), &out, &det, opts, &progress).unwrap_err();
        assert!(matches!(err, MeshError::Cancelled), "{err}");
        assert!(!out.exists());
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}
