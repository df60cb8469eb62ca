//! PLY body reading: vertices (x/y/z of any numeric type; the other scalar properties, when
//! asked for, as attributes of their own type) and faces (`vertex_indices` / `vertex_index`
//! lists, fan-triangulated), ASCII or binary.

use super::attributes::{unique_names, AttributeField, Attributes};
use super::error::FormatError;
use super::ply_header::{parse_header, Element, Encoding, Header, PropKind, Scalar};
use super::tokens::Tokens;
use super::{fan_triangulate, Fail, PointSink};
use std::io::{BufRead, Read};

/// Records decoded per read in the binary fast path.
const CHUNK_RECORDS: usize = 8192;
/// Cap on that read's buffer: a header of many properties makes records up to ~0.5 MB wide.
const CHUNK_BYTES: usize = 1 << 20;
/// Upper bound on capacity reserved from header counts, which untrusted files can inflate.
const MAX_RESERVE: u64 = 1 << 20;

/// Everything read from a PLY file.
pub struct PlyData {
    pub encoding: Encoding,
    pub points: Vec<[f64; 3]>,
    /// `None` when faces were not requested or the file has no face element.
    pub faces: Option<Vec<[u32; 3]>>,
    /// The vertex attributes when requested.
    pub attributes: Attributes,
}

/// The vertex element's scalar properties other than x, y, z, as attributes: each property's
/// index in the record (`None` for the others) and the fields.
fn vertex_attributes(element: &Element) -> (Vec<Option<usize>>, Vec<AttributeField>) {
    let mut slots = vec![None; element.props.len()];
    let mut fields = Vec::new();
    for (i, p) in element.props.iter().enumerate() {
        if let (PropKind::Scalar(ty), false) = (p.kind, ["x", "y", "z"].contains(&p.name.as_str()))
        {
            slots[i] = Some(fields.len());
            fields.push(AttributeField::new(p.name.clone(), ty));
        }
    }
    unique_names(&mut fields);
    (slots, fields)
}

/// The attributes of a PLY file's vertices, from its header.
pub fn fields<R: BufRead>(mut r: R) -> Result<Vec<AttributeField>, Fail> {
    let header = parse_header(&mut r)?;
    let (_, vertex) = header
        .element("vertex")
        .ok_or(Fail::Format(FormatError::MissingElement("vertex")))?;
    Ok(vertex_attributes(vertex).1)
}

/// `file_bytes`, when known, bounds what the header may declare (see [`check_declared`]).
pub fn read_ply<R: BufRead>(
    mut r: R,
    want_faces: bool,
    attrs: bool,
    file_bytes: Option<u64>,
) -> Result<PlyData, Fail> {
    let header = parse_header(&mut r)?;
    check_declared(&header, file_bytes)?;
    let (vertex_idx, _) = header
        .element("vertex")
        .ok_or(Fail::Format(FormatError::MissingElement("vertex")))?;
    let face_idx = header
        .element("face")
        .map(|(i, _)| i)
        .filter(|_| want_faces);
    let last = face_idx.map_or(vertex_idx, |f| f.max(vertex_idx));
    let mut body = Body::new(r, &header);
    let mut points = Vec::new();
    let mut attributes = Attributes::default();
    let mut faces = None;
    for (i, element) in header.elements.iter().enumerate().take(last + 1) {
        if i == vertex_idx {
            (points, attributes) = body.read_vertices(element, attrs)?;
        } else if Some(i) == face_idx {
            faces = Some(body.read_faces(element)?);
        } else {
            body.skip_element(element)?;
        }
    }
    // Indices are checked only now: the face element may come before the vertices.
    let n = points.len();
    for (f, tri) in faces.iter().flatten().enumerate() {
        if let Some(&v) = tri.iter().find(|&&v| v as usize >= n) {
            return Err(Fail::Format(FormatError::BadIndex {
                triangle: f as u64,
                index: v as i64,
                vertices: n,
            }));
        }
    }
    Ok(PlyData {
        encoding: header.encoding,
        points,
        faces,
        attributes,
    })
}

