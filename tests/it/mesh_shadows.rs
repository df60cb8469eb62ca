//! Shadows (issue 12): a closed part whose only long loops are small holes the scanner never
//! sampled is closed; an open surface keeps its border.

use crate::common::mesh::*;
use circmesh::cloud::PointCloud;
use circmesh::detect::CpuDetector;
use circmesh::mesh::{boundary_loops, check_mesh, Mesh};
use circmesh::progress::Progress;
use circmesh::{mesh_cloud, mesh_tiled, MeshOptions, TileOptions};
use glam::DVec3;
use rand::Rng;
use std::f64::consts::TAU;

fn assert_manifold(name: &str, mesh: &Mesh) -> circmesh::mesh::MeshReport {
    let rep = check_mesh(mesh);
    assert_eq!(rep.non_manifold_edges, 0, "{name}: {rep:?}");
    assert_eq!(rep.non_manifold_vertices, 0, "{name}: {rep:?}");
    assert_eq!(rep.inconsistent_edges, 0, "{name}: {rep:?}");
    rep
}

fn detector() -> CpuDetector {
    CpuDetector::new(crate::common::detect::hole_leaving_model())
}

/// Unit-sphere directions of the two unsampled caps: 20 degrees around +z, 15 around -x.
const CAPS: [([f64; 3], f64); 2] = [([0.0, 0.0, 1.0], 20.0), ([-1.0, 0.0, 0.0], 15.0)];

/// 4,000 uniform random points of the unit sphere less the two caps of [`CAPS`]: the holes
/// are about 36 and 27 spacings round, far wider than a crack.
fn shadowed_sphere() -> PointCloud {
    let mut r = rng(51);
    let mut points = Vec::new();
    while points.len() < 4000 {
        let z: f64 = r.random_range(-1.0..1.0);
        let phi: f64 = r.random_range(0.0..TAU);
        let s = (1.0 - z * z).sqrt();
        let p = DVec3::new(s * phi.cos(), s * phi.sin(), z);
        let shadowed = CAPS
            .iter()
            .any(|(d, deg)| p.dot(DVec3::from_array(*d)) > deg.to_radians().cos());
        if !shadowed {
            points.push(p.to_array());
        }
    }
    PointCloud { points }
}

fn long_loops(mesh: &Mesh) -> Vec<Vec<u32>> {
    let mut loops = boundary_loops(mesh.vertices.len(), &mesh.faces);
    loops.retain(|l| l.len() > 20);
    loops
}

fn centroid(mesh: &Mesh, t: &[u32; 3]) -> DVec3 {
    t.iter()
        .map(|&v| DVec3::from_array(mesh.vertices[v as usize]))
        .sum::<DVec3>()
        / 3.0
}

/// Every face lies on the sphere or on the plane of a cap's rim (a lid), never inside.
fn assert_on_sphere_or_lid(name: &str, mesh: &Mesh) {
    for t in &mesh.faces {
        let c = centroid(mesh, t);
        let lid = CAPS.iter().any(|(d, deg)| {
            let h = c.dot(DVec3::from_array(*d));
            (h - deg.to_radians().cos()).abs() < 0.03
        });
        assert!(c.length() > 0.97 || lid, "{name}: face {t:?} at {c}");
    }
}

/// The sphere's two unsampled caps are closed (in memory and in tiles); with the rule off they
/// stay open as the two long loops they are.
#[test]
fn unsampled_holes_of_a_closed_part_are_closed() {
    let det = detector();
    let cloud = shadowed_sphere();
    let hidden = Progress::hidden();
    let mut off = MeshOptions::default();
    off.assemble.complete.close_shadows = false;
    let (open, _) = mesh_cloud(&cloud, &det, &off, &hidden).unwrap();
    assert_manifold("rule off", &open);
    let holes = long_loops(&open);
    assert_eq!(
        holes.len(),
        2,
        "{:?}",
        holes.iter().map(Vec::len).collect::<Vec<_>>()
    );

    let (closed, stats) = mesh_cloud(&cloud, &det, &MeshOptions::default(), &hidden).unwrap();
    let rep = assert_manifold("in memory", &closed);
    eprintln!(
        "shadowed sphere: {} boundary edges, {:?}",
        rep.boundary_edges, stats.report
    );
    assert!(long_loops(&closed).is_empty(), "{rep:?}");
    assert!(rep.boundary_edges <= 6, "{rep:?}");
    assert_on_sphere_or_lid("in memory", &closed);

    let dir = tempfile::tempdir().unwrap();
    let topts = TileOptions {
        tile_points: 800,
        stream_dir: Some(dir.path().join("tiles")),
        ..Default::default()
    };
    let (tiled, ts) = mesh_tiled(&cloud, &det, &MeshOptions::default(), &topts, &hidden).unwrap();
    assert!(ts.tiling.tiles >= 4, "{:?}", ts.tiling);
    let rt = assert_manifold("tiled", &tiled);
    assert!(ts.tiling.seam.shadows >= 1, "{:?}", ts.tiling.seam);
    assert!(long_loops(&tiled).is_empty(), "{rt:?}");
    assert!(
        rt.boundary_edges <= rep.boundary_edges + 6,
        "{rt:?} vs {rep:?}"
    );
    assert_on_sphere_or_lid("tiled", &tiled);
}

