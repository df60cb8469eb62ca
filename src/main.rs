//! circmesh command-line front end: parses arguments, calls the library, prints one clear line
//! on failure (exit 1; usage errors exit 2 through clap).

mod cli;

use circmesh::detect::{CpuDetector, Detector, GpuDetector, GpuOptions};
use circmesh::model::Model;
use circmesh::progress::{say, Progress, Verbosity};
use circmesh::{io, mesh_cloud, MeshOptions};
use clap::Parser;
use cli::{BackendArg, Cli, Command, EvalArgs, InfoArgs, MeshArgs};
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

fn main() -> ExitCode {
    // The Vulkan loader complains on stderr when XDG_RUNTIME_DIR is unset (containers, CI);
    // set it before any adapter probe, while the process is still single-threaded.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Mesh(args) => run_mesh(args),
        Command::Eval(args) => run_eval(args),
        Command::Info(args) => run_info(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say(&format!("circmesh: error: {e}"));
            ExitCode::from(1)
        }
    }
}

type CmdResult = Result<(), Box<dyn std::error::Error>>;

/// Prints a result on stdout. A reader that has gone away (`| head -0`) ends the command
/// quietly: what it wanted is no longer wanted, and that is not an error of the run.
fn print_out(text: impl std::fmt::Display) -> CmdResult {
    use std::io::Write;
    match writeln!(std::io::stdout().lock(), "{text}") {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.map_err(Into::into),
    }
}

fn load_model(path: Option<&Path>) -> Result<Model, circmesh::model::ModelError> {
    match path {
        Some(p) => Model::load(p),
        None => circmesh::shipped::shipped_model(),
    }
}

/// The detector a run uses, kept concrete so that `-v` can print backend statistics.
enum Backend {
    Cpu(CpuDetector),
    /// `--backend gpu`: a device fault fails the run.
    Gpu(Box<GpuDetector>),
    /// `--backend auto` on a GPU: a device fault moves the rest of the run to the CPU.
    AutoGpu(Box<circmesh::detect::FallbackDetector>),
}

impl Backend {
    fn detector(&self) -> &dyn Detector {
        match self {
            Backend::Cpu(d) => d,
            Backend::Gpu(d) => d.as_ref(),
            Backend::AutoGpu(d) => d.as_ref(),
        }
    }

    fn gpu(&self) -> Option<&GpuDetector> {
        match self {
            Backend::Cpu(_) => None,
            Backend::Gpu(d) => Some(d),
            Backend::AutoGpu(d) => Some(d.primary()),
        }
    }
}

/// `auto`: a real GPU when wgpu finds one (falling back to the CPU with a warning if it cannot
/// be set up, or if the device is lost or runs out of memory during the run), else the CPU
/// backend; `gpu`: wgpu on any adapter, software ones included, or a clear error (also on a
/// device fault during the run); `cpu`: the rayon backend. Testing hook:
/// `CIRCMESH_GPU_ALLOW_SOFTWARE=1` lets `auto` use a software adapter such as lavapipe.
fn make_backend(choice: BackendArg, model: Model, progress: &Progress) -> Result<Backend, String> {
    match choice {
        BackendArg::Cpu => Ok(Backend::Cpu(CpuDetector::new(model))),
        BackendArg::Gpu => GpuDetector::new(model, GpuOptions::default())
            .map(|d| Backend::Gpu(Box::new(d)))
            .map_err(|e| format!("--backend gpu: {e}")),
        BackendArg::Auto => {
            let software_ok =
                std::env::var_os("CIRCMESH_GPU_ALLOW_SOFTWARE").is_some_and(|v| v == "1");
            let hardware = circmesh::gpu::probe().filter(|a| a.is_hardware() || software_ok);
            if let Some(adapter) = hardware {
                match GpuDetector::new(model.clone(), GpuOptions::default()) {
                    Ok(d) => {
                        let d = circmesh::detect::FallbackDetector::new(d, |w: &str| {
                            say(&format!("circmesh: warning: {w}"))
                        });
                        return Ok(Backend::AutoGpu(Box::new(d)));
                    }
                    Err(e) => say(&format!(
                        "circmesh: warning: GPU {} unusable ({e}); using the CPU backend",
                        adapter.name
                    )),
                }
            }
            progress.detail("backend: cpu (no hardware GPU adapter)");
            Ok(Backend::Cpu(CpuDetector::new(model)))
        }
    }
}

