//! The README's "Bad input" table, end to end through the CLI: every row is a test here (or a
//! named test elsewhere, listed in the table). An error row asserts exit status 1, exactly one
//! line on stderr that names the problem, no panic text, and no output (nor temporary) file; a
//! "works" row compares the faces with those of the same cloud in its plain form.

use crate::common::cli::mesh_cpu as mesh;
use circmesh::io::{read_mesh, read_points};
use circmesh::mesh::check_mesh;
use std::path::{Path, PathBuf};
use std::process::Output;

fn kitten() -> Vec<[f64; 3]> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply");
    read_points(&p).unwrap().points
}

/// Asserts the one-line error contract, and that `dir` holds nothing but `keep`.
fn assert_error(out: &Output, words: &[&str], dir: &Path, keep: &[&Path]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "exit status; stderr: {err}");
    assert_eq!(err.lines().count(), 1, "exactly one line: {err:?}");
    assert!(err.starts_with("circmesh: error: "), "{err}");
    assert!(err.ends_with('\n'), "{err:?}");
    for w in words {
        assert!(err.contains(w), "missing {w:?} in: {err}");
    }
    for bad in ["panicked", "RUST_BACKTRACE", "stack backtrace"] {
        assert!(!err.contains(bad), "panic text: {err}");
    }
    let mut left: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| !keep.contains(&p.as_path()))
        .collect();
    left.sort();
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[derive(Clone, Copy, PartialEq)]
enum Ply {
    LeFloat,
    LeDouble,
    BeFloat,
    BeDouble,
}

/// A binary PLY of `points` that claims `count` vertices.
fn ply_bytes(points: &[[f64; 3]], kind: Ply, count: usize) -> Vec<u8> {
    let (format, ty) = match kind {
        Ply::LeFloat => ("binary_little_endian", "float"),
        Ply::LeDouble => ("binary_little_endian", "double"),
        Ply::BeFloat => ("binary_big_endian", "float"),
        Ply::BeDouble => ("binary_big_endian", "double"),
    };
    let mut out = format!(
        "ply\nformat {format} 1.0\nelement vertex {count}\nproperty {ty} x\n\
         property {ty} y\nproperty {ty} z\nend_header\n"
    )
    .into_bytes();
    for &c in points.iter().flatten() {
        match kind {
            Ply::LeFloat => out.extend((c as f32).to_le_bytes()),
            Ply::LeDouble => out.extend(c.to_le_bytes()),
            Ply::BeFloat => out.extend((c as f32).to_be_bytes()),
            Ply::BeDouble => out.extend(c.to_be_bytes()),
        }
    }
    out
}

fn write_ply(dir: &Path, name: &str, points: &[[f64; 3]], kind: Ply) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, ply_bytes(points, kind, points.len())).unwrap();
    p
}

/// Meshes `input` successfully and returns the faces; checks the vertex count and manifoldness.
fn faces_of(input: &Path, out: &Path, extra: &[&str], n_points: usize) -> Vec<[u32; 3]> {
    let run = mesh(input, out, extra);
    assert!(
        run.status.success(),
        "{}: {}",
        input.display(),
        String::from_utf8_lossy(&run.stderr)
    );
    let m = read_mesh(out).unwrap();
    assert_eq!(m.vertices.len(), n_points, "every input point is written");
    let rep = check_mesh(&m);
    assert_eq!(rep.non_manifold_edges, 0, "{rep:?}");
    assert!(!m.faces.is_empty());
    m.faces
}

/// n points on a wavy grid patch (not coplanar), the shape of tests/it/cloud_validate.rs.
fn patch(n: usize) -> Vec<[f64; 3]> {
    let side = (n as f64).sqrt().ceil() as usize;
    (0..n)
        .map(|i| {
            let (u, v) = ((i % side) as f64, (i / side) as f64);
            [u, v, 0.3 * (u * 0.7).sin() * (v * 0.5).cos()]
        })
        .collect()
}

