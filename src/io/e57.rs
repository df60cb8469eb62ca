//! E57 through the `e57` crate: every point set of the file (structured grids and unstructured
//! lists alike), in file order, each with its pose (rotation quaternion and translation)
//! applied; spherical coordinates are converted to Cartesian. Records without a position
//! (`cartesianInvalidState` 2, or only a direction) are no points and are skipped. The crate
//! reads from `Read + Seek` (a page-checksummed binary section per point set) and decodes a
//! point set in packets, so a stream holds one chunk at a time.
//!
//! The records come from the crate's raw reader, which hands on every field of a record; its
//! simple reader gives only colour, intensity, row and column. Positions are made with that
//! simple reader's formulas, in its order of operations ([`Pose`]), so they are the same bits.
//! Attributes: the fields of [`FIELDS`] that every point set has, as stored (not normalised),
//! in the type their records declare (the widest over the point sets: an integer range picks
//! uchar, ushort, int or uint, single floats float, doubles and scaled integers double), 0
//! where a point's value is marked invalid (`isColorInvalid`, `isIntensityInvalid`,
//! `isTimeStampInvalid`). The colours count only when all three are there.

use super::attributes::{AttributeField, AttributeType};
use super::las::Seekable;
use super::{Fail, FormatError, PointSink};
use e57::{E57Reader, PointCloud, Record, RecordDataType, RecordName, RecordValue};
use std::io::{Read, Seek};

/// Points handed on per chunk.
const CHUNK: usize = 65_536;

/// The first bytes of every E57 file.
pub(crate) const MAGIC: &[u8] = b"ASTM-E57";

/// The per-point fields carried as attributes: circmesh's name, the record, its invalid flag.
const FIELDS: [(&str, RecordName, Option<RecordName>); 9] = [
    (
        "red",
        RecordName::ColorRed,
        Some(RecordName::IsColorInvalid),
    ),
    (
        "green",
        RecordName::ColorGreen,
        Some(RecordName::IsColorInvalid),
    ),
    (
        "blue",
        RecordName::ColorBlue,
        Some(RecordName::IsColorInvalid),
    ),
    (
        "intensity",
        RecordName::Intensity,
        Some(RecordName::IsIntensityInvalid),
    ),
    ("row_index", RecordName::RowIndex, None),
    ("column_index", RecordName::ColumnIndex, None),
    ("return_index", RecordName::ReturnIndex, None),
    ("return_count", RecordName::ReturnCount, None),
    (
        "time_stamp",
        RecordName::TimeStamp,
        Some(RecordName::IsTimeStampInvalid),
    ),
];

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

/// The type that holds every value of a record exactly.
fn record_type(r: &Record) -> AttributeType {
    match r.data_type {
        RecordDataType::Integer { min, max } if min >= 0 && max <= 255 => AttributeType::U8,
        RecordDataType::Integer { min, max } if min >= 0 && max <= 65535 => AttributeType::U16,
        RecordDataType::Integer { min, max }
            if min >= i64::from(i32::MIN) && max <= i64::from(i32::MAX) =>
        {
            AttributeType::I32
        }
        RecordDataType::Integer { min, max } if min >= 0 && max <= i64::from(u32::MAX) => {
            AttributeType::U32
        }
        RecordDataType::Single { .. } => AttributeType::F32,
        _ => AttributeType::F64,
    }
}

fn find(pc: &PointCloud, name: &RecordName) -> Option<usize> {
    pc.prototype.iter().position(|r| &r.name == name)
}

/// The types of [`FIELDS`] common to all point sets (`None`: some set lacks it).
fn file_fields(sets: &[PointCloud]) -> Vec<AttributeField> {
    let mut common: Vec<Option<AttributeType>> = vec![None; FIELDS.len()];
    for (k, (_, name, _)) in FIELDS.iter().enumerate() {
        common[k] = sets
            .iter()
            .map(|pc| find(pc, name).map(|i| record_type(&pc.prototype[i])))
            .reduce(|a, b| a.zip(b).map(|(a, b)| a.wider(b)))
            .flatten();
    }
    // the colours: all three or none, in one type
    let colour = common[0..3]
        .iter()
        .copied()
        .reduce(|a, b| a.zip(b).map(|(a, b)| a.wider(b)))
        .flatten();
    common[0..3].fill(colour);
    FIELDS
        .iter()
        .zip(common)
        .filter_map(|((n, _, _), t)| t.map(|t| AttributeField::new(*n, t)))
        .collect()
}

/// A point set's pose as the crate's simple reader applies it: the rotation matrix from
/// the quaternion, then `R p + t`, in that reader's order of operations.
struct Pose {
    rotation: [f64; 9],
    translation: [f64; 3],
}

