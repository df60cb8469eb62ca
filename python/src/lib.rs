//! The `circmesh._native` extension module: the library's entry points for the Python package
//! (`python/circmesh/__init__.py` checks arguments and documents the API). Only conversion and
//! error mapping live here; every run goes through `circmesh::mesh_points`/`mesh_file`, with
//! the GIL released and Ctrl-C stopping it (`detached`).

mod convert;
mod detached;
mod errors;
mod steps;

use circmesh::detect::backend::{Backend, BackendChoice, BackendOptions};
use circmesh::mesh::Mesh;
use circmesh::model::shipped::load_or_shipped;
use circmesh::progress::{Progress, Verbosity};
use circmesh::{MeshOptions, RunOptions, TileOptions};
use numpy::{PyArray2, PyReadonlyArray2};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

/// The options `mesh` and `mesh_file` share, as the CLI's flags of the same names.
pub(crate) struct Common {
    threshold: Option<f32>,
    max_hole: usize,
    keep_shadows: bool,
    tile_points: Option<u64>,
    backend: BackendChoice,
    pub(crate) threads: Option<usize>,
    model: Option<PathBuf>,
    progress: bool,
    drop_invalid: bool,
    drop_outliers: bool,
}

impl Common {
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        threshold: Option<f32>,
        max_hole: usize,
        keep_shadows: bool,
        tile_points: Option<u64>,
        backend: &str,
        threads: Option<usize>,
        model: Option<PathBuf>,
        progress: bool,
        drop_invalid: bool,
        drop_outliers: bool,
    ) -> PyResult<Common> {
        if let Some(t) = threshold {
            if !(t > 0.0 && t < 1.0) {
                return Err(PyValueError::new_err(format!(
                    "threshold: {t} is not in (0, 1)"
                )));
            }
        }
        if threads == Some(0) {
            return Err(PyValueError::new_err("threads: 0 is not a thread count"));
        }
        let backend = match backend {
            "auto" => BackendChoice::Auto,
            "cpu" => BackendChoice::Cpu,
            "gpu" => BackendChoice::Gpu,
            other => {
                return Err(PyValueError::new_err(format!(
                    "backend: '{other}' is not one of 'auto', 'cpu', 'gpu'"
                )))
            }
        };
        Ok(Common {
            threshold,
            max_hole,
            keep_shadows,
            tile_points,
            backend,
            threads,
            model,
            progress,
            drop_invalid,
            drop_outliers,
        })
    }

    pub(crate) fn run_options(&self) -> RunOptions {
        let mut mesh = MeshOptions {
            threshold: self.threshold,
            drop_invalid: self.drop_invalid,
            drop_outliers: self.drop_outliers,
            ..MeshOptions::default()
        };
        mesh.assemble.max_hole = self.max_hole;
        mesh.assemble.complete.close_shadows = !self.keep_shadows;
        let mut opts = RunOptions {
            mesh,
            tiles: TileOptions::default(),
            ..RunOptions::default()
        };
        opts.set_tile_points(self.tile_points);
        opts
    }

    pub(crate) fn progress(&self) -> Progress {
        if self.progress {
            Progress::new(Verbosity::Normal)
        } else {
            Progress::hidden()
        }
    }

    /// Loads the model and sets up the backend (on the worker thread: a GPU probe takes time);
    /// the backend's warnings are collected for Python's `warnings`.
    pub(crate) fn backend(&self, warnings: &Arc<Mutex<Vec<String>>>) -> PyResult<Backend> {
        let model = load_or_shipped(self.model.as_deref()).map_err(|e| errors::model_error(&e))?;
        let sink = Arc::clone(warnings);
        let warn = move |w: &str| {
            sink.lock()
                .unwrap_or_else(|e| e.into_inner())
                .push(w.into())
        };
        Backend::new(
            self.backend,
            model,
            &BackendOptions::default(),
            warn,
            |_| {},
        )
        .map_err(|e| {
            let name = match self.backend {
                BackendChoice::Auto => "auto",
                BackendChoice::Cpu => "cpu",
                BackendChoice::Gpu => "gpu",
            };
            PyRuntimeError::new_err(format!("backend='{name}': {e}"))
        })
    }
}