// ---- file format errors ----

const HEADER_100: &str = "ply\nformat binary_little_endian 1.0\nelement vertex 100\n\
                          property float x\nproperty float y\nproperty float z\nend_header\n";

#[test]
fn header_only_ply() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("h.ply");
    std::fs::write(&input, HEADER_100).unwrap();
    let out = dir.path().join("out.ply");
    let run = mesh(&input, &out, &[]);
    assert_error(
        &run,
        &[
            "h.ply",
            "header declares 100 'vertex' records",
            "the file has only",
        ],
        dir.path(),
        &[&input],
    );
}

#[test]
fn truncated_binary_ply() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = ply_bytes(&patch(100), Ply::LeFloat, 100);
    bytes.truncate(bytes.len() - 7);
    let input = dir.path().join("t.ply");
    std::fs::write(&input, bytes).unwrap();
    let out = dir.path().join("out.ply");
    for extra in [&[][..], &["--tile-points", "40"]] {
        let run = mesh(&input, &out, extra);
        assert_error(
            &run,
            &["t.ply", "data ends after 99 of 100 vertices", "truncated"],
            dir.path(),
            &[&input],
        );
    }
}

#[test]
fn vertex_count_larger_than_data() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("c.ply");
    std::fs::write(&input, ply_bytes(&patch(100), Ply::LeFloat, 200)).unwrap();
    let out = dir.path().join("out.ply");
    let run = mesh(&input, &out, &[]);
    assert_error(
        &run,
        &[
            "c.ply",
            "header declares 200 'vertex' records",
            "the file has only",
        ],
        dir.path(),
        &[&input],
    );
}

#[test]
fn unknown_format_extension() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.ply");
    let foo = dir.path().join("cloud.foo");
    std::fs::write(&foo, b"1 2 3\n4 5 6\n").unwrap();
    let none = dir.path().join("cloud");
    std::fs::write(&none, b"1 2 3\n4 5 6\n").unwrap();
    let run = mesh(&foo, &out, &[]);
    assert_error(
        &run,
        &["cloud.foo", "unsupported input format '.foo'", ".ply, .xyz"],
        dir.path(),
        &[&foo, &none],
    );
    let run = mesh(&none, &out, &[]);
    assert_error(
        &run,
        &["unsupported input format '(no extension)'"],
        dir.path(),
        &[&foo, &none],
    );
}

#[test]
fn ply_extension_but_not_ply() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("model.ply");
    std::fs::write(&input, b"solid cube\nfacet normal 0 0 1\nendsolid\n").unwrap();
    let out = dir.path().join("out.ply");
    let run = mesh(&input, &out, &[]);
    assert_error(
        &run,
        &["model.ply", "not a PLY file"],
        dir.path(),
        &[&input],
    );
}

// ---- PLY variants that work ----

#[test]
fn ply_with_list_properties_and_extra_elements_works() {
    let dir = tempfile::tempdir().unwrap();
    let pts = kitten();
    let plain = write_ply(dir.path(), "plain.ply", &pts, Ply::LeFloat);
    let reference = faces_of(&plain, &dir.path().join("a.ply"), &[], pts.len());
    // An element before the vertices, a list property between x/y/z, a colour, faces and an
    // extra element after them.
    let mut bytes = format!(
        "ply\nformat binary_little_endian 1.0\ncomment extra stuff\nelement camera 1\n\
         property float fov\nproperty list uchar float params\nelement vertex {}\n\
         property float x\nproperty list uchar int tags\nproperty float y\n\
         property uchar red\nproperty float z\nelement face 1\n\
         property list uchar int vertex_indices\nelement edge 1\nproperty int vertex1\n\
         property int vertex2\nend_header\n",
        pts.len()
    )
    .into_bytes();
    bytes.extend(1.5f32.to_le_bytes());
    bytes.push(2);
    bytes.extend(7f32.to_le_bytes());
    bytes.extend(8f32.to_le_bytes());
    for (i, p) in pts.iter().enumerate() {
        bytes.extend((p[0] as f32).to_le_bytes());
        let tags = (i % 3) as u8;
        bytes.push(tags);
        for t in 0..tags as i32 {
            bytes.extend(t.to_le_bytes());
        }
        bytes.extend((p[1] as f32).to_le_bytes());
        bytes.push(200);
        bytes.extend((p[2] as f32).to_le_bytes());
    }
    bytes.push(3);
    for v in [0i32, 1, 2] {
        bytes.extend(v.to_le_bytes());
    }
    for v in [0i32, 1] {
        bytes.extend(v.to_le_bytes());
    }
    let fancy = dir.path().join("fancy.ply");
    std::fs::write(&fancy, bytes).unwrap();
    let faces = faces_of(&fancy, &dir.path().join("b.ply"), &[], pts.len());
    assert_eq!(
        faces, reference,
        "extra properties and elements change nothing"
    );
}

