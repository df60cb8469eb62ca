//! Tiled meshes stay consistently oriented where sheets meet. The bench's indoor scene
//! (`bench/tiling_bench.py`: rooms in a row, each wall's foot where two rooms' floors meet)
//! once came out of the seam pass with inconsistent edges: reopening holes at those
//! junctions tied one fragment's windings into an odd cycle (7 inconsistent edges on this
//! cloud with 20k-point tiles, 21 at 400k points, 11 at 2M).

use crate::common::cli::command;
use crate::common::mesh::cgal_dir;

#[test]
fn tiled_scene_with_wall_floor_junctions_is_consistently_oriented() {
    let Some(meshes) = cgal_dir() else {
        eprintln!("CGAL sample meshes not available; skipping");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let cloud = dir.path().join("scene.ply");
    let bench = concat!(env!("CARGO_MANIFEST_DIR"), "/bench");
    // the bench's generator: two rooms of 6 x 6 x 3 m with CGAL meshes as furniture
    let script = "import sys; sys.path.insert(0, sys.argv[1]); import tiling_bench as tb; \
                  from pathlib import Path; tb.sample(tb.scene(sys.argv[2], 2), 200000, Path(sys.argv[3]))";
    let made = std::process::Command::new("python3")
        .args([
            "-c",
            script,
            bench,
            meshes.to_str().unwrap(),
            cloud.to_str().unwrap(),
        ])
        .status()
        .expect("python3 runs the scene generator");
    assert!(made.success());
    let out = dir.path().join("mesh.ply");
    let r = command()
        .args(["mesh", cloud.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args(["--backend", "cpu", "--tile-points", "20000", "--json"])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(v["decomposition"], "tiled", "{v}");
    assert_eq!(v["inconsistent_edges"], 0, "{v}");
    assert_eq!(v["non_manifold_edges"], 0, "{v}");
    assert_eq!(v["non_manifold_vertices"], 0, "{v}");
}
