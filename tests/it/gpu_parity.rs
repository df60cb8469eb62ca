//! GPU backend parity with the CPU backend, stage by stage and end to end (lavapipe in CI).
//!
//! Each GPU stage is compared with its CPU twin fed the GPU's own input of that stage, so a
//! difference points at one kernel. Floats: |gpu - cpu| <= 1e-4 * max(|cpu|, rms of the
//! stage's output). Selection: identical on identical logits. Decode: identical to the f64
//! CPU twin on the GPU's offsets (f32 decisions near a tie are redone in f64 on the host).
//!
//! Without an adapter the tests print why they were skipped; with CIRCMESH_REQUIRE_GPU=1 (CI)
//! a missing adapter fails them.

use std::collections::HashMap;

use crate::common::detect::{data, read_ply_xyz, repo};
use circmesh::detect::decode::{decode_rows, DecodeRule, Reject};
use circmesh::detect::gpu::{status, GpuDetector, GpuOptions};
use circmesh::detect::{cpu, logit_threshold, CpuDetector, Selected};
use circmesh::knn::{KnnIndex, PatchParams, Patches};
use circmesh::mesh::Candidate;
use circmesh::model::Model;

fn gpu(test: &str, model: &Model, opts: GpuOptions) -> Option<GpuDetector> {
    std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    match GpuDetector::new(model.clone(), opts) {
        Ok(g) => {
            eprintln!("{test}: GPU adapter {}", g.adapter());
            Some(g)
        }
        Err(e) => {
            if std::env::var("CIRCMESH_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("{test}: CIRCMESH_REQUIRE_GPU=1 but the GPU backend failed: {e}");
            }
            eprintln!("{test}: SKIPPED (no usable GPU adapter: {e})");
            None
        }
    }
}

/// Largest |g - w| / max(|w|, rms(want)); panics past `rel`.
fn cmp(stage: &str, got: &[f32], want: &[f32], rel: f64) -> f64 {
    assert_eq!(got.len(), want.len(), "{stage}: lengths");
    let rms =
        (want.iter().map(|&v| (v as f64).powi(2)).sum::<f64>() / want.len().max(1) as f64).sqrt();
    let mut worst = 0f64;
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let scale = (w as f64).abs().max(rms).max(1e-30);
        let r = (g as f64 - w as f64).abs() / scale;
        assert!(
            r <= rel,
            "{stage}: element {i}: gpu {g} vs cpu {w} (relative {r:.3e})"
        );
        worst = worst.max(r);
    }
    worst
}

/// `s[c*beta + j] = sum_k relu(h_k . W[:, c*beta + j] + b) * h[k, c]`, accumulated in f64.
fn star_reference(
    h: &[f32],
    np: usize,
    k: usize,
    star: &circmesh::model::Dense,
    beta: usize,
) -> Vec<f32> {
    let (c_in, cb) = (star.n_in, star.n_out);
    let mut s = vec![0f32; np * cb];
    for p in 0..np {
        let mut acc = vec![0f64; cb];
        for kk in 0..k {
            let hk = &h[(p * k + kk) * c_in..(p * k + kk + 1) * c_in];
            for (o, a) in acc.iter_mut().enumerate() {
                let mut g = star.b[o] as f64;
                for (i, &hv) in hk.iter().enumerate() {
                    g += hv as f64 * star.at(i, o) as f64;
                }
                *a += g.max(0.0) * hk[o / beta] as f64;
            }
        }
        for (o, a) in acc.iter().enumerate() {
            s[p * cb + o] = *a as f32;
        }
    }
    s
}

fn offset_t(model: &Model) -> Vec<f32> {
    let cfg = &model.config;
    let (t_cells, s3, g) = (cfg.n_cells(), cfg.s * 3, cfg.global_width());
    let w = &model.weights.offset;
    let mut out = vec![0f32; t_cells * s3 * g];
    for t in 0..t_cells {
        for col in 0..s3 {
            for i in 0..g {
                out[(t * s3 + col) * g + i] = w.at(i, t * s3 + col);
            }
        }
    }
    out
}

