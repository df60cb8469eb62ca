//! `mesh --json` and `info --json`: stdout is exactly one JSON object whose numbers are the
//! run's (checked against the mesh written and the points read), for whole and tiled runs.

use crate::common::cli::{command, run as circmesh};
use circmesh::io::{read_mesh, read_points};
use std::path::Path;

fn kitten() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/kitten.ply"))
}

/// Parses all of stdout as one JSON object: anything else on stdout fails.
fn json_of(stdout: &[u8]) -> serde_json::Value {
    let text = std::str::from_utf8(stdout).unwrap();
    assert_eq!(text.lines().count(), 1, "one line on stdout: {text}");
    let v: serde_json::Value = serde_json::from_str(text).unwrap();
    assert!(v.is_object(), "{text}");
    v
}

#[test]
fn mesh_json_is_the_summary_of_the_mesh_written() {
    let dir = tempfile::tempdir().unwrap();
    let points = read_points(kitten()).unwrap().points.len();
    for (name, extra, decomposition) in [
        ("whole.ply", vec!["--tile-points", "0"], "whole"),
        ("tiled.obj", vec!["--tile-points", "3000"], "tiled"),
    ] {
        let out = dir.path().join(name);
        let r = command()
            .args([
                "mesh",
                kitten().to_str().unwrap(),
                "-o",
                out.to_str().unwrap(),
            ])
            .args(["--backend", "cpu", "--json"])
            .args(&extra)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(r.status.success(), "{name}: {err}");
        // the summary line is replaced, not repeated on stderr
        assert!(!err.contains("triangles"), "{name}: {err}");
        let v = json_of(&r.stdout);
        let mesh = read_mesh(&out).unwrap();
        assert_eq!(v["decomposition"], decomposition, "{name}");
        assert_eq!(v["points"], points, "{name}");
        assert_eq!(v["triangles"], mesh.faces.len(), "{name}");
        assert_eq!(v["backend"], "cpu");
        assert_eq!(v["output"], out.to_str().unwrap());
        let mut used = vec![false; mesh.vertices.len()];
        mesh.faces
            .iter()
            .flatten()
            .for_each(|&i| used[i as usize] = true);
        assert_eq!(v["used_points"], used.iter().filter(|&&u| u).count());
        assert!(v["total_seconds"].as_f64().unwrap() > 0.0);
        assert!(v["seconds"]["detect"].as_f64().is_some(), "{v}");
        if decomposition == "tiled" {
            assert!(v["tiles"].as_u64().unwrap() > 1, "{v}");
            assert_eq!(v["output_format"], "OBJ");
        } else {
            assert!(v.get("tiles").is_none());
            assert_eq!(v["output_format"], "PLY (binary little endian)");
        }
    }
}

#[test]
fn info_json_describes_the_cloud() {
    let r = circmesh(&["info", kitten().to_str().unwrap(), "--json"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let v = json_of(&r.stdout);
    let pts = read_points(kitten()).unwrap().points;
    assert_eq!(v["points"], pts.len());
    assert_eq!(v["format"], "PLY (binary little endian)");
    assert_eq!(v["meshable"], true);
    assert!(v["faces"].is_null());
    for axis in 0..3 {
        let lo = pts.iter().map(|p| p[axis]).fold(f64::INFINITY, f64::min);
        let hi = pts
            .iter()
            .map(|p| p[axis])
            .fold(f64::NEG_INFINITY, f64::max);
        let got_lo = v["bbox"]["min"][axis].as_f64().unwrap();
        let got_hi = v["bbox"]["max"][axis].as_f64().unwrap();
        assert!(
            (got_lo - lo).abs() <= 1e-12 * lo.abs().max(1.0),
            "{axis}: {got_lo} {lo}"
        );
        assert!(
            (got_hi - hi).abs() <= 1e-12 * hi.abs().max(1.0),
            "{axis}: {got_hi} {hi}"
        );
    }
    assert!(v["mean_spacing"].as_f64().unwrap() > 0.0);
}

#[test]
fn info_json_of_a_bad_file_is_one_error_line_and_no_stdout() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.ply");
    std::fs::write(&bad, b"ply\nformat ascii 1.0\nelement vertex 3\n").unwrap();
    let r = circmesh(&["info", bad.to_str().unwrap(), "--json"]);
    assert_eq!(r.status.code(), Some(1));
    assert!(r.stdout.is_empty());
    assert_eq!(String::from_utf8_lossy(&r.stderr).lines().count(), 1);
}
