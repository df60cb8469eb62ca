//! `--resume` continues only the same run: the key covers the input's contents (not its size
//! or modification time), so another file of the same size, or an in-place edit with the mtime
//! put back, starts over; a corrupted state record is recomputed, never a panic; an input that
//! changes while a run reads it again fails in one line with nothing written.

use circmesh::io::{read_points, write_mesh};
use circmesh::mesh::Mesh;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

fn kitten() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply")
}

fn mesh(input: &Path, out: &Path, extra: &[&str], envs: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_circmesh"));
    c.args(["mesh", input.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args(["--backend", "cpu", "--tile-points", "400"])
        .args(extra)
        .env("XDG_RUNTIME_DIR", "/tmp")
        // killed runs leave their spill directory; keep it out of the shared /tmp
        .env("TMPDIR", out.parent().unwrap());
    for (k, v) in envs {
        c.env(k, v);
    }
    c.output().unwrap()
}

fn write_points(path: &Path, points: Vec<[f64; 3]>) {
    write_mesh(
        path,
        &Mesh {
            vertices: points,
            faces: vec![],
        },
    )
    .unwrap();
}

/// Kills a streamed run of `input` after 3 tiles; returns the stream directory's arguments.
fn killed_run(input: &Path, dir: &Path, extra: &[&str]) -> Vec<String> {
    let st = dir.join("tiles");
    let mut args: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    args.extend(["--stream".into(), st.to_str().unwrap().into()]);
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = dir.join("killed.ply");
    let run = mesh(input, &out, &a, &[("CIRCMESH_TEST_ABORT_AFTER_TILES", "3")]);
    assert!(!run.status.success(), "the run was killed");
    args
}

fn resumed(input: &Path, out: &Path, args: &[String]) -> String {
    let mut a: Vec<&str> = args.iter().map(String::as_str).collect();
    a.push("--resume");
    let run = mesh(input, out, &a, &[]);
    let err = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(run.status.success(), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

fn fresh(input: &Path, out: &Path, extra: &[&str]) -> Vec<u8> {
    let run = mesh(input, out, extra, &[]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    fs::read(out).unwrap()
}

/// `--resume` on `input` takes nothing over and gives the mesh of a fresh run.
fn assert_starts_over(input: &Path, dir: &Path, args: &[String], extra: &[&str]) {
    let out = dir.join("out.ply");
    let err = resumed(input, &out, args);
    assert!(!err.contains("resuming"), "took over stale tiles: {err}");
    let want = fresh(input, &dir.join("fresh.ply"), extra);
    assert_eq!(fs::read(&out).unwrap(), want, "{extra:?}");
}

const MODES: [&[&str]; 2] = [&[], &["--spill-above", "1000"]];

#[test]
fn another_input_of_the_same_size_starts_over() {
    for extra in MODES {
        let dir = tempfile::tempdir().unwrap();
        let pts = read_points(&kitten()).unwrap().points;
        let a = dir.path().join("a.ply");
        let b = dir.path().join("b.ply");
        write_points(&a, pts.clone());
        // the same points in reverse order: same size, same tiles, other indices (the old
        // key, point count plus options, took over a's connectivity)
        write_points(&b, pts.iter().rev().copied().collect());
        assert_eq!(
            fs::metadata(&a).unwrap().len(),
            fs::metadata(&b).unwrap().len()
        );
        let args = killed_run(&a, dir.path(), extra);
        assert_starts_over(&b, dir.path(), &args, extra);
    }
}

#[test]
fn in_place_edit_with_mtime_put_back_starts_over() {
    for extra in MODES {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("scan.ply");
        write_points(&input, read_points(&kitten()).unwrap().points);
        let mtime = fs::metadata(&input).unwrap().modified().unwrap();
        let args = killed_run(&input, dir.path(), extra);
        // move one point in place (same size), then restore the modification time
        let mut bytes = fs::read(&input).unwrap();
        let body = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .unwrap()
            + 11;
        let x0 = f32::from_le_bytes(bytes[body..body + 4].try_into().unwrap());
        bytes[body..body + 4].copy_from_slice(&(x0 + 0.01).to_le_bytes());
        fs::write(&input, &bytes).unwrap();
        fs::File::options()
            .write(true)
            .open(&input)
            .unwrap()
            .set_modified(mtime)
            .unwrap();
        assert_eq!(fs::metadata(&input).unwrap().modified().unwrap(), mtime);
        assert_starts_over(&input, dir.path(), &args, extra);
    }
}

#[test]
fn corrupted_state_records_are_recomputed() {
    for extra in MODES {
        let dir = tempfile::tempdir().unwrap();
        let input = kitten();
        let want = fresh(&input, &dir.path().join("whole.ply"), extra);
        let args = killed_run(&input, dir.path(), extra);
        let state = dir.path().join("tiles/.state");
        // one byte flipped in a final record, a detection record cut short
        let fin = state.join("fin-00001.bin");
        let mut b = fs::read(&fin).unwrap();
        let mid = b.len() / 2;
        b[mid] ^= 0x01;
        fs::write(&fin, &b).unwrap();
        let det = fs::read_dir(&state)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.file_name().unwrap().to_string_lossy().starts_with("det-"));
        if let Some(det) = det {
            let b = fs::read(&det).unwrap();
            fs::write(&det, &b[..b.len() - 3]).unwrap();
        }
        let out = dir.path().join("out.ply");
        let err = resumed(&input, &out, &args);
        assert!(
            err.contains("resuming: 2 of"),
            "the corrupt tile is redone: {err}"
        );
        assert_eq!(fs::read(&out).unwrap(), want, "{extra:?}");
    }
}

/// Points on a sphere (a Fibonacci spiral), enough for a run that lasts a few seconds.
fn sphere(n: usize) -> Vec<[f64; 3]> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let y = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - y * y).sqrt();
            let t = golden * i as f64;
            [r * t.cos(), y, r * t.sin()]
        })
        .collect()
}

#[test]
fn input_changed_during_an_out_of_core_run_fails_with_nothing_written() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("scan.ply");
    write_points(&input, sphere(60_000));
    let out = dir.path().join("out.ply");
    let tiles = dir.path().join("tiles");
    let mut child = Command::new(env!("CARGO_BIN_EXE_circmesh"))
        .args(["mesh", input.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args([
            "--backend",
            "cpu",
            "--tile-points",
            "10000",
            "--spill-above",
            "0",
        ])
        .args(["--stream", tiles.to_str().unwrap(), "-q"])
        .env("XDG_RUNTIME_DIR", "/tmp")
        .env("TMPDIR", dir.path())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // once the first tile is final the input has been read twice; edit it in place
    let t0 = std::time::Instant::now();
    while !tiles.join("tile-00000.ply").exists() {
        assert!(t0.elapsed() < Duration::from_secs(300), "no tile appeared");
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut bytes = fs::read(&input).unwrap();
    let n = bytes.len();
    bytes[n - 5] ^= 0x40; // the last point's z
    fs::write(&input, &bytes).unwrap();
    let result = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("changed while it was being meshed"), "{err}");
    assert!(!out.exists(), "nothing written");
    let left: Vec<_> = fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), 2, "no temporaries: {left:?}");
}
