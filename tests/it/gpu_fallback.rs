//! GPU faults: a lost device (or failed allocation) under `--backend auto` finishes the run on
//! the CPU with one warning; under `--backend gpu` it fails with one line.
//!
//! Faults are injected with the GPU detector's testing hook (`GpuOptions::fault_after_chunks`,
//! which the CLI sets from `CIRCMESH_GPU_FAULT_AFTER`), which really destroys the device;
//! `CIRCMESH_GPU_ALLOW_SOFTWARE=1` lets `--backend auto` pick lavapipe. The routing logic is
//! also checked with a fake primary detector, which needs no GPU. Without an adapter the GPU
//! tests print why they were skipped; with CIRCMESH_REQUIRE_GPU=1 (CI) they fail instead.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use circmesh::detect::gpu::GpuError;
use circmesh::detect::{
    CpuDetector, DetectError, DetectOptions, Detections, Detector, FallbackDetector, GpuDetector,
    GpuOptions,
};
use circmesh::knn::{KnnIndex, PatchParams, Patches};
use circmesh::mesh::Candidate;
use circmesh::model::Model;

fn example() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply")
}

fn model() -> Model {
    circmesh::model::shipped::shipped_model().unwrap()
}

/// The patches of the first `n` points of the kitten scan (all 5,210: three 2,048-patch
/// chunks on lavapipe).
fn kitten_patches(model: &Model, n: usize) -> Patches {
    let pts = circmesh::io::read_points(&example()).unwrap().points;
    let index = KnnIndex::new(&pts, None, PatchParams::from_config(&model.config)).unwrap();
    let centres: Vec<u32> = (0..pts.len().min(n) as u32).collect();
    index.patches(&centres).unwrap()
}

/// Whether the GPU tests can run (a wgpu adapter exists), else why they are skipped.
fn have_gpu(test: &str) -> bool {
    std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    if circmesh::detect::gpu::probe().is_some() {
        return true;
    }
    if std::env::var("CIRCMESH_REQUIRE_GPU").as_deref() == Ok("1") {
        panic!("{test}: CIRCMESH_REQUIRE_GPU=1 but wgpu found no adapter");
    }
    eprintln!("{test}: SKIPPED (no GPU adapter)");
    false
}

fn collector() -> (
    Arc<Mutex<Vec<String>>>,
    impl Fn(&str) + Send + Sync + 'static,
) {
    let lines = Arc::new(Mutex::new(Vec::new()));
    let l2 = lines.clone();
    (lines, move |w: &str| l2.lock().unwrap().push(w.to_string()))
}

/// A CPU detector that fails with `error()` from call `fail_at` on (0-based), counting calls.
struct Flaky {
    inner: CpuDetector,
    fail_at: usize,
    calls: AtomicUsize,
    error: fn() -> GpuError,
}

impl Flaky {
    fn check(&self) -> Result<(), DetectError> {
        if self.calls.fetch_add(1, Ordering::SeqCst) >= self.fail_at {
            return Err(DetectError::Gpu((self.error)()));
        }
        Ok(())
    }
}

impl Detector for Flaky {
    fn name(&self) -> &str {
        "flaky"
    }
    fn model(&self) -> &Model {
        self.inner.model()
    }
    fn detect(&self, patches: &Patches, opts: &DetectOptions) -> Result<Detections, DetectError> {
        self.check()?;
        self.inner.detect(patches, opts)
    }
    fn candidates(&self, patches: &Patches, threshold: f32) -> Result<Vec<Candidate>, DetectError> {
        self.check()?;
        self.inner.candidates(patches, threshold)
    }
}

#[test]
fn error_classification() {
    assert!(GpuError::Lost("x".into()).is_device_fault());
    assert!(GpuError::OutOfMemory("x".into()).is_device_fault());
    assert!(!GpuError::Device("validation".into()).is_device_fault());
    assert!(!GpuError::NoAdapter.is_device_fault());
    assert!(DetectError::Gpu(GpuError::OutOfMemory("x".into())).is_device_fault());
    assert!(!DetectError::BadThreshold(2.0).is_device_fault());
    assert!(!DetectError::Backend("lost".into()).is_device_fault());
}

