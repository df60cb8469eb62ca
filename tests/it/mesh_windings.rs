//! Windings on real sampling: a white-noise cloud of a CAD part comes out wound one way, not as
//! two large regions of opposite winding with a crack between them (issue 12; the rule is in
//! `mesh::manifold`, "deferred").

use crate::common::mesh::*;
use circmesh::cloud::PointCloud;
use circmesh::detect::CpuDetector;
use circmesh::mesh::{check_mesh, Mesh};
use circmesh::progress::Progress;
use circmesh::{mesh_cloud, MeshOptions};
use glam::DVec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rand::Rng;

/// `n` points uniformly random by area on `m` (white noise, as scanners never give blue noise).
pub(crate) fn white_noise(m: &OffMesh, n: usize, seed: u64) -> PointCloud {
    // stored as f32 and sorted, as bench/clouds.py writes its clouds
    let mut points: Vec<[f64; 3]> = sample(m, n, seed)
        .into_iter()
        .map(|(q, _)| q.map(|x| x as f32 as f64))
        .collect();
    points.sort_by(|a, b| a.partial_cmp(b).unwrap());
    PointCloud { points }
}

/// [`white_noise`] with the face each point lies on.
fn sample(m: &OffMesh, n: usize, seed: u64) -> Vec<([f64; 3], usize)> {
    let p = |v: u32| DVec3::from(m.vertices[v as usize]);
    let mut cum = Vec::with_capacity(m.faces.len());
    let mut total = 0.0;
    for t in &m.faces {
        total += (p(t[1]) - p(t[0])).cross(p(t[2]) - p(t[0])).length();
        cum.push(total);
    }
    let mut r = rng(seed);
    (0..n)
        .map(|_| {
            let x: f64 = r.random_range(0.0..total);
            let f = cum.partition_point(|&c| c < x).min(m.faces.len() - 1);
            let t = m.faces[f];
            let (s, u): (f64, f64) = (r.random_range(0.0..1.0f64).sqrt(), r.random());
            let q = p(t[0]) * (1.0 - s) + p(t[1]) * (s * (1.0 - u)) + p(t[2]) * (s * u);
            (q.to_array(), f)
        })
        .collect()
}

/// Faces of `mesh` wound against the rest: each face is compared with the normal of the
/// reference face nearest its centroid (found among dense samples of the reference, each
/// carrying its face's normal).
fn wound_against_majority(mesh: &Mesh, reference: &OffMesh) -> usize {
    let p = |v: u32| DVec3::from(reference.vertices[v as usize]);
    let (points, faces): (Vec<[f64; 3]>, Vec<usize>) =
        sample(reference, 200_000, 99).into_iter().unzip();
    let tree: ImmutableKdTree<f64, 3> =
        ImmutableKdTree::new_from_slice(&points).expect("reference samples");
    let agree = mesh
        .faces
        .iter()
        .filter(|t| {
            let [a, b, c] = t.map(|v| DVec3::from(mesh.vertices[v as usize]));
            let centroid = ((a + b + c) / 3.0).to_array();
            let near = tree
                .query(&centroid)
                .nearest_one::<SquaredEuclidean<f64>>()
                .execute();
            let r = reference.faces[faces[near.item as usize]];
            let n = (p(r[1]) - p(r[0])).cross(p(r[2]) - p(r[0]));
            (b - a).cross(c - a).dot(n) > 0.0
        })
        .count();
    agree.min(mesh.faces.len() - agree)
}

/// White noise on CGAL's anchor (10k points, as the benchmark's uniform kind): with the smooth
/// faces selected first, under 2 % of the faces are wound against the rest. Selecting every
/// face in priority order (the rule off), these two clouds wound over a fifth of the part
/// inwards (5,341 and 6,092 of about 20,000 faces), its border with the rest a crack no face
/// could close: the test reproduces that first.
#[test]
fn white_noise_anchor_is_wound_one_way() {
    let Some(anchor) = load("anchor.off") else {
        return;
    };
    let det = CpuDetector::new(crate::common::detect::hole_leaving_model());
    let hidden = Progress::hidden();
    // shadow closing off on both sides: it would close the cracks the wrong windings leave
    let mut smooth_first = MeshOptions {
        detect: circmesh::pipeline::DetectScope::All,
        ..MeshOptions::default()
    };
    smooth_first.assemble.complete.close_shadows = false;
    let mut in_order = smooth_first.clone();
    in_order.assemble.defer_dihedral_deg = 0.0;
    for seed in [3, 6] {
        let cloud = white_noise(&anchor, 10_000, seed);
        let (m0, _) = mesh_cloud(&cloud, &det, &in_order, &hidden).unwrap();
        let (m1, _) = mesh_cloud(&cloud, &det, &smooth_first, &hidden).unwrap();
        let (r0, r1) = (check_mesh(&m0), check_mesh(&m1));
        let (w0, w1) = (
            wound_against_majority(&m0, &anchor),
            wound_against_majority(&m1, &anchor),
        );
        eprintln!(
            "white-noise anchor {seed}: wound against the rest {w0} -> {w1} of {} faces, \
             boundary edges {} -> {}",
            m1.faces.len(),
            r0.boundary_edges,
            r1.boundary_edges
        );
        assert!(
            w0 * 10 > m0.faces.len(),
            "in order: {w0} of {}",
            m0.faces.len()
        );
        assert!(w1 * 50 < m1.faces.len(), "{w1} of {}", m1.faces.len());
        assert!(r1.boundary_edges * 2 < r0.boundary_edges, "{r0:?} {r1:?}");
        for r in [&r0, &r1] {
            assert_eq!(r.non_manifold_edges + r.non_manifold_vertices, 0, "{r:?}");
            assert_eq!(r.inconsistent_edges, 0, "{r:?}");
        }
    }
}
