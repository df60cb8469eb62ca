//! LAS/LAZ extra bytes: the LAS 1.4 Extra Bytes VLR (user id `LASF_Spec`, record id 4) holds
//! one 192-byte descriptor per extra dimension (R15, table 24), describing the bytes `las`
//! hands on after each record's standard fields. `las` 0.11 gives the VLR's data and the
//! record bytes but parses no descriptor, so only the descriptor is read here.
//!
//! Each dimension becomes attributes under its name, read as laspy reads it: a dimension
//! whose options set a scale or an offset is the double `raw * scale + offset` (the missing
//! one 1 or 0, as laspy), any other keeps its stored type (64-bit integers become double:
//! PLY has none, and values beyond 2^53 round). An array dimension (types 11-30, two or three
//! values) gives `NAME_0`, `NAME_1`, ...; an undocumented one (type 0, `options` bytes) gives
//! one uchar per byte, as laspy's `u1` array. `no_data`, `min` and `max` do not change the
//! values. Bytes no descriptor covers are not read (laspy calls them `ExtraBytes`).

use super::attributes::{AttributeField, AttributeType as T};
use super::{Fail, FormatError};

/// The size of one descriptor.
const DESCRIPTOR: usize = 192;
/// Options bits: a scale, an offset (R15, table 25).
const SCALE_BIT: u8 = 1 << 3;
const OFFSET_BIT: u8 = 1 << 4;

/// How one stored value is decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stored {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    U64,
    I64,
    F32,
    F64,
}

impl Stored {
    /// The base types of data types 1-10 (and, repeated, 11-20 and 21-30).
    fn of(code: u8) -> Stored {
        use Stored::*;
        [U8, I8, U16, I16, U32, I32, U64, I64, F32, F64][usize::from((code - 1) % 10)]
    }

    fn size(self) -> usize {
        use Stored::*;
        match self {
            U8 | I8 => 1,
            U16 | I16 => 2,
            U32 | I32 | F32 => 4,
            U64 | I64 | F64 => 8,
        }
    }

    fn attribute_type(self) -> T {
        use Stored::*;
        match self {
            U8 => T::U8,
            I8 => T::I8,
            U16 => T::U16,
            I16 => T::I16,
            U32 => T::U32,
            I32 => T::I32,
            F32 => T::F32,
            U64 | I64 | F64 => T::F64,
        }
    }

    /// The value stored at the start of `b` (at least `size()` bytes).
    fn read(self, b: &[u8]) -> f64 {
        use Stored::*;
        let eight = || -> [u8; 8] { b[..8].try_into().expect("8 bytes") };
        match self {
            U8 => f64::from(b[0]),
            I8 => f64::from(b[0] as i8),
            U16 => f64::from(u16::from_le_bytes([b[0], b[1]])),
            I16 => f64::from(i16::from_le_bytes([b[0], b[1]])),
            U32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            I32 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            U64 => u64::from_le_bytes(eight()) as f64,
            I64 => i64::from_le_bytes(eight()) as f64,
            F64 => f64::from_le_bytes(eight()),
        }
    }
}

/// One value of a dimension: where it sits among the extra bytes and how it is decoded.
#[derive(Debug, Clone, PartialEq)]
struct Element {
    at: usize,
    stored: Stored,
    /// `Some((scale, offset))` when the descriptor sets either.
    scaled: Option<(f64, f64)>,
}

/// The described extra dimensions of a file's points, one attribute per element.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct ExtraBytes {
    elements: Vec<Element>,
    fields: Vec<AttributeField>,
}

fn bad(what: String) -> Fail {
    Fail::Format(FormatError::Las(format!("Extra Bytes VLR: {what}")))
}

fn f64_at(d: &[u8], at: usize) -> f64 {
    f64::from_le_bytes(d[at..at + 8].try_into().expect("8 bytes"))
}

