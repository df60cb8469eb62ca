//! Helpers shared by the model/detect/knn/decode integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

pub fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

pub fn repo(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(name)
}

/// Minimal reader for the golden cloud: binary little-endian PLY whose first vertex properties
/// are `float x, y, z` (any further float/double properties are skipped).
pub fn read_ply_xyz(path: &Path) -> Vec<[f64; 3]> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let end = b"end_header\n";
    let hlen = bytes
        .windows(end.len())
        .position(|w| w == end)
        .expect("PLY header")
        + end.len();
    let header = std::str::from_utf8(&bytes[..hlen]).unwrap();
    assert!(header.contains("format binary_little_endian 1.0"));
    let mut n = 0usize;
    let mut props: Vec<(String, usize)> = Vec::new();
    let mut in_vertex = false;
    for line in header.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["element", "vertex", c] => {
                n = c.parse().unwrap();
                in_vertex = true;
            }
            ["element", ..] => in_vertex = false,
            ["property", ty, name] if in_vertex => {
                let size = match *ty {
                    "float" | "float32" => 4,
                    "double" | "float64" => 8,
                    t => panic!("unsupported property type {t}"),
                };
                props.push((name.to_string(), size));
            }
            _ => {}
        }
    }
    assert_eq!(props[0].0, "x");
    assert!(props[..3].iter().all(|p| p.1 == 4));
    let stride: usize = props.iter().map(|p| p.1).sum();
    let body = &bytes[hlen..];
    assert!(body.len() >= n * stride);
    (0..n)
        .map(|i| {
            let r = &body[i * stride..];
            std::array::from_fn(|a| {
                f32::from_le_bytes(r[a * 4..a * 4 + 4].try_into().unwrap()) as f64
            })
        })
        .collect()
}

pub fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1.0)
}

/// The first shipped model, `models/circmesh-v1.onnx`. It leaves the holes, cracks and
/// mis-wound fragments that the assembly's completion stages are tested on; the shipped v2
/// leaves far fewer of them, too few for those tests to exercise the stages.
pub fn hole_leaving_model() -> circmesh::model::Model {
    circmesh::model::Model::load(repo(HOLE_LEAVING_MODEL)).unwrap()
}

/// [`hole_leaving_model`]'s file, relative to the repository (for `--model`).
pub const HOLE_LEAVING_MODEL: &str = "models/circmesh-v1.onnx";
