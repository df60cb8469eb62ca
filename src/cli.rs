//! Command-line surface (clap). Converts arguments into the library's options and adds, to a
//! library error, the flag that changes its outcome; no meshing logic here.

use circmesh::cloud::CloudError;
use circmesh::detect::backend::BackendChoice;
use circmesh::io::{AttributeSelection, MeshFormat, OutputError, STDIN_FORMATS};
use circmesh::mesh::HoleOptions;
use circmesh::metrics::{DEFAULT_SAMPLES, MAX_SAMPLES};
use circmesh::pipeline::DetectScope;
use circmesh::{MeshError, MeshOptions, RunOptions, TileOptions};
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "circmesh",
    version,
    about = "Mesh point clouds by circumcenter detection (CircNet); output vertices are the input points"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Triangulate a point cloud (PLY, XYZ/CSV/PTS, OFF, OBJ, LAS/LAZ, PCD, E57) into an
    /// edge-manifold mesh.
    Mesh(MeshArgs),
    /// Compare a mesh against a reference mesh (CD1, CD2, F1, NC, NR, ECD1, EF1, mesh checks).
    Eval(EvalArgs),
    /// Describe a point cloud, mesh or model file.
    Info(InfoArgs),
    /// Watch a `--stream DIR` run in a web browser as its tiles appear, or look at a mesh.
    View(ViewArgs),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BackendArg {
    /// A real GPU when one is present, otherwise the CPU backend.
    Auto,
    /// The rayon CPU backend.
    Cpu,
    /// The wgpu backend (any Vulkan/Metal/DX12 adapter, software ones included).
    Gpu,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DetectArg {
    /// Run every point's patch through the detector.
    All,
    /// Detect an independent set of points first, then only points whose fan their
    /// neighbours' confident triangles do not close.
    Needed,
}

#[derive(Debug, clap::Args)]
pub struct MeshArgs {
    /// Input point cloud: .ply, .xyz/.csv/.txt, .pts, .off, .obj, .las/.laz, .pcd, .e57
    /// (any of them gzip-compressed), or `-` for standard input.
    pub input: PathBuf,
    /// The format of standard input (`-`) when its content does not say (text formats).
    #[arg(long, value_name = "FORMAT", value_parser = clap::builder::PossibleValuesParser::new(STDIN_FORMATS))]
    pub input_format: Option<String>,
    /// Output mesh, the format by extension: PLY (.ply, or a name without extension; binary
    /// unless --ascii), OBJ (.obj), OFF (.off), STL (.stl; binary unless --ascii; float32, so
    /// vertices that are not f32 values are rounded, with a warning).
    #[arg(short, long, value_parser = parse_output)]
    pub output: PathBuf,
    /// Write PLY and STL as text instead of binary (OBJ and OFF are always text).
    #[arg(long)]
    pub ascii: bool,
    /// Per-point attributes of the input written on the output vertices: all, none, or names
    /// separated by commas (e.g. red,green,blue,intensity; `circmesh info` lists them). PLY
    /// keeps each with its type, OBJ keeps colours, OFF and STL keep none (with a warning).
    #[arg(long, value_name = "none|all|LIST", default_value = "all", value_parser = parse_attributes)]
    pub attributes: AttributeSelection,
    /// Detector model (ONNX exported by training/); defaults to the shipped model.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Detector backend.
    #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
    pub backend: BackendArg,
    /// Which points are detected (default `needed`: the same quality with less detection;
    /// `all` is the reference run).
    #[arg(long, value_enum, default_value_t = DetectArg::Needed)]
    pub detect: DetectArg,
    /// Cell confidence threshold in (0, 1); defaults to the model's.
    #[arg(long, value_parser = parse_threshold)]
    pub threshold: Option<f32>,
    /// Fill boundary loops of at most this many edges.
    #[arg(long, default_value_t = HoleOptions::DEFAULT_MAX_HOLE)]
    pub max_hole: usize,
    /// Leave open the long holes of closed parts that no point samples (occlusion shadows of
    /// a scan); by default a part whose only long boundary loops are small beside it is closed.
    #[arg(long)]
    pub keep_shadows: bool,
    /// Mesh tile by tile, each tile owning at most N points (bounded memory, seams stitched;
    /// clouds over 1M points are spilled to temporary files). 0: all in memory. Default: tiled
    /// with 200000-point tiles when the cloud is larger, in memory otherwise.
    #[arg(long, value_name = "N")]
    pub tile_points: Option<u64>,
    /// Write each finalised tile as a PLY plus manifest.json into DIR while the run goes on
    /// (implies tiled meshing).
    #[arg(long, value_name = "DIR")]
    pub stream: Option<PathBuf>,
    /// Continue the killed run saved in the --stream DIR (same input, model and options):
    /// its finalised tiles and saved detections are reused, the result is the same mesh.
    /// Starts over when DIR holds no unfinished run of this input.
    #[arg(long, requires = "stream")]
    pub resume: bool,
    /// Memory budget (e.g. 2G, 1500M): chooses the tile size and spilling so the run stays
    /// within it; a cloud that cannot fit is refused before any work.
    #[arg(long, value_name = "SIZE", value_parser = circmesh::tiling::budget::parse_size)]
    pub max_memory: Option<u64>,
    /// Spill clouds of more than N points to per-tile temporary files (default 1000000;
    /// for tests of the out-of-core path on small files).
    #[arg(long, value_name = "N", hide = true)]
    pub spill_above: Option<u64>,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    pub threads: Option<u16>,
    /// Ignore points with NaN/Inf coordinates instead of refusing the file.
    #[arg(long)]
    pub drop_invalid: bool,
    /// Ignore far outliers (points more than 100 times the cloud's robust size away from it)
    /// instead of refusing the file; they are still written, unused.
    #[arg(long)]
    pub drop_outliers: bool,
    /// No progress bars and no summary line.
    #[arg(short, long, conflicts_with = "verbose")]
    pub quiet: bool,
    /// Print the summary as one JSON object on stdout (instead of the summary line on
    /// stderr); nothing else goes to stdout.
    #[arg(long)]
    pub json: bool,
    /// Per-stage details.
    #[arg(short, long)]
    pub verbose: bool,
}

#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// The mesh to evaluate.
    pub mesh: PathBuf,
    /// Ground-truth mesh; without it only the mesh checks are reported.
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Surface samples per mesh.
    #[arg(long, default_value_t = DEFAULT_SAMPLES, value_parser = parse_samples)]
    pub samples: usize,
    /// Machine-readable output.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// A point cloud, mesh, or .onnx model file; `-` for standard input.
    pub file: PathBuf,
    /// The format of standard input (`-`) when its content does not say (text formats).
    #[arg(long, value_name = "FORMAT", value_parser = clap::builder::PossibleValuesParser::new(STDIN_FORMATS))]
    pub input_format: Option<String>,
    /// Machine-readable output: one JSON object on stdout (point clouds and meshes).
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, clap::Args)]
pub struct ViewArgs {
    /// A `--stream` directory (of a finished or a running `circmesh mesh`), or a mesh file.
    pub path: PathBuf,
    /// Port to listen on (0: any free port; the address is printed).
    #[arg(long, default_value_t = 8000)]
    pub port: u16,
    /// Address to listen on; the default serves this machine only.
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: std::net::IpAddr,
    /// Open the page in the default browser.
    #[arg(long)]
    pub open: bool,
}

