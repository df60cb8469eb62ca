//! Readers and writers. Input format is chosen from the content first (gzip magic, then PLY
//! magic, LAS's `LASF`, a PCD header, the OFF keyword) and then from the extension (of the name
//! without `.gz` inside gzip); every failure becomes one [`InputError`] / [`OutputError`] line.

pub mod atomic;
mod attributes;
mod columns;
mod e57;
mod error;
mod exact;
mod gz;
mod info;
mod las;
mod las_extra;
mod output_path;
mod pcd;
mod ply;
mod ply_header;
mod stdin;
mod stl;
mod text;
mod tokens;
mod write;

pub use attributes::{
    colour_fields, project, AttributeField, AttributeSelection, AttributeType, Attributes,
    OutputAttributes, UnknownAttributes,
};
pub use error::{FormatError, InputError, OutputError};
pub use exact::{exact_in_f32, needs_double, rounded_in_f32};
pub use info::{info, FileInfo};
pub use output_path::{check_output_is_not_input, check_output_path};
pub use ply_header::Encoding as PlyEncoding;
pub use stdin::{spill_stdin, StdinFile, STDIN_FORMATS};
pub use write::{
    encode_mesh, write_mesh, write_mesh_as, write_mesh_file, write_mesh_with, MeshEncoder,
    MeshFormat, MeshLayout, TileFace, OUTPUT_COMMENT,
};

use crate::cloud::PointCloud;
use crate::mesh::Mesh;
use std::fmt;
use std::fs::File;
use std::io::{BufRead, BufReader, Cursor, Read, Seek};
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
        if let Some(gz) = e.get_ref().and_then(|i| i.downcast_ref::<gz::GzCorrupt>()) {
            Fail::Format(FormatError::Gzip(gz.0.clone()))
        } else if e.kind() == std::io::ErrorKind::InvalidData {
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
    /// Point columns: XYZ, CSV, TXT (header lines may name the columns).
    Xyz,
    /// Leica PTS: point columns after each scan's count line.
    Pts,
    Off,
    Obj,
    /// LAS 1.0–1.4 or LAZ.
    Las,
    /// PCD (ascii, binary or binary_compressed).
    Pcd,
    /// E57 (every point set, posed).
    E57,
}

impl fmt::Display for InputFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InputFormat::Ply(e) => write!(f, "PLY ({})", e.name()),
            InputFormat::Xyz => write!(f, "XYZ text"),
            InputFormat::Pts => write!(f, "Leica PTS"),
            InputFormat::Off => write!(f, "OFF"),
            InputFormat::Obj => write!(f, "OBJ"),
            InputFormat::Las => write!(f, "LAS/LAZ"),
            InputFormat::Pcd => write!(f, "PCD"),
            InputFormat::E57 => write!(f, "E57"),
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
    /// The points' attributes when requested (no fields otherwise, and for OFF/OBJ).
    pub attributes: Attributes,
}

/// A chunk of points and, when attributes were asked for, their values row-major (one row
/// of the input's [`attribute_fields`] per point; empty otherwise).
pub type PointSink<'a> = dyn FnMut(&[[f64; 3]], &[f64]) + 'a;

/// Reads the points of any supported input (PLY, XYZ, OFF, OBJ, LAS/LAZ, PCD, any of them
/// gzip-compressed); faces are not read.
pub fn read_points(path: &Path) -> Result<PointCloud, InputError> {
    let data = read_input(path, false)?;
    Ok(PointCloud {
        points: data.points,
    })
}

/// [`read_points`] with every attribute of the points ([`attribute_fields`]).
pub fn read_points_with_attributes(path: &Path) -> Result<(PointCloud, Attributes), InputError> {
    let data = read_job(
        path,
        Job::Read {
            want_faces: false,
            attrs: true,
        },
    )?;
    Ok((
        PointCloud {
            points: data.points,
        },
        data.attributes,
    ))
}

/// Reads the cloud whole with the `chosen` attributes (of the input's `fields`, as read from
/// its header before), or positions only when none are chosen.
pub fn read_points_chosen(
    input: &Path,
    fields: &[AttributeField],
    chosen: &OutputAttributes,
) -> Result<(PointCloud, Attributes), InputError> {
    if chosen.pick.is_empty() {
        return Ok((read_points(input)?, Attributes::default()));
    }
    let (cloud, all) = read_points_with_attributes(input)?;
    if all.fields != fields {
        // the header read before names other attributes: the file was replaced meanwhile
        let n = cloud.points.len() as u64;
        return Err(InputError::Changed {
            path: input.to_path_buf(),
            before: n,
            after: n,
        });
    }
    // all of them in the input's order (the default): no second copy
    if chosen.pick.iter().copied().eq(0..all.fields.len()) {
        return Ok((cloud, all));
    }
    Ok((cloud, all.select(&chosen.pick)))
}

