//! E57 through the `e57` crate: every point set of the file (structured grids and unstructured
//! lists alike), in file order, each with its pose (rotation quaternion and translation)
//! applied by the crate's simple reader; spherical coordinates are converted to Cartesian.
//! Records without a position (`cartesianInvalidState` 2, or only a direction) are no points
//! and are skipped. The crate reads from `Read + Seek` (a page-checksummed binary section per
//! point set) and decodes a point set in packets, so a stream holds one chunk at a time.

use super::las::Seekable;
use super::{Fail, FormatError};
use e57::{CartesianCoordinate, E57Reader};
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
    /// Streams the positioned points of every point set, posed, in chunks; returns their number.
    fn stream(&mut self, f: &mut dyn FnMut(&[[f64; 3]])) -> Result<u64, Fail>;
}

impl<T: Read + Seek> PointSets for E57Reader<T> {
    fn records(&self) -> u64 {
        self.pointclouds().iter().map(|pc| pc.records).sum()
    }

    fn stream(&mut self, f: &mut dyn FnMut(&[[f64; 3]])) -> Result<u64, Fail> {
        let mut chunk = Vec::with_capacity(CHUNK);
        let mut count = 0u64;
        for pc in self.pointclouds() {
            let mut points = self.pointcloud_simple(&pc).map_err(e57_error)?;
            points.apply_pose(true);
            points.spherical_to_cartesian(true);
            // colours and intensities are not read: no conversion or normalisation work
            points.intensity_to_color(false);
            for p in points {
                if let CartesianCoordinate::Valid { x, y, z } = p.map_err(e57_error)?.cartesian {
                    chunk.push([x, y, z]);
                    if chunk.len() == CHUNK {
                        count += chunk.len() as u64;
                        f(&chunk);
                        chunk.clear();
                    }
                }
            }
        }
        count += chunk.len() as u64;
        f(&chunk);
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

/// Streams the points of every point set, posed, in chunks; returns their number.
pub(crate) fn stream<F: Read + Seek>(
    src: Seekable<F>,
    f: &mut dyn FnMut(&[[f64; 3]]),
) -> Result<u64, Fail> {
    with_reader(src, |sets| {
        checked_records(sets)?;
        sets.stream(f)
    })
}

/// Reads the points of every point set, posed.
pub(crate) fn read<F: Read + Seek>(src: Seekable<F>) -> Result<Vec<[f64; 3]>, Fail> {
    let mut points = Vec::new();
    stream(src, &mut |c| points.extend_from_slice(c))?;
    Ok(points)
}
