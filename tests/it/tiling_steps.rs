//! Tiled meshing as separate steps over a run directory (`tiling::Steps`): the output equals
//! the one-process run's byte for byte whatever order the steps run in, each finalisation
//! needs only the detections its schedule lists, steps skip valid outputs and redo damaged
//! ones, and a run directory of another run is refused.

use circmesh::detect::CpuDetector;
use circmesh::progress::Progress;
use circmesh::tiling::run_dir::RunDir;
use circmesh::tiling::schedule::Schedule;
use circmesh::tiling::sweep_state::SweepState;
use circmesh::tiling::Steps;
use circmesh::{MeshOptions, TileOptions};
use std::path::{Path, PathBuf};
use std::process::Command;

fn kitten() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply")
}

fn cli_mesh(out: &Path, extra: &[&str]) {
    let run = Command::new(env!("CARGO_BIN_EXE_circmesh"))
        .args([
            "mesh",
            kitten().to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ])
        .args(["--backend", "cpu", "--tile-points", "400", "-q"])
        .args(extra)
        .env("XDG_RUNTIME_DIR", "/tmp")
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

fn tile_options(tile_points: usize) -> TileOptions {
    TileOptions {
        tile_points,
        ..Default::default()
    }
}

/// A run of every step, detections in reverse order; returns the schedule.
fn run_steps(s: &Steps, output: &Path) -> Schedule {
    run_steps_on(s, &kitten(), output)
}

fn run_steps_on(s: &Steps, input: &Path, output: &Path) -> Schedule {
    s.plan(input, Some(output)).unwrap();
    let (schedule, resumed) = s.spill(input).unwrap();
    assert!(!resumed);
    for t in (0..schedule.tiles()).rev() {
        assert!(!s.detect(t).unwrap().resumed);
    }
    for t in 0..schedule.tiles() {
        assert!(!s.finalise(t).unwrap().resumed);
    }
    s.write(input, output).unwrap();
    schedule
}

#[test]
fn steps_in_any_order_write_the_cli_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let det = CpuDetector::new(circmesh::model::shipped::shipped_model().unwrap());
    let (opts, topts, hidden) = (
        MeshOptions::default(),
        tile_options(400),
        Progress::hidden(),
    );
    let steps = Steps {
        dir: RunDir::new(&dir.path().join("run")),
        detector: &det,
        mesh: &opts,
        tiles: &topts,
        progress: &hidden,
        pause_before_publish: None,
    };
    let out = dir.path().join("steps.ply");
    let schedule = run_steps(&steps, &out);
    let n = schedule.tiles();
    assert!(n >= 8, "{n} tiles");
    // the same bytes as the CLI's in-memory tiled route and its spilled route
    for extra in [&[][..], &["--spill-above", "0"][..]] {
        let cli = dir.path().join("cli.ply");
        cli_mesh(&cli, extra);
        assert!(
            std::fs::read(&out).unwrap() == std::fs::read(&cli).unwrap(),
            "steps and `circmesh mesh {extra:?}` differ"
        );
    }
    // the schedule: tile i is finalised after detecting d(i) >= i, reads at most those
    // detections, and some finalisation leaves a consumed detection out
    for i in 0..n {
        assert!(schedule.detected_before[i] as usize >= i);
        assert!(schedule.detections[i]
            .iter()
            .all(|&j| j <= schedule.detected_before[i]));
        assert!(schedule.fixed[i].iter().all(|&f| (f as usize) < i));
    }
    assert!((0..n).any(|i| schedule.detections[i].len() < schedule.detected_before[i] as usize + 1));
    // every step again: all resumed, same output
    let input = kitten();
    steps.plan(&input, Some(&out)).unwrap();
    assert!(steps.spill(&input).unwrap().1);
    assert!((0..n).all(|t| steps.detect(t).unwrap().resumed));
    assert!((0..n).all(|t| steps.finalise(t).unwrap().resumed));
    // a damaged record is redone, a temporary file is never read
    let run = dir.path().join("run");
    let victim = run.join("detect/tile-00002.bin");
    let good = std::fs::read(&victim).unwrap();
    std::fs::write(&victim, &good[..good.len() / 2]).unwrap();
    std::fs::write(run.join("detect/.circmesh-x.tmp"), b"partial").unwrap();
    assert!(!steps.detect(2).unwrap().resumed);
    assert_eq!(std::fs::read(&victim).unwrap(), good);
    let again = dir.path().join("again.ply");
    steps.write(&input, &again).unwrap();
    assert_eq!(std::fs::read(&again).unwrap(), std::fs::read(&out).unwrap());
}

