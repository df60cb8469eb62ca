//! Ownership of a `--stream DIR`: circmesh writes into a directory only when it is new, empty,
//! or already marked as circmesh's own (the marker file is written before anything else), and
//! holds an exclusive advisory lock (`flock`) on the marker for the whole run so that a second
//! run on the same directory fails at once instead of mixing its tiles in. What a later run may
//! remove is decided by the previous run's manifest (see `stream::TileStreamer`), never by
//! file-name patterns: a foreign `tile-scan.ply` or a home directory is never touched.

use crate::pipeline::MeshError;
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// The marker that makes a directory circmesh's own.
pub const MARKER: &str = "circmesh-stream.lock";
const MARKER_TEXT: &[u8] = b"circmesh stream directory: tiles, manifest.json and .state/ \
are written and removed by circmesh; other files here are left alone\n";

/// A stream directory claimed for this run: marked and locked until dropped.
#[derive(Debug)]
pub struct StreamDir {
    path: PathBuf,
    /// The marker file, locked exclusively; the lock ends with the process or this value.
    _lock: File,
}

impl StreamDir {
    /// Claims `dir`: creates it (and its parents) when missing, marks an empty one, accepts one
    /// already marked, refuses a non-empty directory without the marker and a directory that
    /// another run holds. Nothing in the directory is removed or changed here except that the
    /// marker is created in a new or empty directory.
    pub fn claim(dir: &Path) -> Result<StreamDir, MeshError> {
        let fail =
            |msg: String| MeshError::Stream(format!("stream directory {}: {msg}", dir.display()));
        match std::fs::symlink_metadata(dir) {
            Ok(md) if md.is_dir() => {}
            Ok(md) if md.file_type().is_symlink() && dir.is_dir() => {}
            Ok(_) => return Err(fail("exists and is not a directory".into())),
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                std::fs::create_dir_all(dir).map_err(|e| fail(e.to_string()))?
            }
            Err(e) => return Err(fail(e.to_string())),
        }
        let marker = dir.join(MARKER);
        match std::fs::symlink_metadata(&marker) {
            Ok(md) if md.is_file() => {}
            Ok(_) => return Err(fail(format!("{MARKER} is not a regular file"))),
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                let foreign = first_entry(dir).map_err(|e| fail(e.to_string()))?;
                if let Some(name) = foreign {
                    return Err(fail(format!(
                        "directory is not empty (it holds {name:?}) and was not created by \
                         circmesh (no {MARKER} marker file); give a new or empty directory"
                    )));
                }
                create_marker(&marker).map_err(|e| fail(e.to_string()))?;
            }
            Err(e) => return Err(fail(e.to_string())),
        }
        let lock = OpenOptions::new()
            .read(true)
            .open(&marker)
            .map_err(|e| fail(e.to_string()))?;
        match lock.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                return Err(fail(
                    "another circmesh run is using this directory (its lock is held)".into(),
                ))
            }
            Err(TryLockError::Error(e)) => return Err(fail(format!("locking {MARKER}: {e}"))),
        }
        Ok(StreamDir {
            path: dir.to_path_buf(),
            _lock: lock,
        })
    }

    /// Claims the run's `--stream DIR`, if any, before any work, after refusing an input or
    /// an output that lies inside it.
    pub fn claim_for_run(
        stream_dir: Option<&Path>,
        input: Option<&Path>,
        output: Option<&Path>,
    ) -> Result<Option<StreamDir>, MeshError> {
        let Some(dir) = stream_dir else {
            return Ok(None);
        };
        if let Some(p) = input {
            check_outside(dir, "input", p)?;
        }
        if let Some(p) = output {
            check_outside(dir, "output", p)?;
        }
        StreamDir::claim(dir).map(Some)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Writes the marker unless another run created it a moment ago (then the lock decides).
fn create_marker(marker: &Path) -> io::Result<()> {
    match OpenOptions::new().write(true).create_new(true).open(marker) {
        Ok(mut f) => {
            f.write_all(MARKER_TEXT)?;
            f.sync_all()
        }
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => Ok(()),
        Err(e) => Err(e),
    }
}

/// The name of some entry of `dir`, if it has any.
fn first_entry(dir: &Path) -> io::Result<Option<String>> {
    let mut entries = std::fs::read_dir(dir)?;
    entries
        .next()
        .transpose()
        .map(|e| e.map(|e| e.file_name().to_string_lossy().into_owned()))
}

/// Refuses an input or output that lies inside the stream directory: a later run there could
/// otherwise overwrite or remove it.
pub fn check_outside(dir: &Path, what: &str, path: &Path) -> Result<(), MeshError> {
    let (Ok(d), Some(p)) = (std::fs::canonicalize(dir), absolute_parent(path)) else {
        return Ok(());
    };
    if p.starts_with(&d) {
        return Err(MeshError::Stream(format!(
            "stream directory {}: the {what} {} lies inside it; keep it elsewhere",
            dir.display(),
            path.display()
        )));
    }
    Ok(())
}

/// The canonical directory holding `path` (which need not exist yet).
fn absolute_parent(path: &Path) -> Option<PathBuf> {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    std::fs::canonicalize(parent).ok()
}
