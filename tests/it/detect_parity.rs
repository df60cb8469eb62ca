//! Parity of the Rust patches, CPU detector and decoder with the golden vectors written by
//! training/circmesh_train/golden.py through onnxruntime.

use std::collections::HashSet;
use std::path::Path;

use crate::common::detect::{close, data, read_ply_xyz, repo};
use circmesh::detect::{CpuDetector, DetectOptions, Detector};
use circmesh::knn::{KnnIndex, PatchParams};
use circmesh::model::Model;
use serde_json::Value;

fn f64s(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(f64s).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap()],
        other => panic!("not numeric: {other}"),
    }
}

fn u32s(v: &Value) -> Vec<u32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap() as u32)
        .collect()
}

/// Eigenvalues (ascending) of the covariance of a patch's rows (rotation invariant).
fn cov_eigenvalues(rows: &[[f64; 3]]) -> [f64; 3] {
    let n = rows.len() as f64;
    let m: [f64; 3] = std::array::from_fn(|a| rows.iter().map(|x| x[a]).sum::<f64>() / n);
    let mut c = [[0.0; 3]; 3];
    for x in rows {
        for i in 0..3 {
            for j in 0..3 {
                c[i][j] += (x[i] - m[i]) * (x[j] - m[j]) / n;
            }
        }
    }
    // Closed form for symmetric 3x3 (trigonometric method).
    let p1 = c[0][1].powi(2) + c[0][2].powi(2) + c[1][2].powi(2);
    let q = (c[0][0] + c[1][1] + c[2][2]) / 3.0;
    let p2 = (0..3).map(|i| (c[i][i] - q).powi(2)).sum::<f64>() + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    if p == 0.0 {
        return [q; 3];
    }
    let b: [[f64; 3]; 3] = std::array::from_fn(|i| {
        std::array::from_fn(|j| (c[i][j] - if i == j { q } else { 0.0 }) / p)
    });
    let det = b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1])
        - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0])
        + b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]);
    let phi = (det / 2.0).clamp(-1.0, 1.0).acos() / 3.0;
    let e_max = q + 2.0 * p * phi.cos();
    let e_min = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
    [e_min, 3.0 * q - e_max - e_min, e_max]
}

