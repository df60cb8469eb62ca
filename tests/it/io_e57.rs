//! E57 written by pye57 (libE57Format; tests/python/scanner_fixtures.py): two scans, each
//! stored in its own frame with a pose (rotation and UTM-like translation), the second
//! structured (row/column indices) with invalid records. circmesh reads every scan posed,
//! without the invalid records, whole, streamed, from bytes and inside gzip, and the posed
//! coordinates are bit-identical to what pye57 reads back with `transform=True`; a two-scan
//! file meshes end to end with those points as its vertices.

use crate::common::cli::mesh_cpu;
use crate::io_scanners::{assert_same_bits, check, fixtures, truth};
use circmesh::io::{declared_points, read_mesh, read_points};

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
    let input = dir.join("mesh.e57");
    let want = truth(&input);
    for (name, extra) in [
        ("e57_whole.ply", vec!["--tile-points", "0"]),
        (
            "e57_spilled.ply",
            vec!["--tile-points", "800", "--spill-above", "0"],
        ),
    ] {
        let out = dir.join(name);
        let r = mesh_cpu(&input, &out, &extra);
        assert!(
            r.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
        let mesh = read_mesh(&out).unwrap();
        assert_same_bits(name, &mesh.vertices, &want);
        // the two scans join into one sheet: about two triangles a point
        assert!(
            mesh.faces.len() > want.len(),
            "{name}: {} faces",
            mesh.faces.len()
        );
    }
}