/// The per-point attributes an input holds, in the order its readers give their values,
/// read from the header (the first lines of a text file) without touching the body.
pub fn attribute_fields(path: &Path) -> Result<Vec<AttributeField>, InputError> {
    let (r, size) = open(path)?;
    match dispatch(r, path, size, Job::Fields, seekable_file) {
        Ok(Outcome::Fields(f)) => Ok(f),
        Ok(_) => unreachable!("a fields job names fields"),
        Err(e) => Err(e.at(path)),
    }
}

/// [`stream_points`] with each chunk's attribute values, row-major in the order of
/// [`attribute_fields`]; memory stays at one chunk.
pub fn stream_points_with_attributes(
    path: &Path,
    f: &mut PointSink<'_>,
) -> Result<u64, InputError> {
    stream_job(path, f, true)
}

/// Streams the points of an input file to `f` in chunks of a few thousand, in file order,
/// without holding the cloud in memory (PLY, XYZ, LAS/LAZ, PCD, and those gzip-compressed,
/// except LAS/LAZ in gzip, which is decompressed to memory first; OFF and OBJ are read whole,
/// then chunked). Returns the number of points. Errors as [`read_points`].
pub fn stream_points(path: &Path, f: &mut dyn FnMut(&[[f64; 3]])) -> Result<u64, InputError> {
    stream_job(path, &mut |c, _| f(c), false)
}

fn stream_job(path: &Path, f: &mut PointSink<'_>, attrs: bool) -> Result<u64, InputError> {
    let (r, size) = open(path)?;
    let n = match dispatch(r, path, size, Job::Stream { f, attrs }, seekable_file) {
        Ok(Outcome::Streamed(n)) => n,
        Ok(_) => unreachable!("a stream job streams"),
        Err(e) => return Err(e.at(path)),
    };
    if n == 0 {
        return Err(FormatError::NoPoints.at(path));
    }
    Ok(n)
}

/// The number of points a PLY, LAS/LAZ or PCD header declares (checked against the file's
/// size where the encoding allows), read without touching the body; `None` for the text
/// formats, whose size is known only by reading them.
pub fn declared_points(path: &Path) -> Result<Option<u64>, InputError> {
    let (r, size) = open(path)?;
    match dispatch(r, path, size, Job::Declared, seekable_file) {
        Ok(Outcome::Declared(n)) => Ok(n),
        Ok(_) => unreachable!("a declared job declares"),
        Err(e) => Err(e.at(path)),
    }
}

/// Reads vertices and triangles (polygons fan-triangulated) of a PLY, OFF or OBJ mesh.
/// A file without faces gives a mesh with no faces; XYZ files are refused.
pub fn read_mesh(path: &Path) -> Result<Mesh, InputError> {
    let data = read_input(path, true)?;
    if matches!(data.format, InputFormat::Xyz | InputFormat::Pts) {
        return Err(FormatError::NoFaceSupport("XYZ").at(path));
    }
    Ok(Mesh {
        vertices: data.points,
        faces: data.faces.unwrap_or_default(),
    })
}

/// Reads a file, with faces when `want_faces`. Errors when the file holds no points.
pub fn read_input(path: &Path, want_faces: bool) -> Result<InputData, InputError> {
    read_job(
        path,
        Job::Read {
            want_faces,
            attrs: false,
        },
    )
}

fn read_job(path: &Path, job: Job<'_>) -> Result<InputData, InputError> {
    let (r, size) = open(path)?;
    let data = match dispatch(r, path, size, job, seekable_file) {
        Ok(Outcome::Data(data)) => data,
        Ok(_) => unreachable!("a read job reads"),
        Err(e) => return Err(e.at(path)),
    };
    if data.points.is_empty() {
        return Err(FormatError::NoPoints.at(path));
    }
    Ok(data)
}

fn open(path: &Path) -> Result<(BufReader<File>, Option<u64>), InputError> {
    let file = File::open(path).map_err(|err| InputError::Io {
        path: path.to_path_buf(),
        err,
    })?;
    let size = regular_file_size(&file);
    Ok((BufReader::with_capacity(READ_BUFFER, file), size))
}

/// The size of a regular file (what a header's counts are checked against); pipes and
/// devices have none.
fn regular_file_size(file: &File) -> Option<u64> {
    file.metadata()
        .ok()
        .filter(|m| m.is_file())
        .map(|m| m.len())
}

/// What to do with an opened input.
enum Job<'a> {
    /// Chunks to `f`, with attribute values when `attrs`.
    Stream {
        f: &'a mut PointSink<'a>,
        attrs: bool,
    },
    Read {
        want_faces: bool,
        attrs: bool,
    },
    Declared,
    /// The attribute fields, from the header.
    Fields,
}

