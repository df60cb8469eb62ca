//! PCD (ascii, binary, binary_compressed) through `pcd-rs`: the `x`, `y`, `z` fields, `F` of 4
//! or 8 bytes, widened to f64 (exact); ascii decimals are parsed straight to f64. The header is parsed once from the buffered bytes and
//! checked before `pcd-rs` reads the data: the point count against the file size, and a
//! compressed block's sizes against the records it must hold (so a corrupt size allocates
//! nothing large and the decoder's transposition stays in bounds). Records are streamed one
//! by one (a compressed block is decompressed whole by `pcd-rs`).

use super::attributes::{unique_names, AttributeField, AttributeType};
use super::{Fail, FormatError, PointSink};
use pcd_rs::{DataKind, DynReader, DynRecord, Field, FieldDef, PcdMeta, ValueKind};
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

/// Where one attribute value sits: the field, the element within it and its ascii column.
#[derive(Debug, Clone, Copy)]
struct Slot {
    field: usize,
    element: usize,
    column: usize,
    /// A packed colour (`rgb`/`rgba`, 4 bytes): the byte of the 32 bits, from the low end.
    packed_byte: Option<u32>,
}

/// The attributes of a PCD header: every field but x/y/z and PCL's `_` padding, a field of
/// count c as `name_0`..; a packed `rgb` (or `rgba`) of 4 bytes as uchar red, green, blue
/// (and alpha), as PCL and Open3D store colours. In ascii data a float field is the decimal
/// as spelled, read as Open3D reads it (double), so it is a double.
fn attribute_slots(defs: &[FieldDef], ascii: bool) -> (Vec<Slot>, Vec<AttributeField>) {
    let mut slots = Vec::new();
    let mut fields = Vec::new();
    let mut column = 0;
    for (i, d) in defs.iter().enumerate() {
        let count = d.count as usize;
        let name = d.name.as_str();
        let packed = matches!(name, "rgb" | "rgba")
            && count == 1
            && matches!(d.kind, ValueKind::F32 | ValueKind::U32 | ValueKind::I32);
        if packed {
            let names: &[(&str, u32)] = match name {
                "rgb" => &[("red", 2), ("green", 1), ("blue", 0)],
                _ => &[("red", 2), ("green", 1), ("blue", 0), ("alpha", 3)],
            };
            for &(n, byte) in names {
                slots.push(Slot {
                    field: i,
                    element: 0,
                    column,
                    packed_byte: Some(byte),
                });
                fields.push(AttributeField::new(n, AttributeType::U8));
            }
        } else if !matches!(name, "x" | "y" | "z" | "_") {
            let ty = match d.kind {
                ValueKind::U8 => AttributeType::U8,
                ValueKind::U16 => AttributeType::U16,
                ValueKind::U32 => AttributeType::U32,
                ValueKind::I8 => AttributeType::I8,
                ValueKind::I16 => AttributeType::I16,
                ValueKind::I32 => AttributeType::I32,
                ValueKind::F32 if !ascii => AttributeType::F32,
                // 64-bit integers have no PLY type: double (exact up to 2^53)
                ValueKind::U64 | ValueKind::I64 | ValueKind::F32 | ValueKind::F64 => {
                    AttributeType::F64
                }
            };
            for k in 0..count {
                slots.push(Slot {
                    field: i,
                    element: k,
                    column: column + k,
                    packed_byte: None,
                });
                let n = if count == 1 {
                    name.to_string()
                } else {
                    format!("{name}_{k}")
                };
                fields.push(AttributeField::new(n, ty));
            }
        }
        column += count;
    }
    unique_names(&mut fields);
    (slots, fields)
}

/// One byte of a packed colour's 32 bits.
fn packed(bits: u32, byte: u32) -> f64 {
    f64::from((bits >> (8 * byte)) & 0xFF)
}

/// An attribute value of a binary record.
fn record_value(record: &DynRecord, slot: &Slot) -> Option<f64> {
    let k = slot.element;
    let v = match record.0.get(slot.field)? {
        Field::F32(v) if slot.packed_byte.is_some() => f64::from(v.get(k)?.to_bits()),
        Field::I32(v) if slot.packed_byte.is_some() => f64::from(*v.get(k)? as u32),
        Field::I8(v) => f64::from(*v.get(k)?),
        Field::I16(v) => f64::from(*v.get(k)?),
        Field::I32(v) => f64::from(*v.get(k)?),
        Field::I64(v) => *v.get(k)? as f64,
        Field::U8(v) => f64::from(*v.get(k)?),
        Field::U16(v) => f64::from(*v.get(k)?),
        Field::U32(v) => f64::from(*v.get(k)?),
        Field::U64(v) => *v.get(k)? as f64,
        Field::F32(v) => f64::from(*v.get(k)?),
        Field::F64(v) => *v.get(k)?,
    };
    Some(match slot.packed_byte {
        Some(byte) => packed(v as u32, byte),
        None => v,
    })
}