fn run_mesh(args: MeshArgs) -> CmdResult {
    if let Some(n) = args.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n as usize)
            .build_global()
            .map_err(|e| format!("--threads {n}: {e}"))?;
    }
    let verbosity = if args.quiet {
        Verbosity::Quiet
    } else if args.verbose {
        Verbosity::Verbose
    } else {
        Verbosity::Normal
    };
    let progress = Progress::new(verbosity);
    // Ctrl-C / SIGTERM: remove registered temporaries, print one line, exit 130.
    if let Err(e) = circmesh::cleanup::install_signal_handler() {
        progress.detail(&e);
    }
    let start = Instant::now();
    let model = load_model(args.model.as_deref())?;
    let backend = make_backend(args.backend, model, &progress)?;
    // Fail on an unwritable destination before the (long) meshing, not after it.
    circmesh::check_output_path(&args.output)?;
    circmesh::pipeline::check_output_is_not_input(&args.input, &args.output)?;
    let mut opts = MeshOptions {
        threshold: args.threshold,
        drop_invalid: args.drop_invalid,
        drop_outliers: args.drop_outliers,
        ..MeshOptions::default()
    };
    opts.assemble.max_hole = args.max_hole;
    let default_tile = circmesh::TileOptions::DEFAULT_TILE_POINTS;
    let topts = circmesh::TileOptions {
        tile_points: match args.tile_points {
            Some(n) if n > 0 => n as usize,
            _ => default_tile,
        },
        stream_dir: args.stream.clone(),
        resume: args.resume,
        spill_above: args
            .spill_above
            .map_or(circmesh::TileOptions::DEFAULT_SPILL_ABOVE, |n| n as usize),
        max_memory: args.max_memory,
        abort_after_tiles: std::env::var("CIRCMESH_TEST_ABORT_AFTER_TILES")
            .ok()
            .and_then(|v| v.parse().ok()),
        ..Default::default()
    };
    let no_tiles = args.tile_points == Some(0);
    // A cloud too large to read whole (by its header, before reading it) goes out of core;
    // the header check also refuses one beyond the u32 index range at once.
    let declared = io::declared_points(&args.input)?;
    let large = declared.is_some_and(|n| n > topts.spill_above as u64);
    let mut over_budget = false;
    if let Some(budget) = args.max_memory {
        let n = io::stream_points(&args.input, &mut |_| {})?;
        over_budget = !circmesh::tiling::budget::fits_in_memory(n, budget);
        if over_budget && no_tiles {
            return Err(format!(
                "--max-memory {} MB: meshing {n} points in memory needs about {} MB; \
                 drop --tile-points 0 to mesh in tiles",
                args.max_memory.map_or(0, |b| b >> 20),
                (circmesh::tiling::budget::BASE_BYTES
                    + n * circmesh::tiling::budget::IN_MEMORY_BYTES_PER_POINT)
                    >> 20
            )
            .into());
        }
    }
    if (args.tile_points.is_some() && !no_tiles)
        || args.stream.is_some()
        || over_budget
        || (large && !no_tiles)
    {
        // out of core: two-pass ingestion, spill files for large inputs, streamed output
        let summary = circmesh::mesh_file_tiled(
            &args.input,
            &args.output,
            backend.detector(),
            &opts,
            &topts,
            &progress,
        )?;
        if verbosity != Verbosity::Quiet {
            say(&format!("circmesh: {summary}"));
        }
        return Ok(());
    }
    let cloud = io::read_points(&args.input)?;
    let read_s = start.elapsed().as_secs_f64();
    if cloud.len() > default_tile && !no_tiles {
        let (mesh, mut summary) =
            circmesh::mesh_tiled(&cloud, backend.detector(), &opts, &topts, &progress)?;
        let t = Instant::now();
        io::write_mesh(&args.output, &mesh)?;
        summary.mesh.times.add("write", t.elapsed().as_secs_f64());
        summary.mesh.times.add("read", read_s);
        if verbosity != Verbosity::Quiet {
            say(&format!("circmesh: {summary}"));
        }
        return Ok(());
    }
    let (mesh, mut summary) = mesh_cloud(&cloud, backend.detector(), &opts, &progress)?;
    if let Some(gpu) = backend.gpu() {
        progress.detail(&format!(
            "gpu adapter: {:?}\n{}",
            gpu.adapter(),
            gpu.stats().stage_table()
        ));
    }
    let t = Instant::now();
    io::write_mesh(&args.output, &mesh)?;
    summary.times.add("write", t.elapsed().as_secs_f64());
    summary.times.add("read", read_s);
    if verbosity != Verbosity::Quiet {
        say(&format!("circmesh: {summary}"));
    }
    Ok(())
}

fn run_eval(args: EvalArgs) -> CmdResult {
    let mesh = io::read_mesh(&args.mesh)?;
    let reference = match &args.reference {
        Some(r) => Some(io::read_mesh(r)?),
        None => None,
    };
    match reference {
        Some(reference) => {
            let opts = circmesh::metrics::EvalOptions {
                samples: args.samples,
                ..Default::default()
            };
            let report = circmesh::metrics::evaluate(&mesh, &reference, &opts)?;
            if args.json {
                print_out(serde_json::to_string_pretty(&report)?)?;
            } else {
                print_out(report)?;
            }
        }
        None => {
            let checks = circmesh::metrics::mesh_checks(&mesh);
            if args.json {
                print_out(serde_json::to_string_pretty(&checks)?)?;
            } else {
                print_out(checks)?;
            }
        }
    }
    Ok(())
}

fn run_info(args: InfoArgs) -> CmdResult {
    let is_onnx = args
        .file
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("onnx"));
    if is_onnx {
        let model = Model::load(&args.file)?;
        print_out(circmesh::model_summary(&model))?;
    } else {
        print_out(io::info(&args.file)?)?;
    }
    Ok(())
}
