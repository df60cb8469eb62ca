//! Point text with columns: XYZ, CSV, TXT and Leica PTS. Values are separated by whitespace,
//! commas or semicolons; `#` starts a comment. Header lines before the first point name the
//! columns (`x y z intensity`, `X,Y,Z,R,G,B`, CloudCompare's `//X,Y,Z,...`, quoted names,
//! `easting northing elevation`): x, y and z are read from the columns so named, from the
//! first three without a header. In PTS each scan starts with a line holding its point
//! count (`x y z [intensity [r g b]]` lines follow), and the counts are checked. Streamed line
//! by line in chunks.

use super::attributes::{unique_names, AttributeField, AttributeType};
use super::error::FormatError;
use super::tokens::read_line_capped;
use super::{Fail, PointSink};
use std::io::BufRead;
use std::path::Path;

const CHUNK: usize = 8192;

/// Names each coordinate column may go by (lowercase, after `//` and quotes are removed).
const NAMES: [&[&str]; 3] = [
    &["x", "easting", "east"],
    &["y", "northing", "north"],
    &["z", "elevation", "height", "altitude"],
];

fn bad(line: usize, msg: impl Into<String>) -> Fail {
    Fail::Format(FormatError::bad_value(format!("line {line}"), msg))
}

fn tokens(content: &str) -> impl Iterator<Item = &str> {
    content
        .split(|c: char| c.is_whitespace() || c == ',' || c == ';')
        .filter(|t| !t.is_empty())
}

/// The column names of a header line (`//` and quotes removed), and the x, y, z column
/// indices, if it names all three.
fn named_columns(content: &str) -> Option<([usize; 3], Vec<String>)> {
    let content = content.trim_start().trim_start_matches("//");
    let names: Vec<String> = tokens(content)
        .map(|t| t.trim_matches(|c| c == '"' || c == '\'').to_string())
        .collect();
    let mut at = [0; 3];
    for (k, aliases) in NAMES.iter().enumerate() {
        at[k] = names
            .iter()
            .position(|n| aliases.contains(&n.to_ascii_lowercase().as_str()))?;
    }
    Some((at, names))
}

/// What the columns after x, y, z of a file without a header line hold: by the extension
/// (`.xyzn` normals, `.xyzrgb` colours as Open3D writes them) or, in PTS, intensity and
/// colours; otherwise they are `column_4`, `column_5`, ...
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Columns {
    pts: bool,
    headerless: &'static [(&'static str, AttributeType)],
}

const PTS_NAMES: &[(&str, AttributeType)] = &[
    ("intensity", AttributeType::F64),
    ("red", AttributeType::U8),
    ("green", AttributeType::U8),
    ("blue", AttributeType::U8),
];
const XYZN_NAMES: &[(&str, AttributeType)] = &[
    ("nx", AttributeType::F64),
    ("ny", AttributeType::F64),
    ("nz", AttributeType::F64),
];
const XYZRGB_NAMES: &[(&str, AttributeType)] = &[
    ("red", AttributeType::F64),
    ("green", AttributeType::F64),
    ("blue", AttributeType::F64),
];

/// Header names that mean a colour channel; in text they are integers 0..255 (CloudCompare's
/// and Leica's convention), stored as uchar.
fn colour_name(name: &str) -> Option<&'static str> {
    match name.to_ascii_lowercase().as_str() {
        "r" | "red" => Some("red"),
        "g" | "green" => Some("green"),
        "b" | "blue" => Some("blue"),
        _ => None,
    }
}

impl Columns {
    /// The columns of a text file called `name` (`pts`: Leica PTS).
    pub(crate) fn for_name(pts: bool, name: &Path) -> Columns {
        let ext = name
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        let headerless = match (pts, ext.as_deref()) {
            (true, _) => PTS_NAMES,
            (false, Some("xyzn")) => XYZN_NAMES,
            (false, Some("xyzrgb")) => XYZRGB_NAMES,
            _ => &[],
        };
        Columns { pts, headerless }
    }

    fn reader(self, attrs: bool) -> ColumnReader {
        ColumnReader {
            pts: self.pts,
            xyz: None,
            header: None,
            names: None,
            scan: None,
            columns: self,
            attrs: attrs.then(Vec::new),
            width: 0,
        }
    }