#[test]
fn big_endian_and_double_ply_work() {
    let dir = tempfile::tempdir().unwrap();
    let pts = kitten();
    let mut faces = Vec::new();
    for (i, kind) in [Ply::LeFloat, Ply::BeFloat, Ply::LeDouble, Ply::BeDouble]
        .into_iter()
        .enumerate()
    {
        let input = write_ply(dir.path(), &format!("in{i}.ply"), &pts, kind);
        faces.push(faces_of(
            &input,
            &dir.path().join(format!("out{i}.ply")),
            &[],
            pts.len(),
        ));
    }
    assert_eq!(faces[1], faces[0], "big endian float = little endian float");
    assert_eq!(
        faces[3], faces[2],
        "big endian double = little endian double"
    );
    // The kitten's coordinates are f32 values, so double storage holds the same points.
    assert_eq!(faces[2], faces[0], "double = float for f32-exact points");
}

// ---- invalid coordinates ----

fn with_non_finite() -> Vec<[f64; 3]> {
    let mut pts = kitten();
    pts.push([f64::NAN, 0.0, 0.0]);
    pts.push([0.0, f64::INFINITY, 0.0]);
    pts.push([0.0, 0.0, f64::NEG_INFINITY]);
    pts
}

#[test]
fn nan_and_inf_rejected_with_their_count() {
    let dir = tempfile::tempdir().unwrap();
    let pts = with_non_finite();
    let input = write_ply(dir.path(), "nan.ply", &pts, Ply::LeFloat);
    let out = dir.path().join("out.ply");
    let first = format!("first at index {}", pts.len() - 3);
    for extra in [&[][..], &["--tile-points", "2000"]] {
        let run = mesh(&input, &out, extra);
        assert_error(
            &run,
            &[
                "3 point(s) have NaN or infinite coordinates",
                &first,
                "--drop-invalid",
            ],
            dir.path(),
            &[&input],
        );
    }
}

#[test]
fn nan_and_inf_dropped_with_drop_invalid() {
    let dir = tempfile::tempdir().unwrap();
    let clean = kitten();
    let plain = write_ply(dir.path(), "plain.ply", &clean, Ply::LeFloat);
    let reference = faces_of(&plain, &dir.path().join("a.ply"), &[], clean.len());
    let pts = with_non_finite();
    let input = write_ply(dir.path(), "nan.ply", &pts, Ply::LeFloat);
    // The invalid points come last, so every face keeps its indices.
    let faces = faces_of(
        &input,
        &dir.path().join("b.ply"),
        &["--drop-invalid"],
        pts.len(),
    );
    assert_eq!(faces, reference);
    let tiled = faces_of(
        &input,
        &dir.path().join("c.ply"),
        &["--drop-invalid", "--tile-points", "2000"],
        pts.len(),
    );
    let n = clean.len() as u32;
    assert!(tiled.iter().flatten().all(|&v| v < n), "no face uses them");
}

// ---- degenerate clouds ----

