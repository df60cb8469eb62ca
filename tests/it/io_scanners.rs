//! Scanner formats (LAS 1.2 point formats 0–3 and 1.4 formats 6–8, LAZ, PCD ascii / binary /
//! binary_compressed, gzip-compressed PLY / XYZ / LAS / PCD) written at test time by independent
//! tools (laspy + lazrs, Open3D, Python's gzip; tests/python/scanner_fixtures.py): circmesh's
//! coordinates, read whole and streamed, are bit-identical to what the writing tool reads back,
//! and a LAZ file meshes end to end with its points as the output vertices. Corrupt and
//! truncated files of each format are one error line, never a panic.
//!
//! The fixtures need the venv's python (`CIRCMESH_PYTHON`, set by scripts/test-all, or
//! ~/.cache/circmesh-venv/bin/python). Without one the fixture tests are skipped, as the
//! metrics cross-check is; when `CIRCMESH_PYTHON` is set they must run.

use crate::common::cli::{mesh_cpu, run as circmesh};
use crate::common::python::{python, run_script};
use circmesh::io::{
    declared_points, read_input_from_bytes, read_mesh, read_points, stream_points,
    stream_points_from_bytes, InputError,
};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The fixture directory, written once per test binary; `None` (skip) without python.
pub(crate) fn fixtures() -> Option<&'static Path> {
    static DIR: OnceLock<Option<tempfile::TempDir>> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        run_script("scanner_fixtures.py", &[dir.path()]).then_some(dir)
    })
    .as_ref()
    .map(|d| d.path())
}

pub(crate) fn truth(file: &Path) -> Vec<[f64; 3]> {
    let mut name = file.as_os_str().to_owned();
    name.push(".f64");
    let bytes = std::fs::read(PathBuf::from(name)).unwrap();
    bytes
        .chunks_exact(24)
        .map(|r| {
            let c = |i: usize| f64::from_le_bytes(r[i * 8..i * 8 + 8].try_into().unwrap());
            [c(0), c(1), c(2)]
        })
        .collect()
}

pub(crate) fn assert_same_bits(name: &str, got: &[[f64; 3]], want: &[[f64; 3]]) {
    assert_eq!(got.len(), want.len(), "{name}: point count");
    let moved = got
        .iter()
        .zip(want)
        .filter(|(a, b)| a.map(f64::to_bits) != b.map(f64::to_bits))
        .count();
    assert_eq!(moved, 0, "{name}: {moved} of {} points differ", want.len());
}