    /// The attribute fields: the lines up to the first point are read.
    pub(crate) fn fields<R: BufRead>(self, r: R) -> Result<Vec<AttributeField>, Fail> {
        let mut reader = self.reader(true);
        let mut values = Vec::new();
        let mut found = false;
        each_line(r, |line, content| {
            found = reader.line(line, content, &mut values)?.is_some();
            Ok(!found)
        })?;
        Ok(if found { reader.fields() } else { Vec::new() })
    }

    /// Streams the points (with their attribute values when `attrs`) in chunks to `f`;
    /// returns their number and the fields (none unless `attrs`).
    pub(crate) fn stream<R: BufRead>(
        self,
        r: R,
        attrs: bool,
        f: &mut PointSink<'_>,
    ) -> Result<(u64, Vec<AttributeField>), Fail> {
        let mut reader = self.reader(attrs);
        let mut chunk = Vec::with_capacity(CHUNK);
        let mut values = Vec::new();
        let mut count = 0u64;
        let last = each_line(r, |line, content| {
            if let Some(p) = reader.line(line, content, &mut values)? {
                chunk.push(p);
                if chunk.len() == CHUNK {
                    count += chunk.len() as u64;
                    f(&chunk, &values);
                    chunk.clear();
                    values.clear();
                }
            }
            Ok(true)
        })?;
        if reader.scan.as_ref().is_some_and(|s| s.left > 0) {
            return Err(reader.short_scan(last));
        }
        count += chunk.len() as u64;
        f(&chunk, &values);
        Ok((count, if attrs { reader.fields() } else { Vec::new() }))
    }
}

/// Calls `each` with the number and content (comments removed, trimmed) of every non-empty
/// line while it returns true; returns the last line number read.
fn each_line<R: BufRead>(
    mut r: R,
    mut each: impl FnMut(usize, &str) -> Result<bool, Fail>,
) -> Result<usize, Fail> {
    let mut text = String::new();
    let mut line = 0;
    while read_line_capped(&mut r, &mut text)? > 0 {
        line += 1;
        let content = text.split('#').next().unwrap_or("").trim();
        if !content.is_empty() && !each(line, content)? {
            break;
        }
    }
    Ok(line)
}

/// An attribute column: where it is, its field, and whether it holds a 0..255 colour.
#[derive(Debug, Clone)]
struct AttrColumn {
    at: usize,
    field: AttributeField,
}

/// Where a reader stands in a PTS file: the scan and the points its count line still owes.
struct Scan {
    number: u64,
    declared: u64,
    left: u64,
}

/// Reads the columns of one text file; `pts` checks Leica PTS count lines.
struct ColumnReader {
    pts: bool,
    /// Column indices of x, y, z once the header (or the first point) has decided them.
    xyz: Option<[usize; 3]>,
    /// The last header line, quoted when it names no x, y, z columns.
    header: Option<(usize, String)>,
    /// The column names of the header line that named x, y, z.
    names: Option<Vec<String>>,
    scan: Option<Scan>,
    columns: Columns,
    /// The attribute columns (decided at the first point) when attributes are read.
    attrs: Option<Vec<AttrColumn>>,
    /// The number of values on the first point's line.
    width: usize,
}

impl ColumnReader {
    /// The attribute fields (once the first point decided them).
    fn fields(&self) -> Vec<AttributeField> {
        let mut fields: Vec<AttributeField> = self
            .attrs
            .iter()
            .flatten()
            .map(|a| a.field.clone())
            .collect();
        unique_names(&mut fields);
        fields
    }

    /// Decides the attribute columns from the first point's line of `width` values.
    fn decide_attributes(&mut self, xyz: [usize; 3], width: usize) {
        self.width = width;
        let Some(attrs) = &mut self.attrs else {
            return;
        };
        for (extra, at) in (0..width).filter(|c| !xyz.contains(c)).enumerate() {
            let named = self.names.as_ref().and_then(|n| n.get(at));
            let field = match named {
                Some(name) => match colour_name(name) {
                    Some(c) => AttributeField::new(c, AttributeType::U8),
                    None => AttributeField::new(name.clone(), AttributeType::F64),
                },
                None => match self.columns.headerless.get(extra) {
                    Some(&(n, t)) if self.names.is_none() => AttributeField::new(n, t),
                    _ => AttributeField::new(format!("column_{}", at + 1), AttributeType::F64),
                },
            };
            attrs.push(AttrColumn { at, field });
        }
    }