#[test]
fn fewer_points_than_k_plus_one() {
    let dir = tempfile::tempdir().unwrap();
    let input = write_ply(dir.path(), "few.ply", &patch(30), Ply::LeFloat);
    let out = dir.path().join("out.ply");
    for extra in [&[][..], &["--tile-points", "10"]] {
        let run = mesh(&input, &out, extra);
        assert_error(
            &run,
            &["needs at least K+1 = 51 distinct points, got 30"],
            dir.path(),
            &[&input],
        );
    }
    // 60 points of which 40 distinct.
    let mut pts = patch(40);
    pts.extend_from_within(0..20);
    let input2 = write_ply(dir.path(), "dups.ply", &pts, Ply::LeFloat);
    let run = mesh(&input2, &out, &[]);
    assert_error(
        &run,
        &["needs at least K+1 = 51 distinct points, got 40"],
        dir.path(),
        &[&input, &input2],
    );
}

#[test]
fn all_points_identical() {
    let dir = tempfile::tempdir().unwrap();
    let input = write_ply(
        dir.path(),
        "same.ply",
        &[[1.0, 2.0, 3.0]; 100],
        Ply::LeFloat,
    );
    let out = dir.path().join("out.ply");
    for extra in [&[][..], &["--tile-points", "10"]] {
        let run = mesh(&input, &out, extra);
        assert_error(
            &run,
            &["all 100 points are identical"],
            dir.path(),
            &[&input],
        );
    }
}

#[test]
fn exact_duplicates_are_left_unused() {
    let dir = tempfile::tempdir().unwrap();
    let clean = kitten();
    let plain = write_ply(dir.path(), "plain.ply", &clean, Ply::LeFloat);
    let reference = faces_of(&plain, &dir.path().join("a.ply"), &[], clean.len());
    let mut pts = clean.clone();
    pts.extend_from_within(0..500);
    pts.extend_from_within(100..200);
    let input = write_ply(dir.path(), "dups.ply", &pts, Ply::LeFloat);
    let faces = faces_of(&input, &dir.path().join("b.ply"), &[], pts.len());
    assert_eq!(
        faces, reference,
        "later copies are not used; the rest is unchanged"
    );
}

#[test]
fn near_duplicates_mesh_into_a_manifold() {
    let dir = tempfile::tempdir().unwrap();
    let mut pts = kitten();
    let n = pts.len();
    // 200 copies moved by ~1e-6 of the point spacing (the kitten's spacing is ~2e-2), and 200
    // moved by one f32 step.
    for i in 0..200 {
        let p = pts[i * 13];
        pts.push([p[0] + 3e-8, p[1] - 2e-8, p[2] + 1e-8]);
        let q = pts[i * 17 + 5];
        pts.push(q.map(|c| f32::from_bits((c as f32).to_bits() + 1) as f64));
    }
    let input = write_ply(dir.path(), "near.ply", &pts, Ply::LeDouble);
    let faces = faces_of(&input, &dir.path().join("out.ply"), &[], pts.len());
    let m = circmesh::mesh::Mesh {
        vertices: pts.clone(),
        faces,
    };
    let rep = check_mesh(&m);
    assert!(rep.is_manifold(), "{rep:?}");
    assert!(
        rep.faces as f64 > 1.7 * n as f64,
        "the surface is still meshed: {rep:?}"
    );
}

#[test]
fn collinear_cloud_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let line: Vec<[f64; 3]> = (0..100)
        .map(|i| [i as f64, 2.0 * i as f64, -(i as f64)])
        .collect();
    let input = write_ply(dir.path(), "line.ply", &line, Ply::LeFloat);
    let out = dir.path().join("out.ply");
    for extra in [&[][..], &["--tile-points", "10"]] {
        let run = mesh(&input, &out, extra);
        assert_error(
            &run,
            &["all 100 points are collinear"],
            dir.path(),
            &[&input],
        );
    }
}

