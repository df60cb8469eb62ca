//! The one mesh writer: binary little-endian PLY, or OBJ by extension. The in-memory mesh
//! ([`write_mesh`]), the streamed output of an out-of-core run and the `--stream` tile files
//! all encode through [`MeshEncoder`] and reach the disk through [`write_mesh_file`], which
//! checks the destination and writes with [`super::atomic::write_atomically`] (data synced,
//! renamed into place, directory synced), so a failure leaves nothing partial. The checks a
//! CLI run makes on its output path before any work are here too.

use super::error::OutputError;
use crate::mesh::Mesh;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// The comment line of every output mesh (tile files name their tile instead).
pub const OUTPUT_COMMENT: &str = "written by circmesh";

/// Mesh file formats circmesh writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshFormat {
    /// Binary little-endian PLY.
    Ply,
    /// Wavefront OBJ text.
    Obj,
}

impl MeshFormat {
    /// OBJ when the extension is `.obj` (any case), binary PLY otherwise.
    pub fn of_path(path: &Path) -> MeshFormat {
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("obj"))
        {
            MeshFormat::Obj
        } else {
            MeshFormat::Ply
        }
    }
}

/// What a mesh file declares before its body. PLY needs the counts in its header, so a writer
/// that streams its vertices and faces must know them beforehand; the encoder holds it to them.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshLayout {
    pub format: MeshFormat,
    /// The comment line (`comment ...` in PLY, `# ...` in OBJ).
    pub comment: String,
    pub vertices: u64,
    pub faces: u64,
    /// PLY coordinates as `double` instead of `float` (see [`needs_double`]).
    pub double: bool,
    /// PLY only: each vertex carries a `uint gid` (its index in the whole cloud).
    pub vertex_ids: bool,
    /// PLY only: each face carries a `uint fragment` (its winding fragment).
    pub face_fragments: bool,
}

impl MeshLayout {
    /// The layout of an output mesh at `path`: format by extension, no extra properties.
    pub fn output(path: &Path, vertices: u64, faces: u64, double: bool) -> MeshLayout {
        MeshLayout {
            format: MeshFormat::of_path(path),
            comment: OUTPUT_COMMENT.to_string(),
            vertices,
            faces,
            double,
            vertex_ids: false,
            face_fragments: false,
        }
    }

    fn write_header(&self, w: &mut impl Write) -> io::Result<()> {
        if self.format == MeshFormat::Obj {
            if self.vertex_ids || self.face_fragments {
                return Err(invalid("OBJ files carry no vertex ids or face fragments"));
            }
            return writeln!(w, "# {}", self.comment);
        }
        let ty = if self.double { "double" } else { "float" };
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment {}\nelement vertex {}\n\
             property {ty} x\nproperty {ty} y\nproperty {ty} z\n",
            self.comment, self.vertices
        )?;
        if self.vertex_ids {
            writeln!(w, "property uint gid")?;
        }
        write!(
            w,
            "element face {}\nproperty list uchar int vertex_indices\n",
            self.faces
        )?;
        if self.face_fragments {
            writeln!(w, "property uint fragment")?;
        }
        writeln!(w, "end_header")
    }
}

/// Whether PLY must store these coordinates as `double`: some one would change as f32
/// ([`exact_in_f32`]). Output vertices are the input points bit for bit, so a georeferenced
/// double cloud (x ~ 512345, where an f32 step is 1/32) stays double, while a cloud read from
/// a float file stays as compact as it came.
pub fn needs_double<'a>(coords: impl IntoIterator<Item = &'a f64>) -> bool {
    !coords.into_iter().all(|&c| exact_in_f32(c))
}

/// Whether `v` is stored exactly by an f32 (a round trip, not a range check). NaN counts as
/// exact: it stays NaN, and NaN points are never part of the mesh.
pub fn exact_in_f32(v: f64) -> bool {
    v.is_nan() || (v as f32) as f64 == v
}

fn invalid(msg: impl Into<String>) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, msg.into())
}

/// Encodes the body of a mesh file: all vertices, then all faces, exactly as many as the
/// layout declares, each with the extra properties it declares.
pub struct MeshEncoder<'a, W: Write> {
    w: &'a mut W,
    layout: &'a MeshLayout,
    vertices: u64,
    faces: u64,
}