/// A white-noise sphere, whose cracks run through several tiles: the write step runs the seam
/// pass after the sweep (`tiling::seam`) as the CLI does, so it still writes the CLI's bytes.
#[test]
fn the_write_step_runs_the_seam_pass_as_the_cli_does() {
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
    let sphere = circmesh::mesh::Mesh {
        vertices,
        faces: vec![],
    };
    circmesh::io::write_mesh(&input, &sphere).unwrap();
    let det = CpuDetector::new(circmesh::model::shipped::shipped_model().unwrap());
    let (opts, topts, hidden) = (
        MeshOptions::default(),
        tile_options(400),
        Progress::hidden(),
    );
    let steps = Steps {
        dir: RunDir::new(&dir.path().join("run")),
        detector: &det,
        mesh: &opts,
        tiles: &topts,
        progress: &hidden,
        pause_before_publish: None,
    };
    let out = dir.path().join("steps.ply");
    run_steps_on(&steps, &input, &out);
    let cli = dir.path().join("cli.ply");
    let st = dir.path().join("tiles");
    let run = Command::new(env!("CARGO_BIN_EXE_circmesh"))
        .args(["mesh", input.to_str().unwrap(), "-o", cli.to_str().unwrap()])
        .args([
            "--backend",
            "cpu",
            "--tile-points",
            "400",
            "-q",
            "--spill-above",
            "0",
        ])
        .args(["--stream", st.to_str().unwrap()])
        .env("XDG_RUNTIME_DIR", "/tmp")
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(std::fs::read(&out).unwrap() == std::fs::read(&cli).unwrap());
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(st.join("manifest.json")).unwrap()).unwrap();
    let added: u64 = manifest["tiles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["seam_pass_added"].as_u64().unwrap())
        .sum();
    assert!(added > 0, "the seam pass added no face");
}

#[test]
fn a_finalisation_reads_only_its_listed_detections() {
    let dir = tempfile::tempdir().unwrap();
    let det = CpuDetector::new(circmesh::model::shipped::shipped_model().unwrap());
    let (opts, topts, hidden) = (
        MeshOptions::default(),
        tile_options(600),
        Progress::hidden(),
    );
    let run = dir.path().join("run");
    let steps = Steps {
        dir: RunDir::new(&run),
        detector: &det,
        mesh: &opts,
        tiles: &topts,
        progress: &hidden,
        pause_before_publish: None,
    };
    let input = kitten();
    steps.plan(&input, None).unwrap();
    let (schedule, _) = steps.spill(&input).unwrap();
    let n = schedule.tiles();
    for t in 0..n {
        assert!(!steps.detect(t).unwrap().resumed);
    }
    let all = run.join("detect");
    let kept = dir.path().join("all-detections");
    std::fs::rename(&all, &kept).unwrap();
    for i in 0..n {
        // only the listed detections in place (a finalisation reads no points: anything
        // else it needed would fail), the last one first left out and named
        let _ = std::fs::remove_dir_all(&all);
        std::fs::create_dir(&all).unwrap();
        let listed = &schedule.detections[i];
        let copy = |j: u32| {
            let name = format!("tile-{j:05}.bin");
            std::fs::copy(kept.join(&name), all.join(&name)).unwrap();
        };
        let (&last, rest) = listed.split_last().unwrap();
        rest.iter().for_each(|&j| copy(j));
        let e = steps.finalise(i).unwrap_err().to_string();
        assert!(e.contains(&format!("detection of tile {last}")), "{e}");
        copy(last);
        steps.finalise(i).unwrap();
    }
    let out = dir.path().join("out.ply");
    steps.write(&input, &out).unwrap();
    let cli = dir.path().join("cli.ply");
    let run_cli = Command::new(env!("CARGO_BIN_EXE_circmesh"))
        .args(["mesh", input.to_str().unwrap(), "-o", cli.to_str().unwrap()])
        .args(["--backend", "cpu", "--tile-points", "600", "-q"])
        .output()
        .unwrap();
    assert!(run_cli.status.success());
    assert!(std::fs::read(&out).unwrap() == std::fs::read(&cli).unwrap());
}

