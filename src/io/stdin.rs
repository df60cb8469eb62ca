//! Standard input as an input file: copied once to a temporary file (removed on drop and on
//! Ctrl-C), so every reader and the out-of-core path's second pass see a seekable, re-readable
//! file. The name carries the format the user gave (`--input-format`); without one the format
//! comes from the content (PLY, LAS/LAZ, PCD, E57, OFF, gzip of any of them).

use super::InputError;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The formats standard input can be named as.
pub const STDIN_FORMATS: [&str; 12] = [
    "ply", "xyz", "csv", "txt", "pts", "off", "obj", "las", "laz", "pcd", "e57", "gz",
];

/// Standard input spilled to a temporary file; the file goes when this is dropped.
#[derive(Debug)]
pub struct StdinFile {
    path: PathBuf,
    _dir: tempfile::TempDir,
    _guard: crate::cleanup::TempGuard,
}

impl StdinFile {
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Copies all of `input` (standard input) into a temporary file named `stdin.FORMAT` (or
/// `stdin` without a format).
pub fn spill_stdin(input: impl Read, format: Option<&str>) -> Result<StdinFile, InputError> {
    let err = |err| InputError::Io {
        path: PathBuf::from("-"),
        err,
    };
    let (dir, guard) = crate::cleanup::track(|| {
        tempfile::Builder::new()
            .prefix(".circmesh-stdin-")
            .tempdir()
    })
    .map_err(err)?;
    let name = match format {
        Some(ext) => format!("stdin.{ext}"),
        None => "stdin".to_string(),
    };
    let path = dir.path().join(name);
    let mut file = std::fs::File::create(&path).map_err(err)?;
    std::io::copy(&mut std::io::BufReader::new(input), &mut file).map_err(err)?;
    Ok(StdinFile {
        path,
        _dir: dir,
        _guard: guard,
    })
}
