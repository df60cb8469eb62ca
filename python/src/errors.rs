//! Library errors as Python exceptions, with the CLI's one-line messages: bad data or options
//! are `ValueError`, files and directories `OSError` (`FileNotFoundError`/`PermissionError`
//! where the system said so), a device fault `RuntimeError`. Where the CLI names the flag that
//! changes the outcome, the message names the keyword argument instead.

use circmesh::cloud::CloudError;
use circmesh::io::{InputError, OutputError};
use circmesh::model::ModelError;
use circmesh::MeshError;
use pyo3::exceptions::{
    PyFileNotFoundError, PyKeyboardInterrupt, PyOSError, PyPermissionError, PyRuntimeError,
    PyValueError,
};
use pyo3::PyErr;

/// The keyword argument that changes the outcome of `e` (the CLI's `hint`, in Python terms).
fn hint(e: &MeshError) -> Option<&'static str> {
    match e {
        MeshError::Cloud(CloudError::NonFinite { .. }) => Some("drop_invalid=True ignores them"),
        MeshError::Cloud(CloudError::FarOutliers { .. }) => {
            Some("drop_outliers=True meshes without them")
        }
        MeshError::Cloud(CloudError::ScaleUnsupported { .. }) => {
            Some("tile_points=0 meshes in one piece")
        }
        MeshError::Budget(_) => Some("raise max_memory"),
        MeshError::OverBudget { .. } => {
            Some("raise max_memory, or drop tile_points=0 to mesh in tiles")
        }
        _ => None,
    }
}

fn os_error(err: &std::io::Error, line: String) -> PyErr {
    match err.kind() {
        std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(line),
        std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err(line),
        _ => PyOSError::new_err(line),
    }
}

pub fn input_error(e: &InputError) -> PyErr {
    match e {
        InputError::Io { err, .. } => os_error(err, e.to_string()),
        InputError::Format { .. } => PyValueError::new_err(e.to_string()),
        InputError::Changed { .. } => PyOSError::new_err(e.to_string()),
    }
}

pub fn output_error(e: &OutputError) -> PyErr {
    match e {
        OutputError::MissingDir { .. } => PyFileNotFoundError::new_err(e.to_string()),
        OutputError::SameAsInput { .. } | OutputError::UnknownAttributes { .. } => {
            PyValueError::new_err(e.to_string())
        }
        _ => PyOSError::new_err(e.to_string()),
    }
}

pub fn model_error(e: &ModelError) -> PyErr {
    match e {
        ModelError::Io { source, .. } => os_error(source, e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

pub fn mesh_error(e: &MeshError) -> PyErr {
    let line = match hint(e) {
        Some(h) => format!("{e}; {h}"),
        None => e.to_string(),
    };
    match e {
        MeshError::Input(ie) => input_error(ie),
        MeshError::Output(oe) => output_error(oe),
        MeshError::Cloud(_)
        | MeshError::Knn(_)
        | MeshError::Budget(_)
        | MeshError::OverBudget { .. } => PyValueError::new_err(line),
        MeshError::Tiling(_) | MeshError::Stream(_) => PyOSError::new_err(line),
        MeshError::Detect(_) => PyRuntimeError::new_err(line),
        // only seen when the flag was set by something other than a signal
        MeshError::Cancelled => PyKeyboardInterrupt::new_err(line),
    }
}
