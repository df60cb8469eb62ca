//! The library entry `circmesh::mesh_file`: the decomposition it picks from the options and
//! the input, the same mesh whichever path a small cloud takes, and a budget refusal before
//! any output.

use crate::common::detect::repo;
use circmesh::detect::CpuDetector;
use circmesh::model::shipped::shipped_model;
use circmesh::progress::Progress;
use circmesh::run::{route, Route};
use circmesh::{mesh_file, Decomposition, MeshError, RunOptions, RunSummary};

fn kitten() -> std::path::PathBuf {
    repo("examples/kitten.ply")
}

fn options(decomposition: Decomposition) -> RunOptions {
    let mut opts = RunOptions {
        decomposition,
        ..RunOptions::default()
    };
    opts.tiles.tile_points = 2_000;
    opts
}

#[test]
fn route_follows_the_decomposition_and_the_header() {
    let input = kitten();
    let auto = options(Decomposition::Auto);
    assert_eq!(
        route(&input, &auto).unwrap(),
        Route::InMemory {
            tiles_allowed: true
        }
    );
    // a header declaring more points than spill_above goes out of core before any read
    let mut large = options(Decomposition::Auto);
    large.tiles.spill_above = 1_000;
    assert_eq!(route(&input, &large).unwrap(), Route::OutOfCore);
    // Whole stays in memory even when large; Tiles always reads the file in passes
    large.decomposition = Decomposition::Whole;
    assert_eq!(
        route(&input, &large).unwrap(),
        Route::InMemory {
            tiles_allowed: false
        }
    );
    assert_eq!(
        route(&input, &options(Decomposition::Tiles)).unwrap(),
        Route::OutOfCore
    );
    // streaming tiles needs tiles
    let mut streamed = options(Decomposition::Whole);
    streamed.tiles.stream_dir = Some(std::env::temp_dir().join("never-created"));
    assert_eq!(route(&input, &streamed).unwrap(), Route::OutOfCore);
}

#[test]
fn attributes_read_with_the_cloud_count_against_the_budget() {
    // kitten.ply: 5,210 points with colours and normals; a budget that holds the points
    // read whole but not their attributes too
    let input = kitten();
    let fields = circmesh::io::attribute_fields(&input).unwrap().len() as u64;
    assert!(fields >= 3, "{fields} attributes");
    let n = 5_210;
    let budget = circmesh::tiling::budget::in_memory_bytes(n, 4 * fields);
    let mut opts = options(Decomposition::Auto);
    opts.tiles.max_memory = Some(budget);
    opts.tiles.output_attributes = circmesh::io::AttributeSelection::None;
    assert!(matches!(
        route(&input, &opts).unwrap(),
        Route::InMemory { .. }
    ));
    opts.tiles.output_attributes = circmesh::io::AttributeSelection::All;
    assert_eq!(route(&input, &opts).unwrap(), Route::OutOfCore);
    opts.decomposition = Decomposition::Whole;
    let e = route(&input, &opts).unwrap_err().to_string();
    assert!(e.contains("budget"), "{e}");
}

#[test]
fn whole_over_the_budget_is_refused_before_any_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.ply");
    let mut opts = options(Decomposition::Whole);
    opts.tiles.max_memory = Some(1 << 20);
    let det = CpuDetector::new(shipped_model().unwrap());
    let err = mesh_file(&kitten(), &out, &det, &opts, &Progress::hidden()).unwrap_err();
    assert!(
        matches!(err, MeshError::OverBudget { points: 5210, .. }),
        "{err}"
    );
    assert!(!err.to_string().contains("--"), "no CLI flags: {err}");
    assert!(!out.exists());
}

#[test]
fn every_path_meshes_the_same_points_into_a_manifold_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let det = CpuDetector::new(shipped_model().unwrap());
    let input = kitten();
    let points = circmesh::io::read_points(&input).unwrap().points;
    for (name, decomposition, tiled) in [
        ("whole", Decomposition::Whole, false),
        ("auto", Decomposition::Auto, true),
        ("tiles", Decomposition::Tiles, true),
    ] {
        let out = dir.path().join(format!("{name}.ply"));
        let summary = mesh_file(
            &input,
            &out,
            &det,
            &options(decomposition),
            &Progress::hidden(),
        )
        .unwrap();
        assert_eq!(matches!(summary, RunSummary::Tiled(_)), tiled, "{name}");
        let mesh = circmesh::io::read_mesh(&out).unwrap();
        assert_eq!(
            mesh.vertices, points,
            "{name}: vertices are the input points"
        );
        let report = circmesh::mesh::check_mesh(&mesh);
        assert!(report.is_manifold(), "{name}: {report:?}");
        assert!(
            mesh.faces.len() > 10_000,
            "{name}: {} faces",
            mesh.faces.len()
        );
    }
}
