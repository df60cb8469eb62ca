//! Mesh writers: binary little-endian PLY, or OBJ by extension. Output goes to a temporary file
//! in the destination directory and is renamed into place, so a failure leaves nothing partial.

use super::error::OutputError;
use crate::mesh::Mesh;
use std::io::Write;
use std::path::Path;

/// Writes `mesh` to `path` (OBJ when the extension is `.obj`, binary PLY otherwise).
///
/// PLY vertices are `float`, unless a finite coordinate does not fit f32 ([`fits_f32`]), in
/// which case the whole vertex element is written as `double` rather than turning it into
/// infinity or zero.
pub fn write_mesh(path: &Path, mesh: &Mesh) -> Result<(), OutputError> {
    check_indices(mesh)?;
    let io_err = |err| OutputError::Io {
        path: path.to_path_buf(),
        err,
    };
    if path.is_dir() {
        return Err(OutputError::IsDirectory {
            path: path.to_path_buf(),
        });
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        let dir = dir.to_path_buf();
        return Err(if dir.exists() {
            OutputError::NotADirectory { dir }
        } else {
            OutputError::MissingDir { dir }
        });
    }
    let is_obj = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
    super::atomic::write_atomically(path, |w| {
        if is_obj {
            write_obj(w, mesh)
        } else {
            write_ply(w, mesh)
        }
    })
    .map_err(io_err)
}

fn check_indices(mesh: &Mesh) -> Result<(), OutputError> {
    let n = mesh.vertices.len();
    if n > i32::MAX as usize || mesh.faces.len() > i32::MAX as usize {
        return Err(OutputError::TooLarge {
            vertices: n,
            faces: mesh.faces.len(),
        });
    }
    for (face, tri) in mesh.faces.iter().enumerate() {
        if let Some(&index) = tri.iter().find(|&&v| v as usize >= n) {
            return Err(OutputError::BadIndex {
                face,
                index,
                vertices: n,
            });
        }
    }
    Ok(())
}

/// Whether `v` survives storage as f32 to f32 precision: not beyond f32's range, and not so
/// small (1e-200) that it would become zero or lose precision as an f32 subnormal.
pub fn fits_f32(v: f64) -> bool {
    !v.is_finite() || v == 0.0 || (f32::MIN_POSITIVE as f64..=f32::MAX as f64).contains(&v.abs())
}

fn write_ply<W: Write>(w: &mut W, mesh: &Mesh) -> std::io::Result<()> {
    let double = !mesh.vertices.iter().flatten().all(|&v| fits_f32(v));
    let ty = if double { "double" } else { "float" };
    write!(
        w,
        "ply\nformat binary_little_endian 1.0\ncomment written by circmesh\n\
         element vertex {}\nproperty {ty} x\nproperty {ty} y\nproperty {ty} z\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.vertices.len(),
        mesh.faces.len()
    )?;
    for v in &mesh.vertices {
        for &c in v {
            if double {
                w.write_all(&c.to_le_bytes())?;
            } else {
                w.write_all(&(c as f32).to_le_bytes())?;
            }
        }
    }
    let mut rec = [0u8; 13];
    rec[0] = 3;
    for f in &mesh.faces {
        for (k, &i) in f.iter().enumerate() {
            // check_indices bounded every index by the vertex count, itself below i32::MAX.
            rec[1 + 4 * k..5 + 4 * k].copy_from_slice(&(i as i32).to_le_bytes());
        }
        w.write_all(&rec)?;
    }
    Ok(())
}

fn write_obj<W: Write>(w: &mut W, mesh: &Mesh) -> std::io::Result<()> {
    writeln!(w, "# written by circmesh")?;
    for [x, y, z] in &mesh.vertices {
        // `{}` prints the shortest representation that reads back to the same f64.
        writeln!(w, "v {x} {y} {z}")?;
    }
    for [a, b, c] in &mesh.faces {
        writeln!(w, "f {} {} {}", a + 1, b + 1, c + 1)?;
    }
    Ok(())
}