#[test]
fn coplanar_cloud_meshes() {
    let dir = tempfile::tempdir().unwrap();
    // A jittered planar grid (a regular grid has cocircular ties everywhere).
    let pts: Vec<[f64; 3]> = (0..900)
        .map(|i| {
            let (u, v) = ((i % 30) as f64, (i / 30) as f64);
            let j = ((i * 7919) % 101) as f64 / 101.0 - 0.5;
            [u + 0.2 * j, v - 0.15 * j, 5.0]
        })
        .collect();
    let input = write_ply(dir.path(), "plane.ply", &pts, Ply::LeFloat);
    let faces = faces_of(&input, &dir.path().join("out.ply"), &[], pts.len());
    assert!(faces.len() > pts.len(), "{} faces", faces.len());
}

// ---- extreme coordinate scales ----

#[test]
fn extreme_scales_mesh_like_unit_scale() {
    let dir = tempfile::tempdir().unwrap();
    let pts = kitten();
    let unit = write_ply(dir.path(), "unit.ply", &pts, Ply::LeDouble);
    let reference = faces_of(&unit, &dir.path().join("unit-out.ply"), &[], pts.len());
    let tiled_ref = faces_of(
        &unit,
        &dir.path().join("unit-tiled.ply"),
        &["--tile-points", "2000"],
        pts.len(),
    );
    for s in [1e30, 1e-30, 1e200, 1e-200] {
        let scaled: Vec<[f64; 3]> = pts.iter().map(|p| p.map(|c| c * s)).collect();
        let input = write_ply(dir.path(), &format!("s{s:e}.ply"), &scaled, Ply::LeDouble);
        let out = dir.path().join(format!("s{s:e}-out.ply"));
        let faces = faces_of(&input, &out, &[], pts.len());
        assert_eq!(faces, reference, "scale {s:e}");
        // The written vertices are the input points (as f32 where they fit, else f64).
        let written = read_mesh(&out).unwrap().vertices;
        for (w, p) in written.iter().zip(&scaled) {
            for k in 0..3 {
                let rel = ((w[k] - p[k]) / p[k]).abs();
                assert!(p[k] == 0.0 || rel < 1e-7, "scale {s:e}: {w:?} vs {p:?}");
            }
        }
        if (1e-40..1e40).contains(&s) {
            let tiled = faces_of(
                &input,
                &dir.path().join(format!("s{s:e}-tiled.ply")),
                &["--tile-points", "2000"],
                pts.len(),
            );
            assert_eq!(tiled, tiled_ref, "tiled, scale {s:e}");
        }
    }
}

#[test]
fn extreme_scale_tiled_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let pts: Vec<[f64; 3]> = kitten().iter().map(|p| p.map(|c| c * 1e-200)).collect();
    let input = write_ply(dir.path(), "tiny.ply", &pts, Ply::LeDouble);
    let out = dir.path().join("out.ply");
    let run = mesh(&input, &out, &["--tile-points", "2000"]);
    assert_error(
        &run,
        &[
            "outside the range tiled meshing supports",
            "--tile-points 0",
        ],
        dir.path(),
        &[&input],
    );
}

// ---- model files ----

fn shipped_model_bytes() -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("models/circmesh-v1.onnx")).unwrap()
}

fn model_error(model_bytes: &[u8], words: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let pts = patch(100);
    let input = write_ply(dir.path(), "in.ply", &pts, Ply::LeFloat);
    let model = dir.path().join("m.onnx");
    std::fs::write(&model, model_bytes).unwrap();
    let out = dir.path().join("out.ply");
    let run = mesh(&input, &out, &["--model", model.to_str().unwrap()]);
    let mut all = vec!["model file", "m.onnx"];
    all.extend_from_slice(words);
    assert_error(&run, &all, dir.path(), &[&input, &model]);
}

#[test]
fn truncated_model_file() {
    let b = shipped_model_bytes();
    model_error(&b[..b.len() / 2], &["corrupted/truncated ONNX"]);
}

