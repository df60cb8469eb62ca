//! Short holes that hole filling cannot close are reopened and meshed again (issue 12;
//! `mesh::reopen`).

use crate::common::mesh::*;
use crate::mesh_windings::white_noise;
use circmesh::detect::CpuDetector;
use circmesh::mesh::{boundary_loops, check_mesh};
use circmesh::progress::Progress;
use circmesh::{mesh_cloud, MeshOptions};
use glam::DVec3;

/// White noise on CGAL's anchor (10k points): hole filling leaves short loops open whose fill
/// would fold onto the faces around them; reopening them (the faces around removed, the region
/// proposed and filled again) closes most of them, stays manifold and consistently wound, and
/// keeps every face on the surface (no face far from the reference).
#[test]
fn short_unfillable_holes_are_reopened_and_closed() {
    let Some(anchor) = load("anchor.off") else {
        return;
    };
    let det = CpuDetector::new(crate::common::detect::hole_leaving_model());
    let hidden = Progress::hidden();
    let mut without = MeshOptions::default();
    without.assemble.complete.reopen_rounds = 0;
    let max_hole = without.assemble.max_hole;
    let cloud = white_noise(&anchor, 10_000, 3);
    let (m0, _) = mesh_cloud(&cloud, &det, &without, &hidden).unwrap();
    let (m1, _) = mesh_cloud(&cloud, &det, &MeshOptions::default(), &hidden).unwrap();
    let short = |m: &circmesh::mesh::Mesh| {
        let loops = boundary_loops(m.vertices.len(), &m.faces);
        loops
            .iter()
            .filter(|l| l.len() <= max_hole)
            .map(|l| l.len())
            .sum::<usize>()
    };
    let (r0, r1) = (check_mesh(&m0), check_mesh(&m1));
    eprintln!(
        "white-noise anchor: boundary edges {} -> {} (on short loops {} -> {})",
        r0.boundary_edges,
        r1.boundary_edges,
        short(&m0),
        short(&m1)
    );
    assert!(
        short(&m0) >= 20,
        "hole filling left few short loops: {r0:?}"
    );
    assert!(
        short(&m1) * 4 <= short(&m0),
        "{} -> {}",
        short(&m0),
        short(&m1)
    );
    assert!(r1.boundary_edges < r0.boundary_edges);
    assert_eq!(
        r1.non_manifold_edges + r1.non_manifold_vertices,
        0,
        "{r1:?}"
    );
    assert_eq!(
        r1.inconsistent_edges + r1.degenerate_faces + r1.duplicate_faces,
        0,
        "{r1:?}"
    );
    // every face's centroid lies near the reference surface (within 2 % of its size: a face
    // across the part would not)
    let diag = {
        let (mut lo, mut hi) = (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN));
        for p in &anchor.vertices {
            lo = lo.min(DVec3::from(*p));
            hi = hi.max(DVec3::from(*p));
        }
        (hi - lo).length()
    };
    let near: Vec<DVec3> = white_noise(&anchor, 100_000, 11)
        .points
        .iter()
        .map(|p| DVec3::from(*p))
        .collect();
    let tree = kiddo::ImmutableKdTree::<f64, 3>::new_from_slice(
        &near.iter().map(|p| p.to_array()).collect::<Vec<_>>(),
    )
    .unwrap();
    for t in &m1.faces {
        let c = t
            .iter()
            .map(|&v| DVec3::from(m1.vertices[v as usize]))
            .sum::<DVec3>()
            / 3.0;
        let d = tree
            .query(&c.to_array())
            .nearest_one::<kiddo::SquaredEuclidean<f64>>()
            .execute()
            .distance
            .sqrt();
        assert!(
            d < 0.02 * diag,
            "face {t:?} is {d} from the surface (size {diag})"
        );
    }
}