#[derive(Debug, Default)]
#[allow(dead_code)] // printed with {:?}
struct StageReport {
    patches: usize,
    selected: usize,
    decoded: usize,
    accepted: usize,
    uncertain: usize,
    raw_f32_differs: usize,
    near_threshold_vs_cpu_logits: usize,
    worst: Vec<(&'static str, f64)>,
}

/// Every stage of the GPU backend against its CPU twin on `patches`.
fn stage_parity(
    gpu: &GpuDetector,
    model: &Model,
    patches: &Patches,
    threshold: f32,
) -> StageReport {
    let cfg = &model.config;
    let w = &model.weights;
    let (k, np, t_cells, s) = (cfg.k, patches.len(), cfg.n_cells(), cfg.s);
    let rows = np * k;
    let rel = 1e-4;
    let d = gpu.debug_stages(patches, threshold).expect("gpu stages");
    let mut rep = StageReport {
        patches: np,
        ..Default::default()
    };

    let mut pe = vec![0f32; rows * cfg.pe_width()];
    cpu::encode(&patches.rows_f32, cfg.pe_levels, &mut pe);
    rep.worst.push(("encode", cmp("encode", &d.pe, &pe, rel)));

    let mut input: &[f32] = &d.pe;
    for (i, layer) in w.point.iter().enumerate() {
        let mut out = vec![0f32; rows * layer.n_out];
        cpu::dense(input, rows, layer, &mut out, true);
        rep.worst
            .push(("dense(point)", cmp("dense point", &d.point[i], &out, rel)));
        input = &d.point[i];
    }

    // The contract's star convolution in f64 (the CPU twin's blocking parameters are its own).
    let sv = star_reference(input, np, k, &w.star, cfg.widths.star_beta);
    rep.worst
        .push(("star_conv", cmp("star_conv", &d.star, &sv, rel)));

    let mut input: &[f32] = &d.star;
    for (i, layer) in w.global.iter().enumerate() {
        let mut out = vec![0f32; np * layer.n_out];
        cpu::dense(input, np, layer, &mut out, true);
        rep.worst.push((
            "dense(global)",
            cmp("dense global", &d.global[i], &out, rel),
        ));
        input = &d.global[i];
    }
    let z = input;

    let mut logits = vec![0f32; np * t_cells];
    cpu::cell_logits(z, np, &w.logit, &mut logits);
    rep.worst
        .push(("cell_logits", cmp("cell_logits", &d.logits, &logits, rel)));

    // select: identical on the GPU's logits.
    let lt = logit_threshold(threshold);
    let mut sel: Vec<Selected> = Vec::new();
    cpu::select(&d.logits, np, t_cells, 0, lt, &mut sel);
    assert_eq!(
        d.selected, sel,
        "select: GPU list != CPU twin on the same logits"
    );
    rep.selected = sel.len();
    // Against the CPU's own logits: differences only at threshold ties.
    let mut sel_cpu: Vec<Selected> = Vec::new();
    cpu::select(&logits, np, t_cells, 0, lt, &mut sel_cpu);
    let a: std::collections::HashSet<(u32, u32)> = sel.iter().map(|x| (x.patch, x.cell)).collect();
    let b: std::collections::HashSet<(u32, u32)> =
        sel_cpu.iter().map(|x| (x.patch, x.cell)).collect();
    for &(p, t) in a.symmetric_difference(&b) {
        let l = logits[p as usize * t_cells + t as usize];
        assert!(
            ((l - lt) as f64).abs() <= 1e-4 * (lt as f64).abs().max(1.0),
            "select: cell ({p}, {t}) differs with logit {l} far from the threshold {lt}"
        );
        rep.near_threshold_vs_cpu_logits += 1;
    }

    // offsets of the selected cells only.
    let mut off = Vec::new();
    cpu::offsets(
        z,
        cfg.global_width(),
        0,
        &d.selected,
        &offset_t(model),
        &w.offset.b,
        s * 3,
        &mut off,
    );
    rep.worst
        .push(("offsets", cmp("offsets", &d.offsets, &off, rel)));

    // decode: the GPU's f32 decision equals the f64 CPU twin unless flagged uncertain.
    let rule = DecodeRule::from(&cfg.decode);
    assert_eq!(d.decode.len(), d.selected.len() * s);
    for (n, sel) in d.selected.iter().enumerate() {
        for j in 0..s {
            let (u, v, st) = d.decode[n * s + j];
            let o = &d.offsets[(n * s + j) * 3..(n * s + j) * 3 + 3];
            let c = model.anchors.decode(sel.cell as usize, [o[0], o[1], o[2]]);
            let want = decode_rows(patches.rows(sel.patch as usize), c, &rule);
            let raw = match st & 15 {
                status::ACCEPT => Ok((u as usize, v as usize)),
                status::ZERO_RADIUS => Err(Reject::ZeroRadius),
                status::BAD_FIT => Err(Reject::BadFit),
                status::DEGENERATE => Err(Reject::Degenerate),
                other => panic!("decode: bad status {other}"),
            };
            rep.decoded += 1;
            if want.is_ok() {
                rep.accepted += 1;
            }
            if st & status::UNCERTAIN != 0 {
                rep.uncertain += 1;
                if raw != want {
                    rep.raw_f32_differs += 1;
                }
            } else {
                assert_eq!(
                    raw, want,
                    "decode: patch {} cell {} slot {j}: GPU {raw:?} (not flagged) vs CPU {want:?}",
                    sel.patch, sel.cell
                );
            }
        }
    }

    // The direct candidates path equals detect-on-GPU + decode-on-CPU exactly.
    let got = gpu.candidates(patches, threshold).unwrap();
    let det = circmesh::detect::Detector::detect(
        gpu,
        patches,
        &circmesh::detect::DetectOptions::new(threshold),
    )
    .unwrap();
    let want = circmesh::detect::decode::decode_detections(patches, &det, &model.anchors, &rule);
    assert_eq!(
        got, want,
        "gpu candidates != CPU decode of the GPU detections"
    );
    rep
}

fn golden() -> (Model, Patches, f32) {
    let model = Model::load(data("random-model.onnx")).unwrap();
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data("golden-random.json")).unwrap())
            .unwrap();
    let threshold = doc["threshold"].as_f64().unwrap() as f32;
    let cloud = read_ply_xyz(&data(doc["cloud"].as_str().unwrap()));
    let centres: Vec<u32> = doc["patches"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["index"].as_u64().unwrap() as u32)
        .collect();
    let index = KnnIndex::new(&cloud, None, PatchParams::from_config(&model.config)).unwrap();
    let patches = index.patches(&centres).unwrap();
    (model, patches, threshold)
}

