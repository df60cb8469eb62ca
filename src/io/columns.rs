//! Point text with columns: XYZ, CSV, TXT and Leica PTS. Values are separated by whitespace,
//! commas or semicolons; `#` starts a comment. Header lines before the first point name the
//! columns (`x y z intensity`, `X,Y,Z,R,G,B`, CloudCompare's `//X,Y,Z,...`, quoted names,
//! `easting northing elevation`): x, y and z are read from the columns so named, from the
//! first three without a header. In PTS each scan starts with a line holding its point
//! count (`x y z [intensity [r g b]]` lines follow), and the counts are checked. Streamed line
//! by line in chunks.

use super::error::FormatError;
use super::tokens::read_line_capped;
use super::Fail;
use std::io::BufRead;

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

/// The x, y, z column indices a header line names, if it names all three.
fn named_columns(content: &str) -> Option<[usize; 3]> {
    let content = content.trim_start().trim_start_matches("//");
    let names: Vec<String> = tokens(content)
        .map(|t| {
            t.trim_matches(|c| c == '"' || c == '\'')
                .to_ascii_lowercase()
        })
        .collect();
    let mut at = [0; 3];
    for (k, aliases) in NAMES.iter().enumerate() {
        at[k] = names.iter().position(|n| aliases.contains(&n.as_str()))?;
    }
    Some(at)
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
    scan: Option<Scan>,
}

impl ColumnReader {
    /// The point on `content` (line `line`), or `None` for a header or count line.
    fn line(&mut self, line: usize, content: &str) -> Result<Option<[f64; 3]>, Fail> {
        let values: Vec<&str> = tokens(content).collect();
        let numeric = values.iter().all(|t| t.parse::<f64>().is_ok());
        if self.xyz.is_none() && !numeric {
            self.header = Some((line, content.chars().take(80).collect()));
            if let Some(at) = named_columns(content) {
                self.xyz = Some(at);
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

/// Streams the points of a column text file (`pts`: Leica PTS) in chunks to `f`; returns
/// their number.
pub fn stream_columns<R: BufRead>(
    mut r: R,
    pts: bool,
    f: &mut dyn FnMut(&[[f64; 3]]),
) -> Result<u64, Fail> {
    let mut reader = ColumnReader {
        pts,
        xyz: None,
        header: None,
        scan: None,
    };
    let mut chunk = Vec::with_capacity(CHUNK);
    let mut count = 0u64;
    let mut text = String::new();
    let mut line = 0;
    while read_line_capped(&mut r, &mut text)? > 0 {
        line += 1;
        let content = text.split('#').next().unwrap_or("").trim();
        if content.is_empty() {
            continue;
        }
        if let Some(p) = reader.line(line, content)? {
            chunk.push(p);
            if chunk.len() == CHUNK {
                count += chunk.len() as u64;
                f(&chunk);
                chunk.clear();
            }
        }
    }
    if reader.scan.as_ref().is_some_and(|s| s.left > 0) {
        return Err(reader.short_scan(line));
    }
    count += chunk.len() as u64;
    f(&chunk);
    Ok(count)
}

/// Reads every point of a column text file (`pts`: Leica PTS).
pub fn read_columns<R: BufRead>(r: R, pts: bool) -> Result<Vec<[f64; 3]>, Fail> {
    let mut points = Vec::new();
    stream_columns(r, pts, &mut |c| points.extend_from_slice(c))?;
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str, pts: bool) -> Result<Vec<[f64; 3]>, String> {
        read_columns(text.as_bytes(), pts).map_err(|e| match e {
            Fail::Format(f) => f.to_string(),
            Fail::Io(e) => e.to_string(),
        })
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
