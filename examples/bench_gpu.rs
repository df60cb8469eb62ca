//! GPU vs CPU detector throughput on one cloud:
//! `cargo run --release --example bench_gpu -- [CLOUD] [MODEL] [N_PATCHES] [CHUNK]`
//! (defaults: examples/kitten.ply, the shipped model, every point, automatic chunk). MODEL `synthetic-v1`
//! is the random test model re-widthed to the v1 training config with random weights. Times detect + decode
//! (`candidates`) on both backends over the same patches, prints patches per second, the GPU
//! time per stage from timestamp queries, and the FLOPs per patch of the model.

use std::time::Instant;

use circmesh::detect::gpu::{GpuDetector, GpuOptions};
use circmesh::detect::{candidates, CpuDetector};
use circmesh::knn::{KnnIndex, PatchParams};
use circmesh::model::Model;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let cloud_path = args.get(1).cloned().unwrap_or("examples/kitten.ply".into());
    let model = match args.get(2).map(String::as_str) {
        None | Some("shipped") => circmesh::model::shipped::shipped_model()?,
        Some("synthetic-v1") => synthetic_v1(&Model::load("tests/data/random-model.onnx")?),
        Some("synthetic-v1-big") => synthetic_big(&Model::load("tests/data/random-model.onnx")?),
        Some(p) => Model::load(p)?,
    };
    let cloud = circmesh::io::read_points(std::path::Path::new(&cloud_path))?;
    let n: usize = args
        .get(3)
        .map(|s| s.parse().expect("N_PATCHES"))
        .unwrap_or(cloud.points.len())
        .min(cloud.points.len());
    let chunk: usize = args.get(4).map(|s| s.parse().expect("CHUNK")).unwrap_or(0);
    let cfg = &model.config;
    let thr = cfg.threshold as f32;
    let index = KnnIndex::new(&cloud.points, None, PatchParams::from_config(cfg))?;
    let patches = index.patches_range(0..n)?;
    let model = if args.get(2).is_some_and(|a| a.starts_with("synthetic")) {
        calibrate(model, &patches, 10.0)?
    } else {
        model
    };
    let cfg = &model.config;

    // FLOPs per patch (multiply-add = 2).
    let w = &model.weights;
    let k = cfg.k as f64;
    let mut flops = 0.0;
    for l in &w.point {
        flops += 2.0 * k * (l.n_in * l.n_out) as f64;
    }
    flops += 2.0 * k * (w.star.n_in * w.star.n_out) as f64 + 2.0 * k * w.star.n_out as f64;
    for l in &w.global {
        flops += 2.0 * (l.n_in * l.n_out) as f64;
    }
    flops += 2.0 * (w.logit.n_in * w.logit.n_out) as f64;
    println!(
        "cloud {cloud_path}: {n} patches; model widths point {:?} beta {} global {:?}; {:.2} MFLOP/patch",
        cfg.widths.point,
        cfg.widths.star_beta,
        cfg.widths.global,
        flops / 1e6
    );

    let cpu = CpuDetector::new(model.clone());
    let _ = candidates(&cpu, &patches, thr)?; // warm up
    let t = Instant::now();
    let c_cpu = candidates(&cpu, &patches, thr)?;
    let t_cpu = t.elapsed().as_secs_f64();

    let gpu = GpuDetector::new(
        model.clone(),
        GpuOptions {
            chunk_patches: chunk,
            ..GpuOptions::default()
        },
    )?;
    println!(
        "GPU adapter: {} (chunk {} patches, timestamps {})",
        gpu.adapter(),
        gpu.chunk_patches(),
        gpu.has_timestamps()
    );
    let _ = gpu.candidates(&patches, thr)?; // warm up (pipeline compilation, allocation)
    gpu.reset_stats();
    let t = Instant::now();
    let c_gpu = gpu.candidates(&patches, thr)?;
    let t_gpu = t.elapsed().as_secs_f64();
    let st = gpu.stats();

    println!("\n| backend | seconds | patches/s | GFLOP/s | candidates |");
    println!("|---|---|---|---|---|");
    for (name, secs, c) in [("cpu", t_cpu, c_cpu.len()), ("gpu", t_gpu, c_gpu.len())] {
        println!(
            "| {name} | {secs:.3} | {:.0} | {:.2} | {c} |",
            n as f64 / secs,
            n as f64 * flops / secs / 1e9
        );
    }
    println!(
        "\nGPU: {} chunks, {} selected cells, {} centres decoded, {} redone in f64 ({:.3}%)",
        st.chunks,
        st.selected,
        st.decoded,
        st.redone_f64,
        100.0 * st.redone_f64 as f64 / st.decoded.max(1) as f64
    );
    if let Some(gs) = st.gpu_seconds() {
        println!(
            "GPU busy {gs:.3} s of {t_gpu:.3} s wall ({:.0} patches/s on GPU time alone)",
            n as f64 / gs
        );
    }
    println!("GPU time per stage:\n{}", st.stage_table());
    Ok(())
}

/// The random test model with the v1 widths (point 32x3, beta 8, global 256x2), random weights.
fn synthetic_v1(base: &Model) -> Model {
    circmesh::model::synthetic::random_model(base, 32, 8, 256, 0x9e3779b97f4a7c15, -4.0)
}

/// The reference CircNet widths (point 32x3, beta 16, global 1024x2), random weights.
fn synthetic_big(base: &Model) -> Model {
    circmesh::model::synthetic::random_model(base, 32, 16, 1024, 7, 0.0)
}

/// Shifts the logit biases of a synthetic model so that about `per_patch` cells per patch pass
/// the threshold (as a trained model would), measured on the CPU backend.
fn calibrate(
    mut model: Model,
    patches: &circmesh::knn::Patches,
    per_patch: f64,
) -> anyhow::Result<Model> {
    use circmesh::detect::{DetectOptions, Detector};
    let n = patches.len().min(256);
    let sample = circmesh::knn::Patches {
        k: patches.k,
        centre: patches.centre[..n].to_vec(),
        idx: patches.idx[..n * patches.k].to_vec(),
        rows_f32: patches.input(0..n).to_vec(),
        rows_f64: patches.rows_f64[..n * patches.k].to_vec(),
        d0: patches.d0[..n].to_vec(),
        skipped: Vec::new(),
    };
    let det = CpuDetector::new(model.clone()).detect(
        &sample,
        &DetectOptions {
            threshold: model.config.threshold as f32,
            keep_logits: true,
        },
    )?;
    let mut l = det.logits.unwrap_or_default();
    l.sort_unstable_by(|a, b| b.total_cmp(a));
    let q = l[((per_patch * n as f64) as usize).min(l.len() - 1)];
    let shift = circmesh::detect::logit_threshold(model.config.threshold as f32) - q;
    for b in &mut model.weights.logit.b {
        *b += shift;
    }
    Ok(model)
}
