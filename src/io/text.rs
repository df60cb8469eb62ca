//! Line-based mesh text formats: OFF and OBJ (vertices, optional faces, OBJ's vertex colours);
//! point columns (XYZ, CSV, PTS) are `super::columns`.

use super::attributes::{AttributeField, AttributeType};
use super::error::FormatError;
use super::tokens::read_line_capped;
use super::{fan_triangulate, Fail};
use std::io::BufRead;

/// Vertices and triangles of a mesh file.
type PointsFaces = (Vec<[f64; 3]>, Vec<[u32; 3]>);

/// Calls `f(line_no, content)` for each line with `#` comments stripped and blank lines skipped.
fn for_each_line<R: BufRead>(
    mut r: R,
    mut f: impl FnMut(usize, &str) -> Result<bool, Fail>,
) -> Result<(), Fail> {
    let mut line = String::new();
    let mut line_no = 0;
    loop {
        if read_line_capped(&mut r, &mut line)? == 0 {
            return Ok(());
        }
        line_no += 1;
        let content = line.split('#').next().unwrap_or("").trim();
        if !content.is_empty() && !f(line_no, content)? {
            return Ok(());
        }
    }
}

fn parse_f64(tok: &str, line: usize) -> Result<f64, Fail> {
    tok.parse::<f64>().map_err(|_| {
        let shown: String = tok.chars().take(32).collect();
        Fail::Format(FormatError::bad_value(
            format!("line {line}"),
            format!("'{shown}' is not a number"),
        ))
    })
}

fn first_three<'a>(mut toks: impl Iterator<Item = &'a str>, line: usize) -> Result<[f64; 3], Fail> {
    let mut p = [0.0; 3];
    for c in &mut p {
        let tok = toks.next().ok_or_else(|| {
            Fail::Format(FormatError::bad_value(
                format!("line {line}"),
                "expected 3 coordinates",
            ))
        })?;
        *c = parse_f64(tok, line)?;
    }
    Ok(p)
}

/// OFF header keyword: `[ST][C][N]OFF`; 4D and n-dimensional variants are refused.
fn is_off_keyword(word: &str) -> bool {
    let Some(prefix) = word.strip_suffix("OFF") else {
        return false;
    };
    let prefix = prefix.strip_prefix("ST").unwrap_or(prefix);
    let prefix = prefix.strip_prefix('C').unwrap_or(prefix);
    matches!(prefix, "" | "N")
}

/// True when the text starts like an OFF file (used for files without a known extension).
pub fn looks_like_off(head: &[u8]) -> bool {
    let text = String::from_utf8_lossy(head);
    text.split_whitespace().next().is_some_and(is_off_keyword)
}

fn parse_counts<'a>(
    mut toks: impl Iterator<Item = &'a str>,
    line: usize,
) -> Result<(u64, u64), Fail> {
    let mut count = || -> Result<u64, Fail> {
        let bad = |msg: String| Fail::Format(FormatError::bad_value(format!("line {line}"), msg));
        let tok = toks
            .next()
            .ok_or_else(|| bad("expected vertex and face counts".into()))?;
        tok.parse::<u64>()
            .map_err(|_| bad(format!("bad count '{tok}'")))
    };
    Ok((count()?, count()?))
}