/// Reads `name` whole and streamed (from the file and from its bytes) and compares each with
/// what the writing tool reads back.
pub(crate) fn check(name: &str) {
    let Some(dir) = fixtures() else { return };
    let path = dir.join(name);
    let want = truth(&path);
    assert!(
        want.len() > 100,
        "{name}: fixture has {} points",
        want.len()
    );
    let read = read_points(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_same_bits(name, &read.points, &want);
    let mut streamed = Vec::new();
    let n = stream_points(&path, &mut |c| streamed.extend_from_slice(c)).unwrap();
    assert_eq!(n as usize, want.len());
    assert_same_bits(&format!("{name} streamed"), &streamed, &want);
    let bytes = std::fs::read(&path).unwrap();
    let mut from_bytes = Vec::new();
    stream_points_from_bytes(&bytes, &path, &mut |c| from_bytes.extend_from_slice(c)).unwrap();
    assert_same_bits(&format!("{name} from bytes"), &from_bytes, &want);
    let data = read_input_from_bytes(&bytes, &path, true).unwrap();
    assert_same_bits(&format!("{name} bytes read"), &data.points, &want);
}

#[test]
fn io_las_1_2_point_formats_0_to_3() {
    for f in 0..4 {
        check(&format!("v2_f{f}.las"));
    }
}

#[test]
fn io_las_1_4_point_formats_6_to_8() {
    for f in 6..9 {
        check(&format!("v4_f{f}.las"));
    }
}

#[test]
fn io_laz_every_point_format() {
    for f in [0, 1, 2, 3, 6, 7, 8] {
        check(&format!("v{}_f{f}.laz", if f < 6 { 2 } else { 4 }));
    }
}

#[test]
fn io_pcd_ascii_binary_and_compressed() {
    for e in ["ascii", "binary", "compressed"] {
        check(&format!("pcd_{e}.pcd"));
    }
}

#[test]
fn io_gzip_ply_xyz_las_laz_pcd() {
    for name in [
        "cloud.ply.gz",
        "cloud.xyz.gz",
        "v2_f1.las.gz",
        "v4_f6.laz.gz",
        "pcd_binary.pcd.gz",
    ] {
        check(name);
    }
}

#[test]
fn io_las_header_declares_the_point_count() {
    let Some(dir) = fixtures() else { return };
    for name in [
        "v2_f0.las",
        "v4_f8.las",
        "v4_f6.laz",
        "pcd_binary.pcd",
        "mesh.laz",
    ] {
        let path = dir.join(name);
        let n = truth(&path).len() as u64;
        assert_eq!(declared_points(&path).unwrap(), Some(n), "{name}");
    }
    // the content decides, not the name: a LAS file called .xyz is LAS
    let renamed = dir.join("renamed.xyz");
    std::fs::copy(dir.join("v2_f0.las"), &renamed).unwrap();
    assert_same_bits(
        "renamed",
        &read_points(&renamed).unwrap().points,
        &truth(&dir.join("v2_f0.las")),
    );
}

/// Meshes `input` whole and spilled out of core (tiles of `tile_points`), prefixing the
/// output names with `tag`: each run succeeds, its vertices are `truth(input)` bit for bit,
/// and it has more faces than points (a surface, not scraps).
pub(crate) fn assert_meshes_exactly(dir: &Path, input: &Path, tag: &str, tile_points: &str) {
    let want = truth(input);
    for (name, extra) in [
        (format!("{tag}whole.ply"), vec!["--tile-points", "0"]),
        (
            format!("{tag}spilled.ply"),
            vec!["--tile-points", tile_points, "--spill-above", "0"],
        ),
    ] {
        let out = dir.join(&name);
        let r = mesh_cpu(input, &out, &extra);
        assert!(
            r.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
        let mesh = read_mesh(&out).unwrap();
        assert_same_bits(&name, &mesh.vertices, &want);
        assert!(
            mesh.faces.len() > want.len(),
            "{name}: {} faces",
            mesh.faces.len()
        );
    }
}

#[test]
fn io_laz_meshes_end_to_end_with_exact_vertices() {
    let Some(dir) = fixtures() else { return };
    assert_meshes_exactly(dir, &dir.join("mesh.laz"), "", "1200");
}

/// Every prefix and many corrupted copies of each format give an error (or, for a prefix
/// that happens to be complete, points), never a panic; the error is one line naming the file.
#[test]
fn fuzz_truncated_and_corrupt_scanner_files() {
    let Some(dir) = fixtures() else { return };
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    for name in [
        "v2_f3.las",
        "v4_f8.las",
        "v4_f7.laz",
        "pcd_ascii.pcd",
        "pcd_binary.pcd",
        "pcd_compressed.pcd",
        "cloud.ply.gz",
        "v4_f6.laz.gz",
        "scans.e57",
        "scans.pts",
        "cc.csv.gz",
    ] {
        let bytes = std::fs::read(dir.join(name)).unwrap();
        let path = Path::new(name);
        let check_err = |e: InputError| {
            let msg = e.to_string();
            assert!(!msg.contains('\n') && msg.contains(name), "{name}: {msg}");
        };
        let mut cases: Vec<Vec<u8>> = Vec::new();
        let mut cut = 0;
        while cut < bytes.len() {
            cases.push(bytes[..cut].to_vec());
            cut += 1 + cut / 8;
        }
        for _ in 0..150 {
            let mut b = bytes.clone();
            let flips = 1 + next() as usize % 8;
            for _ in 0..flips {
                // corrupt the header more often than the body
                let at = if next() % 2 == 0 {
                    next() as usize % b.len().min(400)
                } else {
                    next() as usize % b.len()
                };
                b[at] = next() as u8;
            }
            cases.push(b);
        }
        for b in &cases {
            let mut n = 0usize;
            match stream_points_from_bytes(b, path, &mut |c| n += c.len()) {
                Ok(m) => assert_eq!(m as usize, n),
                Err(e) => check_err(e),
            }
            if let Err(e) = read_input_from_bytes(b, path, false) {
                check_err(e);
            }
        }
    }
}

#[test]
fn bad_inputs_scanner_errors_are_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &[u8], &str); 5] = [
        ("a.las", b"not a las file", "not a LAS/LAZ file"),
        ("b.las", b"LASF\x00\x01", "bad LAS/LAZ file"),
        (
            "c.pcd",
            b"# .PCD v0.7\nVERSION 0.7\nFIELDS a b\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nWIDTH 1\n\
              HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1\nDATA ascii\n1 2\n",
            "no 'x' field",
        ),
        (
            "d.ply.gz",
            b"\x1f\x8b\x08\x00garbage",
            "gzip data is corrupt or truncated",
        ),
        ("e.xyz", b"\x1f\x8b", "gzip data is corrupt or truncated"),
    ];
    for (name, bytes, want) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let r = circmesh(&[
            "mesh",
            path.to_str().unwrap(),
            "-o",
            dir.path().join("out.ply").to_str().unwrap(),
            "-q",
        ]);
        assert_eq!(r.status.code(), Some(1), "{name}");
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(err.lines().count(), 1, "{name}: {err}");
        assert!(err.contains(want) && err.contains(name), "{name}: {err}");
        assert!(!dir.path().join("out.ply").exists());
    }
}