fn kitten() -> Vec<[f64; 3]> {
    circmesh::io::read_points(&repo("examples/kitten.ply"))
        .unwrap()
        .points
}

fn kitten_patches(model: &Model, every: usize) -> Patches {
    let pts = kitten();
    let index = KnnIndex::new(&pts, None, PatchParams::from_config(&model.config)).unwrap();
    let centres: Vec<u32> = (0..pts.len() as u32).step_by(every).collect();
    index.patches(&centres).unwrap()
}

#[test]
fn gpu_stages_golden_patches() {
    let (model, patches, threshold) = golden();
    let Some(g) = gpu("gpu_stages_golden_patches", &model, GpuOptions::default()) else {
        return;
    };
    for thr in [threshold, 0.3] {
        let rep = stage_parity(&g, &model, &patches, thr);
        eprintln!("golden patches, threshold {thr}: {rep:?}");
        if thr == threshold {
            assert!(rep.selected > 0, "golden patches select cells");
        }
    }
}

#[test]
fn gpu_stages_real_cloud_chunked() {
    let model = Model::load(data("random-model.onnx")).unwrap();
    let patches = kitten_patches(&model, 20);
    // Small chunks (several chunks, selection regrowth) and a tiny workgroup-grid limit, so
    // that every dispatch takes the 2D path.
    let opts = GpuOptions {
        chunk_patches: 96,
        max_workgroups_per_dim: 7,
        ..GpuOptions::default()
    };
    let Some(g) = gpu("gpu_stages_real_cloud_chunked", &model, opts) else {
        return;
    };
    assert_eq!(g.chunk_patches(), 96);
    // Stage dump covers the first chunk.
    let first = KnnIndex::new(&kitten(), None, PatchParams::from_config(&model.config))
        .unwrap()
        .patches(&(0..96u32).map(|i| i * 20).collect::<Vec<_>>())
        .unwrap();
    let rep = stage_parity(&g, &model, &first, 0.5);
    eprintln!("kitten patches (random model): {rep:?}");
    // Whole run, multi-chunk: same cells and triangles as the CPU backend (low threshold: many
    // selections, so the selection buffers grow).
    let cpu_det = CpuDetector::new(model.clone());
    for thr in [0.5f32, 0.05] {
        let got = g.candidates(&patches, thr).unwrap();
        let want = circmesh::detect::candidates(&cpu_det, &patches, thr).unwrap();
        let same = agreement(&got, &want);
        eprintln!(
            "kitten {} patches, threshold {thr}: {} GPU / {} CPU candidates, {:.4}% identical",
            patches.len(),
            got.len(),
            want.len(),
            100.0 * same
        );
        assert!(same >= 0.999, "candidates agree {same}");
    }
    let st = g.stats();
    eprintln!("stats: {st:?}\n{}", st.stage_table());
}

