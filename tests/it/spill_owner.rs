//! Spill directories of killed runs: the next run removes them; live runs' and foreign
//! directories are left alone.

use std::fs::{self, File};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn kitten() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply")
}

/// An out-of-core tiled run of kitten with TMPDIR (where it spills) set to `tmp`.
fn spilled_run(tmp: &Path, out: &Path, extra: &[&str], envs: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_circmesh"));
    c.args([
        "mesh",
        kitten().to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ])
    .args([
        "--backend",
        "cpu",
        "--tile-points",
        "400",
        "--spill-above",
        "0",
    ])
    .args(extra)
    .env("XDG_RUNTIME_DIR", "/tmp")
    .env("TMPDIR", tmp);
    for (k, v) in envs {
        c.env(k, v);
    }
    c.output().unwrap()
}

fn spill_dirs(tmp: &Path) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = fs::read_dir(tmp)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            name.starts_with("circmesh-spill-")
        })
        .collect();
    dirs.sort();
    dirs
}

#[test]
fn the_spill_of_a_killed_run_is_removed_by_the_next_run() {
    let tmp = tempfile::tempdir().unwrap();
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("out.ply");
    // abort(): no destructor, no signal handler, as under SIGKILL or the OOM killer
    let st = work.path().join("tiles");
    let stream = ["--stream", st.to_str().unwrap()];
    let abort = [("CIRCMESH_TEST_ABORT_AFTER_TILES", "2")];
    let killed = spilled_run(tmp.path(), &out, &stream, &abort);
    assert!(!killed.status.success());
    let left = spill_dirs(tmp.path());
    assert_eq!(left.len(), 1, "a killed run leaves its spill directory");
    assert!(
        fs::read_dir(&left[0]).unwrap().count() > 1,
        "tile files in it"
    );

    let run = spilled_run(tmp.path(), &out, &[], &[]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    assert!(
        err.contains("spill directory of a run that was killed"),
        "{err}"
    );
    assert!(err.contains(&*left[0].to_string_lossy()), "{err}");
    assert!(
        spill_dirs(tmp.path()).is_empty(),
        "{:?}",
        spill_dirs(tmp.path())
    );
}

#[test]
fn live_and_foreign_spill_directories_are_left_alone() {
    let tmp = tempfile::tempdir().unwrap();
    let make = |name: &str, files: &[&str]| -> PathBuf {
        let d = tmp.path().join(name);
        fs::create_dir(&d).unwrap();
        for f in files {
            fs::write(d.join(f), b"x").unwrap();
        }
        d
    };
    // a live run: its lock is held (here by this test process)
    let live = make("circmesh-spill-live01", &["0.bin", "owner.lock"]);
    let held = File::open(live.join("owner.lock")).unwrap();
    held.lock().unwrap();
    // unlocked, but holding something circmesh never writes there
    let foreign = make(
        "circmesh-spill-user01",
        &["0.bin", "owner.lock", "notes.txt"],
    );
    // no lock file: not made by a circmesh that locks (or not circmesh at all)
    let unmarked = make("circmesh-spill-old001", &["0.bin"]);
    // unlocked and circmesh's own: removed
    let orphan = make("circmesh-spill-dead01", &["0.bin", "12.bin", "owner.lock"]);

    let out = tmp.path().join("out.ply");
    let run = spilled_run(tmp.path(), &out, &[], &[]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    assert!(live.join("0.bin").exists() && foreign.join("notes.txt").exists());
    assert!(unmarked.join("0.bin").exists());
    assert!(!orphan.exists(), "{err}");
    assert_eq!(err.matches("was killed").count(), 1, "{err}");
    // the run's own spill directory is gone after it
    assert_eq!(spill_dirs(tmp.path()).len(), 3);
    drop(held);
}