/// Reading speed of a 1M-point LAS 1.4 (format 6) and its LAZ, circmesh streamed against
/// laspy's `read` + x/y/z on the same files. `cargo test --release --test it --
/// --ignored io_las_read_speed --nocapture`.
#[test]
#[ignore]
fn io_las_read_speed_1m_points() {
    let Some((py, _)) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let script = r#"
import sys, time, numpy as np, laspy
out = sys.argv[1]
n = 1_000_000
rng = np.random.default_rng(5)
h = laspy.LasHeader(point_format=6, version="1.4")
h.scales = np.array([0.001] * 3); h.offsets = np.array([500000.0, 4100000.0, 0.0])
las = laspy.LasData(h)
las.x = 512345.0 + rng.uniform(0, 1000, n); las.y = 4123456.0 + rng.uniform(0, 1000, n)
las.z = 100.0 + rng.uniform(0, 50, n)
for ext in ("las", "laz"):
    las.write(f"{out}/big.{ext}")
for ext in ("las", "laz"):
    best = 1e9
    for _ in range(3):
        t = time.perf_counter(); r = laspy.read(f"{out}/big.{ext}")
        xyz = np.column_stack([r.x, r.y, r.z]); best = min(best, time.perf_counter() - t)
    print(f"{ext} {best}")
"#;
    let out = std::process::Command::new(&py)
        .args(["-c", script])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let laspy_times = String::from_utf8_lossy(&out.stdout).to_string();
    for (ext, line) in ["las", "laz"].iter().zip(laspy_times.lines()) {
        let path = dir.path().join(format!("big.{ext}"));
        let mut best = f64::INFINITY;
        for _ in 0..3 {
            let t = std::time::Instant::now();
            let mut sum = 0.0;
            let n = stream_points(&path, &mut |c| sum += c[0][0]).unwrap();
            assert_eq!(n, 1_000_000);
            best = best.min(t.elapsed().as_secs_f64());
        }
        let py_s: f64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
        println!(
            "{ext}: circmesh {:.2} M points/s ({best:.3} s), laspy {:.2} M points/s ({py_s:.3} s)",
            1.0 / best,
            1.0 / py_s
        );
    }
}
