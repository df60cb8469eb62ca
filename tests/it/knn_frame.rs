//! Patches are rotation invariant: the canonical frame (src/knn/frame.rs) undoes any rotation
//! of the cloud, up to the mirror (x, y, z) -> (x, -y, -z) that the world-fixed normal sign
//! allows.

use circmesh::knn::{KnnIndex, PatchParams};

fn surface(n: usize) -> Vec<[f64; 3]> {
    // A deterministic curved sheet with irregular spacing (no KNN ties).
    (0..n)
        .map(|i| {
            let u = ((i as f64 * 0.754_877_666).fract() - 0.5) * 2.0;
            let v = ((i as f64 * 0.569_840_291).fract() - 0.5) * 2.0;
            [u, v, 0.3 * (2.0 * u).sin() + 0.2 * v * v]
        })
        .collect()
}

fn rotate(p: [f64; 3]) -> [f64; 3] {
    // Rotation about the axis (1, 2, 2)/3 by 1.3 rad (Rodrigues).
    let k = [1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0];
    let (s, c) = 1.3f64.sin_cos();
    let kxp = [
        k[1] * p[2] - k[2] * p[1],
        k[2] * p[0] - k[0] * p[2],
        k[0] * p[1] - k[1] * p[0],
    ];
    let kdp = k[0] * p[0] + k[1] * p[1] + k[2] * p[2];
    [0, 1, 2].map(|i| p[i] * c + kxp[i] * s + k[i] * kdp * (1.0 - c))
}

#[test]
fn rotated_cloud_gives_the_same_rows() {
    let pts = surface(600);
    let rotated: Vec<[f64; 3]> = pts.iter().map(|&p| rotate(p)).collect();
    let params = PatchParams { k: 50, eta0: 0.01 };
    let a = KnnIndex::new(&pts, None, params).unwrap();
    let b = KnnIndex::new(&rotated, None, params).unwrap();
    let centres: Vec<u32> = (0..600).step_by(7).collect();
    let pa = a.patches(&centres).unwrap();
    let pb = b.patches(&centres).unwrap();
    assert_eq!(pa.idx, pb.idx);
    let mut mirrored = 0;
    for p in 0..pa.len() {
        let (ra, rb) = (pa.rows(p), pb.rows(p));
        let same = ra
            .iter()
            .zip(rb)
            .all(|(x, y)| (0..3).all(|c| (x[c] - y[c]).abs() < 1e-9));
        let mirror = ra.iter().zip(rb).all(|(x, y)| {
            (x[0] - y[0]).abs() < 1e-9 && (x[1] + y[1]).abs() < 1e-9 && (x[2] + y[2]).abs() < 1e-9
        });
        assert!(same || mirror, "patch {p} differs beyond a mirror");
        mirrored += usize::from(!same);
        // The nearest neighbour sits at distance eta0, in the x-z half plane with x > 0.
        let r0 = ra[0];
        assert!(((r0[0] * r0[0] + r0[2] * r0[2]).sqrt() - 0.01).abs() < 1e-12);
        assert!(r0[0] > 0.0 && r0[1].abs() < 1e-12, "{r0:?}");
    }
    eprintln!("{mirrored} of {} patches mirrored", pa.len());
}