/// Runs the whole parity check; returns (patches compared, selected cells, triangles).
///
/// Per the contract, a patch whose two smallest covariance eigenvalues are within 1e-3 of the
/// largest has an ill-conditioned canonical frame (LAPACK and the Rust Jacobi solver may pick
/// different axes): such a patch is only compared when its rows agree anyway.
fn parity(model_path: &Path, golden_path: &Path) -> (usize, usize, usize) {
    let model = Model::load(model_path).unwrap();
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(golden_path).unwrap()).unwrap();
    let k = doc["k"].as_u64().unwrap() as usize;
    assert_eq!(k, model.config.k);
    assert_eq!(doc["eta0"].as_f64().unwrap(), model.config.eta0);
    let rule = &doc["decode"];
    let d = &model.config.decode;
    assert_eq!(rule["candidates"].as_u64().unwrap() as usize, d.candidates);
    assert_eq!(rule["centre_tol"].as_f64().unwrap(), d.centre_tol);
    assert_eq!(rule["empty_margin"].as_f64().unwrap(), d.empty_margin);
    assert_eq!(
        doc["n_cells"].as_u64().unwrap() as usize,
        model.anchors.n_cells()
    );
    assert_eq!(doc["s"].as_u64().unwrap() as usize, model.config.s);
    let threshold = doc["threshold"].as_f64().unwrap() as f32;

    let cloud = read_ply_xyz(&data(doc["cloud"].as_str().unwrap()));
    assert_eq!(cloud.len(), doc["n_points"].as_u64().unwrap() as usize);
    let recs = doc["patches"].as_array().unwrap();
    let centres: Vec<u32> = recs
        .iter()
        .map(|r| r["index"].as_u64().unwrap() as u32)
        .collect();

    // Patches.
    let index = KnnIndex::new(&cloud, None, PatchParams::from_config(&model.config)).unwrap();
    let patches = index.patches(&centres).unwrap();
    assert_eq!(patches.centre, centres, "no patch skipped");
    let mut compare = vec![true; recs.len()];
    for (p, r) in recs.iter().enumerate() {
        let c = centres[p] as usize;
        // (serde_json's default float parsing is not always correctly rounded: 1 ulp slack.)
        for (a, b) in f64s(&r["p"]).iter().zip(cloud[c]) {
            assert!(
                (a - b).abs() <= 1e-15 * b.abs().max(1e-300),
                "cloud point {c}"
            );
        }
        assert_eq!(
            patches.neighbours(p),
            u32s(&r["neighbour_indices"]).as_slice(),
            "neighbours of point {c}"
        );
        let want = f64s(&r["patch"]);
        let got = &patches.rows_f32[p * k * 3..(p + 1) * k * 3];
        let rows_agree = got
            .iter()
            .zip(&want)
            .all(|(&g, &w)| (g as f64 - w).abs() <= 1e-6);
        if !rows_agree {
            let ev = cov_eigenvalues(patches.rows(p));
            let gap = (ev[1] - ev[0]) / ev[2];
            assert!(
                gap <= 1e-3,
                "patch rows of point {c} differ with a well-conditioned frame (gap {gap:.2e})"
            );
            eprintln!("point {c}: ill-conditioned frame (gap {gap:.2e}), rows differ; skipped");
            compare[p] = false;
        }
    }

    // Detection.
    let det = CpuDetector::new(model.clone());
    let out = det
        .detect(
            &patches,
            &DetectOptions {
                threshold,
                keep_logits: true,
            },
        )
        .unwrap();
    let logits = out.logits.as_ref().unwrap();
    let t_cells = model.anchors.n_cells();
    let mut worst = 0f64;
    let mut n_sel = 0;
    let mut sel_iter = out.selected.iter().enumerate().peekable();
    for (p, r) in recs.iter().enumerate() {
        let mut got_cells = Vec::new();
        let mut got_sel = Vec::new();
        while let Some((n, sel)) = sel_iter.peek().copied() {
            if sel.patch as usize != p {
                break;
            }
            sel_iter.next();
            got_cells.push(sel.cell);
            got_sel.push(n);
        }
        if !compare[p] {
            continue;
        }
        let want = f64s(&r["logits"]);
        for (t, (&g, &w)) in logits[p * t_cells..(p + 1) * t_cells]
            .iter()
            .zip(&want)
            .enumerate()
        {
            worst = worst.max((g as f64 - w).abs() / w.abs().max(1.0));
            assert!(
                close(g as f64, w, 1e-4),
                "logit {t} of patch {p}: {g} vs {w}"
            );
        }
        let want_cells = u32s(&r["selected_cells"]);
        assert_eq!(got_cells, want_cells, "selected cells of patch {p}");
        let want_offsets = r["selected_offsets"].as_array().unwrap();
        for (pos, &n) in got_sel.iter().enumerate() {
            let wo = f64s(&want_offsets[pos]);
            for j in 0..model.config.s {
                let o = out.offset(n, j);
                for a in 0..3 {
                    let w = wo[j * 3 + a];
                    assert!(
                        close(o[a] as f64, w, 1e-4),
                        "offset ({j},{a}) of cell {} patch {p}: {} vs {w}",
                        got_cells[pos],
                        o[a]
                    );
                }
            }
        }
        n_sel += got_cells.len();
    }
    eprintln!("worst logit relative error {worst:.2e}");

    // Decoding, patch by patch (candidates come in patch order, tri[0] = the centre).
    let cands = circmesh::detect::candidates(&det, &patches, threshold).unwrap();
    let mut n_tri = 0;
    let mut distinct = HashSet::new();
    for (p, r) in recs.iter().enumerate() {
        let mine: Vec<_> = cands.iter().filter(|c| c.tri[0] == centres[p]).collect();
        if !compare[p] {
            continue;
        }
        let want_tris: Vec<Vec<u32>> = r["triangles"]
            .as_array()
            .unwrap()
            .iter()
            .map(u32s)
            .collect();
        let got_tris: Vec<Vec<u32>> = mine.iter().map(|c| c.tri.to_vec()).collect();
        assert_eq!(got_tris, want_tris, "decoded triangles of patch {p}");
        for (c, w) in mine
            .iter()
            .zip(r["triangle_confidence"].as_array().unwrap())
        {
            let w = w.as_f64().unwrap();
            assert!(
                close(c.confidence as f64, w, 1e-4),
                "{} vs {w}",
                c.confidence
            );
        }
        n_tri += got_tris.len();
        distinct.extend(got_tris);
    }
    let n_cmp = compare.iter().filter(|&&c| c).count();
    eprintln!(
        "{n_cmp} of {} patches compared, {n_sel} selected cells, {n_tri} triangles ({} distinct)",
        recs.len(),
        distinct.len()
    );
    assert!(
        n_cmp * 10 >= recs.len() * 9,
        "at least 90% of the patches compared"
    );
    (n_cmp, n_sel, n_tri)
}

