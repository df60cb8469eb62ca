//! The run-directory steps of tiled meshing (`circmesh::tiling::Steps`) for Python: one
//! function per step, each a whole step on its own (model and backend loaded, the GIL
//! released), so that `circmesh.dask` can run any of them in any worker process. They take
//! the options of `mesh_file`; every step of one run must get the same ones (the run key
//! checks it).

use crate::{convert, detached, emit_warnings, errors, Common};
use circmesh::tiling::run_dir::RunDir;
use circmesh::tiling::Steps;
use circmesh::RunOptions;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Testing hook of the kill test (python/tests/test_dask.py): see `Steps::pause_before_publish`.
const PAUSE_ENV: &str = "CIRCMESH_TEST_PAUSE_BEFORE_PUBLISH";

/// The options of one step, as `mesh_file`'s keyword arguments.
struct StepArgs {
    common: Common,
    opts: RunOptions,
}

impl StepArgs {
    /// From `mesh_file`'s keyword arguments (the same names and defaults, `ascii` added).
    fn from_kwargs(kw: Option<&Bound<'_, PyDict>>) -> PyResult<StepArgs> {
        const KNOWN: [&str; 10] = [
            "threshold",
            "max_hole",
            "keep_shadows",
            "tile_points",
            "backend",
            "threads",
            "model",
            "drop_invalid",
            "drop_outliers",
            "ascii",
        ];
        let get = |name: &str| -> PyResult<Option<Bound<'_, PyAny>>> {
            match kw {
                Some(d) => Ok(d.get_item(name)?.filter(|v| !v.is_none())),
                None => Ok(None),
            }
        };
        if let Some(d) = kw {
            for k in d.keys() {
                let k: String = k.extract()?;
                if !KNOWN.contains(&k.as_str()) {
                    return Err(PyTypeError::new_err(format!(
                        "unexpected keyword argument '{k}'"
                    )));
                }
            }
        }
        macro_rules! arg {
            ($name:literal, $ty:ty) => {
                match get($name)? {
                    Some(v) => Some(v.extract::<$ty>()?),
                    None => None,
                }
            };
        }
        let tile_points = arg!("tile_points", u64);
        if tile_points == Some(0) {
            return Err(PyValueError::new_err(
                "tile_points: 0 meshes in one piece; a distributed run needs tiles",
            ));
        }
        let backend = arg!("backend", String);
        let common = Common::new(
            arg!("threshold", f32),
            arg!("max_hole", usize).unwrap_or(circmesh::mesh::HoleOptions::DEFAULT_MAX_HOLE),
            arg!("keep_shadows", bool).unwrap_or(false),
            tile_points.or(Some(circmesh::TileOptions::DEFAULT_TILE_POINTS as u64)),
            backend.as_deref().unwrap_or("auto"),
            arg!("threads", usize),
            arg!("model", PathBuf),
            false,
            arg!("drop_invalid", bool).unwrap_or(false),
            arg!("drop_outliers", bool).unwrap_or(false),
        )?;
        let mut opts = common.run_options();
        opts.tiles.output_ascii = arg!("ascii", bool).unwrap_or(false);
        Ok(StepArgs { common, opts })
    }

    /// Runs `work` on the steps of `run_dir` with the backend set up, the GIL released.
    fn run<T: Send>(
        &self,
        py: Python<'_>,
        run_dir: &Path,
        work: impl FnOnce(&Steps) -> Result<T, circmesh::MeshError> + Send,
    ) -> PyResult<T> {
        let warnings = Arc::new(Mutex::new(Vec::new()));
        let result = detached::run(
            py,
            self.common.progress(),
            self.common.threads,
            |progress| {
                let backend = self.common.backend(&warnings)?;
                let steps = Steps {
                    dir: RunDir::new(run_dir),
                    detector: backend.detector(),
                    mesh: &self.opts.mesh,
                    tiles: &self.opts.tiles,
                    progress,
                    pause_before_publish: std::env::var_os(PAUSE_ENV).map(PathBuf::from),
                };
                work(&steps).map_err(|e| errors::mesh_error(&e))
            },
        );
        emit_warnings(py, &warnings)?;
        result
    }
}

