//! The one mesh writer: PLY (binary or ASCII), OBJ, OFF or STL (binary or ASCII), the format
//! following the extension. The in-memory mesh ([`write_mesh`]), the streamed output of an
//! out-of-core run and the `--stream` tile files all encode through [`MeshEncoder`] and reach the disk through [`write_mesh_file`], which
//! checks the destination and writes with [`super::atomic::write_atomically`] (data synced,
//! renamed into place, directory synced), so a failure leaves nothing partial.

use super::attributes::{colour_fields, AttributeField, Attributes};
use super::error::OutputError;
use super::exact::needs_double;
use super::output_path::check_destination;
use super::stl;
use crate::mesh::Mesh;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

/// The comment line of every output mesh (tile files name their tile instead).
pub const OUTPUT_COMMENT: &str = "written by circmesh";

/// Mesh file formats circmesh writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshFormat {
    /// Binary little-endian PLY.
    Ply,
    /// ASCII PLY (coordinates as shortest round-trip decimals).
    PlyAscii,
    /// Wavefront OBJ text.
    Obj,
    /// OFF text.
    Off,
    /// Binary STL: a triangle soup of float32 coordinates.
    Stl,
    /// ASCII STL: the same float32 triangle soup as text.
    StlAscii,
}

impl MeshFormat {
    /// The format an output name asks for: by its extension (any case), binary PLY without
    /// one; `ascii` picks the text encoding of PLY and STL (OBJ and OFF are text anyway).
    /// `None` for an extension circmesh does not write.
    pub fn for_output(path: &Path, ascii: bool) -> Option<MeshFormat> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        Some(match (ext.as_deref(), ascii) {
            (None | Some("ply"), false) => MeshFormat::Ply,
            (None | Some("ply"), true) => MeshFormat::PlyAscii,
            (Some("obj"), _) => MeshFormat::Obj,
            (Some("off"), _) => MeshFormat::Off,
            (Some("stl"), false) => MeshFormat::Stl,
            (Some("stl"), true) => MeshFormat::StlAscii,
            _ => return None,
        })
    }

    /// [`Self::for_output`] in binary, PLY for an extension it does not know.
    pub fn of_path(path: &Path) -> MeshFormat {
        Self::for_output(path, false).unwrap_or(MeshFormat::Ply)
    }

    /// Whether the format stores float32 coordinates whatever the input (STL): vertices
    /// that are not f32 values are rounded ([`rounded_in_f32`] counts them).
    pub fn is_float32(self) -> bool {
        matches!(self, MeshFormat::Stl | MeshFormat::StlAscii)
    }

    /// The name `mesh --json` reports.
    pub fn name(self) -> &'static str {
        match self {
            MeshFormat::Ply => "PLY (binary little endian)",
            MeshFormat::PlyAscii => "PLY (ascii)",
            MeshFormat::Obj => "OBJ",
            MeshFormat::Off => "OFF",
            MeshFormat::Stl => "STL (binary)",
            MeshFormat::StlAscii => "STL (ascii)",
        }
    }

    fn is_ply(self) -> bool {
        matches!(self, MeshFormat::Ply | MeshFormat::PlyAscii)
    }

    /// Which of `fields` the format stores: all in PLY, the colours in OBJ, none in OFF/STL.
    pub fn stores(self, fields: &[AttributeField]) -> Vec<bool> {
        let colours = colour_fields(fields).map(|(at, _)| at);
        (0..fields.len())
            .map(|i| match self {
                MeshFormat::Ply | MeshFormat::PlyAscii => true,
                MeshFormat::Obj => colours.is_some_and(|at| at.contains(&i)),
                _ => false,
            })
            .collect()
    }
}