/// Emits the backend's warnings (a GPU that could not be used, a fallback to the CPU).
pub(crate) fn emit_warnings(py: Python<'_>, warnings: &Mutex<Vec<String>>) -> PyResult<()> {
    let category = py.get_type::<pyo3::exceptions::PyRuntimeWarning>();
    for w in warnings.lock().unwrap_or_else(|e| e.into_inner()).drain(..) {
        let msg = std::ffi::CString::new(format!("circmesh: {w}")).unwrap_or_default();
        PyErr::warn(py, &category, &msg, 1)?;
    }
    Ok(())
}

#[pyfunction]
#[pyo3(signature = (points, *, threshold=None, max_hole=20, keep_shadows=false, tile_points=None, backend="auto",
    threads=None, model=None, progress=false, drop_invalid=false, drop_outliers=false))]
#[allow(clippy::too_many_arguments)]
fn mesh<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    threshold: Option<f32>,
    max_hole: usize,
    keep_shadows: bool,
    tile_points: Option<u64>,
    backend: &str,
    threads: Option<usize>,
    model: Option<PathBuf>,
    progress: bool,
    drop_invalid: bool,
    drop_outliers: bool,
) -> PyResult<(Bound<'py, PyArray2<u32>>, Bound<'py, PyDict>)> {
    let common = Common::new(
        threshold,
        max_hole,
        keep_shadows,
        tile_points,
        backend,
        threads,
        model,
        progress,
        drop_invalid,
        drop_outliers,
    )?;
    // the one copy of the points: into the library's f64 cloud, while the GIL is held
    let cloud = convert::cloud_of(points)?;
    let opts = common.run_options();
    let warnings = Arc::new(Mutex::new(Vec::new()));
    let result = detached::run(py, common.progress(), common.threads, |progress| {
        let backend = common.backend(&warnings)?;
        circmesh::mesh_points(&cloud, backend.detector(), &opts, progress)
            .map_err(|e| errors::mesh_error(&e))
    });
    emit_warnings(py, &warnings)?;
    let (mesh, summary) = result?;
    drop(cloud);
    let summary = convert::run_summary(py, &summary)?;
    // the mesh's vertices are the caller's points: only the faces go back
    Ok((convert::faces_array(py, mesh.faces)?, summary))
}

#[pyfunction]
#[pyo3(signature = (input, output, *, threshold=None, max_hole=20, keep_shadows=false, tile_points=None,
    stream=None, resume=false, max_memory=None, backend="auto", threads=None, model=None,
    progress=false, drop_invalid=false, drop_outliers=false, attributes="all"))]
#[allow(clippy::too_many_arguments)]
fn mesh_file<'py>(
    py: Python<'py>,
    input: PathBuf,
    output: PathBuf,
    threshold: Option<f32>,
    max_hole: usize,
    keep_shadows: bool,
    tile_points: Option<u64>,
    stream: Option<PathBuf>,
    resume: bool,
    max_memory: Option<String>,
    backend: &str,
    threads: Option<usize>,
    model: Option<PathBuf>,
    progress: bool,
    drop_invalid: bool,
    drop_outliers: bool,
    attributes: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let common = Common::new(
        threshold,
        max_hole,
        keep_shadows,
        tile_points,
        backend,
        threads,
        model,
        progress,
        drop_invalid,
        drop_outliers,
    )?;
    if resume && stream.is_none() {
        return Err(PyValueError::new_err("resume=True needs stream=DIR"));
    }
    let mut opts = common.run_options();
    opts.tiles.stream_dir = stream;
    opts.tiles.resume = resume;
    opts.tiles.output_attributes = attributes
        .parse()
        .map_err(|e| PyValueError::new_err(format!("attributes: {e}")))?;
    opts.tiles.max_memory = match max_memory {
        Some(s) => Some(
            circmesh::tiling::budget::parse_size(&s)
                .map_err(|e| PyValueError::new_err(format!("max_memory: {e}")))?,
        ),
        None => None,
    };
    let warnings = Arc::new(Mutex::new(Vec::new()));
    let result = detached::run(py, common.progress(), common.threads, |progress| {
        let backend = common.backend(&warnings)?;
        circmesh::mesh_file(&input, &output, backend.detector(), &opts, progress)
            .map_err(|e| errors::mesh_error(&e))
    });
    emit_warnings(py, &warnings)?;
    convert::run_summary(py, &result?)
}