impl Pose {
    fn of(pc: &PointCloud) -> Pose {
        let t = pc.transform.clone().unwrap_or_default();
        let q = &t.rotation;
        Pose {
            rotation: [
                q.w * q.w + q.x * q.x - q.y * q.y - q.z * q.z,
                2.0 * (q.x * q.y + q.w * q.z),
                2.0 * (q.x * q.z - q.w * q.y),
                2.0 * (q.x * q.y - q.w * q.z),
                q.w * q.w + q.y * q.y - q.x * q.x - q.z * q.z,
                2.0 * (q.y * q.z + q.w * q.x),
                2.0 * (q.x * q.z + q.w * q.y),
                2.0 * (q.y * q.z - q.w * q.x),
                q.w * q.w + q.z * q.z - q.x * q.x - q.y * q.y,
            ],
            translation: [t.translation.x, t.translation.y, t.translation.z],
        }
    }

    fn apply(&self, [x, y, z]: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        let t = &self.translation;
        [
            r[0] * x + r[3] * y + r[6] * z + t[0],
            r[1] * x + r[4] * y + r[7] * z + t[1],
            r[2] * x + r[5] * y + r[8] * z + t[2],
        ]
    }
}

/// Where one point set keeps what a point needs, by prototype index.
struct Layout<'a> {
    proto: &'a [Record],
    cartesian: Option<[usize; 3]>,
    cartesian_state: Option<usize>,
    spherical: Option<[usize; 3]>,
    spherical_state: Option<usize>,
    /// Per wanted attribute: the value and its invalid flag.
    attributes: Vec<(usize, Option<usize>)>,
    pose: Pose,
}

impl<'a> Layout<'a> {
    fn new(pc: &'a PointCloud, wanted: &[AttributeField]) -> Layout<'a> {
        let three = |a: RecordName, b: RecordName, c: RecordName| {
            Some([find(pc, &a)?, find(pc, &b)?, find(pc, &c)?])
        };
        let attributes = wanted
            .iter()
            .filter_map(|w| FIELDS.iter().find(|(n, _, _)| *n == w.name))
            .map(|(_, name, flag)| {
                let at = find(pc, name).expect("a field every point set has");
                (at, flag.as_ref().and_then(|f| find(pc, f)))
            })
            .collect();
        Layout {
            proto: &pc.prototype,
            cartesian: three(
                RecordName::CartesianX,
                RecordName::CartesianY,
                RecordName::CartesianZ,
            ),
            cartesian_state: find(pc, &RecordName::CartesianInvalidState),
            spherical: three(
                RecordName::SphericalRange,
                RecordName::SphericalAzimuth,
                RecordName::SphericalElevation,
            ),
            spherical_state: find(pc, &RecordName::SphericalInvalidState),
            attributes,
            pose: Pose::of(pc),
        }
    }

    fn number(&self, v: &[RecordValue], i: usize) -> Result<f64, Fail> {
        v[i].to_f64(&self.proto[i].data_type).map_err(e57_error)
    }

    fn integer(&self, v: &[RecordValue], i: usize) -> Result<i64, Fail> {
        v[i].to_i64(&self.proto[i].data_type).map_err(e57_error)
    }

    /// An invalid state (0 valid, 1 direction only, 2 invalid; 0 without the field).
    fn state(&self, v: &[RecordValue], at: Option<usize>, what: &str) -> Result<i64, Fail> {
        let s = at.map_or(Ok(0), |i| self.integer(v, i))?;
        if !(0..=2).contains(&s) {
            return Err(Fail::Format(FormatError::E57(format!(
                "{what} invalid state contains invalid value: {s}"
            ))));
        }
        Ok(s)
    }

    /// The posed position of a record, `None` when it has none (the simple reader's rules:
    /// a valid Cartesian coordinate, else a valid spherical one converted).
    fn position(&self, v: &[RecordValue]) -> Result<Option<[f64; 3]>, Fail> {
        if let Some([x, y, z]) = self.cartesian {
            if self.state(v, self.cartesian_state, "Cartesian")? == 0 {
                let p = [self.number(v, x)?, self.number(v, y)?, self.number(v, z)?];
                return Ok(Some(self.pose.apply(p)));
            }
        }
        if let Some([r, a, e]) = self.spherical {
            if self.state(v, self.spherical_state, "Spherical")? == 0 {
                let (range, azimuth) = (self.number(v, r)?, self.number(v, a)?);
                let elevation = self.number(v, e)?;
                let cos_ele = f64::cos(elevation);
                let p = [
                    range * cos_ele * f64::cos(azimuth),
                    range * cos_ele * f64::sin(azimuth),
                    range * f64::sin(elevation),
                ];
                return Ok(Some(self.pose.apply(p)));
            }
        }
        Ok(None)
    }

    /// Appends the wanted attribute values of a record, 0 where its flag says invalid.
    fn attribute_values(&self, v: &[RecordValue], out: &mut Vec<f64>) -> Result<(), Fail> {
        for &(at, flag) in &self.attributes {
            let invalid = match flag {
                Some(i) => self.integer(v, i)? != 0,
                None => false,
            };
            out.push(if invalid { 0.0 } else { self.number(v, at)? });
        }
        Ok(())
    }
}

impl<T: Read + Seek> PointSets for E57Reader<T> {
    fn records(&self) -> u64 {
        self.pointclouds().iter().map(|pc| pc.records).sum()
    }