#[test]
fn corrupted_model_file() {
    let mut b = shipped_model_bytes();
    for (i, x) in b.iter_mut().take(256).enumerate() {
        *x = (i as u8).wrapping_mul(37) ^ 0xa5;
    }
    model_error(&b, &["corrupted/truncated ONNX"]);
}

#[test]
fn model_of_another_architecture() {
    use circmesh::model::config::CONFIG_KEY;
    use circmesh::model::onnx::ModelProto;
    use prost::Message;
    let mut p = ModelProto::decode(shipped_model_bytes().as_slice()).unwrap();
    let e = p
        .metadata_props
        .iter_mut()
        .find(|e| e.key == CONFIG_KEY)
        .unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&e.value).unwrap();
    v["architecture"] = "pointnet-9000".into();
    e.value = v.to_string();
    model_error(
        &p.encode_to_vec(),
        &["architecture pointnet-9000, expected circnet-star-v1"],
    );
    // An ONNX file without circmesh's metadata.
    let mut p = ModelProto::decode(shipped_model_bytes().as_slice()).unwrap();
    p.metadata_props.clear();
    model_error(&p.encode_to_vec(), &[]);
}

// ---- output paths ----

#[test]
fn output_directory_not_writable() {
    let dir = tempfile::tempdir().unwrap();
    let input = write_ply(dir.path(), "in.ply", &patch(100), Ply::LeFloat);
    // Under a regular file: no directory can be created there, even by root.
    let file = dir.path().join("somefile");
    std::fs::write(&file, b"not a directory").unwrap();
    let out = file.join("out.ply");
    let run = mesh(&input, &out, &[]);
    assert_error(
        &run,
        &["output directory", "somefile", "is not a directory"],
        dir.path(),
        &[&input, &file],
    );
    // The output path is itself a directory.
    let sub = dir.path().join("sub");
    std::fs::create_dir(&sub).unwrap();
    let run = mesh(&input, &sub, &[]);
    assert_error(
        &run,
        &["output path", "is a directory"],
        dir.path(),
        &[&input, &file, &sub],
    );
    // A read-only directory (root ignores permissions, so only checked for other users).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let ro = dir.path().join("ro");
        std::fs::create_dir(&ro).unwrap();
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
        if std::fs::write(ro.join("probe"), b"").is_err() {
            let run = mesh(&input, &ro.join("out.ply"), &[]);
            assert_error(
                &run,
                &["cannot write to", "ro/out.ply", "ermission denied"],
                dir.path(),
                &[&input, &file, &sub, &ro],
            );
            assert_eq!(std::fs::read_dir(&ro).unwrap().count(), 0);
        }
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    // --stream under a regular file.
    let out = dir.path().join("out.ply");
    let stream = file.join("tiles");
    let run = mesh(&input, &out, &["--stream", stream.to_str().unwrap()]);
    assert_error(
        &run,
        &["stream directory", "somefile/tiles", "ot a directory"],
        dir.path(),
        &[&input, &file, &sub, &dir.path().join("ro")],
    );
}

#[test]
fn output_path_equal_to_input() {
    let dir = tempfile::tempdir().unwrap();
    let pts = patch(100);
    let input = write_ply(dir.path(), "in.ply", &pts, Ply::LeFloat);
    let before = std::fs::read(&input).unwrap();
    let link = dir.path().join("link.ply");
    std::fs::hard_link(&input, &link).unwrap();
    let other_spelling = dir.path().join(".").join("in.ply");
    for out in [&input, &link, &other_spelling] {
        for extra in [&[][..], &["--tile-points", "40"]] {
            let run = mesh(&input, out, extra);
            assert_error(
                &run,
                &["is the input file", "choose another output path"],
                dir.path(),
                &[&input, &link],
            );
            assert_eq!(std::fs::read(&input).unwrap(), before, "input untouched");
        }
    }
}
