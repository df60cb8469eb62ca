//! circmesh command-line front end: parses arguments, calls the library, prints one clear line
//! on failure (exit 1; usage errors exit 2 through clap).

mod cli;

use circmesh::detect::backend::{Backend, BackendOptions};
use circmesh::model::shipped::load_or_shipped;
use circmesh::model::Model;
use circmesh::progress::{say, Progress, Verbosity};
use circmesh::{io, RunSummary};
use clap::{Parser, ValueEnum};
use cli::{Cli, Command, EvalArgs, InfoArgs, MeshArgs};
use std::process::ExitCode;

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

/// `circmesh mesh`: options from the arguments, the backend, one library run, the summary.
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
    let model = load_or_shipped(args.model.as_deref())?;
    let backend = Backend::new(
        args.backend.into(),
        model,
        &backend_options(),
        |w: &str| say(&format!("circmesh: warning: {w}")),
        |note: &str| progress.detail(note),
    )
    .map_err(|e| {
        // the value as typed on the command line (clap's name for it)
        let name = args
            .backend
            .to_possible_value()
            .map(|v| v.get_name().to_owned());
        format!("--backend {}: {e}", name.unwrap_or_default())
    })?;
    let mut opts = args.run_options();
    opts.tiles.abort_after_tiles = test_hook("CIRCMESH_TEST_ABORT_AFTER_TILES");
    let summary = circmesh::mesh_file(
        &args.input,
        &args.output,
        backend.detector(),
        &opts,
        &progress,
    )
    .map_err(|e| match cli::hint(&e) {
        Some(hint) => format!("{e}; {hint}"),
        None => e.to_string(),
    })?;
    if let (Some(gpu), RunSummary::Whole(_)) = (backend.gpu(), &summary) {
        progress.detail(&format!(
            "gpu adapter: {:?}\n{}",
            gpu.adapter(),
            gpu.stats().stage_table()
        ));
    }
    if verbosity != Verbosity::Quiet {
        say(&format!("circmesh: {summary}"));
    }
    Ok(())
}

/// Test hooks are environment variables read here, never inside the library: the tests set
/// them on the `circmesh` process. `CIRCMESH_GPU_ALLOW_SOFTWARE=1` lets `--backend auto` use a
/// software adapter such as lavapipe; `CIRCMESH_GPU_FAULT_AFTER=N` loses the device after N
/// chunks; `CIRCMESH_TEST_ABORT_AFTER_TILES=N` stops a tiled run after N finalised tiles.
/// `CIRCMESH_SHADER_DIR` (kernel development) replaces embedded WGSL kernels by its files.
fn backend_options() -> BackendOptions {
    let mut opts = BackendOptions {
        allow_software: std::env::var_os("CIRCMESH_GPU_ALLOW_SOFTWARE").is_some_and(|v| v == "1"),
        ..BackendOptions::default()
    };
    opts.gpu.fault_after_chunks = test_hook("CIRCMESH_GPU_FAULT_AFTER");
    opts.gpu.shader_dir = std::env::var_os("CIRCMESH_SHADER_DIR").map(Into::into);
    opts
}

fn test_hook<T: std::str::FromStr>(name: &str) -> Option<T> {
    std::env::var(name).ok().and_then(|v| v.parse().ok())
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
