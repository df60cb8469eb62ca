//! LAS 1.0–1.4 and LAZ through the `las` crate (with `laz`). Coordinates are the f64 values
//! `scale * X + offset` that `las` computes; points are decoded in chunks, so a stream never
//! holds more than one chunk. The header is checked first (point count against the u32 index
//! range and, uncompressed, against the file size) so a corrupt count allocates nothing.
//! Attributes are the point format's fields under laspy's names and in the types LAS stores
//! them (u16 intensity and RGB, u8 classification and flags, f64 GPS time, the raw scan
//! angle), then the described extra bytes (`io::las_extra`).

use super::attributes::{unique_names, AttributeField, AttributeType as T};
use super::las_extra::ExtraBytes;
use super::{Fail, FormatError, PointSink};
use std::io::{BufReader, Cursor, Read, Seek, SeekFrom};

/// Points decoded per chunk.
const CHUNK: u64 = 65_536;

/// A seekable LAS source: `las` needs `Read + Seek` (LAZ reads its chunk table at the end).
pub(crate) enum Seekable<F> {
    File(F),
    Memory(Cursor<Vec<u8>>),
}

/// A buffered file whose absolute seeks stay inside its buffer when they can.
/// `BufReader::seek` always drops the buffer, and the `e57` crate seeks to every 1 KiB page
/// it reads: with a 1 MiB buffer that re-read a MiB per page (E57 reading was 0.11x pye57).
pub(crate) struct KeepBuffer<R>(pub(crate) BufReader<R>);

impl<R: Read> Read for KeepBuffer<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.0.read(buf)
    }
}

impl<R: Read + Seek> Seek for KeepBuffer<R> {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        match to {
            SeekFrom::Start(n) => {
                let here = self.0.stream_position()?;
                match i64::try_from(n).ok().zip(i64::try_from(here).ok()) {
                    Some((n, here)) => {
                        self.0.seek_relative(n - here)?;
                        self.0.stream_position()
                    }
                    None => self.0.seek(to),
                }
            }
            other => self.0.seek(other),
        }
    }

    fn stream_position(&mut self) -> std::io::Result<u64> {
        self.0.stream_position()
    }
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

/// The attribute fields of a point format, in laspy's order and with its names.
fn format_fields(format: &las::point::Format) -> Vec<AttributeField> {
    let mut names: Vec<(&str, T)> = vec![
        ("intensity", T::U16),
        ("return_number", T::U8),
        ("number_of_returns", T::U8),
    ];
    if format.is_extended {
        names.extend([
            ("synthetic", T::U8),
            ("key_point", T::U8),
            ("withheld", T::U8),
            ("overlap", T::U8),
            ("scanner_channel", T::U8),
            ("scan_direction_flag", T::U8),
            ("edge_of_flight_line", T::U8),
            ("classification", T::U8),
            ("user_data", T::U8),
            ("scan_angle", T::I16),
        ]);
    } else {
        names.extend([
            ("scan_direction_flag", T::U8),
            ("edge_of_flight_line", T::U8),
            ("classification", T::U8),
            ("synthetic", T::U8),
            ("key_point", T::U8),
            ("withheld", T::U8),
            ("scan_angle_rank", T::I8),
            ("user_data", T::U8),
        ]);
    }
    names.push(("point_source_id", T::U16));
    if format.has_gps_time {
        names.push(("gps_time", T::F64));
    }
    if format.has_color {
        names.extend([("red", T::U16), ("green", T::U16), ("blue", T::U16)]);
    }
    if format.has_nir {
        names.push(("nir", T::U16));
    }
    names
        .into_iter()
        .map(|(n, t)| AttributeField::new(n, t))
        .collect()
}

/// Every attribute field: the point format's, then the extra dimensions', made unique.
fn all_fields(format: &las::point::Format, extra: &ExtraBytes) -> Vec<AttributeField> {
    let mut fields = format_fields(format);
    fields.extend_from_slice(extra.fields());
    unique_names(&mut fields);
    fields
}

/// The attribute fields of a LAS/LAZ file, from its header and the VLRs that follow it
/// (read in order, so a stream that cannot seek will do).
pub(crate) fn fields<R: Read>(mut r: R) -> Result<Vec<AttributeField>, Fail> {
    let raw = las::raw::Header::read_from(&mut r).map_err(las_error)?;
    let format = las::point::Format::new(raw.point_data_record_format & 0x3F).map_err(las_error)?;
    let mut vlrs = Vec::new();
    for _ in 0..raw.number_of_variable_length_records {
        let vlr = las::raw::Vlr::read_from(&mut r, false).map_err(las_error)?;
        vlrs.push(las::Vlr::new(vlr));
    }
    let extra_bytes = raw.point_data_record_length.saturating_sub(format.len());
    let extra = ExtraBytes::from_vlrs(&vlrs, usize::from(extra_bytes))?;
    Ok(all_fields(&format, &extra))
}