#[test]
fn fallback_routing_without_gpu() {
    let model = model();
    let patches = kitten_patches(&model, usize::MAX);
    let thr = model.config.threshold as f32;
    let cpu = CpuDetector::new(model.clone());
    let want = cpu.candidates(&patches, thr).unwrap();
    let few = kitten_patches(&model, 300);
    let want_few = cpu.candidates(&few, thr).unwrap();

    // Out of memory on the third call, from several threads at once: one warning, every
    // result is the CPU's, the primary is not called again after the switch.
    let flaky = Flaky {
        inner: CpuDetector::new(model.clone()),
        fail_at: 2,
        calls: AtomicUsize::new(0),
        error: || GpuError::OutOfMemory("buffer allocation failed".into()),
    };
    let (warnings, warn) = collector();
    let fb = FallbackDetector::new(flaky, warn);
    assert_eq!(fb.name(), "flaky");
    for _ in 0..2 {
        assert_eq!(fb.candidates(&few, thr).unwrap(), want_few);
    }
    assert!(!fb.fell_back());
    std::thread::scope(|s| {
        for _ in 0..4 {
            s.spawn(|| assert_eq!(fb.candidates(&few, thr).unwrap(), want_few));
        }
    });
    assert_eq!(fb.candidates(&patches, thr).unwrap(), want);
    assert!(fb.fell_back());
    assert_eq!(fb.name(), "cpu (after a GPU fault)");
    let w = warnings.lock().unwrap().clone();
    assert_eq!(w.len(), 1, "one warning: {w:?}");
    assert_eq!(
        w[0],
        "GPU out of memory: buffer allocation failed; continuing on the CPU backend for the \
         remaining work"
    );
    assert_eq!(
        fb.fault(),
        Some("GPU out of memory: buffer allocation failed")
    );
    // The 4 racing calls each hit the primary at most once; after that nothing reaches it.
    let calls = fb.primary().calls.load(Ordering::SeqCst);
    assert!((3..=6).contains(&calls), "primary calls {calls}");
    let opts = DetectOptions::new(thr);
    assert_eq!(
        fb.detect(&few, &opts).unwrap(),
        cpu.detect(&few, &opts).unwrap()
    );
    assert_eq!(fb.primary().calls.load(Ordering::SeqCst), calls);

    // Errors that are not device faults are returned as they are, without a switch.
    let flaky = Flaky {
        inner: CpuDetector::new(model.clone()),
        fail_at: 0,
        calls: AtomicUsize::new(0),
        error: || GpuError::Device("validation error".into()),
    };
    let (warnings, warn) = collector();
    let fb = FallbackDetector::new(flaky, warn);
    let e = fb.candidates(&few, thr).unwrap_err();
    assert!(e.to_string().contains("validation error"), "{e}");
    assert!(!fb.fell_back());
    assert!(fb.candidates(&few, 1.5).is_err());
    assert!(warnings.lock().unwrap().is_empty());
}