#[test]
fn steps_refuse_another_run_and_missing_work() {
    let dir = tempfile::tempdir().unwrap();
    let det = CpuDetector::new(circmesh::model::shipped::shipped_model().unwrap());
    let hidden = Progress::hidden();
    let opts = MeshOptions::default();
    let (a, b) = (tile_options(800), tile_options(900));
    let run = dir.path().join("run");
    let steps = |t| Steps {
        dir: RunDir::new(&run),
        detector: &det,
        mesh: &opts,
        tiles: t,
        progress: &hidden,
        pause_before_publish: None,
    };
    let (a, b) = (&a, &b);
    let input = kitten();
    let err = steps(a).detect(0).unwrap_err().to_string();
    assert!(err.contains("no plan.json"), "{err}");
    steps(a).plan(&input, None).unwrap();
    let err = steps(a).detect(0).unwrap_err().to_string();
    assert!(err.contains("no schedule.json"), "{err}");
    steps(a).spill(&input).unwrap();
    // other options: every step refuses the directory
    let err = steps(b).plan(&input, None).unwrap_err().to_string();
    assert!(err.contains("another input, model or options"), "{err}");
    let err = steps(b).detect(0).unwrap_err().to_string();
    assert!(err.contains("another input, model or options"), "{err}");
    let err = steps(a).finalise(1).unwrap_err().to_string();
    assert!(err.contains("needs the detection of tile"), "{err}");
    let err = steps(a).detect(10_000).unwrap_err().to_string();
    assert!(
        err.contains("tile 10000 is not a tile of this plan"),
        "{err}"
    );
    let out = dir.path().join("o.ply");
    let err = steps(a).write(&input, &out).unwrap_err().to_string();
    assert!(err.contains("tile 0 is not final"), "{err}");
    assert!(!out.exists());
    let err = steps(a).plan(&input, Some(&input)).unwrap_err().to_string();
    assert!(err.contains("input"), "{err}");
}

/// Runs finalise 0..n, calling `before(i)` ahead of each and `before(n)` at the end.
fn finalise_all(steps: &Steps, n: usize, before: &mut dyn FnMut(usize)) {
    for i in 0..n {
        before(i);
        assert!(!steps.finalise(i).unwrap().resumed, "tile {i}");
    }
    before(n);
}

#[test]
fn a_finalisation_continues_the_previous_sweep_and_reads_only_the_faces_it_sees() {
    let dir = tempfile::tempdir().unwrap();
    let det = CpuDetector::new(circmesh::model::shipped::shipped_model().unwrap());
    let (opts, topts, hidden) = (
        MeshOptions::default(),
        tile_options(400),
        Progress::hidden(),
    );
    let run = dir.path().join("run");
    let steps = Steps {
        dir: RunDir::new(&run),
        detector: &det,
        mesh: &opts,
        tiles: &topts,
        progress: &hidden,
        pause_before_publish: None,
    };
    let out = dir.path().join("steps.ply");
    let schedule = run_steps(&steps, &out);
    let n = schedule.tiles();
    // every step left its sweep state; the snapshots hold handed-on triangles
    let states: Vec<SweepState> = (0..n)
        .map(|i| {
            let b = std::fs::read(run.join(format!("sweep/after-{i:05}.bin"))).unwrap();
            SweepState::decode(&b).unwrap()
        })
        .collect();
    assert!(states.iter().any(|s| !s.carried.is_empty()));
    assert!(states
        .windows(2)
        .all(|w| w[0].frags.len() <= w[1].frags.len()));
    let redo = |tag: &str, before: &mut dyn FnMut(usize)| {
        std::fs::remove_dir_all(run.join("final")).unwrap();
        std::fs::remove_dir_all(run.join("sweep")).unwrap();
        finalise_all(&steps, n, before);
        let again = dir.path().join(format!("{tag}.ply"));
        steps.write(&kitten(), &again).unwrap();
        assert!(
            std::fs::read(&again).unwrap() == std::fs::read(&out).unwrap(),
            "{tag}: not the first run's bytes"
        );
    };
    // with the previous state, only the records in `fixed` are read: the others are
    // moved away while tile i is finalised (a read of one would fail)
    let stash = dir.path().join("stash");
    std::fs::create_dir(&stash).unwrap();
    let mut hidden_tiles: Vec<usize> = Vec::new();
    let name = |j: usize| format!("tile-{j:05}.bin");
    redo("continued", &mut |i| {
        for &j in &hidden_tiles {
            std::fs::rename(stash.join(name(j)), run.join("final").join(name(j))).unwrap();
        }
        if i == n {
            return;
        }
        hidden_tiles = (0..i)
            .filter(|j| !schedule.fixed[i].contains(&(*j as u32)))
            .collect();
        for &j in &hidden_tiles {
            std::fs::rename(run.join("final").join(name(j)), stash.join(name(j))).unwrap();
        }
    });
    assert!(
        (0..n).any(|i| schedule.fixed[i].len() < i),
        "some record was released before a later tile"
    );
    // without it (missing or damaged), the full replay gives the same bytes
    redo("replayed", &mut |i| {
        if let Some(prev) = i.checked_sub(1).filter(|_| i < n) {
            let p = run.join(format!("sweep/after-{prev:05}.bin"));
            if prev % 2 == 0 {
                std::fs::remove_file(&p).unwrap();
            } else {
                let mut b = std::fs::read(&p).unwrap();
                b[10] ^= 1;
                std::fs::write(&p, b).unwrap();
            }
        }
    });
}