    fn fields(&self) -> Vec<AttributeField> {
        file_fields(&self.pointclouds())
    }

    fn stream(&mut self, attrs: bool, f: &mut PointSink<'_>) -> Result<u64, Fail> {
        let wanted = if attrs { self.fields() } else { Vec::new() };
        let mut chunk = Vec::with_capacity(CHUNK);
        let mut values = Vec::new();
        let mut count = 0u64;
        for pc in self.pointclouds() {
            let layout = Layout::new(&pc, &wanted);
            for record in self.pointcloud_raw(&pc).map_err(e57_error)? {
                let record = record.map_err(e57_error)?;
                let Some(p) = layout.position(&record)? else {
                    continue;
                };
                chunk.push(p);
                layout.attribute_values(&record, &mut values)?;
                if chunk.len() == CHUNK {
                    count += chunk.len() as u64;
                    f(&chunk, &values);
                    chunk.clear();
                    values.clear();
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

#[cfg(test)]
mod tests {
    use super::*;
    use e57::{CartesianCoordinate, E57Writer, Quaternion, Transform, Translation};

    fn record(name: RecordName, data_type: RecordDataType) -> Record {
        Record { name, data_type }
    }

    /// Positions made from raw records are the crate's simple reader's, bit for bit:
    /// spherical records converted, poses applied, records with only a direction or no
    /// position skipped.
    #[test]
    fn positions_are_the_simple_readers_bits() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("two.e57");
        let state = RecordDataType::Integer { min: 0, max: 2 };
        let mut w = E57Writer::from_file(&path, "file").unwrap();
        let sets = [
            [
                RecordName::SphericalRange,
                RecordName::SphericalAzimuth,
                RecordName::SphericalElevation,
                RecordName::SphericalInvalidState,
            ],
            [
                RecordName::CartesianX,
                RecordName::CartesianY,
                RecordName::CartesianZ,
                RecordName::CartesianInvalidState,
            ],
        ];
        for (k, names) in sets.into_iter().enumerate() {
            let proto = names
                .into_iter()
                .enumerate()
                .map(|(i, n)| {
                    record(
                        n,
                        if i < 3 {
                            RecordDataType::F64
                        } else {
                            state.clone()
                        },
                    )
                })
                .collect();
            let mut pc = w.add_pointcloud(&format!("set{k}"), proto).unwrap();
            pc.set_transform(Some(Transform {
                rotation: Quaternion {
                    w: 0.8,
                    x: 0.0,
                    y: 0.6 * k as f64,
                    z: 0.6 * (1 - k) as f64,
                },
                translation: Translation {
                    x: 512_345.25,
                    y: 4_123_456.5,
                    z: 100.125,
                },
            }));
            for i in 0..300 {
                let t = i as f64;
                pc.add_point(vec![
                    RecordValue::Double(3.0 + (t * 0.37).sin()),
                    RecordValue::Double(t * 0.021 - 3.0),
                    RecordValue::Double((t * 0.013).cos() - 0.5),
                    RecordValue::Integer([0, 0, 0, 1, 2][i % 5]),
                ])
                .unwrap();
            }
            pc.finalize().unwrap();
        }
        w.finalize().unwrap();
        drop(w);
        let mut simple = E57Reader::from_file(&path).unwrap();
        let mut want = Vec::new();
        for pc in simple.pointclouds() {
            for p in simple.pointcloud_simple(&pc).unwrap() {
                if let CartesianCoordinate::Valid { x, y, z } = p.unwrap().cartesian {
                    want.push([x, y, z].map(f64::to_bits));
                }
            }
        }
        let file = std::fs::File::open(&path).unwrap();
        let mut got = Vec::new();
        stream(Seekable::File(file), false, &mut |c, _| {
            got.extend(c.iter().map(|p| p.map(f64::to_bits)))
        })
        .unwrap();
        assert_eq!(want.len(), 2 * 180);
        assert_eq!(got, want);
    }
}