/// What a mesh file declares before its body. PLY and OFF need the counts in their header
/// (STL the face count), so a writer that streams its vertices and faces must know them
/// beforehand; the encoder holds it to them.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshLayout {
    pub format: MeshFormat,
    /// The comment line (`comment ...` in PLY, `# ...` in OBJ, the STL header; OFF has none).
    pub comment: String,
    pub vertices: u64,
    pub faces: u64,
    /// PLY coordinates as `double` instead of `float` (see [`needs_double`]).
    pub double: bool,
    /// PLY only: each vertex carries a `uint gid` (its index in the whole cloud).
    pub vertex_ids: bool,
    /// PLY only: each face carries a `uint fragment` (its winding fragment) and a `uchar
    /// source` (the stage that made it; see [`TileFace`]).
    pub tile_faces: bool,
    /// Per-vertex attributes after the coordinates: PLY stores each with its name and type,
    /// OBJ the colours among them ([`colour_fields`]), OFF and STL none
    /// ([`MeshFormat::stores`]).
    pub attributes: Vec<AttributeField>,
}

/// The extra properties of a face in a tile file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TileFace {
    pub fragment: u32,
    /// `crate::mesh::complete`'s source tag: 0 confident, 1 second chance, 2 geometric,
    /// 3 hole filling.
    pub source: u8,
}

impl MeshLayout {
    /// The layout of an output mesh in `format`, with no extra properties.
    pub fn output(format: MeshFormat, vertices: u64, faces: u64, double: bool) -> MeshLayout {
        MeshLayout {
            format,
            comment: OUTPUT_COMMENT.to_string(),
            vertices,
            faces,
            double,
            vertex_ids: false,
            tile_faces: false,
            attributes: Vec::new(),
        }
    }

    /// This layout with per-vertex `attributes`.
    pub fn with_attributes(self, attributes: Vec<AttributeField>) -> MeshLayout {
        MeshLayout { attributes, ..self }
    }

    fn write_header(&self, w: &mut impl Write) -> io::Result<()> {
        if !self.format.is_ply() && (self.vertex_ids || self.tile_faces) {
            return Err(invalid(
                "only PLY files carry vertex ids or tile face properties",
            ));
        }
        match self.format {
            MeshFormat::Ply | MeshFormat::PlyAscii => self.write_ply_header(w),
            MeshFormat::Obj => writeln!(w, "# {}", self.comment),
            MeshFormat::Off => writeln!(w, "OFF\n{} {} 0", self.vertices, self.faces),
            MeshFormat::Stl => stl::write_binary_header(w, &self.comment, self.faces),
            MeshFormat::StlAscii => writeln!(w, "solid circmesh"),
        }
    }

    fn write_ply_header(&self, w: &mut impl Write) -> io::Result<()> {
        let ty = if self.double { "double" } else { "float" };
        let encoding = match self.format {
            MeshFormat::PlyAscii => "ascii",
            _ => "binary_little_endian",
        };
        write!(
            w,
            "ply\nformat {encoding} 1.0\ncomment {}\nelement vertex {}\n\
             property {ty} x\nproperty {ty} y\nproperty {ty} z\n",
            self.comment, self.vertices
        )?;
        for a in &self.attributes {
            writeln!(w, "property {} {}", a.ty.ply_name(), a.name)?;
        }
        if self.vertex_ids {
            writeln!(w, "property uint gid")?;
        }
        write!(
            w,
            "element face {}\nproperty list uchar int vertex_indices\n",
            self.faces
        )?;
        if self.tile_faces {
            writeln!(w, "property uint fragment\nproperty uchar source")?;
        }
        writeln!(w, "end_header")
    }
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
    /// STL only: the vertices as stored (float32), for the triangles that name them.
    stl_vertices: Vec<[f32; 3]>,
    /// OBJ only: the colour attributes and their full-intensity values.
    obj_colours: Option<([usize; 3], [f64; 3])>,
    /// A binary PLY record's attribute bytes, reused.
    scratch: Vec<u8>,
}

