//! Decoding circumcentres into triangles on synthetic patches.

use circmesh::detect::decode::{decode_detections, decode_patch, decode_rows, DecodeRule, Reject};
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

/// The contract's anchor grid (720 cells).
fn grid() -> AnchorGrid {
    AnchorGrid {
        n_rho: 10,
        n_theta: 12,
        n_phi: 6,
        d_rho: 0.02,
        d_theta: PI / 6.0,
        d_phi: PI / 6.0,
    }
}

/// The rule used by the shipped models (the contract's defaults).
fn rule() -> DecodeRule {
    DecodeRule {
        candidates: 6,
        centre_tol: 0.8,
        empty_margin: 0.02,
    }
}

/// Pairs `(u, v)` whose triangle `(0, x_u, x_v)` has an empty circumsphere (no other row
/// inside it), found by brute force: the triangles a Delaunay triangulation would have at p.
fn empty_pairs(rows: &[[f64; 3]]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for u in 0..rows.len() {
        for v in u + 1..rows.len() {
            let c = circumcentre(rows[u], rows[v]);
            let rc = c.iter().map(|x| x * x).sum::<f64>().sqrt();
            let inside = rows.iter().enumerate().any(|(k, x)| {
                k != u && k != v && {
                    let d: f64 = (0..3).map(|i| (x[i] - c[i]).powi(2)).sum();
                    d.sqrt() < rc * 0.98
                }
            });
            if rc.is_finite() && !inside {
                out.push((u, v));
            }
        }
    }
    out
}

#[test]
fn empty_triangles_decode_to_themselves_from_near_centres() {
    let rows = synthetic(50);
    let pairs = empty_pairs(&rows);
    assert!(pairs.len() >= 4, "the spiral has triangles at p: {pairs:?}");
    for &(u, v) in &pairs {
        let c = circumcentre(rows[u], rows[v]);
        for scale in [1.0, 1.1, 0.9] {
            let near = c.map(|x| x * scale);
            let (gu, gv) = decode_rows(&rows, near, &rule()).unwrap();
            let mut got = [gu, gv];
            got.sort();
            assert_eq!(got, [u, v], "({u},{v}) from the centre x {scale}");
        }
    }
}

#[test]
fn a_pair_whose_circumsphere_holds_a_row_is_passed_over() {
    // Rows 0 and 1 fit the sphere around c exactly, but row 2 lies well inside it: the
    // triangle (p, x0, x1) is not the surface's, and the decoder must not return it.
    let c = [0.01, 0.0, 0.0];
    let rows = vec![
        [0.02, 0.0, 0.0],
        [0.01, 0.01, 0.0],
        [0.011, 0.001, 0.0],
        [0.03, 0.03, 0.0],
    ];
    let got = decode_rows(&rows, c, &rule());
    assert_ne!(got, Ok((0, 1)));
    // Without the inner row the same centre decodes to (0, 1).
    assert_eq!(
        decode_rows(&[rows[0], rows[1], rows[3]], c, &rule()),
        Ok((0, 1))
    );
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
    let (u, v) = decode_rows(&rows, c, &rule()).unwrap();
    assert_eq!((u, v), (0, 1));
}

