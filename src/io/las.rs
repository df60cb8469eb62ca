//! LAS 1.0–1.4 and LAZ through the `las` crate (with `laz`). Coordinates are the f64 values
//! `scale * X + offset` that `las` computes; points are decoded in chunks, so a stream never
//! holds more than one chunk. The header is checked first (point count against the u32 index
//! range and, uncompressed, against the file size) so a corrupt count allocates nothing.

use super::{Fail, FormatError};
use std::io::{Cursor, Read, Seek};

/// Points decoded per chunk.
const CHUNK: u64 = 65_536;

/// A seekable LAS source: `las` needs `Read + Seek` (LAZ reads its chunk table at the end).
pub(crate) enum LasSource<F> {
    File(F),
    Memory(Cursor<Vec<u8>>),
}

fn las_error(e: las::Error) -> Fail {
    match e {
        las::Error::Io(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            Fail::Format(FormatError::Las("data ends early (truncated file)".into()))
        }
        other => Fail::Format(FormatError::Las(other.to_string())),
    }
}

/// The point count the header declares, checked: at most the u32 index range and, for an
/// uncompressed file of known size, no more records than the file holds.
pub(crate) fn declared<R: Read>(r: R, file_bytes: Option<u64>) -> Result<u64, Fail> {
    let raw = las::raw::Header::read_from(r).map_err(las_error)?;
    let legacy = u64::from(raw.number_of_point_records);
    let count = match &raw.large_file {
        Some(large) if large.number_of_point_records != 0 => large.number_of_point_records,
        _ => legacy,
    };
    if count > u64::from(u32::MAX) {
        return Err(Fail::Format(FormatError::TooManyPoints { count }));
    }
    let compressed = raw.point_data_record_format & 0xC0 != 0;
    if let (false, Some(size)) = (compressed, file_bytes) {
        let needed = u128::from(raw.offset_to_point_data)
            + u128::from(count) * u128::from(raw.point_data_record_length);
        if needed > u128::from(size) {
            return Err(Fail::Format(FormatError::DeclaredTooLarge {
                element: "point".into(),
                count,
                needed,
                file_bytes: size,
            }));
        }
    }
    Ok(count)
}

fn open<R>(mut r: R, file_bytes: Option<u64>) -> Result<(las::Reader, u64), Fail>
where
    R: Read + Seek + Send + Sync + 'static,
{
    let start = r.stream_position()?;
    let count = declared(&mut r, file_bytes)?;
    r.seek(std::io::SeekFrom::Start(start))?;
    let reader = las::Reader::new(r).map_err(las_error)?;
    Ok((reader, count))
}

fn stream_reader(
    mut reader: las::Reader,
    count: u64,
    f: &mut dyn FnMut(&[[f64; 3]]),
) -> Result<u64, Fail> {
    let mut data = las::PointDataBuilder::new()
        .for_header(reader.header())
        .build();
    let mut chunk = Vec::with_capacity(CHUNK as usize);
    let mut done = 0u64;
    while done < count {
        let n = reader
            .fill_points(CHUNK.min(count - done), &mut data)
            .map_err(las_error)?;
        if n == 0 {
            return Err(Fail::Format(FormatError::Truncated {
                what: "points".into(),
                got: done,
                expected: count,
            }));
        }
        chunk.clear();
        chunk.extend(
            data.x()
                .zip(data.y())
                .zip(data.z())
                .map(|((x, y), z)| [x, y, z]),
        );
        f(&chunk);
        done += n;
    }
    Ok(done)
}

/// Streams the points of a LAS/LAZ source in chunks; returns their number.
pub(crate) fn stream<F>(
    src: LasSource<F>,
    file_bytes: Option<u64>,
    f: &mut dyn FnMut(&[[f64; 3]]),
) -> Result<u64, Fail>
where
    F: Read + Seek + Send + Sync + 'static,
{
    let (reader, count) = match src {
        LasSource::File(r) => open(r, file_bytes)?,
        LasSource::Memory(c) => open(c, file_bytes)?,
    };
    stream_reader(reader, count, f)
}

/// Reads every point of a LAS/LAZ source.
pub(crate) fn read<F>(src: LasSource<F>, file_bytes: Option<u64>) -> Result<Vec<[f64; 3]>, Fail>
where
    F: Read + Seek + Send + Sync + 'static,
{
    let mut points = Vec::new();
    stream(src, file_bytes, &mut |c| points.extend_from_slice(c))?;
    Ok(points)
}
