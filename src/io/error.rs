//! Error types for reading inputs and writing outputs. Each `Display` is the single line the CLI
//! prints, so messages name the file and say what is wrong in plain words.

use std::path::{Path, PathBuf};

/// An input file that cannot be used: unreadable, malformed, or changed while it was read.
/// (A cloud that was read but cannot be meshed is a [`crate::cloud::CloudError`].)
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// The operating system refused to open or read the file.
    #[error("cannot read {}: {err}", path.display())]
    Io { path: PathBuf, err: std::io::Error },
    /// The file was read but its contents are not a valid input.
    #[error("{}: {error}", path.display())]
    Format { path: PathBuf, error: FormatError },
    /// A later pass over the input read other points than the first one: the file was
    /// changed while circmesh was meshing it.
    #[error(
        "{} changed while it was being meshed ({before} points in the first pass, {after} \
         in a later one, or other coordinates); nothing was written",
        path.display()
    )]
    Changed {
        path: PathBuf,
        before: u64,
        after: u64,
    },
}

/// What is wrong inside a file whose bytes could be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FormatError {
    #[error("file is empty")]
    Empty,
    #[error(
        "unsupported input format '{0}' (expected .ply, .xyz, .csv, .txt, .pts, .off, .obj, .las, .laz, .pcd or .e57, \
         optionally gzip-compressed as .gz)"
    )]
    UnknownExtension(String),
    #[error("not a PLY file (it does not start with 'ply')")]
    NotPly,
    #[error("not an OFF file (it does not start with an OFF header)")]
    NotOff,
    #[error("PLY header is not terminated by 'end_header' (header-only or corrupt file)")]
    UnterminatedHeader,
    #[error("bad PLY header at line {line}: {msg}")]
    BadHeader { line: usize, msg: String },
    #[error(
        "header declares {count} '{element}' records, which need at least {needed} bytes, \
         but the file has only {file_bytes} (corrupt or truncated header?)"
    )]
    DeclaredTooLarge {
        element: String,
        count: u64,
        needed: u128,
        file_bytes: u64,
    },
    #[error("{count} points exceed the u32 index range of a mesh")]
    TooManyPoints { count: u64 },
    #[error("no '{0}' element")]
    MissingElement(&'static str),
    #[error("'{element}' element lacks property '{property}'")]
    MissingProperty {
        element: &'static str,
        property: &'static str,
    },
    #[error("data ends after {got} of {expected} {what} (truncated file)")]
    Truncated {
        what: String,
        got: u64,
        expected: u64,
    },
    #[error("bad value at {location}: {msg}")]
    BadValue { location: String, msg: String },
    #[error("triangle {triangle} refers to vertex {index}, but there are {vertices} vertices")]
    BadIndex {
        triangle: u64,
        index: i64,
        vertices: usize,
    },
    #[error("contains bytes that are not UTF-8 text")]
    NotText,
    #[error("has a line longer than 1 MiB (binary or corrupt file?)")]
    LineTooLong,
    #[error("binary OFF files are not supported")]
    BinaryOff,
    #[error("contains no points")]
    NoPoints,
    #[error("bad LAS/LAZ file: {0}")]
    Las(String),
    #[error("bad PCD file: {0}")]
    Pcd(String),
    #[error("bad E57 file: {0}")]
    E57(String),
    #[error("gzip data is corrupt or truncated: {0}")]
    Gzip(String),
    #[error("{0} files hold no faces")]
    NoFaceSupport(&'static str),
}

impl FormatError {
    pub(crate) fn at(self, path: &Path) -> InputError {
        InputError::Format {
            path: path.to_path_buf(),
            error: self,
        }
    }

    pub(crate) fn bad_value(location: impl Into<String>, msg: impl Into<String>) -> Self {
        FormatError::BadValue {
            location: location.into(),
            msg: msg.into(),
        }
    }
}

/// Failure to write an output mesh. Nothing is left at the destination when this is returned.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("output directory {} does not exist", dir.display())]
    MissingDir { dir: PathBuf },
    #[error("output path {} is a directory", path.display())]
    IsDirectory { path: PathBuf },
    #[error("output directory {} is not a directory", dir.display())]
    NotADirectory { dir: PathBuf },
    #[error("output {} is the input file; choose another output path", path.display())]
    SameAsInput { path: PathBuf },
    #[error("cannot write to {}: {err}", path.display())]
    Io { path: PathBuf, err: std::io::Error },
    #[error("face {face} refers to vertex {index}, but the mesh has {vertices} vertices")]
    BadIndex {
        face: usize,
        index: u32,
        vertices: usize,
    },
    #[error("mesh too large for PLY int indices ({vertices} vertices, {faces} faces)")]
    TooLarge { vertices: usize, faces: usize },
    #[error("{}: circmesh writes .ply, .obj, .off or .stl meshes", path.display())]
    UnknownFormat { path: PathBuf },
    /// Attributes were asked for by names the input does not have (checked before any work).
    #[error("{}: {error}", input.display())]
    UnknownAttributes {
        input: PathBuf,
        error: super::UnknownAttributes,
    },
}
