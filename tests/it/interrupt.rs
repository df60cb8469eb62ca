//! Ctrl-C / SIGTERM and mid-run failures leave nothing partial: the process exits with 130 and
//! one line, no file appears at the destination, and no temporary file or spill directory is
//! left behind (src/cleanup.rs). Runs the real CLI on generated clouds that take seconds.

#![cfg(unix)]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const INTERRUPTED: &str = "circmesh: interrupted; partial outputs removed";

/// `n` points on a bumpy sphere of radius 1 (uniformly random directions, fixed seed), as a
/// binary little-endian float PLY.
fn bumpy_sphere(path: &Path, n: usize) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\n\
         property float y\nproperty float z\nend_header\n"
    )
    .into_bytes();
    for _ in 0..n {
        let z: f64 = rng.random_range(-1.0..1.0);
        let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let r = (1.0 - z * z).sqrt();
        let (x, y) = (r * a.cos(), r * a.sin());
        let s = 1.0 + 0.05 * (5.0 * x).sin() * (4.0 * y).cos() * (3.0 * z).sin();
        for c in [x * s, y * s, z * s] {
            out.extend((c as f32).to_le_bytes());
        }
    }
    std::fs::write(path, out).unwrap();
}

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_circmesh"))
        .args(args)
        .env("XDG_RUNTIME_DIR", "/tmp")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn circmesh")
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .expect("run kill")
        .success();
    assert!(ok, "kill {sig} failed");
}