#[test]
fn parity_random_model() {
    let (p, s, t) = parity(&data("random-model.onnx"), &data("golden-random.json"));
    assert!(
        p > 0 && s > 0 && t > 0,
        "golden file exercises selection and decoding"
    );
}

#[test]
fn parity_v1_model() {
    let golden = data("golden-v1.json");
    let model = repo("models/circmesh-v1.onnx");
    if !golden.exists() || !model.exists() {
        eprintln!(
            "skipped: {} or {} not present yet",
            golden.display(),
            model.display()
        );
        return;
    }
    let (p, s, t) = parity(&model, &golden);
    assert!(p > 0 && s > 0 && t > 0);
}

/// The shipped model (embedded in the binary) against onnxruntime's outputs on its golden file.
#[test]
fn parity_shipped_v2_model() {
    let model = repo("models/circmesh-v2.onnx");
    assert_eq!(
        std::fs::read(&model).unwrap(),
        circmesh::model::shipped::SHIPPED_MODEL,
        "the embedded model is models/circmesh-v2.onnx"
    );
    let (p, s, t) = parity(&model, &data("golden-v2.json"));
    assert!(p > 0 && s > 0 && t > 0);
}

/// Development hook: `CIRCMESH_PARITY_MODEL=m.onnx CIRCMESH_PARITY_GOLDEN=g.json cargo test`.
#[test]
fn parity_env_model() {
    let (Some(m), Some(g)) = (
        std::env::var_os("CIRCMESH_PARITY_MODEL"),
        std::env::var_os("CIRCMESH_PARITY_GOLDEN"),
    ) else {
        return;
    };
    parity(Path::new(&m), Path::new(&g));
}

#[test]
fn covariance_eigenvalues_closed_form() {
    // Rows spread 3:2:1 along rotated axes: variances 9:4:1 (times a common factor).
    let (c, s) = (0.6f64, 0.8f64);
    let mut rows = Vec::new();
    for &(a, b, d) in &[(3.0, 0.0, 0.0), (0.0, 2.0, 0.0), (0.0, 0.0, 1.0)] {
        for sign in [-1.0, 1.0] {
            let x = [sign * a, sign * b, sign * d];
            rows.push([c * x[0] - s * x[1], s * x[0] + c * x[1], x[2]]);
        }
    }
    let ev = cov_eigenvalues(&rows);
    let want = [1.0 / 3.0, 4.0 / 3.0, 9.0 / 3.0];
    for i in 0..3 {
        assert!((ev[i] - want[i]).abs() < 1e-12, "{ev:?}");
    }
}
