//! circmesh command-line front end: parses arguments, calls the library, prints one clear line
//! on failure (exit 1; usage errors exit 2 through clap).

mod cli;

use circmesh::detect::backend::{Backend, BackendOptions};
use circmesh::model::shipped::load_or_shipped;
use circmesh::model::Model;
use circmesh::progress::{say, Progress, Verbosity};
use circmesh::{io, RunSummary};
use clap::{Parser, ValueEnum};
use cli::{Cli, Command, EvalArgs, InfoArgs, MeshArgs, ViewArgs};
use std::path::{Path, PathBuf};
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
        Command::View(args) => run_view(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say(&format!("circmesh: error: {e}"));
            ExitCode::from(if e.is::<Usage>() { 2 } else { 1 })
        }
    }
}

type CmdResult = Result<(), Box<dyn std::error::Error>>;

/// A usage error found after parsing (arguments that do not fit the input): exit 2, as clap's.
#[derive(Debug)]
struct Usage(String);

impl std::fmt::Display for Usage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Usage {}

/// `--attributes LIST` names only attributes the input has: checked from its header before
/// the model or a device is touched.
fn check_attributes(args: &MeshArgs, input: &Path, spilled: &Option<io::StdinFile>) -> CmdResult {
    let (io::AttributeSelection::List(_), Some(format)) = (
        &args.attributes,
        io::MeshFormat::for_output(&args.output, args.ascii),
    ) else {
        return Ok(());
    };
    let fields = io::attribute_fields(input).map_err(|e| stdin_named(e.to_string(), spilled))?;
    if let Err(e) = io::OutputAttributes::choose(input, &fields, &args.attributes, format) {
        let line = stdin_named(format!("--attributes: {e}"), spilled);
        return Err(Box::new(Usage(line)));
    }
    Ok(())
}

/// Prints a result on stdout. A reader that has gone away (`| head -0`) ends the command
/// quietly: what it wanted is no longer wanted, and that is not an error of the run.
fn print_out(text: impl std::fmt::Display) -> CmdResult {
    use std::io::Write;
    match writeln!(std::io::stdout().lock(), "{text}") {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.map_err(Into::into),
    }
}

/// The input file of a command: the path itself, or standard input (`-`) spilled to a
/// temporary file that lives as long as the returned guard. `--input-format` names only
/// standard input's format: a file's comes from its content and name.
fn input_file(
    input: &Path,
    format: Option<&str>,
) -> Result<(PathBuf, Option<io::StdinFile>), String> {
    if input != Path::new("-") {
        if format.is_some() {
            return Err(
                "--input-format names the format of standard input (-); a file's \
                        format comes from its content and extension"
                    .into(),
            );
        }
        return Ok((input.to_path_buf(), None));
    }
    let spilled = io::spill_stdin(std::io::stdin().lock(), format).map_err(|e| e.to_string())?;
    Ok((spilled.path().to_path_buf(), Some(spilled)))
}

/// An error line with the temporary copy of standard input named as what the user gave.
fn stdin_named(msg: String, spilled: &Option<io::StdinFile>) -> String {
    match spilled {
        Some(s) if msg.contains("unsupported input format") => format!(
            "{}; --input-format names it",
            msg.replace(&s.path().display().to_string(), "standard input")
        ),
        Some(s) => msg.replace(&s.path().display().to_string(), "standard input"),
        None => msg,
    }
}

/// `circmesh mesh`: options from the arguments, the backend, one library run, the summary.
fn run_mesh(args: MeshArgs) -> CmdResult {
    let (input, spilled) = input_file(&args.input, args.input_format.as_deref())?;
    check_attributes(&args, &input, &spilled)?;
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
    let summary = circmesh::mesh_file(&input, &args.output, backend.detector(), &opts, &progress)
        .map_err(|e| {
        let line = match cli::hint(&e) {
            Some(hint) => format!("{e}; {hint}"),
            None => e.to_string(),
        };
        stdin_named(line, &spilled)
    })?;
    if let (Some(gpu), RunSummary::Whole(_)) = (backend.gpu(), &summary) {
        progress.detail(&format!(
            "gpu adapter: {:?}\n{}",
            gpu.adapter(),
            gpu.stats().stage_table()
        ));
    }
    if args.json {
        print_out(summary_json(&summary, &args)?)?;
    } else if verbosity != Verbosity::Quiet {
        say(&format!("circmesh: {summary}"));
    }
    Ok(())
}

/// `mesh --json`: the run's summary with the input, the output and its format.
fn summary_json(summary: &RunSummary, args: &MeshArgs) -> Result<String, serde_json::Error> {
    let mut json = summary.to_json();
    json["input"] = args.input.display().to_string().into();
    json["output"] = args.output.display().to_string().into();
    let format = io::MeshFormat::for_output(&args.output, args.ascii);
    json["output_format"] = format.map(|f| f.name()).into();
    serde_json::to_string(&json)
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
        if args.json {
            return Err("info --json describes point clouds and meshes, not models".into());
        }
        let model = Model::load(&args.file)?;
        return print_out(circmesh::model_summary(&model));
    }
    let (file, spilled) = input_file(&args.file, args.input_format.as_deref())?;
    let mut info = io::info(&file).map_err(|e| stdin_named(e.to_string(), &spilled))?;
    // name standard input as it was given, not by its temporary copy
    info.path = args.file.clone();
    if args.json {
        print_out(serde_json::to_string(&info.to_json())?)
    } else {
        print_out(info)
    }
}

/// `circmesh view`: binds the server, prints where it is, serves until interrupted.
fn run_view(args: ViewArgs) -> CmdResult {
    let viewer = circmesh::view::Viewer::bind(&args.path, args.bind, args.port)?;
    let url = viewer.url();
    print_out(format_args!(
        "circmesh view: {} at {url} (Ctrl-C to stop)",
        args.path.display()
    ))?;
    if args.open {
        if let Err(e) = open::that_detached(&url) {
            say(&format!(
                "circmesh view: cannot open a browser ({e}); open {url} yourself"
            ));
        }
    }
    viewer.serve();
    Ok(())
}