/// OFF: header keyword, counts, vertex lines, then face lines `n i1 .. in [colour]`.
pub fn read_off<R: BufRead>(r: R, want_faces: bool) -> Result<PointsFaces, Fail> {
    #[derive(PartialEq)]
    enum Stage {
        Keyword,
        Counts,
        Vertices,
        Faces,
    }
    let mut stage = Stage::Keyword;
    let (mut nv, mut nf) = (0u64, 0u64);
    let mut points = Vec::new();
    let mut faces = Vec::new();
    let mut faces_read = 0u64;
    let mut polygon = Vec::new();
    for_each_line(r, |line, content| {
        let mut toks = content.split_whitespace();
        if stage == Stage::Keyword {
            let word = toks.next().unwrap_or("");
            if !is_off_keyword(word) {
                return Err(Fail::Format(FormatError::NotOff));
            }
            let rest: Vec<&str> = toks.collect();
            if rest.first() == Some(&"BINARY") {
                return Err(Fail::Format(FormatError::BinaryOff));
            }
            stage = Stage::Counts;
            // Some writers put the counts on the keyword line.
            if rest.is_empty() {
                return Ok(true);
            }
            toks = content.split_whitespace();
            toks.next();
        }
        if stage == Stage::Counts {
            (nv, nf) = parse_counts(toks, line)?;
            stage = Stage::Vertices;
            points.reserve(nv.min(1 << 20) as usize);
            if nv == 0 {
                stage = Stage::Faces;
            }
            return Ok(nv > 0 || (want_faces && nf > 0));
        }
        if stage == Stage::Vertices {
            points.push(first_three(toks, line)?);
            if points.len() as u64 == nv {
                stage = Stage::Faces;
                return Ok(want_faces && nf > 0);
            }
            return Ok(true);
        }
        let n = toks
            .next()
            .map(|t| t.parse::<usize>())
            .transpose()
            .ok()
            .flatten()
            .ok_or_else(|| {
                Fail::Format(FormatError::bad_value(
                    format!("line {line}"),
                    "bad face vertex count",
                ))
            })?;
        polygon.clear();
        for _ in 0..n {
            let idx = toks
                .next()
                .and_then(|t| t.parse::<u64>().ok())
                .ok_or_else(|| {
                    Fail::Format(FormatError::bad_value(
                        format!("line {line}"),
                        "bad or missing vertex index",
                    ))
                })?;
            if idx >= nv || idx > u32::MAX as u64 {
                return Err(Fail::Format(FormatError::BadIndex {
                    triangle: faces.len() as u64,
                    index: idx as i64,
                    vertices: nv as usize,
                }));
            }
            polygon.push(idx as u32);
        }
        fan_triangulate(&polygon, &mut faces);
        faces_read += 1;
        Ok(faces_read < nf)
    })?;
    match stage {
        Stage::Keyword => return Err(Fail::Format(FormatError::Empty)),
        Stage::Counts => {
            return Err(Fail::Format(FormatError::Truncated {
                what: "OFF counts".into(),
                got: 0,
                expected: 2,
            }))
        }
        _ => {}
    }
    if (points.len() as u64) < nv {
        return Err(Fail::Format(FormatError::Truncated {
            what: "vertices".into(),
            got: points.len() as u64,
            expected: nv,
        }));
    }
    if want_faces && faces_read < nf {
        return Err(Fail::Format(FormatError::Truncated {
            what: "faces".into(),
            got: faces_read,
            expected: nf,
        }));
    }
    Ok((points, faces))
}

/// OBJ: `v x y z` lines give vertices; `f a/b/c ...` lines give faces (1-based, negative =
/// relative to the vertices so far). Everything else is ignored.
/// The colours of the common OBJ extension `v x y z r g b`: the numbers after the position
/// when there are exactly three (`v x y z w` is a weight, not a colour).
fn vertex_colour<'a>(
    mut toks: impl Iterator<Item = &'a str>,
    line: usize,
) -> Result<Option<[f64; 3]>, Fail> {
    let rest = [toks.next(), toks.next(), toks.next(), toks.next()];
    match rest {
        [Some(r), Some(g), Some(b), None] => Ok(Some([
            parse_f64(r, line)?,
            parse_f64(g, line)?,
            parse_f64(b, line)?,
        ])),
        _ => Ok(None),
    }
}

/// The attribute fields of an OBJ file: `red`, `green`, `blue` (double, the numbers as
/// written, usually 0..1) when its first vertex has a colour, none otherwise.
pub fn obj_fields<R: BufRead>(r: R) -> Result<Vec<AttributeField>, Fail> {
    let mut coloured = false;
    for_each_line(r, |line, content| {
        let mut toks = content.split_whitespace();
        if toks.next() != Some("v") {
            return Ok(true);
        }
        first_three(&mut toks, line)?;
        coloured = vertex_colour(toks, line)?.is_some();
        Ok(false)
    })?;
    Ok(obj_colour_fields(coloured))
}

fn obj_colour_fields(coloured: bool) -> Vec<AttributeField> {
    match coloured {
        true => ["red", "green", "blue"]
            .map(|n| AttributeField::new(n, AttributeType::F64))
            .to_vec(),
        false => Vec::new(),
    }
}