impl ExtraBytes {
    /// Reads the descriptors of the first Extra Bytes VLR among `vlrs`, for points with
    /// `extra_bytes` bytes after their standard fields. Descriptors that need more bytes
    /// than the points have, a length that is not a whole number of descriptors, or a data
    /// type beyond 30 are errors (as in laspy).
    pub(crate) fn from_vlrs<'a>(
        vlrs: impl IntoIterator<Item = &'a las::Vlr>,
        extra_bytes: usize,
    ) -> Result<ExtraBytes, Fail> {
        let Some(vlr) = vlrs
            .into_iter()
            .find(|v| v.user_id == "LASF_Spec" && v.record_id == 4)
        else {
            return Ok(ExtraBytes::default());
        };
        if vlr.data.len() % DESCRIPTOR != 0 {
            return Err(bad(format!(
                "{} bytes are no whole number of {DESCRIPTOR}-byte descriptors",
                vlr.data.len()
            )));
        }
        let mut out = ExtraBytes::default();
        let mut at = 0usize;
        for d in vlr.data.chunks_exact(DESCRIPTOR) {
            let (code, options) = (d[2], d[3]);
            let raw_name = &d[4..36];
            let end = raw_name.iter().position(|&b| b == 0).unwrap_or(32);
            let name = String::from_utf8_lossy(&raw_name[..end]).into_owned();
            let (stored, count, scaled) = match code {
                0 => (Stored::U8, usize::from(options), false),
                1..=30 => {
                    let count = usize::from((code - 1) / 10 + 1);
                    let scaled = options & (SCALE_BIT | OFFSET_BIT) != 0;
                    (Stored::of(code), count, scaled)
                }
                _ => return Err(bad(format!("'{name}' has unknown data type {code}"))),
            };
            for k in 0..count {
                let scale = match options & SCALE_BIT != 0 {
                    true => f64_at(d, 112 + 8 * k),
                    false => 1.0,
                };
                let offset = match options & OFFSET_BIT != 0 {
                    true => f64_at(d, 136 + 8 * k),
                    false => 0.0,
                };
                let scaled = (code != 0 && scaled).then_some((scale, offset));
                out.elements.push(Element { at, stored, scaled });
                let ty = match scaled {
                    Some(_) => T::F64,
                    None => stored.attribute_type(),
                };
                let field_name = match count {
                    1 if code != 0 || options == 1 => name.clone(),
                    _ => format!("{name}_{k}"),
                };
                out.fields.push(AttributeField::new(field_name, ty));
                at += stored.size();
            }
        }
        if at > extra_bytes {
            return Err(bad(format!(
                "the descriptors need {at} bytes per point, the points have {extra_bytes}"
            )));
        }
        Ok(out)
    }

    /// One attribute per element, in the file's order.
    pub(crate) fn fields(&self) -> &[AttributeField] {
        &self.fields
    }

    /// Writes the values of the extra bytes `extra` of one record into `row`
    /// (`fields().len()` values).
    pub(crate) fn values(&self, extra: &[u8], row: &mut [f64]) {
        for (e, v) in self.elements.iter().zip(row) {
            let raw = e.stored.read(&extra[e.at..]);
            *v = match e.scaled {
                // no fused multiply-add: the rounding laspy's numpy does
                Some((scale, offset)) => raw * scale + offset,
                None => raw,
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn descriptor(code: u8, options: u8, name: &str, scale: [f64; 3], offset: [f64; 3]) -> Vec<u8> {
        let mut d = vec![0u8; DESCRIPTOR];
        d[2] = code;
        d[3] = options;
        d[4..4 + name.len()].copy_from_slice(name.as_bytes());
        for k in 0..3 {
            d[112 + 8 * k..120 + 8 * k].copy_from_slice(&scale[k].to_le_bytes());
            d[136 + 8 * k..144 + 8 * k].copy_from_slice(&offset[k].to_le_bytes());
        }
        d
    }

    fn vlr(data: Vec<u8>) -> las::Vlr {
        las::Vlr {
            user_id: "LASF_Spec".into(),
            record_id: 4,
            description: String::new(),
            data,
        }
    }

    #[test]
    fn descriptors_give_typed_scaled_and_array_attributes() {
        let mut data = descriptor(4, 0, "height", [0.0; 3], [0.0; 3]);
        data.extend(descriptor(
            6,
            SCALE_BIT | OFFSET_BIT,
            "t",
            [0.5; 3],
            [10.0; 3],
        ));
        data.extend(descriptor(23, SCALE_BIT, "v", [2.0, 4.0, 8.0], [0.0; 3]));
        data.extend(descriptor(0, 2, "pad", [0.0; 3], [0.0; 3]));
        let eb = ExtraBytes::from_vlrs([&vlr(data.clone())], 14).unwrap();
        let names: Vec<(&str, T)> = eb.fields().iter().map(|f| (&*f.name, f.ty)).collect();
        let want = [
            ("height", T::I16),
            ("t", T::F64),
            ("v_0", T::F64),
            ("v_1", T::F64),
            ("v_2", T::F64),
            ("pad_0", T::U8),
            ("pad_1", T::U8),
        ];
        assert_eq!(names, want);
        let mut rec = Vec::new();
        rec.extend((-3i16).to_le_bytes());
        rec.extend(7i32.to_le_bytes());
        rec.extend([1u16, 2, 3].iter().flat_map(|v| v.to_le_bytes()));
        rec.extend([9u8, 250]);
        let mut row = [0.0; 7];
        eb.values(&rec, &mut row);
        assert_eq!(row, [-3.0, 13.5, 2.0, 8.0, 24.0, 9.0, 250.0]);
        // more described than stored, a broken length, an unknown type: one error each
        assert!(ExtraBytes::from_vlrs([&vlr(data.clone())], 13).is_err());
        assert!(ExtraBytes::from_vlrs([&vlr(data[..100].to_vec())], 14).is_err());
        let unknown = descriptor(31, 0, "q", [0.0; 3], [0.0; 3]);
        let err = ExtraBytes::from_vlrs([&vlr(unknown)], 8).unwrap_err();
        assert!(matches!(err, Fail::Format(FormatError::Las(m)) if m.contains("'q'")));
        // another user's record 4 is not the Extra Bytes VLR
        let mut other = vlr(descriptor(1, 0, "a", [0.0; 3], [0.0; 3]));
        other.user_id = "someone".into();
        assert!(ExtraBytes::from_vlrs([&other], 8)
            .unwrap()
            .fields()
            .is_empty());
    }
}
