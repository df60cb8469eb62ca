//! Point text with header lines and named columns: Leica PTS written by Open3D (two scans,
//! each after its count line), CloudCompare-style CSV (`//X,Y,Z,R,G,B`, NumPy's savetxt), and
//! a TXT with a title line and the columns in another order; each also inside gzip. The
//! coordinates are bit-identical to the values in the text, read whole, streamed and from
//! bytes; a CSV meshes end to end with those points as its vertices.

use crate::common::cli::mesh_cpu;
use crate::io_scanners::{assert_meshes_exactly, check, fixtures};
use circmesh::io::{declared_points, read_input, InputFormat};

#[test]
fn io_text_pts_csv_and_named_columns() {
    for name in [
        "scans.pts",
        "cc.csv",
        "named.txt",
        "scans.pts.gz",
        "cc.csv.gz",
    ] {
        check(name);
    }
    let Some(dir) = fixtures() else { return };
    let pts = read_input(&dir.join("scans.pts"), false).unwrap();
    assert_eq!(pts.format, InputFormat::Pts);
    // text declares no count: the route counts them by a pass
    assert_eq!(declared_points(&dir.join("cc.csv")).unwrap(), None);
}

#[test]
fn io_text_pts_with_a_wrong_count_is_one_line() {
    let Some(dir) = fixtures() else { return };
    let text = std::fs::read_to_string(dir.join("scans.pts")).unwrap();
    // drop the last point of the second scan
    let cut = text.trim_end().rfind('\n').unwrap();
    let bad = dir.join("short.pts");
    std::fs::write(&bad, &text[..cut + 1]).unwrap();
    let out = dir.join("short.ply");
    let r = mesh_cpu(&bad, &out, &[]);
    assert_eq!(r.status.code(), Some(1));
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("short.pts") && err.contains("PTS scan 2"),
        "{err}"
    );
    assert!(!out.exists());
}

#[test]
fn io_text_csv_meshes_end_to_end_with_exact_vertices() {
    let Some(dir) = fixtures() else { return };
    assert_meshes_exactly(dir, &dir.join("cc.csv"), "csv_", "600");
}