fn dict_of<'py>(py: Python<'py>, v: serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    convert::json_value(py, &v)
}

/// Plan step: pass 1 over `input` into `run_dir/plan.json` (kept when it is already this
/// run's); `output` is checked first.
#[pyfunction]
#[pyo3(signature = (input, run_dir, output=None, **options))]
fn tile_plan<'py>(
    py: Python<'py>,
    input: PathBuf,
    run_dir: PathBuf,
    output: Option<PathBuf>,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let args = StepArgs::from_kwargs(options)?;
    let p = args.run(py, &run_dir, |s| s.plan(&input, output.as_deref()))?;
    dict_of(
        py,
        serde_json::json!({
            "tiles": p.plan.tiles.len(), "points": p.points, "usable_max": p.usable_max,
            "key": p.key,
        }),
    )
}

/// Spill step: pass 2 into `run_dir/points/`, the halos and `run_dir/schedule.json`;
/// returns the schedule (each step's dependencies) with `resumed`.
#[pyfunction]
#[pyo3(signature = (input, run_dir, **options))]
fn tile_spill<'py>(
    py: Python<'py>,
    input: PathBuf,
    run_dir: PathBuf,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let args = StepArgs::from_kwargs(options)?;
    let (s, resumed) = args.run(py, &run_dir, |s| s.spill(&input))?;
    let mut v = s.to_json();
    v["resumed"] = resumed.into();
    dict_of(py, v)
}

/// Detect step of tile `tile`: `run_dir/detect/tile-N.bin`.
#[pyfunction]
#[pyo3(signature = (run_dir, tile, **options))]
fn tile_detect<'py>(
    py: Python<'py>,
    run_dir: PathBuf,
    tile: usize,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let args = StepArgs::from_kwargs(options)?;
    let o = args.run(py, &run_dir, |s| s.detect(tile))?;
    dict_of(
        py,
        serde_json::json!({
            "tile": o.tile, "candidates": o.candidates, "owned": o.owned,
            "resumed": o.resumed, "seconds": o.seconds, "pid": std::process::id(),
        }),
    )
}

/// Finalise step of tile `tile`: `run_dir/final/tile-N.bin`.
#[pyfunction]
#[pyo3(signature = (run_dir, tile, **options))]
fn tile_finalise<'py>(
    py: Python<'py>,
    run_dir: PathBuf,
    tile: usize,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let args = StepArgs::from_kwargs(options)?;
    let o = args.run(py, &run_dir, |s| s.finalise(tile))?;
    dict_of(
        py,
        serde_json::json!({
            "tile": o.tile, "faces": o.faces, "resumed": o.resumed, "seconds": o.seconds,
            "pid": std::process::id(),
        }),
    )
}

/// Write step: `output` from the final records and a pass over `input`.
#[pyfunction]
#[pyo3(signature = (input, output, run_dir, **options))]
fn tile_write<'py>(
    py: Python<'py>,
    input: PathBuf,
    output: PathBuf,
    run_dir: PathBuf,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let args = StepArgs::from_kwargs(options)?;
    let o = args.run(py, &run_dir, |s| s.write(&input, &output))?;
    let r = &o.report;
    dict_of(
        py,
        serde_json::json!({
            "points": o.points, "tiles": o.tiles, "triangles": r.faces,
            "boundary_edges": r.boundary_edges, "non_manifold_edges": r.non_manifold_edges,
            "non_manifold_vertices": r.non_manifold_vertices,
            "inconsistent_edges": r.inconsistent_edges, "components": r.components,
            "seconds": o.seconds,
        }),
    )
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(tile_plan, m)?)?;
    m.add_function(wrap_pyfunction!(tile_spill, m)?)?;
    m.add_function(wrap_pyfunction!(tile_detect, m)?)?;
    m.add_function(wrap_pyfunction!(tile_finalise, m)?)?;
    m.add_function(wrap_pyfunction!(tile_write, m)?)?;
    Ok(())
}
