//! Readers and writers. Input format is chosen from the content first (PLY magic, OFF keyword)
//! and then from the extension; every failure becomes one [`InputError`] / [`OutputError`] line.

pub mod atomic;
mod error;
mod info;
mod ply;
mod ply_header;
mod text;
mod tokens;
mod write;

pub use error::{FormatError, InputError, OutputError};
pub use info::{info, FileInfo};
pub use ply_header::Encoding as PlyEncoding;
pub use write::{
    check_output_is_not_input, check_output_path, encode_mesh, exact_in_f32, needs_double,
    write_mesh, write_mesh_file, MeshEncoder, MeshFormat, MeshLayout, OUTPUT_COMMENT,
};

use crate::cloud::PointCloud;
use crate::mesh::Mesh;
use std::fmt;
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::Path;

const READ_BUFFER: usize = 1 << 20;

/// Internal failure before the path is attached.
#[derive(Debug)]
pub(crate) enum Fail {
    Io(std::io::Error),
    Format(FormatError),
}

impl From<std::io::Error> for Fail {
    fn from(e: std::io::Error) -> Self {
        // `read_line` reports non-UTF-8 input as InvalidData: that is a content problem.
        if e.kind() == std::io::ErrorKind::InvalidData {
            Fail::Format(FormatError::NotText)
        } else {
            Fail::Io(e)
        }
    }
}

impl Fail {
    fn at(self, path: &Path) -> InputError {
        match self {
            Fail::Io(err) => InputError::Io {
                path: path.to_path_buf(),
                err,
            },
            Fail::Format(error) => error.at(path),
        }
    }
}

/// The detected format of an input file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputFormat {
    Ply(PlyEncoding),
    Xyz,
    Off,
    Obj,
}

impl fmt::Display for InputFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InputFormat::Ply(e) => write!(f, "PLY ({})", e.name()),
            InputFormat::Xyz => write!(f, "XYZ text"),
            InputFormat::Off => write!(f, "OFF"),
            InputFormat::Obj => write!(f, "OBJ"),
        }
    }
}

/// Points and (when requested and present) triangles read from one file.
#[derive(Debug, Clone, PartialEq)]
pub struct InputData {
    pub format: InputFormat,
    pub points: Vec<[f64; 3]>,
    /// `None` when faces were not requested or the format/file holds none.
    pub faces: Option<Vec<[u32; 3]>>,
}

/// Reads the points of any supported input (PLY, XYZ, OFF, OBJ); faces are not read.
pub fn read_points(path: &Path) -> Result<PointCloud, InputError> {
    let data = read_input(path, false)?;
    Ok(PointCloud {
        points: data.points,
    })
}

/// Streams the points of an input file to `f` in chunks of a few thousand, in file order,
/// without holding the cloud in memory (PLY and XYZ; OFF and OBJ are read whole, then
/// chunked). Returns the number of points. Errors as [`read_points`].
pub fn stream_points(path: &Path, f: &mut dyn FnMut(&[[f64; 3]])) -> Result<u64, InputError> {
    let file = File::open(path).map_err(|err| InputError::Io {
        path: path.to_path_buf(),
        err,
    })?;
    let size = regular_file_size(&file);
    let mut r = BufReader::with_capacity(READ_BUFFER, file);
    let format = detect(&mut r, path).map_err(|e| e.at(path))?;
    let n = match format {
        InputFormat::Ply(_) => ply::stream_ply_points(&mut r, f, size),
        InputFormat::Xyz => text::stream_xyz(&mut r, f),
        InputFormat::Off | InputFormat::Obj => {
            drop(r);
            let cloud = read_points(path)?;
            for c in cloud.points.chunks(8192) {
                f(c);
            }
            Ok(cloud.points.len() as u64)
        }
    }
    .map_err(|e| e.at(path))?;
    if n == 0 {
        return Err(FormatError::NoPoints.at(path));
    }
    Ok(n)
}

/// The number of points a PLY file's header declares (checked against the file's size),
/// read without touching the body; `None` for the text formats, whose size is known only
/// by reading them.
pub fn declared_points(path: &Path) -> Result<Option<u64>, InputError> {
    let file = File::open(path).map_err(|err| InputError::Io {
        path: path.to_path_buf(),
        err,
    })?;
    let size = regular_file_size(&file);
    let mut r = BufReader::with_capacity(1 << 16, file);
    match detect(&mut r, path).map_err(|e| e.at(path))? {
        InputFormat::Ply(_) => ply::declared_vertices(&mut r, size)
            .map(Some)
            .map_err(|e| e.at(path)),
        _ => Ok(None),
    }
}

/// Reads vertices and triangles (polygons fan-triangulated) of a PLY, OFF or OBJ mesh.
/// A file without faces gives a mesh with no faces; XYZ files are refused.
pub fn read_mesh(path: &Path) -> Result<Mesh, InputError> {
    let data = read_input(path, true)?;
    if data.format == InputFormat::Xyz {
        return Err(FormatError::NoFaceSupport("XYZ").at(path));
    }
    Ok(Mesh {
        vertices: data.points,
        faces: data.faces.unwrap_or_default(),
    })
}