/// An OBJ file read: its vertices and triangles, and the vertex colours (rows of red, green,
/// blue) when they were asked for and the first vertex has one ([`obj_fields`]).
pub struct ObjRead {
    pub points: Vec<[f64; 3]>,
    pub faces: Vec<[u32; 3]>,
    pub colours: Option<Vec<f64>>,
}

impl ObjRead {
    /// The colours as attributes (none without colours).
    pub fn attributes(&mut self) -> super::Attributes {
        match self.colours.take() {
            Some(values) => super::Attributes {
                fields: obj_colour_fields(true),
                values,
            },
            None => super::Attributes::default(),
        }
    }
}

/// Reads an OBJ file; with `colours`, a file whose first vertex has a colour must have one
/// on every vertex (one clear error otherwise: the colours would not line up).
pub fn read_obj<R: BufRead>(r: R, want_faces: bool, colours: bool) -> Result<ObjRead, Fail> {
    let mut points: Vec<[f64; 3]> = Vec::new();
    let mut faces = Vec::new();
    let mut polygon = Vec::new();
    let mut rgb: Option<Vec<f64>> = None;
    for_each_line(r, |line, content| {
        let mut toks = content.split_whitespace();
        match toks.next() {
            Some("v") => {
                points.push(first_three(&mut toks, line)?);
                if colours {
                    match (vertex_colour(toks, line)?, &mut rgb) {
                        (Some(c), Some(all)) => all.extend_from_slice(&c),
                        (Some(c), None) if points.len() == 1 => rgb = Some(c.to_vec()),
                        (None, Some(_)) => {
                            return Err(Fail::Format(FormatError::bad_value(
                                format!("line {line}"),
                                "vertex without the colour the first vertex has \
                                 (--attributes none reads the positions only)",
                            )))
                        }
                        _ => {}
                    }
                }
            }
            Some("f") if want_faces => {
                polygon.clear();
                for tok in toks {
                    let first = tok.split('/').next().unwrap_or("");
                    let idx: i64 = first.parse().map_err(|_| {
                        Fail::Format(FormatError::bad_value(
                            format!("line {line}"),
                            format!("bad face index '{first}'"),
                        ))
                    })?;
                    let n = points.len() as i64;
                    let resolved = if idx < 0 { n + idx } else { idx - 1 };
                    if resolved < 0 || resolved >= n {
                        return Err(Fail::Format(FormatError::BadIndex {
                            triangle: faces.len() as u64,
                            index: idx,
                            vertices: points.len(),
                        }));
                    }
                    polygon.push(resolved as u32);
                }
                fan_triangulate(&polygon, &mut faces);
            }
            _ => {}
        }
        Ok(true)
    })?;
    Ok(ObjRead {
        points,
        faces,
        colours: rgb,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obj_vertex_colours_are_all_or_none() {
        let coloured = "# c\nv 1 2 3 0.5 0.25 1\nv 4 5 6 0 1 0.125\nf 1 2 1\n";
        let names: Vec<String> = obj_fields(coloured.as_bytes())
            .unwrap()
            .into_iter()
            .map(|f| f.name)
            .collect();
        assert_eq!(names, ["red", "green", "blue"]);
        let obj = read_obj(coloured.as_bytes(), true, true).unwrap();
        assert_eq!(obj.colours.unwrap(), [0.5, 0.25, 1.0, 0.0, 1.0, 0.125]);
        assert_eq!(obj.points, [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        assert!(read_obj(coloured.as_bytes(), false, false)
            .unwrap()
            .colours
            .is_none());
        // a weight is no colour; colours after an uncoloured first vertex are not read
        for plain in ["v 1 2 3 1\nv 4 5 6 1\n", "v 1 2 3\nv 4 5 6 1 1 1\n"] {
            assert!(obj_fields(plain.as_bytes()).unwrap().is_empty());
            assert!(read_obj(plain.as_bytes(), false, true)
                .unwrap()
                .colours
                .is_none());
        }
        // a vertex without the colour the first one has: one error naming its line
        let mixed = "v 1 2 3 0.5 0.5 0.5\nv 4 5 6\n";
        let Err(Fail::Format(e)) = read_obj(mixed.as_bytes(), false, true) else {
            panic!("mixed colours read");
        };
        assert!(e.to_string().contains("line 2"), "{e}");
        assert!(read_obj(mixed.as_bytes(), false, false).is_ok());
    }
}
