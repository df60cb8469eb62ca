//! One far outlier (10^7 times the object's size away) no longer makes a cloud "collinear" or
//! stretches the tile grid: it is refused with its count and index, or, with
//! `--drop-outliers`, left out, giving exactly the faces of the cloud without it.

use crate::common::cli::mesh_cpu as mesh;
use circmesh::io::{read_mesh, read_points, write_mesh};
use circmesh::mesh::Mesh;
use std::path::Path;

fn write_points(path: &Path, vertices: Vec<[f64; 3]>) {
    write_mesh(
        path,
        &Mesh {
            vertices,
            faces: vec![],
        },
    )
    .unwrap();
}

#[test]
fn one_far_outlier_is_refused_or_dropped() {
    let dir = tempfile::tempdir().unwrap();
    let kitten = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply");
    let mut pts = read_points(&kitten).unwrap().points;
    let n = pts.len();
    let clean = dir.path().join("clean.ply");
    write_points(&clean, pts.clone());
    let size = circmesh::cloud::Bbox::of(pts.iter()).unwrap().diagonal();
    // in the middle of the file, so "first at index" is checked for real
    pts.insert(n / 2, [1e7 * size, 0.0, 0.0]);
    let noisy = dir.path().join("noisy.ply");
    write_points(&noisy, pts);
    // in memory, tiled in memory, and out of core (spilled)
    for extra in [
        &[][..],
        &["--tile-points", "2000"],
        &["--tile-points", "2000", "--spill-above", "1000"],
    ] {
        let out = dir.path().join("out.ply");
        let run = mesh(&noisy, &out, extra);
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(1), "{extra:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains("1 point(s) lie more than 100 times"), "{err}");
        assert!(err.contains(&format!("first at index {}", n / 2)), "{err}");
        assert!(err.contains("--drop-outliers"), "{err}");
        assert!(!out.exists());
        let mut with_flag = extra.to_vec();
        with_flag.push("--drop-outliers");
        let run = mesh(&noisy, &out, &with_flag);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let got = read_mesh(&out).unwrap();
        assert_eq!(got.vertices.len(), n + 1, "the outlier is still written");
        let want_out = dir.path().join("want.ply");
        assert!(mesh(&clean, &want_out, extra).status.success());
        let want = read_mesh(&want_out).unwrap();
        // the same faces as without the outlier, indices shifted past it
        let shift = |v: u32| if v as usize >= n / 2 { v + 1 } else { v };
        let expected: Vec<[u32; 3]> = want.faces.iter().map(|f| f.map(shift)).collect();
        assert_eq!(got.faces, expected, "{extra:?}");
        std::fs::remove_file(&out).unwrap();
    }
}
