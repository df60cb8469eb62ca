//! numpy arrays and Python dicts to and from the library's types. Points are copied once, into
//! the library's `PointCloud` (f64, any strides); faces are handed to numpy without a copy.

use circmesh::cloud::PointCloud;
use circmesh::io::FileInfo;
use circmesh::{MeshSummary, RunSummary};
use numpy::{IntoPyArray, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

/// The points of an (N, 3) float32 or float64 array of any strides, as the library's cloud.
/// Shapes and dtypes are checked in Python first; this is the last word on them.
pub fn cloud_of(points: &Bound<'_, PyAny>) -> PyResult<PointCloud> {
    if let Ok(a) = points.cast::<PyArray2<f64>>() {
        return Ok(copy_rows(&a.readonly().as_array(), |x| x));
    }
    if let Ok(a) = points.cast::<PyArray2<f32>>() {
        return Ok(copy_rows(&a.readonly().as_array(), f64::from));
    }
    let what = match points.cast::<numpy::PyUntypedArray>() {
        Ok(a) => format!("a {}-d {} array", a.ndim(), a.dtype().str()?),
        Err(_) => format!("{}", points.get_type().name()?),
    };
    Err(PyValueError::new_err(format!(
        "points must be an (N, 3) float32 or float64 array, got {what}"
    )))
}

fn copy_rows<T: Copy>(
    a: &numpy::ndarray::ArrayView2<'_, T>,
    to_f64: impl Fn(T) -> f64,
) -> PointCloud {
    if a.ncols() != 3 {
        // unreachable after the Python check; an empty cloud is refused by validation
        return PointCloud::default();
    }
    let points = a
        .rows()
        .into_iter()
        .map(|r| [to_f64(r[0]), to_f64(r[1]), to_f64(r[2])])
        .collect();
    PointCloud { points }
}

/// Faces as an (M, 3) uint32 array owning the library's buffer (no copy).
pub fn faces_array(py: Python<'_>, faces: Vec<[u32; 3]>) -> PyResult<Bound<'_, PyArray2<u32>>> {
    let m = faces.len();
    faces.into_flattened().into_pyarray(py).reshape([m, 3])
}

fn mesh_summary<'py>(py: Python<'py>, s: &MeshSummary) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let r = &s.report;
    d.set_item("points", s.points)?;
    d.set_item("usable_points", s.usable_points)?;
    d.set_item("used_points", s.points - r.unused_vertices)?;
    d.set_item("candidates", s.candidates)?;
    d.set_item("faces", r.faces)?;
    d.set_item("edges", r.edges)?;
    d.set_item("boundary_edges", r.boundary_edges)?;
    d.set_item("non_manifold_edges", r.non_manifold_edges)?;
    d.set_item("non_manifold_vertices", r.non_manifold_vertices)?;
    d.set_item("inconsistent_edges", r.inconsistent_edges)?;
    d.set_item("components", r.components)?;
    d.set_item("filled_holes", s.filled_holes)?;
    d.set_item("backend", &s.backend)?;
    let times = PyDict::new(py);
    for (stage, seconds) in s.times.stages() {
        times.set_item(*stage, *seconds)?;
    }
    d.set_item("seconds", times)?;
    d.set_item("total_seconds", s.times.total())?;
    Ok(d)
}

/// A run's summary: the counts of the CLI's summary line, stage seconds, the tiling counters
/// of a tiled run, and the line itself under "summary".
pub fn run_summary<'py>(py: Python<'py>, s: &RunSummary) -> PyResult<Bound<'py, PyDict>> {
    let d = match s {
        RunSummary::Whole(m) => {
            let d = mesh_summary(py, m)?;
            d.set_item("tiled", false)?;
            d
        }
        RunSummary::Tiled(t) => {
            let d = mesh_summary(py, &t.mesh)?;
            d.set_item("tiled", true)?;
            d.set_item("tiles", t.tiling.tiles)?;
            d.set_item("resumed_tiles", t.tiling.resumed_tiles)?;
            d.set_item("peak_rss", t.peak_rss)?;
            d
        }
    };
    d.set_item("summary", s.to_string())?;
    Ok(d)
}

/// `circmesh info` as a dict.
pub fn file_info<'py>(py: Python<'py>, i: &FileInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("path", i.path.display().to_string())?;
    d.set_item("format", i.format.to_string())?;
    d.set_item("points", i.points)?;
    d.set_item("faces", i.faces)?;
    d.set_item("bbox_min", i.bbox.map(|b| b.min))?;
    d.set_item("bbox_max", i.bbox.map(|b| b.max))?;
    d.set_item("non_finite", i.non_finite)?;
    d.set_item("duplicates", i.duplicates)?;
    d.set_item("mean_spacing", i.mean_spacing)?;
    d.set_item("problem", &i.problem)?;
    Ok(d)
}

/// A serde value (the `--json` output of `circmesh eval`) as Python objects.
pub fn json_value<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use serde_json::Value;
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Number(n) => match n.as_i64() {
            Some(i) => i.into_pyobject(py)?.into_any(),
            None => n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
        },
        Value::String(s) => s.into_pyobject(py)?.into_any(),
        Value::Array(a) => {
            let items = a
                .iter()
                .map(|x| json_value(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any()
        }
        Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, json_value(py, x)?)?;
            }
            d.into_any()
        }
    })
}