    /// Appends the attribute values of a point's line to `out`.
    fn attribute_values(
        &self,
        line: usize,
        values: &[&str],
        out: &mut Vec<f64>,
    ) -> Result<(), Fail> {
        for a in self.attrs.iter().flatten() {
            let tok = values.get(a.at).ok_or_else(|| {
                bad(
                    line,
                    format!(
                        "{} values, but the first point has {} (column {} is missing)",
                        values.len(),
                        self.width,
                        a.at + 1
                    ),
                )
            })?;
            let v = tok.parse::<f64>().map_err(|_| {
                let shown: String = tok.chars().take(32).collect();
                bad(line, format!("'{shown}' is not a number"))
            })?;
            if a.field.ty == AttributeType::U8 && !(v.fract() == 0.0 && (0.0..=255.0).contains(&v))
            {
                return Err(bad(
                    line,
                    format!(
                        "colour '{}' is {tok}, not an integer 0..255 (--attributes none reads \
                         the positions only)",
                        a.field.name
                    ),
                ));
            }
            out.push(v);
        }
        Ok(())
    }

    /// The point on `content` (line `line`), or `None` for a header or count line; its
    /// attribute values (when read) are appended to `out`.
    fn line(
        &mut self,
        line: usize,
        content: &str,
        out: &mut Vec<f64>,
    ) -> Result<Option<[f64; 3]>, Fail> {
        let values: Vec<&str> = tokens(content).collect();
        let numeric = values.iter().all(|t| t.parse::<f64>().is_ok());
        if self.xyz.is_none() && !numeric {
            self.header = Some((line, content.chars().take(80).collect()));
            if let Some((at, names)) = named_columns(content) {
                self.xyz = Some(at);
                self.names = Some(names);
            }
            return Ok(None);
        }
        let xyz = match (self.xyz, &self.header) {
            (Some(at), _) => at,
            (None, Some((l, text))) => {
                return Err(bad(
                    *l,
                    format!("header '{text}' names no x, y and z columns"),
                ))
            }
            (None, None) => [0, 1, 2],
        };
        self.xyz = Some(xyz);
        if self.pts {
            let count = (values.len() == 1)
                .then(|| values[0].parse::<u64>().ok())
                .flatten();
            match (&mut self.scan, count) {
                (Some(s), Some(_)) if s.left > 0 => return Err(self.short_scan(line)),
                (s, Some(n)) => {
                    let number = s.as_ref().map_or(1, |s| s.number + 1);
                    *s = Some(Scan {
                        number,
                        declared: n,
                        left: n,
                    });
                    return Ok(None);
                }
                (None, None) => {
                    return Err(bad(line, "a PTS file starts with its point count"));
                }
                (Some(s), None) if s.left == 0 => {
                    return Err(bad(
                        line,
                        format!(
                            "scan {} declares {} points; this is one more",
                            s.number, s.declared
                        ),
                    ));
                }
                (Some(s), None) => s.left -= 1,
            }
        }
        if self.width == 0 {
            self.decide_attributes(xyz, values.len());
        }
        let mut p = [0.0; 3];
        for (c, &at) in p.iter_mut().zip(&xyz) {
            let tok = values.get(at).ok_or_else(|| {
                bad(
                    line,
                    format!("expected 3 coordinates (column {} is missing)", at + 1),
                )
            })?;
            *c = tok.parse::<f64>().map_err(|_| {
                let shown: String = tok.chars().take(32).collect();
                bad(line, format!("'{shown}' is not a number"))
            })?;
        }
        self.attribute_values(line, &values, out)?;
        Ok(Some(p))
    }

