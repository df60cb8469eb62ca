//! `--detect needed` (pipeline::needed): fewer points through the detector, the mesh kept.
//! Measured on the shipped model and the kitten scan; the bounds are stated per test.

use circmesh::cloud::{PointCloud, ValidateOptions};
use circmesh::detect::CpuDetector;
use circmesh::pipeline::{detect_candidates, DetectRun, DetectScope};
use circmesh::progress::{Progress, StageTimes};
use circmesh::{mesh_cloud, mesh_tiled, MeshOptions, TileOptions};
use std::collections::HashSet;
use std::path::Path;

fn kitten() -> PointCloud {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply");
    circmesh::io::read_points(&p).expect("kitten")
}

fn keys(faces: &[[u32; 3]]) -> HashSet<[u32; 3]> {
    faces
        .iter()
        .map(|f| {
            let mut k = *f;
            k.sort_unstable();
            k
        })
        .collect()
}

fn detector() -> CpuDetector {
    CpuDetector::new(circmesh::model::shipped::shipped_model().expect("shipped model"))
}

#[test]
fn needed_detects_a_share_of_the_points() {
    let cloud = kitten();
    let v = cloud.validate(&ValidateOptions::default()).unwrap();
    let det = detector();
    let run = |scope| {
        let t = circmesh::model::Model::threshold(circmesh::detect::Detector::model(&det));
        let r = DetectRun {
            detector: &det,
            threshold: t,
            confident: t,
            scope,
            batch_points: 1000,
            cancel: None,
        };
        let mut times = StageTimes::default();
        detect_candidates(
            &cloud.points,
            &v.usable,
            &r,
            &Progress::hidden(),
            &mut times,
        )
        .unwrap()
    };
    let all = run(DetectScope::All);
    let needed = run(DetectScope::Needed);
    assert_eq!(all.detected, v.usable_count);
    assert_eq!(all.inferred, 0);
    // every usable point is either detected or stands on a closed fan
    assert_eq!(needed.detected + needed.inferred, v.usable_count);
    let share = needed.detected as f64 / v.usable_count as f64;
    eprintln!("kitten: {:.1}% of the points detected", 100.0 * share);
    assert!(share < 0.75, "share detected {share}");
    // an inferred candidate is a triangle some detected point found confidently, and a
    // detected point's patch gives what it gives in the full run (up to f32 rounding of
    // borderline cells: at most 0.1% new triangles)
    let found: HashSet<[u32; 3]> =
        keys(&needed.candidates.iter().map(|c| c.tri).collect::<Vec<_>>());
    let full: HashSet<[u32; 3]> = keys(&all.candidates.iter().map(|c| c.tri).collect::<Vec<_>>());
    let new = found.difference(&full).count();
    assert!(
        new * 1000 <= found.len(),
        "{new} triangles the full run did not find"
    );
}

#[test]
fn needed_keeps_the_mesh_in_memory_and_tiled() {
    let cloud = kitten();
    let det = detector();
    let hidden = Progress::hidden();
    let all = MeshOptions {
        detect: DetectScope::All,
        ..MeshOptions::default()
    };
    let needed = MeshOptions {
        detect: DetectScope::Needed,
        ..MeshOptions::default()
    };
    let (a, sa) = mesh_cloud(&cloud, &det, &all, &hidden).unwrap();
    let (b, sb) = mesh_cloud(&cloud, &det, &needed, &hidden).unwrap();
    let (ka, kb) = (keys(&a.faces), keys(&b.faces));
    let identical = ka.intersection(&kb).count() as f64 / ka.union(&kb).count() as f64;
    eprintln!(
        "kitten in memory: {} vs {} faces, {:.2}% identical, boundary edges {} vs {}",
        a.faces.len(),
        b.faces.len(),
        100.0 * identical,
        sa.report.boundary_edges,
        sb.report.boundary_edges
    );
    assert_eq!(sb.report.non_manifold_edges, 0);
    assert!(identical > 0.97, "{identical}");
    assert!(
        sb.report.boundary_edges <= sa.report.boundary_edges * 3 / 2 + 10,
        "boundary edges {} vs {}",
        sb.report.boundary_edges,
        sa.report.boundary_edges
    );
    let topts = TileOptions {
        tile_points: 1500,
        ..Default::default()
    };
    let (ta, sta) = mesh_tiled(&cloud, &det, &all, &topts, &hidden).unwrap();
    let (tb, stb) = mesh_tiled(&cloud, &det, &needed, &topts, &hidden).unwrap();
    assert!(stb.tiling.tiles >= 3, "{:?}", stb.tiling);
    assert_eq!(sta.tiling.detected_points, cloud.len());
    assert!(
        stb.tiling.detected_points < cloud.len() * 3 / 4,
        "{:?}",
        stb.tiling
    );
    assert_eq!(stb.mesh.report.non_manifold_edges, 0);
    let (ka, kb) = (keys(&ta.faces), keys(&tb.faces));
    let identical = ka.intersection(&kb).count() as f64 / ka.union(&kb).count() as f64;
    eprintln!(
        "kitten tiled: {} of {} points detected, {:.2}% identical faces, boundary edges {} vs {}",
        stb.tiling.detected_points,
        cloud.len(),
        100.0 * identical,
        sta.mesh.report.boundary_edges,
        stb.mesh.report.boundary_edges
    );
    assert!(identical > 0.97, "{identical}");
    assert!(
        stb.mesh.report.boundary_edges <= sta.mesh.report.boundary_edges * 3 / 2 + 10,
        "boundary edges {} vs {}",
        stb.mesh.report.boundary_edges,
        sta.mesh.report.boundary_edges
    );
}
