//! GPU vs CPU detector throughput on one cloud:
//! `cargo run --release --example bench_gpu -- [CLOUD] [MODEL] [N_PATCHES] [CHUNK]`
//! (defaults: examples/kitten.ply, the shipped model, every point, 2048). Times detect + decode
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
        None | Some("shipped") => circmesh::shipped::shipped_model()?,
        Some(p) => Model::load(p)?,
    };
    let cloud = circmesh::io::read_points(std::path::Path::new(&cloud_path))?;
    let n: usize = args
        .get(3)
        .map(|s| s.parse().expect("N_PATCHES"))
        .unwrap_or(cloud.points.len())
        .min(cloud.points.len());
    let chunk: usize = args
        .get(4)
        .map(|s| s.parse().expect("CHUNK"))
        .unwrap_or(2048);
    let cfg = &model.config;
    let thr = cfg.threshold as f32;
    let index = KnnIndex::new(&cloud.points, None, PatchParams::from_config(cfg))?;
    let patches = index.patches_range(0..n)?;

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