enum Outcome {
    Streamed(u64),
    Data(InputData),
    Declared(Option<u64>),
    Fields(Vec<AttributeField>),
}

fn seekable_file(r: BufReader<File>) -> Result<las::Seekable<las::KeepBuffer<File>>, Fail> {
    Ok(las::Seekable::File(las::KeepBuffer(r)))
}

/// LAS/LAZ from a reader that cannot seek (gzip, bytes): decompressed to memory.
fn seekable_in_memory<R: Read>(mut r: R) -> Result<las::Seekable<Cursor<Vec<u8>>>, Fail> {
    let mut bytes = Vec::new();
    r.read_to_end(&mut bytes)?;
    Ok(las::Seekable::Memory(Cursor::new(bytes)))
}

/// Runs `job` on an input: a gzip stream is decompressed on the fly and its format chosen
/// from its content and the name without `.gz`; otherwise the format is chosen from the
/// content and `name`. `to_seekable` turns the (unconsumed) reader into a seekable LAS source.
fn dispatch<R, F>(
    mut r: R,
    name: &Path,
    size: Option<u64>,
    job: Job<'_>,
    to_seekable: impl FnOnce(R) -> Result<las::Seekable<F>, Fail>,
) -> Result<Outcome, Fail>
where
    R: BufRead,
    F: Read + Seek + Send + Sync + 'static,
{
    if r.fill_buf()?.starts_with(&GZIP_MAGIC) {
        let inner = BufReader::with_capacity(READ_BUFFER, gz::GzRead::new(r));
        let inner_name = gz::inner_name(name);
        return run(inner, &inner_name, None, job, seekable_in_memory);
    }
    run(r, name, size, job, to_seekable)
}

fn run<R, F>(
    mut r: R,
    name: &Path,
    size: Option<u64>,
    job: Job<'_>,
    to_seekable: impl FnOnce(R) -> Result<las::Seekable<F>, Fail>,
) -> Result<Outcome, Fail>
where
    R: BufRead,
    F: Read + Seek + Send + Sync + 'static,
{
    let format = detect(&mut r, name)?;
    let columns = columns::Columns::for_name(format == InputFormat::Pts, name);
    match job {
        Job::Declared => Ok(Outcome::Declared(match format {
            InputFormat::Ply(_) => Some(ply::declared_vertices(&mut r, size)?),
            InputFormat::Las => Some(las::declared(&mut r, size)?),
            InputFormat::Pcd => Some(pcd::declared(&mut r, size)?),
            InputFormat::E57 => Some(e57::declared(to_seekable(r)?)?),
            _ => None,
        })),
        Job::Fields => Ok(Outcome::Fields(match format {
            InputFormat::Ply(_) => ply::fields(&mut r)?,
            InputFormat::Xyz | InputFormat::Pts => columns.fields(&mut r)?,
            InputFormat::Las => las::fields(&mut r)?,
            InputFormat::Pcd => pcd::fields(&mut r, size)?,
            InputFormat::E57 => e57::fields(to_seekable(r)?)?,
            InputFormat::Obj => text::obj_fields(&mut r)?,
            InputFormat::Off => Vec::new(),
        })),
        Job::Stream { f, attrs } => Ok(Outcome::Streamed(
            stream_detected(r, format, size, attrs, columns, to_seekable, f)?.0,
        )),
        Job::Read { want_faces, attrs } => Ok(Outcome::Data(match format {
            InputFormat::Ply(_) | InputFormat::Off | InputFormat::Obj => {
                read_detected(r, format, want_faces, attrs, size)?
            }
            // the point formats hold no faces: their stream, collected
            _ => {
                let mut data = InputData {
                    format,
                    points: Vec::new(),
                    faces: None,
                    attributes: Attributes::default(),
                };
                let mut values = Vec::new();
                let (_, fields) =
                    stream_detected(r, format, size, attrs, columns, to_seekable, &mut |c, v| {
                        data.points.extend_from_slice(c);
                        values.extend_from_slice(v);
                    })?;
                data.attributes = Attributes { fields, values };
                data
            }
        })),
    }
}