#[test]
fn gpu_device_lost_mid_batch_falls_back_to_cpu() {
    if !have_gpu("gpu_device_lost_mid_batch_falls_back_to_cpu") {
        return;
    }
    let model = model();
    let patches = kitten_patches(&model, usize::MAX);
    let thr = model.config.threshold as f32;
    let want = CpuDetector::new(model.clone())
        .candidates(&patches, thr)
        .unwrap();
    let opts = GpuOptions {
        fault_after_chunks: Some(1),
        ..GpuOptions::default()
    };

    // Bare GPU detector: the second chunk fails with a device fault, and so does every later
    // call (the device stays lost).
    let g = GpuDetector::new(model.clone(), opts.clone()).unwrap();
    eprintln!("adapter {}, chunk {}", g.adapter(), g.chunk_patches());
    assert!(
        g.chunk_patches() < patches.len(),
        "the fault must hit mid-batch"
    );
    let e = g.candidates(&patches, thr).unwrap_err();
    assert!(e.is_device_fault(), "{e}");
    assert!(e.to_string().contains("GPU device lost"), "{e}");
    assert!(g.candidates(&patches, thr).unwrap_err().is_device_fault());
    assert_eq!(g.stats().chunks, 1);
    drop(g);

    // Wrapped: the failed batch is redone on the CPU, later batches run there too.
    let g = GpuDetector::new(model.clone(), opts).unwrap();
    let (warnings, warn) = collector();
    let fb = FallbackDetector::new(g, warn);
    assert_eq!(fb.name(), "gpu");
    let got = fb.candidates(&patches, thr).unwrap();
    assert_eq!(got.len(), want.len());
    assert!(got == want, "candidates differ from the CPU backend's");
    assert!(fb.fell_back());
    assert_eq!(fb.primary().stats().chunks, 1);
    let few = kitten_patches(&model, 500);
    assert_eq!(
        fb.candidates(&few, thr).unwrap(),
        CpuDetector::new(model.clone())
            .candidates(&few, thr)
            .unwrap()
    );
    let w = warnings.lock().unwrap().clone();
    assert_eq!(w.len(), 1, "one warning: {w:?}");
    assert!(
        w[0].starts_with("GPU device lost: ")
            && w[0].contains("injected fault before chunk 2 (testing hook fault_after_chunks = 1)")
            && w[0].ends_with("; continuing on the CPU backend for the remaining work"),
        "{}",
        w[0]
    );
}

fn circmesh(args: &[String], env: &[(&str, &str)]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_circmesh"));
    cmd.args(args)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .env_remove("CIRCMESH_GPU_FAULT_AFTER")
        .env_remove("CIRCMESH_GPU_ALLOW_SOFTWARE");
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().expect("run circmesh")
}

fn mesh_args(out: &Path, backend: &str) -> Vec<String> {
    let input = example().to_str().unwrap().to_string();
    let out = out.to_str().unwrap().to_string();
    // every point detected: with `--detect needed` the rounds detected before a device loss
    // keep their GPU results, so the faces would equal a CPU run's only up to the backends'
    // f32 rounding
    [
        "mesh",
        &input,
        "-o",
        &out,
        "--backend",
        backend,
        "-q",
        "--detect",
        "all",
    ]
    .map(String::from)
    .to_vec()
}

#[test]
fn cli_explicit_gpu_fails_on_device_loss() {
    if !have_gpu("cli_explicit_gpu_fails_on_device_loss") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("kitten.ply");
    let out = circmesh(
        &mesh_args(&out_path, "gpu"),
        &[("CIRCMESH_GPU_FAULT_AFTER", "1")],
    );
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "stderr: {err}");
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert!(
        err.starts_with("circmesh: error: GPU backend failed: GPU device lost: "),
        "{err}"
    );
    assert!(!err.contains("warning"), "{err}");
    assert!(!out_path.exists(), "no output file");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "nothing left in the output directory"
    );
}

#[test]
fn cli_auto_falls_back_to_cpu_on_device_loss() {
    if !have_gpu("cli_auto_falls_back_to_cpu_on_device_loss") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let cpu_path = dir.path().join("cpu.ply");
    let auto_path = dir.path().join("auto.ply");
    let cpu = circmesh(&mesh_args(&cpu_path, "cpu"), &[]);
    assert!(cpu.status.success());
    let out = circmesh(
        &mesh_args(&auto_path, "auto"),
        &[
            ("CIRCMESH_GPU_FAULT_AFTER", "1"),
            ("CIRCMESH_GPU_ALLOW_SOFTWARE", "1"),
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(0), "stderr: {err}");
    assert_eq!(err.lines().count(), 1, "one warning line (-q): {err}");
    assert!(
        err.starts_with("circmesh: warning: GPU device lost: ")
            && err
                .trim_end()
                .ends_with("; continuing on the CPU backend for the remaining work"),
        "{err}"
    );
    let a = circmesh::io::read_mesh(&cpu_path).unwrap();
    let b = circmesh::io::read_mesh(&auto_path).unwrap();
    assert!(!a.faces.is_empty());
    assert_eq!(a.faces, b.faces, "same faces as --backend cpu");
    assert_eq!(a.vertices, b.vertices);
}