/// Waits (at most `limit`) for the child to exit; returns its exit code and stderr.
fn finish(mut child: Child, limit: Duration) -> (Option<i32>, String) {
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("circmesh did not exit within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    (status.code(), err)
}

/// Waits until `f` holds (at most `limit`) while the child runs; false if the child exited.
fn wait_for(child: &mut Child, limit: Duration, f: impl Fn() -> bool) -> bool {
    let start = Instant::now();
    while start.elapsed() < limit {
        if f() {
            return true;
        }
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("condition not reached within {limit:?}");
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn has_tile(dir: &Path) -> bool {
    dir.is_dir() && names(dir).iter().any(|n| n.starts_with("tile-"))
}

/// No temporary of circmesh's (`.circmesh-*`) in `dir`.
fn no_temporaries(dir: &Path) {
    let left: Vec<String> = names(dir)
        .into_iter()
        .filter(|n| n.starts_with(".circmesh") || n.ends_with(".tmp"))
        .collect();
    assert!(
        left.is_empty(),
        "temporaries left in {}: {left:?}",
        dir.display()
    );
}

fn assert_interrupted(code: Option<i32>, err: &str) {
    assert_eq!(code, Some(130), "stderr: {err}");
    assert_eq!(err.trim_end(), INTERRUPTED, "one line: {err:?}");
}

struct Setup {
    _dir: tempfile::TempDir,
    input: PathBuf,
    out_dir: PathBuf,
    output: PathBuf,
}

fn setup(n: usize) -> Setup {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("sphere.ply");
    bumpy_sphere(&input, n);
    let out_dir = dir.path().join("out");
    std::fs::create_dir(&out_dir).unwrap();
    let output = out_dir.join("mesh.ply");
    Setup {
        _dir: dir,
        input,
        out_dir,
        output,
    }
}

#[test]
fn sigint_during_an_in_memory_run_leaves_nothing() {
    let s = setup(300_000);
    let child = spawn(&[
        "mesh",
        s.input.to_str().unwrap(),
        "-o",
        s.output.to_str().unwrap(),
        "--backend",
        "cpu",
        "--tile-points",
        "0",
    ]);
    std::thread::sleep(Duration::from_millis(1000));
    signal(&child, "-INT");
    let (code, err) = finish(child, Duration::from_secs(30));
    assert_interrupted(code, &err);
    assert!(names(&s.out_dir).is_empty(), "{:?}", names(&s.out_dir));
}

#[test]
fn sigterm_during_a_tiled_run_leaves_nothing() {
    let s = setup(300_000);
    let child = spawn(&[
        "mesh",
        s.input.to_str().unwrap(),
        "-o",
        s.output.to_str().unwrap(),
        "--backend",
        "cpu",
        "--tile-points",
        "50000",
        "-q",
    ]);
    std::thread::sleep(Duration::from_millis(1500));
    signal(&child, "-TERM");
    let (code, err) = finish(child, Duration::from_secs(30));
    assert_interrupted(code, &err);
    assert!(names(&s.out_dir).is_empty(), "{:?}", names(&s.out_dir));
}

#[test]
fn sigint_while_streaming_tiles_leaves_only_finished_tiles() {
    let s = setup(300_000);
    let tiles = s.out_dir.join("tiles");
    let mut child = spawn(&[
        "mesh",
        s.input.to_str().unwrap(),
        "-o",
        s.output.to_str().unwrap(),
        "--backend",
        "cpu",
        "--tile-points",
        "50000",
        "--stream",
        tiles.to_str().unwrap(),
    ]);
    assert!(
        wait_for(&mut child, Duration::from_secs(300), || has_tile(&tiles)),
        "the run ended before its first tile"
    );
    signal(&child, "-INT");
    let (code, err) = finish(child, Duration::from_secs(30));
    assert_interrupted(code, &err);
    assert_eq!(names(&s.out_dir), ["tiles"], "no mesh, no temporaries");
    no_temporaries(&tiles);
    // What remains is consistent: a manifest of an unfinished run, and its final tiles.
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tiles.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["done"], false);
    for t in manifest["tiles"].as_array().unwrap() {
        if let Some(f) = t["file"].as_str() {
            circmesh::io::read_mesh(&tiles.join(f)).unwrap();
        }
    }
}

#[test]
fn stream_directory_removed_mid_run_fails_cleanly() {
    let s = setup(60_000);
    let tiles = s.out_dir.join("tiles");
    let mut child = spawn(&[
        "mesh",
        s.input.to_str().unwrap(),
        "-o",
        s.output.to_str().unwrap(),
        "--backend",
        "cpu",
        "--tile-points",
        "10000",
        "--stream",
        tiles.to_str().unwrap(),
        "-q",
    ]);
    assert!(
        wait_for(&mut child, Duration::from_secs(300), || has_tile(&tiles)),
        "the run ended before its first tile"
    );
    std::fs::remove_dir_all(&tiles).unwrap();
    let (code, err) = finish(child, Duration::from_secs(300));
    assert_eq!(code, Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("circmesh: error: "), "{err}");
    assert!(err.contains("writing tile"), "{err}");
    assert!(
        err.contains(tiles.to_str().unwrap()),
        "names the directory: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(names(&s.out_dir).is_empty(), "{:?}", names(&s.out_dir));
}

#[test]
fn output_directory_removed_mid_run_fails_cleanly() {
    let s = setup(60_000);
    let tiles = s._dir.path().join("tiles");
    let mut child = spawn(&[
        "mesh",
        s.input.to_str().unwrap(),
        "-o",
        s.output.to_str().unwrap(),
        "--backend",
        "cpu",
        "--tile-points",
        "10000",
        "--stream",
        tiles.to_str().unwrap(),
        "-q",
    ]);
    assert!(
        wait_for(&mut child, Duration::from_secs(300), || has_tile(&tiles)),
        "the run ended before its first tile"
    );
    std::fs::remove_dir(&s.out_dir).unwrap();
    let (code, err) = finish(child, Duration::from_secs(300));
    assert_eq!(code, Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("does not exist"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        !s.out_dir.exists(),
        "nothing recreated the output directory"
    );
    no_temporaries(&tiles);
}

/// Run in a child process by `signal_handler_removes_registered_temporaries`: registers a
/// temporary file and a temporary directory tree, installs the handler, and waits.
#[test]
#[ignore = "helper run as a child process"]
fn child_registers_temporaries_and_waits() {
    let Some(dir) = std::env::var_os("CIRCMESH_TEST_CHILD_DIR") else {
        return;
    };
    let dir = PathBuf::from(dir);
    circmesh::cleanup::install_signal_handler().unwrap();
    let (file, _g1) = circmesh::cleanup::track(|| {
        tempfile::Builder::new()
            .prefix(".circmesh-")
            .suffix(".tmp")
            .tempfile_in(&dir)
    })
    .unwrap();
    std::fs::write(file.path(), b"partial output").unwrap();
    let (spill, _g2) = circmesh::cleanup::track(|| {
        tempfile::Builder::new()
            .prefix("circmesh-spill-")
            .tempdir_in(&dir)
    })
    .unwrap();
    for t in 0..3 {
        std::fs::write(spill.path().join(format!("{t}.bin")), b"points").unwrap();
    }
    std::fs::write(dir.join("ready"), b"").unwrap();
    std::thread::sleep(Duration::from_secs(60));
    panic!("not interrupted");
}

#[test]
fn signal_handler_removes_registered_temporaries() {
    for sig in ["-INT", "-TERM"] {
        let dir = tempfile::tempdir().unwrap();
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args([
                "--ignored",
                "--exact",
                "interrupt::child_registers_temporaries_and_waits",
                "--nocapture",
                "--test-threads",
                "1",
            ])
            .env("CIRCMESH_TEST_CHILD_DIR", dir.path())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let ready = dir.path().join("ready");
        assert!(
            wait_for(&mut child, Duration::from_secs(60), || ready.exists()),
            "child exited early"
        );
        assert_eq!(names(dir.path()).len(), 3, "{:?}", names(dir.path()));
        signal(&child, sig);
        let (code, err) = finish(child, Duration::from_secs(30));
        assert_eq!(code, Some(130), "{sig}: {err}");
        assert!(err.contains(INTERRUPTED), "{sig}: {err}");
        assert_eq!(names(dir.path()), ["ready"], "{sig}");
    }
}
