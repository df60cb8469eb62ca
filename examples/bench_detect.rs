//! CPU detector throughput: `cargo run --release --example bench_detect -- [MODEL] [N_PATCHES]`.
//!
//! Builds N patches (default 20000) on a synthetic surface (a torus sampled uniformly), then times
//! knn, detect and decode separately and prints patches per second. Then each detector stage
//! alone on one thread (`stage_table`): patches per CPU second and GFLOP/s per stage, from the
//! thread's CPU clock, so a loaded machine shows about the same rates.

use std::time::Instant;

use circmesh::detect::cpu::{cell_logits, dense, encode, offsets, select, star_conv};
use circmesh::detect::fused::{self, point_mlp_fused, star_conv_fused};
use circmesh::detect::{logit_threshold, CpuDetector, DetectOptions, Detector};
use circmesh::knn::{KnnIndex, PatchParams, Patches};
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

/// This thread's CPU nanoseconds (`CLOCK_THREAD_CPUTIME_ID`; 0 off Linux).
fn thread_cpu_ns() -> u64 {
    #[cfg(target_os = "linux")]
    {
        #[repr(C)]
        struct Timespec {
            tv_sec: i64,
            tv_nsec: i64,
        }
        extern "C" {
            fn clock_gettime(clock: i32, ts: *mut Timespec) -> i32;
        }
        const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
        let mut ts = Timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes one timespec into the valid pointer given.
        if unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut ts) } == 0 {
            return ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64;
        }
    }
    0
}

