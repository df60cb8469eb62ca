//! STL records. STL is a triangle soup with float32 coordinates by definition: each facet
//! repeats its three corners (rounded to f32 when the input has more bits) and a unit normal
//! computed from them (zero for a degenerate triangle).

use std::io::{self, Write};

/// The 80-byte header (the comment, cut or zero-padded; it must not start with `solid`, which
/// readers take for ASCII STL) and the facet count.
pub fn write_binary_header(w: &mut impl Write, comment: &str, faces: u64) -> io::Result<()> {
    let faces = u32::try_from(faces)
        .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "STL holds < 2^32 facets"))?;
    let mut header = [0u8; 80];
    let text = comment.strip_prefix("solid").unwrap_or(comment).as_bytes();
    let n = text.len().min(80);
    header[..n].copy_from_slice(&text[..n]);
    w.write_all(&header)?;
    w.write_all(&faces.to_le_bytes())
}

/// The unit normal of a counter-clockwise triangle, computed in f64 from its f32 corners.
fn normal(t: &[[f32; 3]; 3]) -> [f32; 3] {
    let p = t.map(|v| glam::DVec3::from(v.map(f64::from)));
    let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
    [n.x as f32, n.y as f32, n.z as f32]
}

/// One 50-byte binary facet: normal, three corners, a zero attribute count.
pub fn write_binary_facet(w: &mut impl Write, t: &[[f32; 3]; 3]) -> io::Result<()> {
    let mut rec = [0u8; 50];
    let values = std::iter::once(normal(t)).chain(t.iter().copied());
    for (k, v) in values.flatten().enumerate() {
        rec[4 * k..4 * k + 4].copy_from_slice(&v.to_le_bytes());
    }
    w.write_all(&rec)
}

/// One ASCII facet; `{}` prints the shortest decimal that reads back to the same f32.
pub fn write_ascii_facet(w: &mut impl Write, t: &[[f32; 3]; 3]) -> io::Result<()> {
    let n = normal(t);
    writeln!(w, "facet normal {} {} {}\nouter loop", n[0], n[1], n[2])?;
    for v in t {
        writeln!(w, "vertex {} {} {}", v[0], v[1], v[2])?;
    }
    writeln!(w, "endloop\nendfacet")
}
