//! KNN patches against brute force, with ties, masks and batching.

use circmesh::knn::frame::{canonical_frame, rotate};
use circmesh::knn::{KnnError, KnnIndex, PatchParams};

const P: PatchParams = PatchParams { k: 50, eta0: 0.01 };

fn lcg_cloud(n: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut x = seed;
    let mut next = move || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n).map(|_| [next(), next(), next()]).collect()
}

fn brute(points: &[[f64; 3]], usable: Option<&[bool]>, i: usize, k: usize) -> Vec<u32> {
    let p = points[i];
    let mut v: Vec<(f64, u32)> = points
        .iter()
        .enumerate()
        .filter(|(j, _)| *j != i && usable.is_none_or(|m| m[*j]))
        .map(|(j, q)| {
            let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2], j as u32)
        })
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    v.truncate(k);
    v.into_iter().map(|x| x.1).collect()
}

#[test]
fn random_cloud_matches_brute_force() {
    let pts = lcg_cloud(2000, 7);
    let index = KnnIndex::new(&pts, None, P).unwrap();
    let patches = index.patches_range(0..2000).unwrap();
    assert_eq!(patches.len(), 2000);
    assert!(patches.skipped.is_empty());
    for p in (0..2000).step_by(37) {
        assert_eq!(patches.neighbours(p), brute(&pts, None, p, 50).as_slice());
        let rows = patches.rows(p);
        let n0 = rows[0].iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((n0 - 0.01).abs() < 1e-15, "|x_0| = eta0");
        // Rows are the scaled offsets rotated into the patch's canonical frame.
        let s = 0.01 / patches.d0[p];
        let world: Vec<[f64; 3]> = patches
            .neighbours(p)
            .iter()
            .map(|&j| std::array::from_fn(|a| (pts[j as usize][a] - pts[p][a]) * s))
            .collect();
        let frame = canonical_frame(&world);
        for k in 0..50 {
            assert_eq!(rows[k], rotate(&frame, world[k]));
            let f32_row = &patches.rows_f32[(p * 50 + k) * 3..(p * 50 + k + 1) * 3];
            assert_eq!(f32_row, rows[k].map(|v| v as f32).as_slice());
        }
    }
}

#[test]
fn grid_ties_broken_by_index() {
    // A regular grid: many neighbours at exactly equal distances, ties at the K-th boundary.
    let mut pts = Vec::new();
    for x in 0..9 {
        for y in 0..9 {
            for z in 0..9 {
                pts.push([x as f64, y as f64, z as f64]);
            }
        }
    }
    // Shuffle indices deterministically so index order differs from spatial order.
    let n = pts.len();
    let perm: Vec<usize> = (0..n).map(|i| (i * 337) % n).collect();
    let pts: Vec<[f64; 3]> = perm.iter().map(|&i| pts[i]).collect();
    let index = KnnIndex::new(&pts, None, P).unwrap();
    let patches = index.patches_range(0..n).unwrap();
    for p in 0..n {
        assert_eq!(
            patches.neighbours(p),
            brute(&pts, None, p, 50).as_slice(),
            "point {p}"
        );
    }
}

#[test]
fn usable_mask_and_batches() {
    let pts = lcg_cloud(600, 3);
    let mask: Vec<bool> = (0..600).map(|i| i % 5 != 0).collect();
    let index = KnnIndex::new(&pts, Some(&mask), P).unwrap();
    assert_eq!(index.len(), 480);
    let all = index.patches_range(0..600).unwrap();
    assert_eq!(
        all.skipped,
        (0..600).step_by(5).map(|i| i as u32).collect::<Vec<_>>()
    );
    assert_eq!(all.len(), 480);
    for p in 0..all.len() {
        let c = all.centre[p] as usize;
        assert_eq!(
            all.neighbours(p),
            brute(&pts, Some(&mask), c, 50).as_slice()
        );
    }
    // Batches concatenate to the whole.
    let mut idx = Vec::new();
    let mut rows = Vec::new();
    for b in (0..600).step_by(128) {
        let part = index.patches_range(b..(b + 128).min(600)).unwrap();
        idx.extend(part.idx);
        rows.extend(part.rows_f32);
    }
    assert_eq!(idx, all.idx);
    assert_eq!(rows, all.rows_f32);
    // Arbitrary order of centres is kept.
    let some = index.patches(&[599, 3, 42]).unwrap();
    assert_eq!(some.centre, vec![599, 3, 42]);
}

#[test]
fn errors_and_duplicates() {
    let pts = lcg_cloud(50, 1);
    assert_eq!(
        KnnIndex::new(&pts, None, P).err(),
        Some(KnnError::TooFewPoints {
            usable: 50,
            needed: 51
        })
    );
    assert!(matches!(
        KnnIndex::new(&pts, Some(&[true; 3]), P).err(),
        Some(KnnError::MaskLength { .. })
    ));
    let mut pts = lcg_cloud(100, 2);
    pts[10] = pts[20];
    let index = KnnIndex::new(&pts, None, P).unwrap();
    let patches = index.patches_range(0..100).unwrap();
    assert_eq!(patches.skipped, vec![10, 20]);
    assert!(index.patches(&[100]).is_err());
}