/// Reads a file, with faces when `want_faces`. Errors when the file holds no points.
pub fn read_input(path: &Path, want_faces: bool) -> Result<InputData, InputError> {
    let file = File::open(path).map_err(|err| InputError::Io {
        path: path.to_path_buf(),
        err,
    })?;
    let size = regular_file_size(&file);
    let mut reader = BufReader::with_capacity(READ_BUFFER, file);
    let data = read_from(&mut reader, path, want_faces, size).map_err(|f| f.at(path))?;
    if data.points.is_empty() {
        return Err(FormatError::NoPoints.at(path));
    }
    Ok(data)
}

/// The size of a regular file (what a header's counts are checked against); pipes and
/// devices have none.
fn regular_file_size(file: &File) -> Option<u64> {
    file.metadata()
        .ok()
        .filter(|m| m.is_file())
        .map(|m| m.len())
}

fn read_from<R: BufRead>(
    r: &mut R,
    path: &Path,
    want_faces: bool,
    file_bytes: Option<u64>,
) -> Result<InputData, Fail> {
    let format = detect(r, path)?;
    let mut data = InputData {
        format,
        points: Vec::new(),
        faces: None,
    };
    match format {
        InputFormat::Ply(_) => {
            let ply = ply::read_ply(r, want_faces, file_bytes)?;
            data.format = InputFormat::Ply(ply.encoding);
            data.points = ply.points;
            data.faces = ply.faces;
        }
        InputFormat::Xyz => data.points = text::read_xyz(r)?,
        InputFormat::Off | InputFormat::Obj => {
            let (points, faces) = if format == InputFormat::Off {
                text::read_off(r, want_faces)?
            } else {
                text::read_obj(r, want_faces)?
            };
            data.points = points;
            data.faces = want_faces.then_some(faces);
        }
    }
    Ok(data)
}

/// Chooses the format from the first bytes, then the extension. Does not consume input.
fn detect<R: BufRead>(r: &mut R, path: &Path) -> Result<InputFormat, Fail> {
    let head = r.fill_buf()?;
    if head.is_empty() {
        return Err(Fail::Format(FormatError::Empty));
    }
    let head = &head[..head.len().min(64)];
    if head.starts_with(b"ply\n") || head.starts_with(b"ply\r") {
        // The real encoding is known after the header; ASCII is a placeholder.
        return Ok(InputFormat::Ply(PlyEncoding::Ascii));
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "ply" => Err(Fail::Format(FormatError::NotPly)),
        "off" => Ok(InputFormat::Off),
        "obj" => Ok(InputFormat::Obj),
        "xyz" | "xyzn" | "xyzrgb" | "txt" | "pts" | "asc" | "csv" => Ok(InputFormat::Xyz),
        _ if text::looks_like_off(head) => Ok(InputFormat::Off),
        "" => Err(Fail::Format(FormatError::UnknownExtension(
            "(no extension)".into(),
        ))),
        other => Err(Fail::Format(FormatError::UnknownExtension(format!(
            ".{other}"
        )))),
    }
}

/// Appends the fan triangulation of a polygon; polygons with fewer than 3 corners are dropped.
pub(crate) fn fan_triangulate(polygon: &[u32], out: &mut Vec<[u32; 3]>) {
    if let Some((&first, rest)) = polygon.split_first() {
        for pair in rest.windows(2) {
            out.push([first, pair[0], pair[1]]);
        }
    }
}

/// Reads from bytes held in memory; `name` picks the format by extension and appears in
/// errors (an entry point for fuzzing).
pub fn read_input_from_bytes(
    bytes: &[u8],
    name: &Path,
    want_faces: bool,
) -> Result<InputData, InputError> {
    let mut r = bytes;
    let data =
        read_from(&mut r, name, want_faces, Some(bytes.len() as u64)).map_err(|f| f.at(name))?;
    if data.points.is_empty() {
        return Err(FormatError::NoPoints.at(name));
    }
    Ok(data)
}

/// [`stream_points`] over bytes held in memory; `name` picks the format by extension and
/// appears in errors (an entry point for fuzzing).
pub fn stream_points_from_bytes(
    bytes: &[u8],
    name: &Path,
    f: &mut dyn FnMut(&[[f64; 3]]),
) -> Result<u64, InputError> {
    let mut r = bytes;
    let format = detect(&mut r, name).map_err(|e| e.at(name))?;
    let n = match format {
        InputFormat::Ply(_) => ply::stream_ply_points(&mut r, f, Some(bytes.len() as u64)),
        InputFormat::Xyz => text::stream_xyz(&mut r, f),
        InputFormat::Off | InputFormat::Obj => {
            read_from(&mut r, name, false, Some(bytes.len() as u64)).map(|data| {
                for c in data.points.chunks(8192) {
                    f(c);
                }
                data.points.len() as u64
            })
        }
    }
    .map_err(|e| e.at(name))?;
    if n == 0 {
        return Err(FormatError::NoPoints.at(name));
    }
    Ok(n)
}