/// Streams the points (and, when `attrs`, their attribute values); returns their number and
/// the attribute fields (none unless `attrs`).
fn stream_detected<R, F>(
    mut r: R,
    format: InputFormat,
    size: Option<u64>,
    attrs: bool,
    columns: columns::Columns,
    to_seekable: impl FnOnce(R) -> Result<las::Seekable<F>, Fail>,
    f: &mut PointSink<'_>,
) -> Result<(u64, Vec<AttributeField>), Fail>
where
    R: BufRead,
    F: Read + Seek + Send + Sync + 'static,
{
    Ok(match format {
        InputFormat::Ply(_) => ply::stream_ply_points(&mut r, attrs, f, size)?,
        InputFormat::Xyz | InputFormat::Pts => columns.stream(&mut r, attrs, f)?,
        InputFormat::Las => las::stream(to_seekable(r)?, size, attrs, f)?,
        InputFormat::Pcd => pcd::stream(&mut r, size, attrs, f)?,
        InputFormat::E57 => e57::stream(to_seekable(r)?, attrs, f)?,
        InputFormat::Off | InputFormat::Obj => {
            let data = read_detected(r, format, false, attrs, size)?;
            let width = data.attributes.fields.len();
            for (k, c) in data.points.chunks(8192).enumerate() {
                let values = match width {
                    0 => &[][..],
                    w => &data.attributes.values[k * 8192 * w..(k * 8192 + c.len()) * w],
                };
                f(c, values);
            }
            (data.points.len() as u64, data.attributes.fields)
        }
    })
}

/// Reads the formats that may hold faces (PLY, OFF, OBJ); PLY and OBJ have attributes.
fn read_detected<R: BufRead>(
    mut r: R,
    format: InputFormat,
    want_faces: bool,
    attrs: bool,
    file_bytes: Option<u64>,
) -> Result<InputData, Fail> {
    let mut data = InputData {
        format,
        points: Vec::new(),
        faces: None,
        attributes: Attributes::default(),
    };
    match format {
        InputFormat::Ply(_) => {
            let ply = ply::read_ply(&mut r, want_faces, attrs, file_bytes)?;
            data.format = InputFormat::Ply(ply.encoding);
            data.points = ply.points;
            data.faces = ply.faces;
            data.attributes = ply.attributes;
        }
        InputFormat::Off => {
            let (points, faces) = text::read_off(&mut r, want_faces)?;
            data.points = points;
            data.faces = want_faces.then_some(faces);
        }
        InputFormat::Obj => {
            let mut obj = text::read_obj(&mut r, want_faces, attrs)?;
            data.attributes = obj.attributes();
            data.points = obj.points;
            data.faces = want_faces.then_some(obj.faces);
        }
        _ => unreachable!("point formats are read through their stream"),
    }
    Ok(data)
}

const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// Chooses the format from the first bytes, then the extension. Does not consume input.
fn detect<R: BufRead>(r: &mut R, path: &Path) -> Result<InputFormat, Fail> {
    let head = r.fill_buf()?;
    if head.is_empty() {
        return Err(Fail::Format(FormatError::Empty));
    }
    let pcd_head = &head[..head.len().min(4096)];
    if pcd::looks_like_pcd(pcd_head) {
        return Ok(InputFormat::Pcd);
    }
    let head = &head[..head.len().min(64)];
    if head.starts_with(b"ply\n") || head.starts_with(b"ply\r") {
        // The real encoding is known after the header; ASCII is a placeholder.
        return Ok(InputFormat::Ply(PlyEncoding::Ascii));
    }
    if head.starts_with(b"LASF") {
        return Ok(InputFormat::Las);
    }
    if head.starts_with(e57::MAGIC) {
        return Ok(InputFormat::E57);
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "ply" => Err(Fail::Format(FormatError::NotPly)),
        "las" | "laz" => Err(Fail::Format(FormatError::Las(
            "not a LAS/LAZ file (it does not start with 'LASF')".into(),
        ))),
        "pcd" => Ok(InputFormat::Pcd),
        "e57" => Err(Fail::Format(FormatError::E57(
            "not an E57 file (it does not start with 'ASTM-E57')".into(),
        ))),
        "off" => Ok(InputFormat::Off),
        "obj" => Ok(InputFormat::Obj),
        "xyz" | "xyzn" | "xyzrgb" | "txt" | "asc" | "csv" => Ok(InputFormat::Xyz),
        "pts" => Ok(InputFormat::Pts),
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
    let size = Some(bytes.len() as u64);
    let job = Job::Read {
        want_faces,
        attrs: true,
    };
    let data = match dispatch(bytes, name, size, job, seekable_in_memory) {
        Ok(Outcome::Data(data)) => data,
        Ok(_) => unreachable!("a read job reads"),
        Err(e) => return Err(e.at(name)),
    };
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
    let size = Some(bytes.len() as u64);
    let job = Job::Stream {
        f: &mut |c, _| f(c),
        attrs: true,
    };
    let n = match dispatch(bytes, name, size, job, seekable_in_memory) {
        Ok(Outcome::Streamed(n)) => n,
        Ok(_) => unreachable!("a stream job streams"),
        Err(e) => return Err(e.at(name)),
    };
    if n == 0 {
        return Err(FormatError::NoPoints.at(name));
    }
    Ok(n)
}
