//! End-to-end CLI tests on the shipped example scan with the shipped model: mesh invariants,
//! exit codes, one-line errors, and nothing half-written.

use crate::common::cli::run as circmesh;
use circmesh::io::{read_mesh, read_points};
use circmesh::mesh::check_mesh;
use std::path::{Path, PathBuf};
use std::process::Output;

fn example() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn meshes_the_example_into_a_manifold_mesh_of_the_input_points() {
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("kitten.ply");
    let out = circmesh(&[
        "mesh",
        example().to_str().unwrap(),
        "-o",
        out_path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "stderr: {}", stderr(&out));
    assert!(
        stderr(&out).contains("triangles"),
        "summary line missing: {}",
        stderr(&out)
    );
    let input = read_points(&example()).unwrap();
    let mesh = read_mesh(&out_path).unwrap();
    // Vertices are exactly the input points, in input order (PLY float storage).
    assert_eq!(mesh.vertices.len(), input.points.len());
    for (a, b) in mesh.vertices.iter().zip(&input.points) {
        for c in 0..3 {
            assert_eq!(a[c] as f32, b[c] as f32);
        }
    }
    let report = check_mesh(&mesh);
    assert_eq!(report.non_manifold_edges, 0, "{report:?}");
    assert_eq!(report.non_manifold_vertices, 0, "{report:?}");
    assert_eq!(report.inconsistent_edges, 0, "{report:?}");
    // A closed scan surface has about two triangles per point; most points must be used and
    // few edges left open.
    let n = input.points.len();
    assert!(report.faces as f64 > 1.7 * n as f64, "{report:?}");
    assert!(
        report.unused_vertices as f64 <= 0.05 * n as f64,
        "{report:?}"
    );
    assert!(
        (report.boundary_edges as f64) < 0.05 * report.edges as f64,
        "{report:?}"
    );
    // Nothing but the output is left in the directory (no temporary files).
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(names.len(), 1);
}

#[test]
fn writes_obj_by_extension() {
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("kitten.obj");
    let out = circmesh(&[
        "mesh",
        example().to_str().unwrap(),
        "-o",
        out_path.to_str().unwrap(),
        "-q",
    ]);
    assert!(out.status.success(), "stderr: {}", stderr(&out));
    assert!(
        stderr(&out).is_empty(),
        "-q must be silent: {}",
        stderr(&out)
    );
    let text = std::fs::read_to_string(&out_path).unwrap();
    assert!(text.lines().any(|l| l.starts_with("v ")));
    assert!(text.lines().any(|l| l.starts_with("f ")));
    let mesh = read_mesh(&out_path).unwrap();
    assert_eq!(check_mesh(&mesh).non_manifold_edges, 0);
}

#[test]
fn missing_output_directory_fails_in_one_line_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("no/such/dir/out.ply");
    let out = circmesh(&[
        "mesh",
        example().to_str().unwrap(),
        "-o",
        out_path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("does not exist"), "{err}");
    assert!(!out_path.exists());
}

#[test]
fn bad_input_and_bad_model_are_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("out.ply");
    let empty = dir.path().join("empty.ply");
    std::fs::write(&empty, b"").unwrap();
    let garbage_model = dir.path().join("garbage.onnx");
    std::fs::write(&garbage_model, b"\x08\x07not really a model file at all").unwrap();
    let cases: Vec<Vec<String>> = vec![
        vec!["mesh".into(), "/no/such/input.ply".into()],
        vec!["mesh".into(), empty.display().to_string()],
        vec![
            "mesh".into(),
            example().display().to_string(),
            "--model".into(),
            garbage_model.display().to_string(),
        ],
        // (an out-of-range --threshold is a usage error, exit 2: tests/it/process_exits.rs)
    ];
    for mut args in cases {
        args.extend(["-o".to_string(), out_path.display().to_string()]);
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = circmesh(&argv);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{argv:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{argv:?}: {err}");
        assert!(err.starts_with("circmesh: error: "), "{argv:?}: {err}");
        assert!(!out_path.exists(), "{argv:?} left an output");
    }
}

#[test]
fn usage_errors_exit_2() {
    let out = circmesh(&["mesh"]);
    assert_eq!(out.status.code(), Some(2));
    let out = circmesh(&["mesh", "a.ply", "-o", "b.ply", "--backend", "tpu"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn info_describes_cloud_and_model() {
    let out = circmesh(&["info", example().to_str().unwrap()]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("5210"), "{text}");
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/circmesh-v1.onnx");
    let out = circmesh(&["info", model.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("circnet-star-v1"), "{text}");
}
