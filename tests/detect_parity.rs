//! Parity of the Rust patches, CPU detector and decoder with the golden vectors written by
//! training/circmesh_train/golden.py through onnxruntime.

mod detect_support;

use std::collections::HashSet;
use std::path::Path;

use circmesh::detect::{CpuDetector, DetectOptions, Detector};
use circmesh::knn::{KnnIndex, PatchParams};
use circmesh::model::Model;
use detect_support::{close, data, read_ply_xyz, repo};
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

/// Runs the whole parity check; returns (patches, selected cells, triangles) compared.
fn parity(model_path: &Path, golden_path: &Path) -> (usize, usize, usize) {
    let model = Model::load(model_path).unwrap();
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(golden_path).unwrap()).unwrap();
    let k = doc["k"].as_u64().unwrap() as usize;
    assert_eq!(k, model.config.k);
    assert_eq!(doc["eta0"].as_f64().unwrap(), model.config.eta0);
    assert_eq!(
        doc["fit_tol"].as_f64().unwrap(),
        model.config.decode.fit_tol
    );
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
        for (i, (&g, &w)) in got.iter().zip(&want).enumerate() {
            assert!(
                (g as f64 - w).abs() <= 1e-6,
                "patch row value {i} of point {c}: {g} vs {w}"
            );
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
        let want_offsets = r["selected_offsets"].as_array().unwrap();
        let mut got_cells = Vec::new();
        while let Some((n, sel)) = sel_iter.peek().copied() {
            if sel.patch as usize != p {
                break;
            }
            sel_iter.next();
            got_cells.push(sel.cell);
            if let Some(pos) = want_cells.iter().position(|&c| c == sel.cell) {
                let wo = f64s(&want_offsets[pos]);
                for j in 0..model.config.s {
                    let o = out.offset(n, j);
                    for a in 0..3 {
                        let w = wo[j * 3 + a];
                        assert!(
                            close(o[a] as f64, w, 1e-4),
                            "offset ({j},{a}) of cell {} patch {p}: {} vs {w}",
                            sel.cell,
                            o[a]
                        );
                    }
                }
            }
        }
        assert_eq!(got_cells, want_cells, "selected cells of patch {p}");
        n_sel += got_cells.len();
    }
    eprintln!("worst logit relative error {worst:.2e}");

    // Decoding.
    let cands = circmesh::detect::candidates(&det, &patches, threshold).unwrap();
    let mut want_tris = Vec::new();
    let mut want_conf = Vec::new();
    for r in recs {
        for (tri, conf) in r["triangles"]
            .as_array()
            .unwrap()
            .iter()
            .zip(r["triangle_confidence"].as_array().unwrap())
        {
            want_tris.push(u32s(tri));
            want_conf.push(conf.as_f64().unwrap());
        }
    }
    let got_tris: Vec<Vec<u32>> = cands.iter().map(|c| c.tri.to_vec()).collect();
    assert_eq!(got_tris, want_tris, "decoded triangles");
    for (c, &w) in cands.iter().zip(&want_conf) {
        assert!(
            close(c.confidence as f64, w, 1e-4),
            "{} vs {w}",
            c.confidence
        );
    }
    let distinct: HashSet<_> = got_tris.iter().collect();
    eprintln!(
        "{} patches, {n_sel} selected cells, {} triangles ({} distinct)",
        recs.len(),
        got_tris.len(),
        distinct.len()
    );
    (recs.len(), n_sel, got_tris.len())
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