/// The vertex count a PLY header declares, once checked against the file size.
pub fn declared_vertices<R: BufRead>(mut r: R, file_bytes: Option<u64>) -> Result<u64, Fail> {
    let header = parse_header(&mut r)?;
    check_declared(&header, file_bytes)?;
    let (_, vertex) = header
        .element("vertex")
        .ok_or(Fail::Format(FormatError::MissingElement("vertex")))?;
    Ok(vertex.count)
}

/// Refuses a header declaring more vertices than u32 indices reach, or whose element counts
/// need more bytes than the whole file has (each binary
/// record at least its scalars and list counts, each ASCII record at least two characters
/// per property), before anything is read or allocated for them.
fn check_declared(header: &Header, file_bytes: Option<u64>) -> Result<(), Fail> {
    if let Some((_, v)) = header.element("vertex") {
        // faces index vertices with u32: more cannot be meshed, whatever the file holds
        if v.count > u32::MAX as u64 {
            return Err(Fail::Format(FormatError::TooManyPoints { count: v.count }));
        }
    }
    let Some(file_bytes) = file_bytes else {
        return Ok(());
    };
    for e in &header.elements {
        let per_record: u64 = e
            .props
            .iter()
            .map(|p| match (header.encoding, p.kind) {
                (Encoding::Ascii, _) => 2,
                (_, PropKind::Scalar(ty)) | (_, PropKind::List { count: ty, .. }) => {
                    ty.size() as u64
                }
            })
            .sum();
        let needed = (e.count as u128) * (per_record as u128);
        if needed > file_bytes as u128 {
            return Err(Fail::Format(FormatError::DeclaredTooLarge {
                element: e.name.clone(),
                count: e.count,
                needed,
                file_bytes,
            }));
        }
    }
    Ok(())
}

enum Body<R> {
    Ascii(Tokens<R>),
    Binary { r: R, big_endian: bool },
}

fn truncated(element: &Element, got: u64) -> Fail {
    Fail::Format(FormatError::Truncated {
        what: plural(&element.name),
        got,
        expected: element.count,
    })
}

fn plural(name: &str) -> String {
    match name {
        "vertex" => "vertices".to_string(),
        other => format!("'{other}' records"),
    }
}