/// An attribute value of an ascii line (a packed colour spelled as its float or integer).
fn ascii_value(tok: &str, slot: &Slot, kind: ValueKind) -> Option<f64> {
    match (slot.packed_byte, kind) {
        (Some(byte), ValueKind::F32) => Some(packed(tok.parse::<f32>().ok()?.to_bits(), byte)),
        (Some(byte), _) => Some(packed(tok.parse::<i64>().ok()? as u32, byte)),
        (None, _) => tok.parse::<f64>().ok(),
    }
}

/// The header, the indices of x/y/z in a record and the checked point count.
struct Layout {
    xyz: [usize; 3],
    /// Token columns of x/y/z in an ascii line (a field of count c takes c columns).
    columns: [usize; 3],
    ascii: bool,
    count: u64,
    /// The attributes and where their values are.
    slots: Vec<Slot>,
    fields: Vec<AttributeField>,
    kinds: Vec<ValueKind>,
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
    let (slots, fields) = attribute_slots(&meta.field_defs.fields, ascii);
    Ok(Layout {
        xyz,
        columns,
        ascii,
        count,
        slots,
        fields,
        kinds: meta.field_defs.iter().map(|d| d.kind).collect(),
    })
}

/// The attribute fields of a PCD file, from its header.
pub(crate) fn fields<R: BufRead>(
    mut r: R,
    file_bytes: Option<u64>,
) -> Result<Vec<AttributeField>, Fail> {
    Ok(layout(&mut r, file_bytes)?.fields)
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

/// Streams the points of a PCD file in chunks (with their attribute values when `attrs`);
/// returns their number and the fields (none unless `attrs`).
pub(crate) fn stream<R: BufRead>(
    mut r: R,
    file_bytes: Option<u64>,
    attrs: bool,
    f: &mut PointSink<'_>,
) -> Result<(u64, Vec<AttributeField>), Fail> {
    let mut layout = layout(&mut r, file_bytes)?;
    if !attrs {
        layout.slots.clear();
        layout.fields.clear();
    }
    let n = if layout.ascii {
        stream_ascii(r, &layout, f)?
    } else {
        stream_binary(r, &layout, f)?
    };
    Ok((n, layout.fields))
}

fn stream_binary<R: BufRead>(r: R, layout: &Layout, f: &mut PointSink<'_>) -> Result<u64, Fail> {
    let (xyz, count) = (layout.xyz, layout.count);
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
        for slot in &layout.slots {
            let v = record_value(&record, slot)
                .ok_or_else(|| bad(format!("point {done} lacks a value of its fields")))?;
            out.values.push(v);
        }
        out.push([x, y, z], f);
    }
    out.finish(count, f)
}

/// ASCII data: the decimals are parsed straight to f64 (as Open3D reads them), not through
/// the header's `F 4`, so the points are the values the text spells.
fn stream_ascii<R: BufRead>(mut r: R, layout: &Layout, f: &mut PointSink<'_>) -> Result<u64, Fail> {
    let (columns, count) = (layout.columns, layout.count);
    PcdMeta::from_reader(&mut r).map_err(pcd_error)?;
    let mut out = Batches::default();
    let mut line = String::new();
    let last = columns
        .iter()
        .copied()
        .chain(layout.slots.iter().map(|s| s.column))
        .max()
        .unwrap_or(0);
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
        for slot in &layout.slots {
            let tok = toks[slot.column];
            let v = ascii_value(tok, slot, layout.kinds[slot.field])
                .ok_or_else(|| bad(format!("point {done}: '{tok}' is not a number")))?;
            out.values.push(v);
        }
        out.push(p, f);
    }
    out.finish(count, f)
}

/// Points handed on in chunks of [`CHUNK`], counted against the header's declaration.
/// The attribute values of a point are pushed to `values` before the point itself.
#[derive(Default)]
struct Batches {
    chunk: Vec<[f64; 3]>,
    values: Vec<f64>,
    done: u64,
}

impl Batches {
    fn push(&mut self, p: [f64; 3], f: &mut PointSink<'_>) {
        self.chunk.push(p);
        self.done += 1;
        if self.chunk.len() == CHUNK {
            f(&self.chunk, &self.values);
            self.chunk.clear();
            self.values.clear();
        }
    }

    /// Hands on the last chunk; a file with fewer points than declared is truncated.
    fn finish(self, count: u64, f: &mut PointSink<'_>) -> Result<u64, Fail> {
        if !self.chunk.is_empty() {
            f(&self.chunk, &self.values);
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