/// Appends the attribute rows of a decoded chunk (in [`all_fields`]'s order) to `out`.
/// The flag bits are the LAS 1.4 record layout (R14, tables 7 and 15).
fn attribute_rows(data: &las::PointData, extra: &ExtraBytes, out: &mut Vec<f64>) {
    let format = *data.format();
    let standard = format_fields(&format).len();
    let width = standard + extra.fields().len();
    let start = out.len();
    let rows = data.len();
    out.resize(start + rows * width, 0.0);
    let rows_out = &mut out[start..];
    let bit = |b: u8, k: u32| f64::from((b >> k) & 1);
    let mut v: Vec<f64> = Vec::with_capacity(width);
    for (row, rec) in rows_out
        .chunks_exact_mut(width)
        .zip(data.raw_bytes().chunks_exact(data.record_len()))
    {
        let u16_at = |o: usize| f64::from(u16::from_le_bytes([rec[o], rec[o + 1]]));
        v.clear();
        v.push(u16_at(12));
        if format.is_extended {
            let (ret, flags) = (rec[14], rec[15]);
            v.extend([f64::from(ret & 15), f64::from(ret >> 4)]);
            v.extend([bit(flags, 0), bit(flags, 1), bit(flags, 2), bit(flags, 3)]);
            v.extend([f64::from((flags >> 4) & 3), bit(flags, 6), bit(flags, 7)]);
            v.extend([f64::from(rec[16]), f64::from(rec[17])]);
            v.push(f64::from(i16::from_le_bytes([rec[18], rec[19]])));
            v.push(u16_at(20));
        } else {
            let (ret, class) = (rec[14], rec[15]);
            v.extend([f64::from(ret & 7), f64::from((ret >> 3) & 7)]);
            v.extend([bit(ret, 6), bit(ret, 7), f64::from(class & 31)]);
            v.extend([bit(class, 5), bit(class, 6), bit(class, 7)]);
            v.extend([f64::from(rec[16] as i8), f64::from(rec[17])]);
            v.push(u16_at(18));
        }
        row[..v.len()].copy_from_slice(&v);
    }
    // the extra bytes end each record
    if !extra.fields().is_empty() {
        let tail = data.record_len() - usize::from(format.extra_bytes);
        for (row, rec) in rows_out
            .chunks_exact_mut(width)
            .zip(data.raw_bytes().chunks_exact(data.record_len()))
        {
            extra.values(&rec[tail..], &mut row[standard..]);
        }
    }
    // the fields whose place depends on the format: the crate's own column readers
    let mut col = standard - usize::from(format.has_nir) - 3 * usize::from(format.has_color);
    if let Some(times) = data.gps_time() {
        col -= 1;
        for (row, t) in rows_out.chunks_exact_mut(width).zip(times) {
            row[col] = t;
        }
        col += 1;
    }
    if let Some(rgb) = data.rgb() {
        for (row, (r, g, b)) in rows_out.chunks_exact_mut(width).zip(rgb) {
            row[col..col + 3].copy_from_slice(&[f64::from(r), f64::from(g), f64::from(b)]);
        }
        col += 3;
    }
    if let Some(nir) = data.nir() {
        for (row, n) in rows_out.chunks_exact_mut(width).zip(nir) {
            row[col] = f64::from(n);
        }
    }
}

fn stream_reader(
    mut reader: las::Reader,
    count: u64,
    attrs: bool,
    f: &mut PointSink<'_>,
) -> Result<(u64, Vec<AttributeField>), Fail> {
    let header = reader.header();
    let extra = match attrs {
        true => ExtraBytes::from_vlrs(
            header.vlrs(),
            usize::from(header.point_format().extra_bytes),
        )?,
        false => ExtraBytes::default(),
    };
    let fields = match attrs {
        true => all_fields(header.point_format(), &extra),
        false => Vec::new(),
    };
    let mut data = las::PointDataBuilder::new()
        .for_header(reader.header())
        .build();
    let mut chunk = Vec::with_capacity(CHUNK as usize);
    let mut values = Vec::new();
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
        values.clear();
        if attrs {
            attribute_rows(&data, &extra, &mut values);
        }
        f(&chunk, &values);
        done += n;
    }
    Ok((done, fields))
}

/// Streams the points of a LAS/LAZ source in chunks; returns their number.
pub(crate) fn stream<F>(
    src: Seekable<F>,
    file_bytes: Option<u64>,
    attrs: bool,
    f: &mut PointSink<'_>,
) -> Result<(u64, Vec<AttributeField>), Fail>
where
    F: Read + Seek + Send + Sync + 'static,
{
    let (reader, count) = match src {
        Seekable::File(r) => open(r, file_bytes)?,
        Seekable::Memory(c) => open(c, file_bytes)?,
    };
    stream_reader(reader, count, attrs, f)
}