/// Reads until `buf` is full or the input ends; returns the bytes read.
fn read_full<R: Read>(r: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match r.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

/// Which vertex coordinate (0..3) each property feeds, if any.
fn coord_slots(element: &Element) -> Result<Vec<Option<usize>>, Fail> {
    let mut slots = vec![None; element.props.len()];
    for (axis, name) in ["x", "y", "z"].into_iter().enumerate() {
        let i = element
            .find(name)
            .ok_or(Fail::Format(FormatError::MissingProperty {
                element: "vertex",
                property: name,
            }))?;
        if !matches!(element.props[i].kind, PropKind::Scalar(_)) {
            return Err(Fail::Format(FormatError::bad_value(
                "PLY header",
                format!("vertex property '{name}' is a list"),
            )));
        }
        slots[i] = Some(axis);
    }
    Ok(slots)
}

/// A list length must be a small non-negative integer.
fn list_len(v: f64, location: impl FnOnce() -> String) -> Result<u64, Fail> {
    if v >= 0.0 && v.fract() == 0.0 && v <= u32::MAX as f64 {
        Ok(v as u64)
    } else {
        Err(Fail::Format(FormatError::bad_value(
            location(),
            format!("bad list length {v}"),
        )))
    }
}

impl<R: BufRead> Body<R> {
    fn new(r: R, header: &Header) -> Self {
        match header.encoding {
            // Line numbers in ASCII errors are counted from the start of the body.
            Encoding::Ascii => Body::Ascii(Tokens::new(r, 1)),
            Encoding::BinaryLittleEndian => Body::Binary {
                r,
                big_endian: false,
            },
            Encoding::BinaryBigEndian => Body::Binary {
                r,
                big_endian: true,
            },
        }
    }

    fn location(&self, element: &Element, record: u64) -> String {
        match self {
            Body::Ascii(t) => format!("body line {} ({} {record})", t.line_no(), element.name),
            Body::Binary { .. } => format!("{} {record}", element.name),
        }
    }

    /// One scalar value, or `None` at end of input.
    fn scalar(&mut self, ty: Scalar) -> Result<Option<f64>, Fail> {
        match self {
            Body::Ascii(t) => {
                let line = t.line_no();
                let Some(tok) = t.next_token() else {
                    return Err(Fail::Format(FormatError::bad_value(
                        format!("body line {line}"),
                        "the line has fewer values than the header's properties",
                    )));
                };
                match tok.parse::<f64>() {
                    Ok(v) if !ty.is_integer() || v.fract() == 0.0 => Ok(Some(v)),
                    _ => {
                        let shown: String = tok.chars().take(32).collect();
                        let kind = if ty.is_integer() {
                            "an integer"
                        } else {
                            "a number"
                        };
                        Err(Fail::Format(FormatError::bad_value(
                            format!("body line {line}"),
                            format!("'{shown}' is not {kind}"),
                        )))
                    }
                }
            }
            Body::Binary { r, big_endian } => {
                let mut b = [0u8; 8];
                let n = ty.size();
                if read_full(r, &mut b[..n])? < n {
                    return Ok(None);
                }
                Ok(Some(ty.decode(&b[..n], *big_endian)))
            }
        }
    }

    /// Skips `n` values of type `ty`; returns false at end of input.
    fn skip_values(&mut self, ty: Scalar, n: u64) -> Result<bool, Fail> {
        match self {
            Body::Ascii(_) => {
                for _ in 0..n {
                    if self.scalar(ty)?.is_none() {
                        return Ok(false);
                    }
                }
                Ok(true)
            }
            Body::Binary { r, .. } => {
                let bytes = n.saturating_mul(ty.size() as u64);
                Ok(std::io::copy(&mut r.take(bytes), &mut std::io::sink())? == bytes)
            }
        }
    }

    /// Reads one record generically, handing scalars and lists to `sink`; false at end of input.
    fn record(
        &mut self,
        element: &Element,
        index: u64,
        mut sink: impl FnMut(usize, f64),
        mut list_sink: impl FnMut(usize) -> bool,
        list_items: &mut Vec<f64>,
    ) -> Result<bool, Fail> {
        if let Body::Ascii(t) = self {
            if !t.next_line()? {
                return Ok(false);
            }
        }
        for (p, prop) in element.props.iter().enumerate() {
            match prop.kind {
                PropKind::Scalar(ty) => match self.scalar(ty)? {
                    Some(v) => sink(p, v),
                    None => return Ok(false),
                },
                PropKind::List { count, item } => {
                    let Some(len) = self.scalar(count)? else {
                        return Ok(false);
                    };
                    let len = list_len(len, || self.location(element, index))?;
                    if list_sink(p) {
                        list_items.clear();
                        for _ in 0..len {
                            match self.scalar(item)? {
                                Some(v) => list_items.push(v),
                                None => return Ok(false),
                            }
                        }
                    } else if !self.skip_values(item, len)? {
                        return Ok(false);
                    }
                }
            }
        }
        if let Body::Ascii(t) = self {
            let line = t.line_no();
            if let Some(tok) = t.next_token() {
                let shown: String = tok.chars().take(32).collect();
                return Err(Fail::Format(FormatError::bad_value(
                    format!("body line {line}"),
                    format!("more values than the header's properties ('{shown}' is extra)"),
                )));
            }
        }
        Ok(true)
    }

    fn read_vertices(
        &mut self,
        element: &Element,
        attrs: bool,
    ) -> Result<(Vec<[f64; 3]>, Attributes), Fail> {
        let mut out = Chunk {
            points: Vec::with_capacity(element.count.min(MAX_RESERVE) as usize),
            values: Vec::new(),
        };
        let fields = self.stream_vertices(element, attrs, &mut out, &mut |_| {})?;
        Ok((
            out.points,
            Attributes {
                fields,
                values: out.values,
            },
        ))
    }

    /// Reads the vertex element into `out` (attribute values too when `attrs`), calling
    /// `flush` whenever a chunk of records has been added (a streaming consumer drains `out`
    /// there). Returns the attribute fields (none unless `attrs`).
    fn stream_vertices(
        &mut self,
        element: &Element,
        attrs: bool,
        out: &mut Chunk,
        flush: &mut dyn FnMut(&mut Chunk),
    ) -> Result<Vec<AttributeField>, Fail> {
        let slots = coord_slots(element)?;
        let (attr_slots, fields) = match attrs {
            true => vertex_attributes(element),
            false => (vec![None; element.props.len()], Vec::new()),
        };
        if let (Body::Binary { r, big_endian }, Some(size)) = (&mut *self, element.fixed_size()) {
            let layout = FixedLayout::new(element, &attr_slots, fields.len());
            read_fixed_vertices(r, *big_endian, element, size, &layout, out, flush)?;
            return Ok(fields);
        }
        let mut scratch = Vec::new();
        let mut row = vec![0.0; fields.len()];
        for i in 0..element.count {
            let mut p = [0.0; 3];
            let complete = self.record(
                element,
                i,
                |prop, v| {
                    if let Some(axis) = slots[prop] {
                        p[axis] = v;
                    } else if let Some(k) = attr_slots[prop] {
                        row[k] = v;
                    }
                },
                |_| false,
                &mut scratch,
            )?;
            if !complete {
                return Err(truncated(element, i));
            }
            out.points.push(p);
            out.values.extend_from_slice(&row);
            if out.points.len() >= CHUNK_RECORDS {
                flush(out);
            }
        }
        Ok(fields)
    }

    fn read_faces(&mut self, element: &Element) -> Result<Vec<[u32; 3]>, Fail> {
        let target = element
            .find("vertex_indices")
            .or_else(|| element.find("vertex_index"))
            .filter(|&i| matches!(element.props[i].kind, PropKind::List { .. }))
            .ok_or(Fail::Format(FormatError::MissingProperty {
                element: "face",
                property: "vertex_indices",
            }))?;
        let mut faces = Vec::with_capacity(element.count.min(MAX_RESERVE) as usize);
        let mut items = Vec::new();
        let mut polygon = Vec::new();
        for i in 0..element.count {
            if !self.record(element, i, |_, _| {}, |p| p == target, &mut items)? {
                return Err(truncated(element, i));
            }
            polygon.clear();
            for &v in &items {
                if !(0.0..=u32::MAX as f64).contains(&v) || v.fract() != 0.0 {
                    return Err(Fail::Format(FormatError::bad_value(
                        self.location(element, i),
                        format!("bad vertex index {v}"),
                    )));
                }
                polygon.push(v as u32);
            }
            fan_triangulate(&polygon, &mut faces);
        }
        Ok(faces)
    }

    fn skip_element(&mut self, element: &Element) -> Result<(), Fail> {
        if element.props.is_empty() {
            return Ok(()); // empty records: any count takes no bytes (and no time)
        }
        if let (Body::Binary { r, .. }, Some(size)) = (&mut *self, element.fixed_size()) {
            let bytes = element.count.saturating_mul(size as u64);
            let copied = std::io::copy(&mut r.take(bytes), &mut std::io::sink())?;
            if copied < bytes {
                return Err(truncated(element, copied / size.max(1) as u64));
            }
            return Ok(());
        }
        let mut scratch = Vec::new();
        for i in 0..element.count {
            if !self.record(element, i, |_, _| {}, |_| false, &mut scratch)? {
                return Err(truncated(element, i));
            }
        }
        Ok(())
    }
}

/// Points and their attribute values (row-major) read so far.
pub(crate) struct Chunk {
    pub points: Vec<[f64; 3]>,
    pub values: Vec<f64>,
}

/// Where a fixed-size binary record holds x, y, z and each attribute.
struct FixedLayout {
    xyz: [(usize, Scalar); 3],
    attrs: Vec<(usize, Scalar)>,
}

impl FixedLayout {
    fn new(element: &Element, attr_slots: &[Option<usize>], n_attrs: usize) -> Self {
        let mut xyz = [(0usize, Scalar::F32); 3];
        let mut attrs = vec![(0usize, Scalar::F32); n_attrs];
        let mut offset = 0;
        for (prop, slot) in element.props.iter().zip(attr_slots) {
            if let PropKind::Scalar(ty) = prop.kind {
                if let Some(axis) = ["x", "y", "z"].iter().position(|n| *n == prop.name) {
                    xyz[axis] = (offset, ty);
                } else if let Some(k) = slot {
                    attrs[*k] = (offset, ty);
                }
                offset += ty.size();
            }
        }
        FixedLayout { xyz, attrs }
    }
}

/// Binary fast path: all-scalar vertex records decoded a chunk at a time.
fn read_fixed_vertices<R: Read>(
    r: &mut R,
    big_endian: bool,
    element: &Element,
    size: usize,
    layout: &FixedLayout,
    out: &mut Chunk,
    flush: &mut dyn FnMut(&mut Chunk),
) -> Result<(), Fail> {
    if size == 0 {
        return Err(Fail::Format(FormatError::bad_value(
            "PLY header",
            "empty vertex record",
        )));
    }
    let decode =
        |rec: &[u8], (off, ty): (usize, Scalar)| ty.decode(&rec[off..off + ty.size()], big_endian);
    let chunk = (CHUNK_BYTES / size).clamp(1, CHUNK_RECORDS);
    let mut buf = vec![0u8; size * chunk.min(element.count.min(MAX_RESERVE) as usize)];
    let mut done = 0u64;
    while done < element.count {
        let records = (element.count - done).min(chunk as u64) as usize;
        let want = records * size;
        let got = read_full(r, &mut buf[..want])?;
        for rec in buf[..got - got % size].chunks_exact(size) {
            out.points.push(layout.xyz.map(|f| decode(rec, f)));
            out.values
                .extend(layout.attrs.iter().map(|&f| decode(rec, f)));
        }
        done += (got / size) as u64;
        if got < want {
            return Err(truncated(element, done));
        }
        flush(out);
    }
    Ok(())
}

/// Streams the vertices of a PLY file in chunks to `f` (faces and other elements are not
/// read); returns the vertex count.
pub fn stream_ply_points<R: BufRead>(
    mut r: R,
    attrs: bool,
    f: &mut PointSink<'_>,
    file_bytes: Option<u64>,
) -> Result<(u64, Vec<AttributeField>), Fail> {
    let header = parse_header(&mut r)?;
    check_declared(&header, file_bytes)?;
    let (vertex_idx, _) = header
        .element("vertex")
        .ok_or(Fail::Format(FormatError::MissingElement("vertex")))?;
    let mut body = Body::new(r, &header);
    let mut out = Chunk {
        points: Vec::with_capacity(CHUNK_RECORDS),
        values: Vec::new(),
    };
    let mut count = 0u64;
    let mut fields = Vec::new();
    for (i, element) in header.elements.iter().enumerate().take(vertex_idx + 1) {
        if i == vertex_idx {
            fields = body.stream_vertices(element, attrs, &mut out, &mut |c| {
                count += c.points.len() as u64;
                f(&c.points, &c.values);
                c.points.clear();
                c.values.clear();
            })?;
            count += out.points.len() as u64;
            f(&out.points, &out.values);
        } else {
            body.skip_element(element)?;
        }
    }
    Ok((count, fields))
}