#[test]
fn rejections() {
    let rows = synthetic(50);
    assert_eq!(
        decode_rows(&rows, [0.0; 3], &rule()),
        Err(Reject::ZeroRadius)
    );
    // A small sphere through p that no triangle's circumcentre comes near: no good fit.
    assert_eq!(
        decode_rows(&rows, [0.0, 0.0, 0.003], &rule()),
        Err(Reject::BadFit)
    );
    // A tight tolerance rejects a perturbed centre that the default one accepts.
    let (u, v) = empty_pairs(&rows)[0];
    let c = circumcentre(rows[u], rows[v]);
    let c2 = c.map(|x| x * 1.3);
    assert!(decode_rows(&rows, c2, &rule()).is_ok());
    let tight = DecodeRule {
        centre_tol: 0.1,
        ..rule()
    };
    assert_eq!(decode_rows(&rows, c2, &tight), Err(Reject::BadFit));
    // Degenerate: every row is collinear with p.
    let line: Vec<[f64; 3]> = (1..8).map(|i| [0.01 * i as f64, 0.0, 0.0]).collect();
    assert_eq!(
        decode_rows(&line, [0.01, 0.0, 0.0], &rule()),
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
    let (u, v) = empty_pairs(&rows)[1];
    let c = circumcentre(rows[u], rows[v]);
    let tri = decode_patch(&patches, 0, c, &rule()).unwrap();
    assert_eq!(tri[0], 7);
    let mut t = [tri[1], tri[2]];
    t.sort();
    assert_eq!(t, [idx[u], idx[v]]);
    // Same point twice is refused.
    let mut dup = patches.clone();
    dup.idx[v] = dup.idx[u];
    assert_eq!(decode_patch(&dup, 0, c, &rule()), Err(Reject::SamePoint));
}

#[test]
fn anchor_roundtrip_of_a_circumcentre() {
    let grid = grid();
    let rows = synthetic(50);
    let (u, v) = empty_pairs(&rows)[2];
    let c = circumcentre(rows[u], rows[v]);
    let (t, g) = grid.locate(c).unwrap();
    assert!(g.iter().all(|v| v.abs() <= 0.5 + 1e-12));
    let c2 = grid.decode(t, [g[0] as f32, g[1] as f32, g[2] as f32]);
    let (gu, gv) = decode_rows(&rows, c2, &rule()).unwrap();
    let mut got = [gu, gv];
    got.sort();
    assert_eq!(got, [u, v]);
}

#[test]
fn a_batch_decodes_as_its_centres_do_one_by_one() {
    // decode_detections reuses pair circumcentres and emptiness across a patch's centres; the
    // triangles must be those of decoding each centre alone.
    use circmesh::detect::{Detections, Selected};
    let grid = grid();
    let k = 50;
    let (mut rows, mut idx, mut centre) = (Vec::new(), Vec::new(), Vec::new());
    for p in 0..4u32 {
        let base = synthetic(k);
        let twist = 0.3 * p as f64;
        rows.extend(base.iter().map(|x| {
            [
                x[0] * twist.cos() - x[1] * twist.sin(),
                x[0] * twist.sin() + x[1] * twist.cos(),
                x[2] * (1.0 + p as f64),
            ]
        }));
        idx.extend((0..k as u32).map(|i| 100 * p + i));
        centre.push(10_000 + p);
    }
    let patches = Patches {
        k,
        centre,
        idx,
        rows_f32: rows.iter().flatten().map(|&v| v as f32).collect(),
        rows_f64: rows,
        d0: vec![1.0; 4],
        skipped: vec![],
    };
    // Every cell of the inner rings of each patch, with offsets that wander over the cell.
    let mut selected = Vec::new();
    let mut offsets = Vec::new();
    for patch in 0..4u32 {
        for cell in 0..grid.n_cells() as u32 / 3 {
            selected.push(Selected {
                patch,
                cell,
                logit: 2.0,
                confidence: 0.88,
            });
            for j in 0..2u32 {
                let w = ((cell * 7 + j * 3 + patch) % 11) as f32 / 11.0 - 0.5;
                offsets.extend([w, -w * 0.7, w * 0.4]);
            }
        }
    }
    let det = Detections {
        s: 2,
        selected,
        offsets,
        logits: None,
    };
    let batch = decode_detections(&patches, &det, &grid, &rule());
    let mut alone = Vec::new();
    for (n, sel) in det.selected.iter().enumerate() {
        for j in 0..2 {
            let c = grid.decode(sel.cell as usize, det.offset(n, j));
            if let Ok(tri) = decode_patch(&patches, sel.patch as usize, c, &rule()) {
                alone.push(tri);
            }
        }
    }
    let got: Vec<[u32; 3]> = batch.iter().map(|c| c.tri).collect();
    assert!(
        got.len() > 100,
        "the batch decodes triangles ({})",
        got.len()
    );
    assert_eq!(got, alone);
}
