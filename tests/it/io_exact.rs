//! Output vertices are the input points, bit for bit: georeferenced double coordinates (UTM-like
//! x ~ 512345, y ~ 4123456) and clouds whose points differ only in bits float32 drops come out
//! unchanged, in memory, in tiles and out of core; an output name circmesh cannot write is a
//! usage error before any work.

use crate::common::cli::{mesh_cpu, run as circmesh};
use circmesh::io::{read_mesh, write_mesh};
use circmesh::mesh::Mesh;
use std::path::Path;

/// `n` points on a wavy sheet of about 40 m, shifted to UTM-like coordinates, as a binary
/// double PLY. Spacing ~0.5 m: float32 (a ulp of 0.25-0.5 m at these magnitudes) would move
/// almost every point.
fn utm_sheet(path: &Path, n_side: usize) -> Vec<[f64; 3]> {
    let mut pts = Vec::new();
    for i in 0..n_side {
        for j in 0..n_side {
            let (u, v) = (i as f64 * 0.5, j as f64 * 0.5);
            // irrational-looking offsets so no coordinate is a short binary fraction
            let u = u + 0.137 * ((j * 7 + i * 3) % 5) as f64 / 5.0;
            let v = v + 0.113 * ((i * 11 + j) % 7) as f64 / 7.0;
            let z = 100.0 + 1.3 * (u * 0.31).sin() * (v * 0.27).cos();
            pts.push([512_345.0 + u, 4_123_456.0 + v, z]);
        }
    }
    write_double_ply(path, &pts);
    pts
}

fn write_double_ply(path: &Path, pts: &[[f64; 3]]) {
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty double x\n\
         property double y\nproperty double z\nend_header\n",
        pts.len()
    )
    .into_bytes();
    for p in pts {
        for c in p {
            out.extend(c.to_le_bytes());
        }
    }
    std::fs::write(path, out).unwrap();
}

fn assert_bit_identical(input: &[[f64; 3]], output: &Path) {
    let mesh = read_mesh(output).unwrap();
    assert_eq!(mesh.vertices.len(), input.len());
    let moved = input
        .iter()
        .zip(&mesh.vertices)
        .filter(|(a, b)| a.map(f64::to_bits) != b.map(f64::to_bits))
        .count();
    assert_eq!(moved, 0, "{moved} of {} vertices changed", input.len());
    assert!(!mesh.faces.is_empty(), "meshed nothing");
}

#[test]
fn utm_coordinates_are_written_exactly_in_every_mode() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("utm.ply");
    let pts = utm_sheet(&input, 60);
    for (name, extra) in [
        ("whole.ply", vec!["--tile-points", "0"]),
        ("tiles.ply", vec!["--tile-points", "1200"]),
        (
            "spilled.ply",
            vec!["--tile-points", "1200", "--spill-above", "0"],
        ),
        ("whole.obj", vec!["--tile-points", "0"]),
    ] {
        let out = dir.path().join(name);
        let r = mesh_cpu(&input, &out, &extra);
        assert!(
            r.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
        assert_bit_identical(&pts, &out);
    }
}

#[test]
fn points_differing_below_float_precision_stay_apart() {
    // magnitudes where f32 is fine for the range but not for the bits
    let vertices: Vec<[f64; 3]> = (0..4)
        .map(|k| [1.0 + k as f64 * 1e-12, 0.3 + k as f64 * 1e-13, 0.1])
        .collect();
    let mesh = Mesh {
        vertices: vertices.clone(),
        faces: vec![[0, 1, 2], [0, 2, 3]],
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.ply");
    write_mesh(&out, &mesh).unwrap();
    let back = read_mesh(&out).unwrap();
    for (a, b) in vertices.iter().zip(&back.vertices) {
        assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
    }
}

#[test]
fn float_exact_clouds_stay_float() {
    // every coordinate is an f32 value: the file stays as compact as its input
    let mesh = Mesh {
        vertices: vec![[0.5, 1.25, -3.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        faces: vec![[0, 1, 2]],
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.ply");
    write_mesh(&out, &mesh).unwrap();
    let bytes = std::fs::read(&out).unwrap();
    let text = String::from_utf8_lossy(&bytes);
    assert!(text.contains("property float x"), "{text}");
}

#[test]
fn unknown_output_extension_is_a_usage_error_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mesh.stl");
    let kitten = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/kitten.ply");
    let r = circmesh(&["mesh", kitten, "-o", out.to_str().unwrap(), "-q"]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("mesh.stl") && err.contains(".ply"), "{err}");
    assert!(!out.exists());
}
