//! `--stream DIR --resume`: a run killed partway continues from its saved tiles and gives the
//! same mesh, byte for byte, as an uninterrupted run; in memory and out of core (spilled).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn kitten() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply")
}

fn mesh(out: &Path, extra: &[&str], envs: &[(&str, &str)]) -> Output {
    mesh_input(&kitten(), out, extra, envs)
}

fn mesh_input(input: &Path, out: &Path, extra: &[&str], envs: &[(&str, &str)]) -> Output {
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

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap()
}

fn killed_then_resumed(extra: &[&str]) {
    killed_then_resumed_input(&kitten(), extra);
}

fn killed_then_resumed_input(input: &Path, extra: &[&str]) {
    let mesh = |out: &Path, extra: &[&str], envs: &[(&str, &str)]| -> Output {
        mesh_input(input, out, extra, envs)
    };
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole.ply");
    let run = mesh(&whole, extra, &[]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    // killed (abort: no cleanup at all) right after its 4th tile was saved
    let out = dir.path().join("out.ply");
    let st = dir.path().join("tiles");
    let mut args = extra.to_vec();
    args.extend(["--stream", st.to_str().unwrap()]);
    let run = mesh(&out, &args, &[("CIRCMESH_TEST_ABORT_AFTER_TILES", "4")]);
    assert!(!run.status.success(), "the run was killed");
    assert!(!out.exists(), "no output from a killed run");
    let m = manifest(&st);
    assert_eq!(m["done"], false);
    assert_eq!(m["final_tiles"], 4);
    let total = m["total_tiles"].as_u64().unwrap();
    assert!(total >= 8, "{total} tiles");
    // resumed: the 4 final tiles are reused, the rest is computed; same bytes as the whole run
    args.push("--resume");
    let run = mesh(&out, &args, &[]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    assert!(
        err.contains(&format!("resuming: 4 of {total} tiles already final")),
        "{err}"
    );
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&whole).unwrap());
    let m = manifest(&st);
    assert_eq!(m["done"], true);
    assert_eq!(m["final_tiles"].as_u64().unwrap(), total);
    assert!(!st.join(".state").exists(), "saved state removed when done");
    // resuming a finished run starts over (nothing to continue) and still gives the same mesh
    let run = mesh(&out, &args, &[]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success() && !err.contains("resuming"), "{err}");
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&whole).unwrap());
}

#[test]
fn killed_run_resumes_to_the_same_mesh_in_memory() {
    killed_then_resumed(&[]);
}

#[test]
fn killed_run_resumes_to_the_same_mesh_out_of_core() {
    killed_then_resumed(&["--spill-above", "1000"]);
}

/// A white-noise sphere, where the tiles' completion stages (second chance, proposals, crack
/// cuts, hole filling) add many faces at the seams: a killed run still resumes to the same
/// bytes, and `-v` counts the faces of every source.
#[test]
fn killed_run_with_completion_faces_resumes_to_the_same_mesh() {
    use circmesh::io::write_mesh;
    use circmesh::mesh::Mesh;
    use rand::{Rng, SeedableRng};
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("sphere.ply");
    let mut r = rand_pcg::Pcg64::seed_from_u64(5);
    let vertices = (0..3000)
        .map(|_| {
            let z: f64 = r.random_range(-1.0..1.0);
            let phi: f64 = r.random_range(0.0..std::f64::consts::TAU);
            let s = (1.0 - z * z).sqrt();
            [s * phi.cos(), s * phi.sin(), z]
        })
        .collect();
    let faces = vec![];
    write_mesh(&input, &Mesh { vertices, faces }).unwrap();
    let run = mesh_input(&input, &dir.path().join("v.ply"), &["-v"], &[]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    let line = err
        .lines()
        .find(|l| l.contains("faces by source:"))
        .unwrap_or_else(|| panic!("{err}"));
    let count = |what: &str| -> usize {
        let rest = &line[line.find(what).unwrap_or_else(|| panic!("{line}")) + what.len()..];
        rest.trim_start()
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("{line}"))
    };
    assert!(count("confident") > 0, "{line}");
    assert!(count("geometric") > 0, "{line}");
    assert!(count("hole filling") > 0, "{line}");
    killed_then_resumed_input(&input, &[]);
    killed_then_resumed_input(&input, &["--spill-above", "1000"]);
}

/// A saved run of other options is not continued: the run starts over and equals a fresh one.
#[test]
fn resume_with_other_options_starts_over() {
    let dir = tempfile::tempdir().unwrap();
    let st = dir.path().join("tiles");
    let out = dir.path().join("out.ply");
    let stream = ["--stream", st.to_str().unwrap()];
    let run = mesh(&out, &stream, &[("CIRCMESH_TEST_ABORT_AFTER_TILES", "3")]);
    assert!(!run.status.success());
    let fresh = dir.path().join("fresh.ply");
    let run = mesh(&fresh, &["--max-hole", "5"], &[]);
    assert!(run.status.success());
    let mut args = stream.to_vec();
    args.extend(["--max-hole", "5", "--resume"]);
    let run = mesh(&out, &args, &[]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success() && !err.contains("resuming"), "{err}");
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&fresh).unwrap());
}

/// A real SIGKILL at an arbitrary moment (while tiles are being written) also resumes to the
/// same mesh.
#[test]
fn sigkill_at_any_moment_resumes_to_the_same_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole.ply");
    assert!(mesh(&whole, &[], &[]).status.success());
    let st = dir.path().join("tiles");
    let out = dir.path().join("out.ply");
    let mut child = Command::new(env!("CARGO_BIN_EXE_circmesh"))
        .args([
            "mesh",
            kitten().to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ])
        .args(["--backend", "cpu", "--tile-points", "400", "-q"])
        .args(["--stream", st.to_str().unwrap(), "--threads", "1"])
        .env("XDG_RUNTIME_DIR", "/tmp")
        .env("TMPDIR", dir.path())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    loop {
        let finals = std::fs::read(st.join("manifest.json"))
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            .and_then(|m| m["final_tiles"].as_u64())
            .unwrap_or(0);
        if finals >= 2 || t0.elapsed().as_secs() > 60 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    let m = manifest(&st);
    if status.success() || m["done"] == true {
        panic!("the run finished before it could be killed; make the test input larger");
    }
    let run = mesh(&out, &["--stream", st.to_str().unwrap(), "--resume"], &[]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success() && err.contains("resuming"), "{err}");
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&whole).unwrap());
}