/// A mesh given as a file path, or as vertices and uint32 faces (checked in Python).
#[derive(FromPyObject)]
enum MeshArg<'py> {
    Arrays(Bound<'py, PyAny>, PyReadonlyArray2<'py, u32>),
    Path(PathBuf),
}

impl MeshArg<'_> {
    /// Arrays are copied while the GIL is held; a path is read later, without it.
    fn into_source(self) -> PyResult<MeshSource> {
        match self {
            MeshArg::Path(p) => Ok(MeshSource::Path(p)),
            MeshArg::Arrays(v, f) => {
                let vertices = convert::cloud_of(&v)?.points;
                let view = f.as_array();
                let faces = view.rows().into_iter().map(|r| [r[0], r[1], r[2]]);
                Ok(MeshSource::Mesh(Mesh {
                    vertices,
                    faces: faces.collect(),
                }))
            }
        }
    }
}

enum MeshSource {
    Path(PathBuf),
    Mesh(Mesh),
}

impl MeshSource {
    fn load(self) -> PyResult<Mesh> {
        match self {
            MeshSource::Path(p) => circmesh::io::read_mesh(&p).map_err(|e| errors::input_error(&e)),
            MeshSource::Mesh(m) => Ok(m),
        }
    }
}

#[pyfunction]
#[pyo3(signature = (mesh, reference=None, *, samples=circmesh::metrics::DEFAULT_SAMPLES))]
fn evaluate<'py>(
    py: Python<'py>,
    mesh: MeshArg<'py>,
    reference: Option<MeshArg<'py>>,
    samples: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let max = circmesh::metrics::MAX_SAMPLES;
    if !(1..=max).contains(&samples) {
        return Err(PyValueError::new_err(format!(
            "samples: {samples} is not in 1..={max}"
        )));
    }
    let mesh = mesh.into_source()?;
    let reference = reference.map(MeshArg::into_source).transpose()?;
    let json = detached::run(py, Progress::hidden(), None, |_| {
        let mesh = mesh.load()?;
        let value = match reference {
            Some(r) => {
                let opts = circmesh::metrics::EvalOptions {
                    samples,
                    ..Default::default()
                };
                let report = circmesh::metrics::evaluate(&mesh, &r.load()?, &opts)
                    .map_err(|e| PyValueError::new_err(e.to_string()))?;
                serde_json::to_value(report)
            }
            None => serde_json::to_value(circmesh::metrics::mesh_checks(&mesh)),
        };
        value.map_err(|e| PyRuntimeError::new_err(e.to_string()))
    })?;
    convert::json_value(py, &json)
}

#[pyfunction]
fn info<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let is_onnx = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("onnx"));
    if is_onnx {
        let text = detached::run(py, Progress::hidden(), None, |_| {
            let model = circmesh::model::Model::load(&path).map_err(|e| errors::model_error(&e))?;
            Ok(circmesh::model_summary(&model))
        })?;
        let d = PyDict::new(py);
        d.set_item("path", path.display().to_string())?;
        d.set_item("format", "ONNX model")?;
        d.set_item("summary", text)?;
        return Ok(d);
    }
    let i = detached::run(py, Progress::hidden(), None, |_| {
        circmesh::io::info(&path).map_err(|e| errors::input_error(&e))
    })?;
    let d = convert::file_info(py, &i)?;
    d.set_item("summary", i.to_string().trim_end())?;
    Ok(d)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(mesh, m)?)?;
    m.add_function(wrap_pyfunction!(mesh_file, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(info, m)?)?;
    steps::register(m)?;
    Ok(())
}
