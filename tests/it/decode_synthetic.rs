//! Decoding circumcentres into triangles on synthetic patches.

use circmesh::detect::decode::{decode_patch, decode_rows, Reject};
use circmesh::knn::Patches;
use circmesh::model::AnchorGrid;
use std::f64::consts::PI;

fn circumcentre(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    // Circumcentre of (0, a, b) in 3D, in the triangle's plane.
    let cross = |u: [f64; 3], v: [f64; 3]| {
        [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ]
    };
    let dot = |u: [f64; 3], v: [f64; 3]| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
    let n = cross(a, b);
    let t1 = cross(n, a);
    let t2 = cross(b, n);
    let (la, lb, ln) = (dot(a, a), dot(b, b), dot(n, n));
    std::array::from_fn(|i| (lb * t1[i] + la * t2[i]) / (2.0 * ln))
}

/// A patch of `k` rows on a noisy plane; rows 3 and 8 are the intended triangle.
fn synthetic(k: usize) -> Vec<[f64; 3]> {
    let mut rows = Vec::new();
    for i in 0..k {
        let ang = i as f64 * 2.399963; // golden angle spiral
        let r = 0.01 * (1.0 + i as f64).sqrt();
        rows.push([r * ang.cos(), r * ang.sin(), 0.0005 * ((i * 7) % 5) as f64]);
    }
    rows
}

#[test]
fn known_triangle_decodes_to_itself() {
    let rows = synthetic(50);
    for (u, v) in [(0, 1), (3, 8), (8, 3), (2, 17)] {
        let c = circumcentre(rows[u], rows[v]);
        let (gu, gv) = decode_rows(&rows, c, 0.2).unwrap();
        // Both rows lie exactly on the circumsphere; any other point that does too would make
        // the choice ambiguous, which this spiral avoids.
        let mut got = [gu, gv];
        got.sort();
        let mut want = [u, v];
        want.sort();
        assert_eq!(got, want, "({u},{v})");
    }
}

#[test]
fn ties_go_to_the_smaller_row() {
    // Four points on one circle around c: e = 0 for all of them.
    let c = [0.01, 0.0, 0.0];
    let rows = vec![
        [0.02, 0.0, 0.0],
        [0.01, 0.01, 0.0],
        [0.01, -0.01, 0.0],
        [0.03, 0.0, 0.0],
        [0.01, 0.0, 0.01],
    ];
    let (u, v) = decode_rows(&rows, c, 0.2).unwrap();
    assert_eq!((u, v), (0, 1));
}

#[test]
fn rejections() {
    let rows = synthetic(50);
    assert_eq!(decode_rows(&rows, [0.0; 3], 0.2), Err(Reject::ZeroRadius));
    // A small sphere through p that no neighbour comes near: no good fit.
    assert_eq!(
        decode_rows(&rows, [0.0, 0.0, 0.003], 0.2),
        Err(Reject::BadFit)
    );
    // A tight tolerance rejects a slightly perturbed centre that a loose one accepts.
    let c = circumcentre(rows[3], rows[8]);
    let c2 = [c[0] * 1.3, c[1] * 1.3, c[2] * 1.3];
    assert!(decode_rows(&rows, c2, 0.2).is_ok());
    assert_eq!(decode_rows(&rows, c2, 1e-4), Err(Reject::BadFit));
    // Degenerate: the two best rows are collinear with p (loose tolerance so the fit passes).
    let line = vec![
        [0.01, 0.0, 0.0],
        [0.02, 0.0, 0.0],
        [0.0, 0.05, 0.0],
        [0.0, -0.07, 0.03],
    ];
    assert_eq!(
        decode_rows(&line, [0.01, 0.0, 0.0], 2.0),
        Err(Reject::Degenerate)
    );
}

#[test]
fn decode_patch_maps_rows_to_point_indices() {
    let rows = synthetic(50);
    let idx: Vec<u32> = (0..50).map(|i| 1000 + 3 * i).collect();
    let patches = Patches {
        k: 50,
        centre: vec![7],
        idx: idx.clone(),
        rows_f32: rows.iter().flatten().map(|&v| v as f32).collect(),
        rows_f64: rows.clone(),
        d0: vec![1.0],
        skipped: vec![],
    };
    let c = circumcentre(rows[3], rows[8]);
    let tri = decode_patch(&patches, 0, c, 0.2).unwrap();
    assert_eq!(tri[0], 7);
    let mut t = [tri[1], tri[2]];
    t.sort();
    assert_eq!(t, [idx[3], idx[8]]);
    // Same point twice is refused.
    let mut dup = patches.clone();
    dup.idx[8] = dup.idx[3];
    assert_eq!(decode_patch(&dup, 0, c, 0.2), Err(Reject::SamePoint));
}

#[test]
fn anchor_roundtrip_of_a_circumcentre() {
    let grid = AnchorGrid {
        n_rho: 10,
        n_theta: 12,
        n_phi: 6,
        d_rho: 0.02,
        d_theta: PI / 6.0,
        d_phi: PI / 6.0,
    };
    let rows = synthetic(50);
    let c = circumcentre(rows[3], rows[8]);
    let (t, g) = grid.locate(c).unwrap();
    assert!(g.iter().all(|v| v.abs() <= 0.5 + 1e-12));
    let c2 = grid.decode(t, [g[0] as f32, g[1] as f32, g[2] as f32]);
    let (u, v) = decode_rows(&rows, c2, 0.2).unwrap();
    let mut got = [u, v];
    got.sort();
    assert_eq!(got, [3, 8]);
}