/// Shared fraction of two candidate lists (as multisets of triangles with confidences within
/// 1e-4), over the larger list.
fn agreement(a: &[Candidate], b: &[Candidate]) -> f64 {
    let mut m: HashMap<[u32; 3], Vec<f32>> = HashMap::new();
    for c in b {
        m.entry(c.tri).or_default().push(c.confidence);
    }
    let mut same = 0usize;
    for c in a {
        if let Some(v) = m.get_mut(&c.tri) {
            if let Some(i) = v.iter().position(|&x| (x - c.confidence).abs() <= 1e-4) {
                v.swap_remove(i);
                same += 1;
            }
        }
    }
    let n = a.len().max(b.len());
    if n == 0 {
        1.0
    } else {
        same as f64 / n as f64
    }
}

#[test]
fn gpu_end_to_end_shipped_model_kitten() {
    let model = circmesh::model::shipped::shipped_model().unwrap();
    let Some(g) = gpu(
        "gpu_end_to_end_shipped_model_kitten",
        &model,
        GpuOptions::default(),
    ) else {
        return;
    };
    let cloud = circmesh::io::read_points(&repo("examples/kitten.ply")).unwrap();
    let thr = model.config.threshold as f32;
    let index =
        KnnIndex::new(&cloud.points, None, PatchParams::from_config(&model.config)).unwrap();
    let patches = index.patches_range(0..cloud.points.len()).unwrap();

    // A few patches, stage by stage, with the shipped widths.
    let few = index
        .patches(&(0..64u32).map(|i| i * 80).collect::<Vec<_>>())
        .unwrap();
    let rep = stage_parity(&g, &model, &few, thr);
    eprintln!("shipped model, 64 kitten patches: {rep:?}");

    let t = std::time::Instant::now();
    let got = g.candidates(&patches, thr).unwrap();
    let t_gpu = t.elapsed().as_secs_f64();
    let cpu_det = CpuDetector::new(model.clone());
    let t = std::time::Instant::now();
    let want = circmesh::detect::candidates(&cpu_det, &patches, thr).unwrap();
    let t_cpu = t.elapsed().as_secs_f64();
    let same = agreement(&got, &want);
    eprintln!(
        "kitten {} patches: {} GPU / {} CPU candidates, {:.4}% identical; GPU {t_gpu:.2}s, CPU {t_cpu:.2}s",
        patches.len(),
        got.len(),
        want.len(),
        100.0 * same
    );
    assert!(same >= 0.999, "candidates agree {same}");

    // Meshes through the pipeline (Detector trait): same faces, manifold.
    let opts = circmesh::MeshOptions::default();
    let progress = circmesh::progress::Progress::hidden();
    let (mg, _) = circmesh::mesh_cloud(&cloud, &g, &opts, &progress).unwrap();
    let (mc, _) = circmesh::mesh_cloud(&cloud, &cpu_det, &opts, &progress).unwrap();
    let key = |f: &[u32; 3]| {
        let mut k = *f;
        k.sort_unstable();
        k
    };
    let fc: std::collections::HashSet<[u32; 3]> = mc.faces.iter().map(key).collect();
    let shared = mg.faces.iter().filter(|f| fc.contains(&key(f))).count();
    let n = mg.faces.len().max(mc.faces.len());
    let frac = if n == 0 {
        1.0
    } else {
        shared as f64 / n as f64
    };
    let rep_g = circmesh::mesh::check_mesh(&mg);
    eprintln!(
        "meshes: GPU {} faces, CPU {} faces, {:.4}% shared; GPU mesh {rep_g:?}",
        mg.faces.len(),
        mc.faces.len(),
        100.0 * frac
    );
    assert!(frac >= 0.999, "meshes share {frac}");
    assert_eq!(rep_g.non_manifold_edges, 0);
    eprintln!("{}", g.stats().stage_table());
}

