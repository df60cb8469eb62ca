//! PCD (ascii, binary, binary_compressed) through `pcd-rs`: the `x`, `y`, `z` fields, `F` of 4
//! or 8 bytes, widened to f64 (exact); ascii decimals are parsed straight to f64. The header is parsed once from the buffered bytes and
//! checked before `pcd-rs` reads the data: the point count against the file size, and a
//! compressed block's sizes against the records it must hold (so a corrupt size allocates
//! nothing large and the decoder's transposition stays in bounds). Records are streamed one
//! by one (a compressed block is decompressed whole by `pcd-rs`).

use super::{Fail, FormatError};
use pcd_rs::{DataKind, DynReader, DynRecord, Field, PcdMeta, ValueKind};
use std::io::BufRead;

const CHUNK: usize = 8192;

fn pcd_error(e: pcd_rs::Error) -> Fail {
    match e {
        // a gzip decoder failure (or a read error) stays what it is
        pcd_rs::Error::IoError(io) if io.kind() != std::io::ErrorKind::UnexpectedEof => {
            Fail::from(io)
        }
        pcd_rs::Error::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            Fail::Format(FormatError::Pcd("data ends early (truncated file)".into()))
        }
        other => Fail::Format(FormatError::Pcd(other.to_string())),
    }
}

fn bad(msg: impl Into<String>) -> Fail {
    Fail::Format(FormatError::Pcd(msg.into()))
}

/// Whether the first bytes look like a PCD header (comments, then `VERSION` or `FIELDS`).
pub(crate) fn looks_like_pcd(head: &[u8]) -> bool {
    let text = String::from_utf8_lossy(head);
    for line in text.lines() {
        let line = line.trim_start();
        if line.starts_with("# .PCD") {
            return true;
        }
        if line.starts_with('#') || line.is_empty() {
            continue;
        }
        return line.starts_with("VERSION ") || line.starts_with("FIELDS ");
    }
    false
}

/// The header, the indices of x/y/z in a record and the checked point count.
struct Layout {
    xyz: [usize; 3],
    /// Token columns of x/y/z in an ascii line (a field of count c takes c columns).
    columns: [usize; 3],
    ascii: bool,
    count: u64,
}

/// Parses and checks the header from the bytes `r` has buffered (it consumes nothing).
fn layout<R: BufRead>(r: &mut R, file_bytes: Option<u64>) -> Result<Layout, Fail> {
    let buf = r.fill_buf()?;
    let mut rest: &[u8] = buf;
    let meta = PcdMeta::from_reader(&mut rest).map_err(pcd_error)?;
    let header_len = (buf.len() - rest.len()) as u64;
    let mut xyz = [0usize; 3];
    for (slot, name) in xyz.iter_mut().zip(["x", "y", "z"]) {
        let (i, def) = meta
            .field_defs
            .iter()
            .enumerate()
            .find(|(_, d)| d.name == name)
            .ok_or_else(|| bad(format!("no '{name}' field")))?;
        if !matches!(def.kind, ValueKind::F32 | ValueKind::F64) || def.count != 1 {
            return Err(bad(format!(
                "field '{name}' is {:?} x {}; expected one F 4 or F 8",
                def.kind, def.count
            )));
        }
        *slot = i;
    }
    let mut columns = [0usize; 3];
    for (c, &i) in columns.iter_mut().zip(&xyz) {
        *c = meta
            .field_defs
            .iter()
            .take(i)
            .map(|d| d.count as usize)
            .sum();
    }
    let ascii = meta.data == DataKind::Ascii;
    let count = meta.num_points;
    if count > u64::from(u32::MAX) {
        return Err(Fail::Format(FormatError::TooManyPoints { count }));
    }
    let record: u128 = meta
        .field_defs
        .iter()
        .map(|d| d.kind.byte_size() as u128 * u128::from(d.count))
        .sum();
    let needed = u128::from(count) * record;
    let at_least = match meta.data {
        DataKind::Binary => Some(u128::from(header_len) + needed),
        // a value and a separator per field
        DataKind::Ascii => {
            Some(u128::from(header_len) + u128::from(count) * 2 * meta.field_defs.len() as u128)
        }
        DataKind::BinaryCompressed => {
            let sizes = rest.get(..8).ok_or_else(|| {
                bad("binary_compressed data ends before its sizes (truncated file)")
            })?;
            let compressed = u32::from_le_bytes(sizes[..4].try_into().unwrap());
            let uncompressed = u32::from_le_bytes(sizes[4..].try_into().unwrap());
            if u128::from(uncompressed) != needed {
                return Err(bad(format!(
                    "binary_compressed block holds {uncompressed} bytes, but {count} records \
                     need {needed}"
                )));
            }
            // LZF expands at most ~88 times (3 bytes for a 264-byte match)
            if u128::from(uncompressed) > 100 * u128::from(compressed) + 1024 {
                return Err(bad(format!(
                    "binary_compressed block of {compressed} bytes cannot hold {uncompressed}"
                )));
            }
            Some(u128::from(header_len) + 8 + u128::from(compressed))
        }
    };
    if let (Some(needed), Some(size)) = (at_least, file_bytes) {
        if needed > u128::from(size) {
            return Err(Fail::Format(FormatError::DeclaredTooLarge {
                element: "point".into(),
                count,
                needed,
                file_bytes: size,
            }));
        }
    }
    Ok(Layout {
        xyz,
        columns,
        ascii,
        count,
    })
}