/// `--threshold`: a probability strictly between 0 and 1 (a usage error otherwise, exit 2).
fn parse_threshold(s: &str) -> Result<f32, String> {
    let t: f32 = s.parse().map_err(|_| format!("'{s}' is not a number"))?;
    if t > 0.0 && t < 1.0 {
        Ok(t)
    } else {
        Err(format!("{s} is not in (0, 1)"))
    }
}

/// `-o`: an extension, when there is one, must name a format circmesh writes (a usage error
/// otherwise, before any work: PLY bytes in `mesh.stl` would surprise every tool opening it).
fn parse_attributes(s: &str) -> Result<AttributeSelection, String> {
    s.parse()
}

fn parse_output(s: &str) -> Result<PathBuf, String> {
    let path = PathBuf::from(s);
    match MeshFormat::for_output(&path, false) {
        Some(_) => Ok(path),
        None => Err(OutputError::UnknownFormat { path }.to_string()),
    }
}

/// `--samples`: at least one, at most the library's [`MAX_SAMPLES`] (memory grows with it).
fn parse_samples(s: &str) -> Result<usize, String> {
    let n: usize = s.parse().map_err(|_| format!("'{s}' is not a count"))?;
    if (1..=MAX_SAMPLES).contains(&n) {
        Ok(n)
    } else {
        Err(format!("{n} is not in 1..={MAX_SAMPLES}"))
    }
}

impl From<BackendArg> for BackendChoice {
    fn from(b: BackendArg) -> BackendChoice {
        match b {
            BackendArg::Auto => BackendChoice::Auto,
            BackendArg::Cpu => BackendChoice::Cpu,
            BackendArg::Gpu => BackendChoice::Gpu,
        }
    }
}

impl MeshArgs {
    /// The library's options for these arguments: `--tile-points 0` meshes in one piece,
    /// `--tile-points N` in tiles of N read from the file, no value lets the library choose.
    pub fn run_options(&self) -> RunOptions {
        let mut mesh = MeshOptions {
            threshold: self.threshold,
            drop_invalid: self.drop_invalid,
            drop_outliers: self.drop_outliers,
            detect: match self.detect {
                DetectArg::All => DetectScope::All,
                DetectArg::Needed => DetectScope::Needed,
            },
            ..MeshOptions::default()
        };
        mesh.assemble.max_hole = self.max_hole;
        mesh.assemble.complete.close_shadows = !self.keep_shadows;
        let tiles = TileOptions {
            stream_dir: self.stream.clone(),
            resume: self.resume,
            spill_above: self
                .spill_above
                .map_or(TileOptions::DEFAULT_SPILL_ABOVE, |n| n as usize),
            max_memory: self.max_memory,
            output_ascii: self.ascii,
            output_attributes: self.attributes.clone(),
            ..TileOptions::default()
        };
        let mut opts = RunOptions {
            mesh,
            tiles,
            ..RunOptions::default()
        };
        opts.set_tile_points(self.tile_points);
        opts
    }
}

/// The flag that changes the outcome of `e`, for the end of its line.
pub fn hint(e: &MeshError) -> Option<&'static str> {
    match e {
        MeshError::Cloud(CloudError::NonFinite { .. }) => Some("--drop-invalid ignores them"),
        MeshError::Cloud(CloudError::FarOutliers { .. }) => {
            Some("--drop-outliers meshes without them")
        }
        MeshError::Cloud(CloudError::ScaleUnsupported { .. }) => {
            Some("--tile-points 0 meshes in memory")
        }
        MeshError::Budget(_) => Some("raise --max-memory"),
        MeshError::OverBudget { .. } => {
            Some("raise --max-memory, or drop --tile-points 0 to mesh in tiles")
        }
        _ => None,
    }
}
