//! The checks a run makes on its output path: before any work (`check_output_path`,
//! `check_output_is_not_input`) and before every write (`check_destination`).

use super::error::OutputError;
use std::path::{Path, PathBuf};

/// The directory a file at `path` is created in.
fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// What every output write checks first: `path` is not a directory and its directory exists.
pub(crate) fn check_destination(path: &Path) -> Result<(), OutputError> {
    if path.is_dir() {
        return Err(OutputError::IsDirectory {
            path: path.to_path_buf(),
        });
    }
    let dir = parent_dir(path);
    if dir.is_dir() {
        return Ok(());
    }
    Err(if dir.exists() {
        OutputError::NotADirectory { dir }
    } else {
        OutputError::MissingDir { dir }
    })
}

/// Fails early, with one line, when `output` cannot be created: its directory is missing or
/// not writable, or it is a special file. Probes with a temporary file that is removed at once.
pub fn check_output_path(output: &Path) -> Result<(), OutputError> {
    check_destination(output)?;
    let io_err = |err| OutputError::Io {
        path: output.to_path_buf(),
        err,
    };
    // devices, FIFOs and sockets are refused; a symbolic link is written through, so the
    // probe goes where its target is
    let target = super::atomic::replace_target(output).map_err(io_err)?;
    let dir = parent_dir(&target);
    crate::cleanup::track(|| tempfile::NamedTempFile::new_in(&dir))
        .map(drop)
        .map_err(io_err)
}

/// Fails when `output` names the file `input` (also through another path or a hard link):
/// the run would replace its own input.
pub fn check_output_is_not_input(input: &Path, output: &Path) -> Result<(), OutputError> {
    let same = match (std::fs::metadata(input), std::fs::metadata(output)) {
        #[cfg(unix)]
        (Ok(a), Ok(b)) => {
            use std::os::unix::fs::MetadataExt;
            a.dev() == b.dev() && a.ino() == b.ino()
        }
        #[cfg(not(unix))]
        (Ok(_), Ok(_)) => std::fs::canonicalize(input).ok() == std::fs::canonicalize(output).ok(),
        _ => false,
    };
    if same {
        return Err(OutputError::SameAsInput {
            path: output.to_path_buf(),
        });
    }
    Ok(())
}