/// The random test model re-widthed to the v1 training config (point 32x3, beta 8, global
/// 256x2) with random weights: exercises the real widths before a trained model exists.
fn synthetic_v1(base: &Model) -> Model {
    circmesh::model::synthetic::random_model(base, 32, 8, 256, 0x9e3779b97f4a7c15, -4.0)
}

#[test]
fn gpu_stages_v1_widths() {
    let base = Model::load(data("random-model.onnx")).unwrap();
    let model = synthetic_v1(&base);
    let Some(g) = gpu("gpu_stages_v1_widths", &model, GpuOptions::default()) else {
        return;
    };
    let patches = kitten_patches(&model, 40);
    let rep = stage_parity(&g, &model, &patches, 0.8);
    eprintln!("v1 widths, {} kitten patches: {rep:?}", patches.len());
    let cpu_det = CpuDetector::new(model.clone());
    let got = g.candidates(&patches, 0.8).unwrap();
    let want = circmesh::detect::candidates(&cpu_det, &patches, 0.8).unwrap();
    let same = agreement(&got, &want);
    eprintln!(
        "v1 widths: {} GPU / {} CPU candidates, {:.4}% identical",
        got.len(),
        want.len(),
        100.0 * same
    );
    assert!(same >= 0.999, "candidates agree {same}");
}

#[test]
fn gpu_stages_other_depths() {
    let base = Model::load(data("random-model.onnx")).unwrap();
    // 2 point + 3 global layers (the widest layer not last, and the global output in the other
    // ping-pong buffer than with 2 layers), and 1 + 1.
    for (point, global) in [(&[24, 40][..], &[64, 96, 48][..]), (&[32][..], &[80][..])] {
        let model = circmesh::model::synthetic::random_model_with_layers(
            &base,
            point,
            4,
            global,
            0x2545f4914f6cdd1d,
            -8.0,
        );
        let test = format!("gpu_stages_other_depths {point:?} {global:?}");
        let Some(g) = gpu(&test, &model, GpuOptions::default()) else {
            return;
        };
        let patches = kitten_patches(&model, 40);
        let rep = stage_parity(&g, &model, &patches, 0.5);
        eprintln!("{test}: {} patches: {rep:?}", patches.len());
        assert_eq!(
            rep.worst
                .iter()
                .filter(|w| w.0.starts_with("dense"))
                .count(),
            point.len() + global.len(),
            "one dense stage per layer"
        );
        assert!(rep.selected > 0, "{test}: cells selected");
        let cpu_det = CpuDetector::new(model.clone());
        let got = g.candidates(&patches, 0.5).unwrap();
        let want = circmesh::detect::candidates(&cpu_det, &patches, 0.5).unwrap();
        assert!(!want.is_empty(), "{test}: CPU candidates");
        let same = agreement(&got, &want);
        assert!(same >= 0.999, "{test}: candidates agree {same}");
    }
}
