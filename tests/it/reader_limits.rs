//! Readers trust neither line structure nor declared sizes: an ASCII PLY line with a value too
//! many or too few is refused where it is; a header declaring more records than the file can
//! hold, or more points than a mesh can index, is refused before anything is allocated; a
//! model path that is a device or a huge file is refused before it is read.

use crate::common::cli::mesh_cpu as mesh;
use crate::common::cli::run as circmesh;
use std::fmt::Write as _;
use std::path::Path;
use std::process::Output;
use std::time::{Duration, Instant};

fn assert_one_line(run: &Output, words: &[&str]) {
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("circmesh: error: "), "{err}");
    for w in words {
        assert!(err.contains(w), "missing {w:?} in: {err}");
    }
}

/// An ASCII PLY of a 10 x 10 grid patch; `edit` may change line `i` (0-based body line).
fn ascii_ply(edit: impl Fn(usize, &mut String)) -> String {
    let mut s = String::from(
        "ply\nformat ascii 1.0\nelement vertex 100\nproperty float x\nproperty float y\n\
         property float z\nend_header\n",
    );
    for i in 0..100 {
        let (x, y) = ((i % 10) as f64, (i / 10) as f64);
        let mut line = format!("{x} {y} {}", 0.05 * (x * y).sin());
        edit(i, &mut line);
        writeln!(s, "{line}").unwrap();
    }
    s
}

#[test]
fn ascii_ply_lines_must_match_the_header() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.ply");
    type Edit = fn(usize, &mut String);
    let cases: [(&str, Edit, &str); 2] = [
        (
            "extra.ply",
            |i, l| {
                if i == 9 {
                    l.push_str(" 7")
                }
            },
            "more values",
        ),
        (
            "short.ply",
            |i, l| {
                if i == 9 {
                    *l = l.rsplit_once(' ').unwrap().0.to_string()
                }
            },
            "fewer values",
        ),
    ];
    for (name, edit, what) in cases {
        let input = dir.path().join(name);
        std::fs::write(&input, ascii_ply(edit)).unwrap();
        // body line 10 is the 10th record; the old reader shifted every value after it
        assert_one_line(&mesh(&input, &out, &[]), &[name, "body line 10", what]);
        assert!(!out.exists());
    }
    let input = dir.path().join("good.ply");
    std::fs::write(&input, ascii_ply(|_, _| {})).unwrap();
    let pts = circmesh::io::read_points(&input).unwrap();
    assert_eq!(pts.points[42], [2.0, 4.0, 0.05 * 8f64.sin()]);
}

#[test]
fn sparse_ply_declaring_8_billion_vertices_is_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("sparse.ply");
    let header = "ply\nformat binary_little_endian 1.0\nelement vertex 8000000000\n\
                  property float x\nproperty float y\nproperty float z\nend_header\n";
    std::fs::write(&input, header).unwrap();
    // a sparse file as large as the header claims: the size check cannot catch it
    let f = std::fs::File::options().write(true).open(&input).unwrap();
    f.set_len(header.len() as u64 + 8_000_000_000 * 12).unwrap();
    drop(f);
    let out = dir.path().join("out.ply");
    for extra in [&[][..], &["--tile-points", "0"], &["--tile-points", "5000"]] {
        let t = Instant::now();
        let run = mesh(&input, &out, extra);
        assert_one_line(&run, &["8000000000 points exceed the u32 index range"]);
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "refused before reading"
        );
        assert!(!out.exists());
    }
}

#[test]
fn header_larger_than_the_file_is_refused_before_reading() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("lies.ply");
    let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement vertex 3000000\n\
                      property double x\nproperty double y\nproperty double z\nend_header\n"
        .to_vec();
    bytes.extend(std::iter::repeat_n(0u8, 24 * 100));
    std::fs::write(&input, bytes).unwrap();
    let out = dir.path().join("out.ply");
    let run = mesh(&input, &out, &[]);
    assert_one_line(
        &run,
        &[
            "lies.ply",
            "header declares 3000000 'vertex' records",
            "72000000 bytes",
        ],
    );
    let run = circmesh(&["info", input.to_str().unwrap()]);
    assert_eq!(run.status.code(), Some(1));
}

#[test]
fn model_that_is_a_device_or_too_large_is_refused_before_reading() {
    let dir = tempfile::tempdir().unwrap();
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply");
    let out = dir.path().join("out.ply");
    // an endless device: the old code read it until memory ran out
    let t = Instant::now();
    let run = mesh(&input, &out, &["--model", "/dev/zero"]);
    assert_one_line(&run, &["/dev/zero", "not a regular file"]);
    assert!(t.elapsed() < Duration::from_secs(30));
    let big = dir.path().join("big.onnx");
    let f = std::fs::File::create(&big).unwrap();
    f.set_len(300 << 20).unwrap();
    drop(f);
    let run = mesh(&input, &out, &["--model", big.to_str().unwrap()]);
    assert_one_line(&run, &["big.onnx", "at most 256 MB"]);
    assert!(!out.exists());
}

#[test]
fn ply_declaring_more_points_than_fit_in_memory_goes_out_of_core() {
    // the hidden --spill-above lowers "too many for memory" from 1M points to 1000 for the test
    let dir = tempfile::tempdir().unwrap();
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply");
    let out = dir.path().join("out.ply");
    let summary = |extra: &[&str]| {
        let mut args = vec!["mesh", input.to_str().unwrap(), "-o", out.to_str().unwrap()];
        args.extend_from_slice(&["--backend", "cpu"]);
        args.extend_from_slice(extra);
        let run = circmesh(&args);
        let err = String::from_utf8_lossy(&run.stderr).into_owned();
        assert!(run.status.success(), "{err}");
        err
    };
    let err = summary(&["--spill-above", "1000"]);
    assert!(err.contains(" tiles"), "meshed in tiles: {err}");
    let mesh = circmesh::io::read_mesh(&out).unwrap();
    assert!(circmesh::mesh::check_mesh(&mesh).is_manifold());
    assert!(mesh.faces.len() > 9000, "{} faces", mesh.faces.len());
    // without the lowered limit the same cloud is meshed in memory, untiled
    let err = summary(&[]);
    assert!(!err.contains(" tiles"), "{err}");
}