impl<W: Write> MeshEncoder<'_, W> {
    /// The next vertex; `id` is given exactly when the layout has vertex ids.
    pub fn vertex(&mut self, p: &[f64; 3], id: Option<u32>) -> io::Result<()> {
        if self.faces > 0 || self.vertices == self.layout.vertices {
            return Err(invalid(
                "more vertices than declared, or a vertex after faces",
            ));
        }
        if id.is_some() != self.layout.vertex_ids {
            return Err(invalid(
                "vertex id given for a layout without ids, or missing",
            ));
        }
        self.vertices += 1;
        match self.layout.format {
            // `{}` prints the shortest representation that reads back to the same f64.
            MeshFormat::Obj => writeln!(self.w, "v {} {} {}", p[0], p[1], p[2]),
            MeshFormat::Ply => {
                for &c in p {
                    if self.layout.double {
                        self.w.write_all(&c.to_le_bytes())?;
                    } else {
                        self.w.write_all(&(c as f32).to_le_bytes())?;
                    }
                }
                match id {
                    Some(g) => self.w.write_all(&g.to_le_bytes()),
                    None => Ok(()),
                }
            }
        }
    }

    /// The next face (indices into the vertices of this file); `fragment` is given exactly
    /// when the layout has face fragments.
    pub fn face(&mut self, f: [u32; 3], fragment: Option<u32>) -> io::Result<()> {
        if self.vertices != self.layout.vertices || self.faces == self.layout.faces {
            return Err(invalid(
                "a face before all vertices, or more faces than declared",
            ));
        }
        if let Some(&index) = f.iter().find(|&&i| i as u64 >= self.vertices) {
            return Err(invalid(format!(
                "face {} refers to vertex {index} of {}",
                self.faces, self.vertices
            )));
        }
        if fragment.is_some() != self.layout.face_fragments {
            return Err(invalid(
                "face fragment given for a layout without, or missing",
            ));
        }
        self.faces += 1;
        match self.layout.format {
            MeshFormat::Obj => writeln!(self.w, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1),
            MeshFormat::Ply => {
                let mut rec = [0u8; 17];
                rec[0] = 3;
                for (k, &i) in f.iter().enumerate() {
                    // below the vertex count, itself at most i32::MAX (write_mesh_file)
                    rec[1 + 4 * k..5 + 4 * k].copy_from_slice(&(i as i32).to_le_bytes());
                }
                let len = match fragment {
                    Some(fr) => {
                        rec[13..].copy_from_slice(&fr.to_le_bytes());
                        17
                    }
                    None => 13,
                };
                self.w.write_all(&rec[..len])
            }
        }
    }

    fn check_complete(&self) -> io::Result<()> {
        if (self.vertices, self.faces) == (self.layout.vertices, self.layout.faces) {
            return Ok(());
        }
        Err(invalid(format!(
            "wrote {} of {} vertices and {} of {} faces",
            self.vertices, self.layout.vertices, self.faces, self.layout.faces
        )))
    }
}