/// A room without ceiling (a 2 x 2 x 1 box open at the top, jittered grid samples): its top
/// border is an opening; it stays open and nothing bridges it.
#[test]
fn a_room_without_ceiling_keeps_its_border() {
    let mut r = rng(52);
    let s = 0.05;
    let mut points = Vec::new();
    let n = (2.0 / s) as usize;
    let m = (1.0 / s) as usize;
    for i in 0..=n {
        for k in 0..=n {
            let (dx, dy): (f64, f64) = (r.random_range(-0.15..0.15), r.random_range(-0.15..0.15));
            points.push([(i as f64 + dx) * s, (k as f64 + dy) * s, 0.0]);
        }
    }
    for i in 0..n {
        for k in 1..=m {
            let (a, z) = (i as f64 * s, k as f64 * s);
            for p in [
                [a, 0.0, z],
                [2.0, a, z],
                [2.0 - a, 2.0, z],
                [0.0, 2.0 - a, z],
            ] {
                points.push(p);
            }
        }
    }
    let cloud = PointCloud { points };
    let (mesh, _) = mesh_cloud(
        &cloud,
        &detector(),
        &MeshOptions::default(),
        &Progress::hidden(),
    )
    .unwrap();
    assert_manifold("room", &mesh);
    let rim = long_loops(&mesh)
        .into_iter()
        .max_by_key(|l| l.len())
        .expect("the top border is a boundary loop");
    let high = rim
        .iter()
        .filter(|&&v| mesh.vertices[v as usize][2] > 1.0 - 2.0 * s)
        .count();
    assert!(high * 10 >= rim.len() * 9, "{high} of {}", rim.len());
    assert!(
        rim.len() as f64 >= 0.9 * 8.0 / s,
        "rim of {} edges",
        rim.len()
    );
    // every face lies on the floor or a wall
    for t in &mesh.faces {
        let c = centroid(&mesh, t);
        let d = [c.z, c.x, c.y, 2.0 - c.x, 2.0 - c.y]
            .into_iter()
            .fold(f64::INFINITY, f64::min);
        assert!(d < 0.5 * s, "face {t:?} at {c} bridges the room");
    }
}

/// `--keep-shadows` leaves the shadowed sphere's two holes open; by default the CLI closes them.
#[test]
fn cli_keeps_shadows_only_when_asked() {
    use std::fmt::Write as _;
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("sphere.xyz");
    let mut text = String::new();
    for p in shadowed_sphere().points {
        writeln!(text, "{} {} {}", p[0], p[1], p[2]).unwrap();
    }
    std::fs::write(&input, text).unwrap();
    let long_loops_of = |extra: &[&str]| {
        let out = dir.path().join("out.ply");
        let model = crate::common::detect::repo(crate::common::detect::HOLE_LEAVING_MODEL);
        let with_model = [extra, &["--model", model.to_str().unwrap()]].concat();
        let run = crate::common::cli::mesh_cpu(&input, &out, &with_model);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let mesh = circmesh::io::read_mesh(&out).unwrap();
        long_loops(&mesh).len()
    };
    assert_eq!(long_loops_of(&["--keep-shadows"]), 2);
    assert_eq!(long_loops_of(&[]), 0);
}

/// `-v`'s seconds of the finishing steps split the `complete` and `holes` stages exactly (each
/// timer starts where the one before stopped), on a torus whose detector missed a face in ten.
#[test]
fn step_seconds_split_the_finishing_stages() {
    use circmesh::mesh::{assemble, AssembleOptions};
    let t = torus(60, 30, 7);
    let mut r = rng(8);
    let kept: Vec<[u32; 3]> = t
        .faces
        .iter()
        .copied()
        .filter(|_| r.random_bool(0.9))
        .collect();
    let cands = candidates_from_faces(&kept, &mut r, (0.85, 1.0));
    let (_, stats) = assemble(&t.vertices, &cands, &AssembleOptions::default());
    let (s, st) = (&stats.seconds, &stats.seconds.steps);
    let steps = [
        st.second_chance,
        st.proposals,
        st.cracks,
        st.fill,
        st.reopen,
        st.shadows,
    ];
    assert!(steps.iter().all(|&x| x >= 0.0), "{s:?}");
    assert!(st.proposals > 0.0, "{s:?}");
    let complete = st.second_chance + st.proposals + st.cracks;
    assert!((complete - s.complete).abs() < 1e-9, "{s:?}");
    assert!(
        (st.fill + st.reopen + st.shadows - s.holes).abs() < 1e-9,
        "{s:?}"
    );
}