impl<W: Write> MeshEncoder<'_, W> {
    /// The next vertex of a layout without attributes; `id` is given exactly when the layout
    /// has vertex ids.
    pub fn vertex(&mut self, p: &[f64; 3], id: Option<u32>) -> io::Result<()> {
        self.vertex_with(p, id, &[])
    }

    /// The next vertex with its values of the layout's attributes (one per attribute).
    pub fn vertex_with(&mut self, p: &[f64; 3], id: Option<u32>, values: &[f64]) -> io::Result<()> {
        if values.len() != self.layout.attributes.len() {
            return Err(invalid(format!(
                "{} attribute values for {} attributes",
                values.len(),
                self.layout.attributes.len()
            )));
        }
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
            MeshFormat::Obj => match self.obj_colours {
                // the common extension: `v x y z r g b`, colours in 0..1
                Some((at, full)) => writeln!(
                    self.w,
                    "v {} {} {} {} {} {}",
                    p[0],
                    p[1],
                    p[2],
                    values[at[0]] / full[0],
                    values[at[1]] / full[1],
                    values[at[2]] / full[2]
                ),
                None => writeln!(self.w, "v {} {} {}", p[0], p[1], p[2]),
            },
            MeshFormat::Off => writeln!(self.w, "{} {} {}", p[0], p[1], p[2]),
            MeshFormat::PlyAscii => {
                write!(self.w, "{} {} {}", p[0], p[1], p[2])?;
                for (a, &v) in self.layout.attributes.iter().zip(values) {
                    write!(self.w, " {}", a.ty.format(v))?;
                }
                match id {
                    Some(g) => writeln!(self.w, " {g}"),
                    None => writeln!(self.w),
                }
            }
            MeshFormat::Ply => {
                for &c in p {
                    if self.layout.double {
                        self.w.write_all(&c.to_le_bytes())?;
                    } else {
                        self.w.write_all(&(c as f32).to_le_bytes())?;
                    }
                }
                if !values.is_empty() {
                    self.scratch.clear();
                    for (a, &v) in self.layout.attributes.iter().zip(values) {
                        a.ty.encode_le(v, &mut self.scratch);
                    }
                    self.w.write_all(&self.scratch)?;
                }
                match id {
                    Some(g) => self.w.write_all(&g.to_le_bytes()),
                    None => Ok(()),
                }
            }
            MeshFormat::Stl | MeshFormat::StlAscii => {
                self.stl_vertices.push(p.map(|c| c as f32));
                Ok(())
            }
        }
    }

    /// The next face (indices into the vertices of this file); `tile` is given exactly when
    /// the layout has tile face properties.
    pub fn face(&mut self, f: [u32; 3], tile: Option<TileFace>) -> io::Result<()> {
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
        if tile.is_some() != self.layout.tile_faces {
            return Err(invalid(
                "tile face properties given for a layout without, or missing",
            ));
        }
        self.faces += 1;
        match self.layout.format {
            MeshFormat::Obj => writeln!(self.w, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1),
            MeshFormat::Off => writeln!(self.w, "3 {} {} {}", f[0], f[1], f[2]),
            MeshFormat::PlyAscii => {
                write!(self.w, "3 {} {} {}", f[0], f[1], f[2])?;
                match tile {
                    Some(t) => writeln!(self.w, " {} {}", t.fragment, t.source),
                    None => writeln!(self.w),
                }
            }
            MeshFormat::Ply => {
                let mut rec = [0u8; 18];
                rec[0] = 3;
                for (k, &i) in f.iter().enumerate() {
                    // below the vertex count, itself at most i32::MAX (write_mesh_file)
                    rec[1 + 4 * k..5 + 4 * k].copy_from_slice(&(i as i32).to_le_bytes());
                }
                let len = match tile {
                    Some(t) => {
                        rec[13..17].copy_from_slice(&t.fragment.to_le_bytes());
                        rec[17] = t.source;
                        18
                    }
                    None => 13,
                };
                self.w.write_all(&rec[..len])
            }
            MeshFormat::Stl | MeshFormat::StlAscii => {
                let tri = f.map(|i| self.stl_vertices[i as usize]);
                if self.layout.format == MeshFormat::Stl {
                    stl::write_binary_facet(self.w, &tri)
                } else {
                    stl::write_ascii_facet(self.w, &tri)
                }
            }
        }
    }

    fn finish(&mut self) -> io::Result<()> {
        if (self.vertices, self.faces) != (self.layout.vertices, self.layout.faces) {
            return Err(invalid(format!(
                "wrote {} of {} vertices and {} of {} faces",
                self.vertices, self.layout.vertices, self.faces, self.layout.faces
            )));
        }
        match self.layout.format {
            MeshFormat::StlAscii => writeln!(self.w, "endsolid circmesh"),
            _ => Ok(()),
        }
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
        stl_vertices: Vec::new(),
        obj_colours: match layout.format {
            MeshFormat::Obj => colour_fields(&layout.attributes),
            _ => None,
        },
        scratch: Vec::new(),
    };
    body(&mut enc)?;
    enc.finish()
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

