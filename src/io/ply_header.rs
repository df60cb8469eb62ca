//! PLY header parsing. Hand-written so the body can be streamed straight from a `BufRead`
//! with a fast path for fixed-size binary records.

use super::error::FormatError;
use super::Fail;
use std::io::{BufRead, Read};

/// Headers larger than this are treated as corrupt rather than read into memory forever.
const MAX_HEADER_BYTES: usize = 1 << 20;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

impl Encoding {
    pub fn name(self) -> &'static str {
        match self {
            Encoding::Ascii => "ascii",
            Encoding::BinaryLittleEndian => "binary little endian",
            Encoding::BinaryBigEndian => "binary big endian",
        }
    }
}

/// PLY scalar types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    pub fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    /// Decodes one value from exactly `self.size()` bytes. Every PLY scalar fits f64 exactly.
    pub fn decode(self, b: &[u8], big_endian: bool) -> f64 {
        macro_rules! num {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if big_endian {
                    <$t>::from_be_bytes(a) as f64
                } else {
                    <$t>::from_le_bytes(a) as f64
                }
            }};
        }
        match self {
            Scalar::I8 => num!(i8, 1),
            Scalar::U8 => num!(u8, 1),
            Scalar::I16 => num!(i16, 2),
            Scalar::U16 => num!(u16, 2),
            Scalar::I32 => num!(i32, 4),
            Scalar::U32 => num!(u32, 4),
            Scalar::F32 => num!(f32, 4),
            Scalar::F64 => num!(f64, 8),
        }
    }

    pub fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }

    /// The PLY type name a writer declares.
    pub fn ply_name(self) -> &'static str {
        match self {
            Scalar::I8 => "char",
            Scalar::U8 => "uchar",
            Scalar::I16 => "short",
            Scalar::U16 => "ushort",
            Scalar::I32 => "int",
            Scalar::U32 => "uint",
            Scalar::F32 => "float",
            Scalar::F64 => "double",
        }
    }

    /// Appends `v` in this type, little endian. `v` is a value of the type (read from one):
    /// the conversion is exact.
    pub fn encode_le(self, v: f64, out: &mut Vec<u8>) {
        match self {
            Scalar::I8 => out.extend_from_slice(&(v as i8).to_le_bytes()),
            Scalar::U8 => out.extend_from_slice(&(v as u8).to_le_bytes()),
            Scalar::I16 => out.extend_from_slice(&(v as i16).to_le_bytes()),
            Scalar::U16 => out.extend_from_slice(&(v as u16).to_le_bytes()),
            Scalar::I32 => out.extend_from_slice(&(v as i32).to_le_bytes()),
            Scalar::U32 => out.extend_from_slice(&(v as u32).to_le_bytes()),
            Scalar::F32 => out.extend_from_slice(&(v as f32).to_le_bytes()),
            Scalar::F64 => out.extend_from_slice(&v.to_le_bytes()),
        }
    }

    /// `v` as ASCII PLY text: integers as integers, floats as the shortest decimal that reads
    /// back to the same value of the type.
    pub fn format(self, v: f64) -> String {
        match self {
            Scalar::F32 => format!("{}", v as f32),
            Scalar::F64 => format!("{v}"),
            _ => format!("{}", v as i64),
        }
    }

    /// The smallest type that holds both (for one field read from sources that differ).
    pub fn wider(self, other: Scalar) -> Scalar {
        if self == other {
            return self;
        }
        if self.is_integer() && other.is_integer() && self.size() != other.size() {
            let (small, big) = if self.size() < other.size() {
                (self, other)
            } else {
                (other, self)
            };
            // an unsigned small type fits a signed bigger one; otherwise signedness decides
            let signed = |t: Scalar| matches!(t, Scalar::I8 | Scalar::I16 | Scalar::I32);
            if signed(big) || !signed(small) {
                return big;
            }
        }
        Scalar::F64
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PropKind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Property {
    pub name: String,
    pub kind: PropKind,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Element {
    pub name: String,
    pub count: u64,
    pub props: Vec<Property>,
}

impl Element {
    pub fn find(&self, name: &str) -> Option<usize> {
        self.props.iter().position(|p| p.name == name)
    }

    /// Record size in bytes when every property is a scalar (binary fast path).
    pub fn fixed_size(&self) -> Option<usize> {
        self.props
            .iter()
            .map(|p| match p.kind {
                PropKind::Scalar(s) => Some(s.size()),
                PropKind::List { .. } => None,
            })
            .sum()
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    pub encoding: Encoding,
    pub elements: Vec<Element>,
}

impl Header {
    pub fn element(&self, name: &str) -> Option<(usize, &Element)> {
        self.elements
            .iter()
            .enumerate()
            .find(|(_, e)| e.name == name)
    }
}

fn bad(line: usize, msg: impl Into<String>) -> Fail {
    Fail::Format(FormatError::BadHeader {
        line,
        msg: msg.into(),
    })
}

/// Reads the header up to and including the `end_header` line, leaving `r` at the body.
pub fn parse_header<R: BufRead>(r: &mut R) -> Result<Header, Fail> {
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut buf = Vec::new();
    let mut total = 0usize;
    let mut line_no = 0usize;
    loop {
        buf.clear();
        let room = (MAX_HEADER_BYTES - total) as u64 + 1;
        let n = r.by_ref().take(room).read_until(b'\n', &mut buf)?;
        if n == 0 {
            return Err(if line_no == 0 {
                Fail::Format(FormatError::Empty)
            } else {
                Fail::Format(FormatError::UnterminatedHeader)
            });
        }
        total += n;
        line_no += 1;
        if total > MAX_HEADER_BYTES {
            return Err(Fail::Format(FormatError::UnterminatedHeader));
        }
        let Ok(text) = std::str::from_utf8(&buf) else {
            return Err(if line_no == 1 {
                Fail::Format(FormatError::NotPly)
            } else {
                bad(line_no, "header line is not text")
            });
        };
        let text = text.trim_end_matches(['\n', '\r']);
        if line_no == 1 {
            if text.trim_end() != "ply" {
                return Err(Fail::Format(FormatError::NotPly));
            }
            continue;
        }
        let mut words = text.split_whitespace();
        let Some(keyword) = words.next() else {
            continue; // tolerate blank header lines
        };
        let rest: Vec<&str> = words.collect();
        match keyword {
            "comment" | "obj_info" => {}
            "format" => {
                let enc = match rest.first().copied() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::BinaryLittleEndian,
                    Some("binary_big_endian") => Encoding::BinaryBigEndian,
                    other => {
                        return Err(bad(
                            line_no,
                            format!("unknown format {:?}", other.unwrap_or("")),
                        ))
                    }
                };
                encoding = Some(enc);
            }
            "element" => {
                let [name, count] = rest[..] else {
                    return Err(bad(line_no, "expected 'element <name> <count>'"));
                };
                let count = count
                    .parse::<u64>()
                    .map_err(|_| bad(line_no, format!("bad element count '{count}'")))?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            "property" => {
                let Some(element) = elements.last_mut() else {
                    return Err(bad(line_no, "property before any element"));
                };
                element.props.push(parse_property(&rest, line_no)?);
            }
            "end_header" => {
                let Some(encoding) = encoding else {
                    return Err(bad(line_no, "no 'format' line"));
                };
                return Ok(Header { encoding, elements });
            }
            other => return Err(bad(line_no, format!("unknown keyword '{other}'"))),
        }
    }
}

fn parse_property(words: &[&str], line: usize) -> Result<Property, Fail> {
    let scalar = |name: &str| {
        Scalar::parse(name).ok_or_else(|| bad(line, format!("unknown property type '{name}'")))
    };
    match words {
        ["list", count, item, name] => Ok(Property {
            name: name.to_string(),
            kind: PropKind::List {
                count: scalar(count)?,
                item: scalar(item)?,
            },
        }),
        [ty, name] if *ty != "list" => Ok(Property {
            name: name.to_string(),
            kind: PropKind::Scalar(scalar(ty)?),
        }),
        _ => Err(bad(
            line,
            "expected 'property <type> <name>' or 'property list <t> <t> <name>'",
        )),
    }
}
