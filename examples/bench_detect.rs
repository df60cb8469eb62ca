//! CPU detector throughput: `cargo run --release --example bench_detect -- [MODEL] [N_PATCHES]`.
//!
//! Builds N patches (default 20000) on a synthetic surface (a torus sampled uniformly), then times
//! knn, detect and decode separately and prints patches per second.

use std::time::Instant;

use circmesh::detect::{CpuDetector, DetectOptions, Detector};
use circmesh::knn::{KnnIndex, PatchParams};
use circmesh::model::Model;

fn torus(n: usize) -> Vec<[f64; 3]> {
    let mut x: u64 = 12345;
    let mut rnd = move || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    let (big, small) = (1.0, 0.35);
    let mut pts = Vec::with_capacity(n);
    while pts.len() < n {
        let (u, v, w) = (
            rnd() * std::f64::consts::TAU,
            rnd() * std::f64::consts::TAU,
            rnd(),
        );
        // Rejection sampling for uniform area density.
        if w > (big + small * v.cos()) / (big + small) {
            continue;
        }
        let r = big + small * v.cos();
        pts.push([r * u.cos(), r * u.sin(), small * v.sin()]);
    }
    pts
}

/// Process CPU seconds (user + system) from /proc/self/stat; 0 where unavailable.
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    let Some(rest) = stat.rsplit(')').next() else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // Fields after the command: state is 0, utime 11, stime 12 (clock ticks, 100 Hz on Linux).
    (ticks(11) + ticks(12)) / 100.0
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let model_path = args.get(1).cloned().unwrap_or_else(|| {
        let v1 = "models/circmesh-v1.onnx";
        if std::path::Path::new(v1).exists() {
            v1.into()
        } else {
            "tests/data/random-model.onnx".into()
        }
    });
    let n: usize = args
        .get(2)
        .map(|s| s.parse().expect("N_PATCHES"))
        .unwrap_or(20_000);
    let model = Model::load(&model_path).unwrap_or_else(|e| panic!("{e}"));
    let w = &model.config.widths;
    println!(
        "model {model_path}: point {:?}, beta {}, global {:?}; threads {}",
        w.point,
        w.star_beta,
        w.global,
        rayon::current_num_threads()
    );
    let pts = torus(n);
    let threshold = model.threshold();
    let fit_tol = model.config.decode.fit_tol;
    let grid = model.anchors;

    let t0 = Instant::now();
    let index = KnnIndex::new(&pts, None, PatchParams::from_config(&model.config)).unwrap();
    let patches = index.patches_range(0..n).unwrap();
    let t_knn = t0.elapsed().as_secs_f64();

    let det = CpuDetector::new(model);
    // Warm-up (thread-local buffers, page faults).
    det.detect(
        &index.patches_range(0..512.min(n)).unwrap(),
        &DetectOptions::new(threshold),
    )
    .unwrap();
    let t1 = Instant::now();
    let c1 = cpu_seconds();
    let d = det
        .detect(&patches, &DetectOptions::new(threshold))
        .unwrap();
    let t_det = t1.elapsed().as_secs_f64();
    let c_det = cpu_seconds() - c1;

    // Optional block-size sweep: CIRCMESH_BENCH_BLOCKS="32x4,64x8" (interleaved, 3 rounds).
    if let Ok(spec) = std::env::var("CIRCMESH_BENCH_BLOCKS") {
        let configs: Vec<(usize, usize)> = spec
            .split(',')
            .map(|c| {
                let (a, b) = c.split_once('x').expect("NxM");
                (a.parse().unwrap(), b.parse().unwrap())
            })
            .collect();
        let model = det.model().clone();
        for round in 0..3 {
            for &(nb, sb) in &configs {
                let d2 = CpuDetector::new(model.clone()).with_blocks(nb, sb);
                let c0 = cpu_seconds();
                d2.detect(&patches, &DetectOptions::new(threshold)).unwrap();
                let c = cpu_seconds() - c0;
                println!("round {round} blocks {nb}x{sb}: {c:.2} CPU s");
            }
        }
    }

    let t2 = Instant::now();
    let cands = circmesh::detect::decode::decode_detections(&patches, &d, &grid, fit_tol);
    let t_dec = t2.elapsed().as_secs_f64();

    println!(
        "{n} patches: knn {:.3} s ({:.0}/s), detect {:.3} s wall ({:.0} patches/s), \
         {:.2} CPU s ({:.0} patches per CPU second), decode {:.3} s; \
         {} selected cells, {} triangles",
        t_knn,
        n as f64 / t_knn,
        t_det,
        n as f64 / t_det,
        c_det,
        n as f64 / c_det.max(1e-9),
        t_dec,
        d.selected.len(),
        cands.len()
    );
}