/// Writes `mesh` to `path` in the format of its extension ([`MeshFormat::of_path`]).
pub fn write_mesh(path: &Path, mesh: &Mesh) -> Result<(), OutputError> {
    write_mesh_as(path, mesh, MeshFormat::of_path(path))
}

/// Writes `mesh` to `path` in `format`.
///
/// PLY vertices are `float` when every coordinate is an f32 value, else `double`
/// ([`needs_double`]); OBJ and OFF print shortest round-trip decimals: the output vertices
/// are the input points bit for bit. STL stores float32 ([`MeshFormat::is_float32`]).
pub fn write_mesh_as(path: &Path, mesh: &Mesh, format: MeshFormat) -> Result<(), OutputError> {
    write_mesh_with(path, mesh, format, &Attributes::default())
}

/// [`write_mesh_as`] with per-vertex `attributes` (one row per vertex, or no fields): those
/// the format stores ([`MeshFormat::stores`]) are written, the others left out.
pub fn write_mesh_with(
    path: &Path,
    mesh: &Mesh,
    format: MeshFormat,
    attributes: &Attributes,
) -> Result<(), OutputError> {
    check_indices(mesh)?;
    let n = mesh.vertices.len();
    if !attributes.fields.is_empty() && attributes.values.len() != n * attributes.fields.len() {
        return Err(OutputError::Io {
            path: path.to_path_buf(),
            err: invalid(format!(
                "{} attribute values for {n} vertices of {} attributes",
                attributes.values.len(),
                attributes.fields.len()
            )),
        });
    }
    let keep: Vec<usize> = format
        .stores(&attributes.fields)
        .iter()
        .enumerate()
        .filter_map(|(i, &k)| k.then_some(i))
        .collect();
    let kept = attributes.select(&keep);
    let layout = MeshLayout::output(
        format,
        n as u64,
        mesh.faces.len() as u64,
        needs_double(mesh.vertices.iter().flatten()),
    )
    .with_attributes(kept.fields.clone());
    write_mesh_file(path, &layout, |enc| {
        for (i, p) in mesh.vertices.iter().enumerate() {
            let row = if kept.fields.is_empty() {
                &[][..]
            } else {
                kept.row(i)
            };
            enc.vertex_with(p, None, row)?;
        }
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
            tile_faces: false,
            attributes: Vec::new(),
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
            tile_faces: true,
            ..l.clone()
        };
        assert!(encoded(&tagged, ok).is_err());
        let with_ids = encoded(&tagged, |e| {
            (0..3).try_for_each(|g| e.vertex(&p, Some(g)))?;
            let tile = TileFace {
                fragment: 5,
                source: 2,
            };
            e.face([0, 1, 2], Some(tile))
        })
        .unwrap();
        // 4 bytes more per vertex, 5 per face, plus the three property lines
        let extra_header =
            "property uint gid\nproperty uint fragment\nproperty uchar source\n".len();
        assert_eq!(with_ids.len(), plain.len() + extra_header + 3 * 4 + 5);
        assert_eq!(&with_ids[with_ids.len() - 5..], &[5, 0, 0, 0, 2]);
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