/// Per-stage CPU seconds and FLOPs over the first patches, one thread, in blocks like the CPU
/// backend's (chunk of 256 patches, per-neighbour stages in blocks of 32, star conv in 4s).
fn stage_table(model: &Model, patches: &Patches, threshold: f32) {
    let cfg = &model.config;
    let w = &model.weights;
    let (k, g, t_cells, s3) = (cfg.k, cfg.global_width(), cfg.n_cells(), cfg.s * 3);
    let np_all = patches.len().min(8192);
    let fused = fused::star_available(w.star.n_out, cfg.widths.star_beta);
    let fused_point = fused::point_mlp_available(&w.point);
    let names = [
        "encode",
        if fused_point {
            "point MLP (fused AVX2/FMA kernel)"
        } else {
            "point MLP"
        },
        if fused {
            "star conv (fused AVX2/FMA kernel)"
        } else {
            "star conv"
        },
        "global MLP",
        "cell logits",
        "select",
        "offsets",
        "(star conv's weight GEMM alone, as a dense layer)",
        "(star conv, portable path: GEMM, then the reduction)",
        "(point MLP, portable path: one GEMM per layer)",
    ];
    let mut ns = [0u64; 10];
    let mut flops = [0f64; 10];
    let lt = logit_threshold(threshold);
    let mut timed = |i: usize, f: &mut dyn FnMut()| {
        let t = thread_cpu_ns();
        f();
        ns[i] += thread_cpu_ns() - t;
    };
    let mut n_sel = 0usize;
    let offset_t = transposed_offsets(model);
    for c0 in (0..np_all).step_by(256) {
        let np = 256.min(np_all - c0);
        let mut s = vec![0f32; np * w.star.n_out];
        for p0 in (0..np).step_by(32) {
            let nb = 32.min(np - p0);
            let rows = patches.input(c0 + p0..c0 + p0 + nb);
            let r = nb * k;
            let mut h = vec![0f32; r * cfg.pe_width()];
            timed(0, &mut || encode(rows, cfg.pe_levels, &mut h));
            let (pe, mut portable) = (h.clone(), h);
            for layer in &w.point {
                let mut out = vec![0f32; r * layer.n_out];
                let at = if fused_point { 9 } else { 1 };
                timed(at, &mut || dense(&portable, r, layer, &mut out, true));
                portable = out;
            }
            let mut h = portable;
            if fused_point {
                timed(1, &mut || point_mlp_fused(&pe, r, &w.point, &mut h));
            }
            let mut gbuf = vec![0f32; r * w.star.n_out];
            timed(7, &mut || dense(&h, r, &w.star, &mut gbuf, true));
            let s_block = &mut s[p0 * w.star.n_out..(p0 + nb) * w.star.n_out];
            let beta = cfg.widths.star_beta;
            let mut portable =
                |s_block: &mut [f32]| star_conv(&h, nb, k, &w.star, beta, 4, &mut gbuf, s_block);
            if fused {
                timed(8, &mut || portable(&mut *s_block));
                timed(2, &mut || {
                    star_conv_fused(&h, k, &w.star.w, &w.star.b, beta, &mut *s_block)
                });
            } else {
                timed(2, &mut || portable(&mut *s_block));
            }
        }
        let mut z = s;
        for layer in &w.global {
            let mut out = vec![0f32; np * layer.n_out];
            timed(3, &mut || dense(&z, np, layer, &mut out, true));
            z = out;
        }
        let mut logits = vec![0f32; np * t_cells];
        timed(4, &mut || cell_logits(&z, np, &w.logit, &mut logits));
        let mut sel = Vec::new();
        timed(5, &mut || select(&logits, np, t_cells, 0, lt, &mut sel));
        let mut off = Vec::new();
        timed(6, &mut || {
            offsets(&z, g, 0, &sel, &offset_t, &w.offset.b, s3, &mut off)
        });
        n_sel += sel.len();
    }
    let np = np_all as f64;
    let mac =
        |l: &[circmesh::model::Dense]| l.iter().map(|d| (d.n_in * d.n_out) as f64).sum::<f64>();
    flops[1] = 2.0 * np * k as f64 * mac(&w.point);
    flops[2] = 2.0 * np * k as f64 * (mac(std::slice::from_ref(&w.star)) + w.star.n_out as f64);
    flops[3] = 2.0 * np * mac(&w.global);
    flops[4] = 2.0 * np * mac(std::slice::from_ref(&w.logit));
    flops[6] = 2.0 * (n_sel * s3 * g) as f64;
    flops[7] = 2.0 * np * k as f64 * mac(std::slice::from_ref(&w.star));
    flops[8] = flops[2];
    flops[9] = flops[1];
    let total_s: f64 = ns[..7].iter().map(|&n| n as f64 * 1e-9).sum();
    println!("\nper stage, one thread, {np_all} patches ({n_sel} selected cells):");
    println!("| stage | CPU s | share | patches per CPU s | GFLOP/s |");
    println!("|---|---:|---:|---:|---:|");
    let shown = |i: usize| i < 8 || (i == 8 && fused) || (i == 9 && fused_point);
    for (i, ((name, &n), &fl)) in names.iter().zip(&ns).zip(&flops).enumerate() {
        if !shown(i) {
            continue;
        }
        let sec = n as f64 * 1e-9;
        let gf = if fl > 0.0 {
            format!("{:.1}", fl / sec.max(1e-12) / 1e9)
        } else {
            "–".into()
        };
        println!(
            "| {name} | {sec:.3} | {:.1}% | {:.0} | {gf} |",
            100.0 * sec / total_s,
            np / sec.max(1e-12)
        );
    }
    println!(
        "| all (without the rows in brackets) | {total_s:.3} | 100% | {:.0} | {:.1} |",
        np / total_s,
        flops[..7].iter().sum::<f64>() / total_s / 1e9
    );
}

/// `head.offset.w` transposed per cell, as `CpuDetector` holds it.
fn transposed_offsets(model: &Model) -> Vec<f32> {
    let cfg = &model.config;
    let (t_cells, s3, g) = (cfg.n_cells(), cfg.s * 3, cfg.global_width());
    let w = &model.weights.offset;
    let mut t = vec![0f32; t_cells * s3 * g];
    for (n, d) in t.iter_mut().enumerate() {
        let (col, i) = (n / g, n % g);
        *d = w.at(i, col);
    }
    t
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let model_path = args.get(1).cloned().unwrap_or_else(|| {
        let shipped = "models/circmesh-v2.onnx";
        if std::path::Path::new(shipped).exists() {
            shipped.into()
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
    let rule = circmesh::detect::decode::DecodeRule::from(&model.config.decode);
    let grid = model.anchors;

    let t0 = Instant::now();
    let index = KnnIndex::new(&pts, None, PatchParams::from_config(&model.config)).unwrap();
    let patches = index.patches_range(0..n).unwrap();
    let t_knn = t0.elapsed().as_secs_f64();

    stage_table(&model, &patches, threshold);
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
    let cands = circmesh::detect::decode::decode_detections(&patches, &d, &grid, &rule);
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