fn coord(record: &DynRecord, i: usize) -> Option<f64> {
    match record.0.get(i)? {
        Field::F32(v) => v.first().map(|&x| f64::from(x)),
        Field::F64(v) => v.first().copied(),
        _ => None,
    }
}

/// The point count the header declares (checked as when reading).
pub(crate) fn declared<R: BufRead>(mut r: R, file_bytes: Option<u64>) -> Result<u64, Fail> {
    Ok(layout(&mut r, file_bytes)?.count)
}

/// Streams the points of a PCD file in chunks; returns their number.
pub(crate) fn stream<R: BufRead>(
    mut r: R,
    file_bytes: Option<u64>,
    f: &mut dyn FnMut(&[[f64; 3]]),
) -> Result<u64, Fail> {
    let Layout {
        xyz,
        columns,
        ascii,
        count,
    } = layout(&mut r, file_bytes)?;
    if ascii {
        return stream_ascii(r, columns, count, f);
    }
    let reader = DynReader::from_reader(r).map_err(pcd_error)?;
    let mut out = Batches::default();
    for record in reader {
        let done = out.done;
        let record = record.map_err(|e| match pcd_error(e) {
            Fail::Format(FormatError::Pcd(msg)) => bad(format!("point {done}: {msg}")),
            other => other,
        })?;
        let p = [
            coord(&record, xyz[0]),
            coord(&record, xyz[1]),
            coord(&record, xyz[2]),
        ];
        let [Some(x), Some(y), Some(z)] = p else {
            return Err(bad(format!("point {done} has no x/y/z values")));
        };
        out.push([x, y, z], f);
    }
    out.finish(count, f)
}

/// ASCII data: the decimals are parsed straight to f64 (as Open3D reads them), not through
/// the header's `F 4`, so the points are the values the text spells.
fn stream_ascii<R: BufRead>(
    mut r: R,
    columns: [usize; 3],
    count: u64,
    f: &mut dyn FnMut(&[[f64; 3]]),
) -> Result<u64, Fail> {
    PcdMeta::from_reader(&mut r).map_err(pcd_error)?;
    let mut out = Batches::default();
    let mut line = String::new();
    let last = columns.iter().copied().max().unwrap_or(0);
    while out.done < count {
        let done = out.done;
        line.clear();
        if r.read_line(&mut line)? == 0 {
            break;
        }
        let toks: Vec<&str> = line.split_ascii_whitespace().collect();
        if toks.is_empty() {
            continue;
        }
        if toks.len() <= last {
            return Err(bad(format!(
                "point {done}: {} values, x/y/z need {}",
                toks.len(),
                last + 1
            )));
        }
        let mut p = [0.0; 3];
        for (v, &c) in p.iter_mut().zip(&columns) {
            *v = toks[c]
                .parse::<f64>()
                .map_err(|_| bad(format!("point {done}: '{}' is not a number", toks[c])))?;
        }
        out.push(p, f);
    }
    out.finish(count, f)
}

/// Points handed on in chunks of [`CHUNK`], counted against the header's declaration.
#[derive(Default)]
struct Batches {
    chunk: Vec<[f64; 3]>,
    done: u64,
}

impl Batches {
    fn push(&mut self, p: [f64; 3], f: &mut dyn FnMut(&[[f64; 3]])) {
        self.chunk.push(p);
        self.done += 1;
        if self.chunk.len() == CHUNK {
            f(&self.chunk);
            self.chunk.clear();
        }
    }

    /// Hands on the last chunk; a file with fewer points than declared is truncated.
    fn finish(self, count: u64, f: &mut dyn FnMut(&[[f64; 3]])) -> Result<u64, Fail> {
        if !self.chunk.is_empty() {
            f(&self.chunk);
        }
        if self.done != count {
            return Err(Fail::Format(FormatError::Truncated {
                what: "points".into(),
                got: self.done,
                expected: count,
            }));
        }
        Ok(self.done)
    }
}

/// Reads every point of a PCD file.
pub(crate) fn read<R: BufRead>(r: R, file_bytes: Option<u64>) -> Result<Vec<[f64; 3]>, Fail> {
    let mut points = Vec::new();
    stream(r, file_bytes, &mut |c| points.extend_from_slice(c))?;
    Ok(points)
}
