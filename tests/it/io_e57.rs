//! E57 written by pye57 (libE57Format; tests/python/scanner_fixtures.py): two scans, each
//! stored in its own frame with a pose (rotation and UTM-like translation), the second
//! structured (row/column indices) with invalid records. circmesh reads every scan posed,
//! without the invalid records, whole, streamed, from bytes and inside gzip, and the posed
//! coordinates are bit-identical to what pye57 reads back with `transform=True`; a two-scan
//! file meshes end to end with those points as its vertices.

use crate::io_scanners::{assert_meshes_exactly, check, fixtures, truth};
use circmesh::io::{declared_points, read_points};

#[test]
fn io_e57_every_scan_posed_structured_and_unstructured() {
    for name in ["scans.e57", "mesh.e57", "scans.e57.gz"] {
        check(name);
    }
}

#[test]
fn io_e57_declares_its_records_and_skips_invalid_ones() {
    let Some(dir) = fixtures() else { return };
    // 450 + 450 records, every 37th of the structured scan invalid
    let path = dir.join("scans.e57");
    assert_eq!(declared_points(&path).unwrap(), Some(900));
    assert_eq!(
        read_points(&path).unwrap().points.len(),
        900 - 450usize.div_ceil(37)
    );
    assert_eq!(truth(&path).len(), 900 - 450usize.div_ceil(37));
}

#[test]
fn io_e57_meshes_end_to_end_with_exact_vertices() {
    let Some(dir) = fixtures() else { return };
    assert_meshes_exactly(dir, &dir.join("mesh.e57"), "e57_", "800");
}

/// Reading speed of a 1M-point E57 (one unstructured scan, with a pose): circmesh streamed
/// against pye57's `read_scan(transform=True)` on the same file, best of 3 each.
/// `cargo test --release --test it -- --ignored io_e57_read_speed --nocapture`.
#[test]
#[ignore]
fn io_e57_read_speed_1m_points() {
    let Some((py, _)) = crate::common::python::python() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let script = r#"
import sys, time, numpy as np, pye57
path = sys.argv[1] + "/big.e57"
n = 1_000_000
rng = np.random.default_rng(5)
p = rng.uniform(-50, 50, (n, 3))
e = pye57.E57(path, mode="w")
e.write_scan_raw({"cartesianX": p[:, 0], "cartesianY": p[:, 1], "cartesianZ": p[:, 2]},
                 rotation=np.array([0.9238795325112867, 0, 0, 0.3826834323650898]),
                 translation=np.array([512345.25, 4123456.5, 100.125]))
e.close()
best = 1e9
for _ in range(3):
    t = time.perf_counter()
    d = pye57.E57(path).read_scan(0, transform=True, ignore_missing_fields=True)
    best = min(best, time.perf_counter() - t)
print(best)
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
    let pye57_s: f64 = String::from_utf8_lossy(&out.stdout).trim().parse().unwrap();
    let path = dir.path().join("big.e57");
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t = std::time::Instant::now();
        let n = circmesh::io::stream_points(&path, &mut |_| {}).unwrap();
        best = best.min(t.elapsed().as_secs_f64());
        assert_eq!(n, 1_000_000);
    }
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("| reader | seconds | points/s |\n|---|---|---|");
    println!("| circmesh (e57 crate) | {best:.3} | {:.2e} |", 1e6 / best);
    println!("| pye57 read_scan | {pye57_s:.3} | {:.2e} |", 1e6 / pye57_s);
    println!(
        "ratio circmesh/pye57 time: {:.2}; load {load}",
        best / pye57_s
    );
}