    fn short_scan(&self, line: usize) -> Fail {
        match &self.scan {
            Some(s) => Fail::Format(FormatError::Truncated {
                what: format!("points of PTS scan {} (line {line})", s.number),
                got: s.declared - s.left,
                expected: s.declared,
            }),
            None => bad(line, "no scan"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type Read = (Vec<[f64; 3]>, Vec<AttributeField>, Vec<f64>);

    fn read_named(text: &str, name: &str, pts: bool, attrs: bool) -> Result<Read, String> {
        let columns = Columns::for_name(pts, Path::new(name));
        let (mut points, mut values) = (Vec::new(), Vec::new());
        let (_, fields) = columns
            .stream(text.as_bytes(), attrs, &mut |c, v| {
                points.extend_from_slice(c);
                values.extend_from_slice(v);
            })
            .map_err(|e| match e {
                Fail::Format(f) => f.to_string(),
                Fail::Io(e) => e.to_string(),
            })?;
        if attrs {
            assert_eq!(columns.fields(text.as_bytes()).ok(), Some(fields.clone()));
        }
        Ok((points, fields, values))
    }

    fn read(text: &str, pts: bool) -> Result<Vec<[f64; 3]>, String> {
        read_named(text, "a.txt", pts, false).map(|r| r.0)
    }

    #[test]
    fn extra_columns_are_attributes_named_by_the_header_or_the_format() {
        let names = |r: &Read| {
            r.1.iter()
                .map(|f| (f.name.clone(), f.ty))
                .collect::<Vec<_>>()
        };
        let cc = read_named(
            "//X,Y,Z,R,G,B,Intensity\n1,2,3,255,0,7,0.5\n",
            "a.txt",
            false,
            true,
        )
        .unwrap();
        use AttributeType::{F64, U8};
        let want = [("red", U8), ("green", U8), ("blue", U8), ("Intensity", F64)];
        assert_eq!(names(&cc), want.map(|(n, t)| (n.to_string(), t)));
        assert_eq!(cc.2, vec![255.0, 0.0, 7.0, 0.5]);
        let pts = read_named("1\n1 2 3 -1200 10 20 30\n", "a.pts", true, true).unwrap();
        assert_eq!(pts.1[0].name, "intensity");
        assert_eq!(pts.2, vec![-1200.0, 10.0, 20.0, 30.0]);
        let n = read_named("1 2 3 0 0 1\n", "a.xyzn", false, true).unwrap();
        assert_eq!(names(&n)[2].0, "nz");
        let plain = read_named("1 2 3 9 8\n4 5 6 7 6\n", "a.xyz", false, true).unwrap();
        assert_eq!(names(&plain)[1].0, "column_5");
        assert_eq!(plain.2, vec![9.0, 8.0, 7.0, 6.0]);
        // a short line or a colour that is not 0..255 is refused where it is
        let err = read_named("1 2 3 9 8\n4 5 6 7\n", "a.xyz", false, true).unwrap_err();
        assert!(err.contains("line 2") && err.contains("column 5"), "{err}");
        let err = read_named("x y z r g b\n1 2 3 0.5 0 0\n", "a.txt", false, true).unwrap_err();
        assert!(err.contains("line 2") && err.contains("0..255"), "{err}");
        // without attributes the same file reads
        assert!(read_named("x y z r g b\n1 2 3 0.5 0 0\n", "a.txt", false, false).is_ok());
    }

    #[test]
    fn headers_name_the_columns() {
        let want = vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]];
        for text in [
            "1 2 3\n4 5 6\n",
            "//X,Y,Z,R,G,B\n1,2,3,255,0,0\n4,5,6,0,255,0\n",
            "id;\"z\";\"x\";\"y\"\n7;3;1;2\n8;6;4;5\n",
            "# exported\nExport of scan 4\nintensity X Y Z\n0.5 1 2 3\n0.25 4 5 6\n",
            "Easting,Northing,Elevation\n1,2,3\n4,5,6\n",
        ] {
            assert_eq!(read(text, false).unwrap(), want, "{text}");
        }
        let err = read("a b c\n1 2 3\n", false).unwrap_err();
        assert!(
            err.contains("line 1") && err.contains("names no x, y and z"),
            "{err}"
        );
        // a header only before the first point
        let err = read("1 2 3\nx y z\n", false).unwrap_err();
        assert!(
            err.contains("line 2") && err.contains("'x' is not a number"),
            "{err}"
        );
        let err = read("x y z\n1 2\n", false).unwrap_err();
        assert!(err.contains("column 3"), "{err}");
    }

    #[test]
    fn pts_counts_are_checked_per_scan() {
        let two = "2\n1 2 3 10 255 0 0\n4 5 6 11 0 255 0\n1\n7 8 9 12 0 0 255\n";
        assert_eq!(
            read(two, true).unwrap(),
            vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]]
        );
        let short = read("3\n1 2 3\n4 5 6\n", true).unwrap_err();
        assert!(
            short.contains("PTS scan 1") && short.contains("2 of 3"),
            "{short}"
        );
        let early = read("3\n1 2 3\n2\n4 5 6\n7 8 9\n", true).unwrap_err();
        assert!(
            early.contains("PTS scan 1") && early.contains("1 of 3"),
            "{early}"
        );
        let long = read("1\n1 2 3\n4 5 6\n", true).unwrap_err();
        assert!(
            long.contains("line 3") && long.contains("declares 1 points"),
            "{long}"
        );
        let none = read("1 2 3\n", true).unwrap_err();
        assert!(none.contains("starts with its point count"), "{none}");
    }
}