/// Encodes a mesh file into `w`: the header of `layout`, then what `body` encodes, which
/// must be exactly the declared vertices and faces.
pub fn encode_mesh<W: Write>(
    w: &mut W,
    layout: &MeshLayout,
    body: impl FnOnce(&mut MeshEncoder<'_, W>) -> io::Result<()>,
) -> io::Result<()> {
    layout.write_header(w)?;
    let mut enc = MeshEncoder {
        w,
        layout,
        vertices: 0,
        faces: 0,
    };
    body(&mut enc)?;
    enc.check_complete()
}

/// Writes the mesh file `path` with the layout and body of [`encode_mesh`], atomically and
/// durably (see the module docs). On any error an existing file at `path` is unchanged.
pub fn write_mesh_file(
    path: &Path,
    layout: &MeshLayout,
    body: impl FnOnce(&mut MeshEncoder<'_, BufWriter<&File>>) -> io::Result<()>,
) -> Result<(), OutputError> {
    check_destination(path)?;
    // PLY indices are `int`
    if layout.vertices > i32::MAX as u64 || layout.faces > i32::MAX as u64 {
        return Err(OutputError::TooLarge {
            vertices: layout.vertices as usize,
            faces: layout.faces as usize,
        });
    }
    super::atomic::write_atomically(path, |w| encode_mesh(w, layout, body)).map_err(|err| {
        OutputError::Io {
            path: path.to_path_buf(),
            err,
        }
    })
}

/// Writes `mesh` to `path` (OBJ when the extension is `.obj`, binary PLY otherwise).
///
/// PLY vertices are `float` when every coordinate is an f32 value, else `double`
/// ([`needs_double`]): the output vertices are the input points bit for bit.
pub fn write_mesh(path: &Path, mesh: &Mesh) -> Result<(), OutputError> {
    check_indices(mesh)?;
    let layout = MeshLayout::output(
        path,
        mesh.vertices.len() as u64,
        mesh.faces.len() as u64,
        needs_double(mesh.vertices.iter().flatten()),
    );
    write_mesh_file(path, &layout, |enc| {
        mesh.vertices.iter().try_for_each(|p| enc.vertex(p, None))?;
        mesh.faces.iter().try_for_each(|&f| enc.face(f, None))
    })
}

/// Refuses, before a temporary file exists, a face index beyond the vertices, naming the face.
fn check_indices(mesh: &Mesh) -> Result<(), OutputError> {
    let n = mesh.vertices.len();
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

/// The directory a file at `path` is created in.
fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// What every output write checks first: `path` is not a directory and its directory exists.
fn check_destination(path: &Path) -> Result<(), OutputError> {
    if path.is_dir() {
        return Err(OutputError::IsDirectory {
            path: path.to_path_buf(),
        });
    }
    let dir = parent_dir(path);
    if dir.is_dir() {
        return Ok(());
    }
    Err(if dir.exists() {
        OutputError::NotADirectory { dir }
    } else {
        OutputError::MissingDir { dir }
    })
}

/// Fails early, with one line, when `output` cannot be created: its directory is missing or
/// not writable, or it is a special file. Probes with a temporary file that is removed at once.
pub fn check_output_path(output: &Path) -> Result<(), OutputError> {
    check_destination(output)?;
    let io_err = |err| OutputError::Io {
        path: output.to_path_buf(),
        err,
    };
    // devices, FIFOs and sockets are refused; a symbolic link is written through, so the
    // probe goes where its target is
    let target = super::atomic::replace_target(output).map_err(io_err)?;
    let dir = parent_dir(&target);
    crate::cleanup::track(|| tempfile::NamedTempFile::new_in(&dir))
        .map(drop)
        .map_err(io_err)
}

/// Fails when `output` names the file `input` (also through another path or a hard link):
/// the run would replace its own input.
pub fn check_output_is_not_input(input: &Path, output: &Path) -> Result<(), OutputError> {
    let same = match (std::fs::metadata(input), std::fs::metadata(output)) {
        #[cfg(unix)]
        (Ok(a), Ok(b)) => {
            use std::os::unix::fs::MetadataExt;
            a.dev() == b.dev() && a.ino() == b.ino()
        }
        #[cfg(not(unix))]
        (Ok(_), Ok(_)) => std::fs::canonicalize(input).ok() == std::fs::canonicalize(output).ok(),
        _ => false,
    };
    if same {
        return Err(OutputError::SameAsInput {
            path: output.to_path_buf(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout(format: MeshFormat, vertices: u64, faces: u64) -> MeshLayout {
        MeshLayout {
            format,
            comment: OUTPUT_COMMENT.into(),
            vertices,
            faces,
            double: false,
            vertex_ids: false,
            face_fragments: false,
        }
    }

    fn encoded(
        layout: &MeshLayout,
        body: impl FnOnce(&mut MeshEncoder<'_, Vec<u8>>) -> io::Result<()>,
    ) -> io::Result<Vec<u8>> {
        let mut out = Vec::new();
        encode_mesh(&mut out, layout, body)?;
        Ok(out)
    }

    #[test]
    fn counts_order_and_properties_are_held_to_the_layout() {
        let l = layout(MeshFormat::Ply, 3, 1);
        let p = [0.0; 3];
        // too few faces, too few vertices, too many vertices, a face first, a bad index
        assert!(encoded(&l, |e| (0..3).try_for_each(|_| e.vertex(&p, None))).is_err());
        assert!(encoded(&l, |e| e.vertex(&p, None)).is_err());
        assert!(encoded(&l, |e| (0..4).try_for_each(|_| e.vertex(&p, None))).is_err());
        assert!(encoded(&l, |e| e.face([0, 1, 2], None)).is_err());
        let bad_index = |e: &mut MeshEncoder<'_, Vec<u8>>| {
            (0..3).try_for_each(|_| e.vertex(&p, None))?;
            e.face([0, 1, 3], None)
        };
        assert!(encoded(&l, bad_index).is_err());
        // extra properties only where declared
        assert!(encoded(&l, |e| e.vertex(&p, Some(7))).is_err());
        let ok = |e: &mut MeshEncoder<'_, Vec<u8>>| {
            (0..3).try_for_each(|_| e.vertex(&p, None))?;
            e.face([0, 1, 2], None)
        };
        let plain = encoded(&l, ok).unwrap();
        let tagged = MeshLayout {
            vertex_ids: true,
            face_fragments: true,
            ..l.clone()
        };
        assert!(encoded(&tagged, ok).is_err());
        let with_ids = encoded(&tagged, |e| {
            (0..3).try_for_each(|g| e.vertex(&p, Some(g)))?;
            e.face([0, 1, 2], Some(5))
        })
        .unwrap();
        // 4 bytes more per vertex and per face, plus the two property lines
        let extra_header = "property uint gid\nproperty uint fragment\n".len();
        assert_eq!(with_ids.len(), plain.len() + extra_header + 3 * 4 + 4);
        // OBJ has no place for them
        let obj = MeshLayout {
            format: MeshFormat::Obj,
            ..tagged
        };
        assert!(encoded(&obj, |_| Ok(())).is_err());
    }

    #[test]
    fn coordinates_f32_would_change_switch_the_whole_element_to_double() {
        let f32_values = [
            0.0,
            -0.0,
            0.5,
            1e-30f32 as f64,
            1e30f32 as f64,
            f64::NAN,
            f64::INFINITY,
        ];
        assert!(!needs_double(&f32_values));
        assert!(needs_double(&[1.0, 1e300]));
        assert!(needs_double(&[1e-200]));
        // UTM-like: in f32's range, but not one of its values
        assert!(needs_double(&[512_345.123]));
        assert!(needs_double(&[0.1]));
    }
}
