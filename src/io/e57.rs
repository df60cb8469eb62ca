//! E57 through the `e57` crate: every point set of the file (structured grids and unstructured
//! lists alike), in file order, each with its pose (rotation quaternion and translation)
//! applied by the crate's simple reader; spherical coordinates are converted to Cartesian.
//! Records without a position (`cartesianInvalidState` 2, or only a direction) are no points
//! and are skipped. The crate reads from `Read + Seek` (a page-checksummed binary section per
//! point set) and decodes a point set in packets, so a stream holds one chunk at a time.
//! Attributes: colours (`red`, `green`, `blue`) and `intensity`, as stored (not normalised),
//! in the type their record declares (an integer range picks uchar, ushort or int; floats are
//! read as float); only those every point set has, 0 where a point's value is invalid.

use super::attributes::{AttributeField, AttributeType};
use super::las::Seekable;
use super::{Fail, FormatError, PointSink};
use e57::{CartesianCoordinate, E57Reader, PointCloud, Record, RecordDataType, RecordName};
use std::io::{Read, Seek};

/// Points handed on per chunk.
const CHUNK: usize = 65_536;

/// The first bytes of every E57 file.
pub(crate) const MAGIC: &[u8] = b"ASTM-E57";

fn e57_error(e: e57::Error) -> Fail {
    Fail::Format(FormatError::E57(e.to_string()))
}

fn with_reader<F, T>(
    src: Seekable<F>,
    job: impl FnOnce(&mut dyn PointSets) -> Result<T, Fail>,
) -> Result<T, Fail>
where
    F: Read + Seek,
{
    match src {
        Seekable::File(r) => job(&mut E57Reader::new(r).map_err(e57_error)?),
        Seekable::Memory(c) => job(&mut E57Reader::new(c).map_err(e57_error)?),
    }
}

/// The point sets of an opened file, whatever its byte source.
trait PointSets {
    /// Records declared by all point sets.
    fn records(&self) -> u64;
    /// The attribute fields of the file.
    fn fields(&self) -> Vec<AttributeField>;
    /// Streams the positioned points of every point set, posed, in chunks (with their
    /// attribute values when `attrs`); returns their number.
    fn stream(&mut self, attrs: bool, f: &mut PointSink<'_>) -> Result<u64, Fail>;
}

/// The type that holds every value of a record as the simple reader hands it on (an f32).
fn record_type(r: &Record) -> AttributeType {
    match r.data_type {
        RecordDataType::Integer { min, max } if min >= 0 && max <= 255 => AttributeType::U8,
        RecordDataType::Integer { min, max } if min >= 0 && max <= 65535 => AttributeType::U16,
        // f32 holds integers up to 2^24 exactly
        RecordDataType::Integer { min, max } if min >= -(1 << 24) && max <= 1 << 24 => {
            AttributeType::I32
        }
        _ => AttributeType::F32,
    }
}

/// The colour and intensity types of one point set, when it has them.
fn set_fields(pc: &PointCloud) -> (Option<AttributeType>, Option<AttributeType>) {
    let ty = |name: RecordName| {
        pc.prototype
            .iter()
            .find(|r| r.name == name)
            .map(record_type)
    };
    let colour = match (
        ty(RecordName::ColorRed),
        ty(RecordName::ColorGreen),
        ty(RecordName::ColorBlue),
    ) {
        (Some(r), Some(g), Some(b)) => Some(r.wider(g).wider(b)),
        _ => None,
    };
    (colour, ty(RecordName::Intensity))
}

/// Colour and intensity types common to all point sets.
fn file_fields(sets: &[PointCloud]) -> Vec<AttributeField> {
    let mut common: Option<(Option<AttributeType>, Option<AttributeType>)> = None;
    for pc in sets {
        let (c, i) = set_fields(pc);
        common = Some(match common {
            None => (c, i),
            Some((cc, ci)) => (
                cc.zip(c).map(|(a, b)| a.wider(b)),
                ci.zip(i).map(|(a, b)| a.wider(b)),
            ),
        });
    }
    let (colour, intensity) = common.unwrap_or((None, None));
    let mut fields = Vec::new();
    if let Some(t) = colour {
        fields.extend(["red", "green", "blue"].map(|n| AttributeField::new(n, t)));
    }
    if let Some(t) = intensity {
        fields.push(AttributeField::new("intensity", t));
    }
    fields
}

impl<T: Read + Seek> PointSets for E57Reader<T> {
    fn records(&self) -> u64 {
        self.pointclouds().iter().map(|pc| pc.records).sum()
    }

    fn fields(&self) -> Vec<AttributeField> {
        file_fields(&self.pointclouds())
    }

    fn stream(&mut self, attrs: bool, f: &mut PointSink<'_>) -> Result<u64, Fail> {
        let fields = if attrs { self.fields() } else { Vec::new() };
        let colour = fields.iter().any(|f| f.name == "red");
        let intensity = fields.iter().any(|f| f.name == "intensity");
        let mut chunk = Vec::with_capacity(CHUNK);
        let mut values = Vec::new();
        let mut count = 0u64;
        for pc in self.pointclouds() {
            let mut points = self.pointcloud_simple(&pc).map_err(e57_error)?;
            points.apply_pose(true);
            points.spherical_to_cartesian(true);
            // the values as stored, and no grey colours made up from intensities
            points.intensity_to_color(false);
            points.normalize_color(false);
            points.normalize_intensity(false);
            for p in points {
                let p = p.map_err(e57_error)?;
                if let CartesianCoordinate::Valid { x, y, z } = p.cartesian {
                    chunk.push([x, y, z]);
                    if colour {
                        let c = p
                            .color
                            .map_or([0.0; 3], |c| [c.red, c.green, c.blue].map(f64::from));
                        values.extend_from_slice(&c);
                    }
                    if intensity {
                        values.push(p.intensity.map_or(0.0, f64::from));
                    }
                    if chunk.len() == CHUNK {
                        count += chunk.len() as u64;
                        f(&chunk, &values);
                        chunk.clear();
                        values.clear();
                    }
                }
            }
        }
        count += chunk.len() as u64;
        f(&chunk, &values);
        Ok(count)
    }
}

/// Refuses a record count beyond the u32 index range before anything is decoded.
fn checked_records(sets: &dyn PointSets) -> Result<u64, Fail> {
    let count = sets.records();
    if count > u64::from(u32::MAX) {
        return Err(Fail::Format(FormatError::TooManyPoints { count }));
    }
    Ok(count)
}

/// The records all point sets declare (an upper bound of the points: invalid records are
/// skipped), from the XML section only.
pub(crate) fn declared<F: Read + Seek>(src: Seekable<F>) -> Result<u64, Fail> {
    with_reader(src, |sets| checked_records(sets))
}

/// The attribute fields of the file (from its XML section).
pub(crate) fn fields<F: Read + Seek>(src: Seekable<F>) -> Result<Vec<AttributeField>, Fail> {
    with_reader(src, |sets| Ok(sets.fields()))
}

/// Streams the points of every point set, posed, in chunks (with their attribute values when
/// `attrs`); returns their number and the fields (none unless `attrs`).
pub(crate) fn stream<F: Read + Seek>(
    src: Seekable<F>,
    attrs: bool,
    f: &mut PointSink<'_>,
) -> Result<(u64, Vec<AttributeField>), Fail> {
    with_reader(src, |sets| {
        checked_records(sets)?;
        let fields = if attrs { sets.fields() } else { Vec::new() };
        Ok((sets.stream(attrs, f)?, fields))
    })
}
