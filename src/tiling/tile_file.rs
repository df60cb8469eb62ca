//! The tile files of `--stream DIR`: a self-contained binary PLY per finalised tile (its own
//! vertices, re-indexed, with their global index as a `gid` property; each face with its
//! winding `fragment` and its `source`, the stage that made it), written by the one mesh writer (`crate::io::write_mesh_file`) and read
//! back here when the run's final windings are applied.

use super::hooks::TileResult;
use crate::io::{needs_double, write_mesh_file, MeshFormat, MeshLayout, OutputError, TileFace};
use std::io;
use std::path::Path;

/// Bytes of a face: count, three indices, fragment, source.
const FACE_RECORD: usize = 1 + 12 + 4 + 1;

/// The comment line that names a tile file's tile.
const TILE_COMMENT: &str = "circmesh tile ";

/// A tile file read back: global vertex indices and coordinates, faces in global indices,
/// winding fragments, face sources.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TileData {
    pub tile: usize,
    pub vertices: Vec<(u32, [f64; 3])>,
    pub faces: Vec<[u32; 3]>,
    pub frags: Vec<u32>,
    pub tags: Vec<u8>,
}

impl TileData {
    pub fn as_result(&self) -> TileResult<'_> {
        TileResult {
            tile: self.tile,
            faces: &self.faces,
            frags: &self.frags,
            tags: &self.tags,
            vertices: &self.vertices,
        }
    }
}

/// Reads a tile file written by this module (not a general PLY reader).
pub fn read_tile_ply(path: &Path) -> io::Result<TileData> {
    let bad = |what: &str| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!("{}: not a circmesh tile ({what})", path.display()),
        )
    };
    let d = std::fs::read(path)?;
    let end = d
        .windows(11)
        .position(|w| w == b"end_header\n")
        .ok_or_else(|| bad("no header"))?
        + 11;
    let hdr = std::str::from_utf8(&d[..end]).map_err(|_| bad("header"))?;
    let num = |key: &str| -> io::Result<usize> {
        hdr.split(key)
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .and_then(|x| x.parse().ok())
            .ok_or_else(|| bad(key))
    };
    let tile = num(TILE_COMMENT)?;
    let nv = num("element vertex ")?;
    let nf = num("element face ")?;
    let double = hdr.contains("property double x");
    let vrec = if double { 28 } else { 16 };
    if d.len() != end + nv * vrec + nf * FACE_RECORD {
        return Err(bad("size"));
    }
    let u32_at = |o: usize| u32::from_le_bytes(d[o..o + 4].try_into().expect("4 bytes"));
    let mut vertices = Vec::with_capacity(nv);
    for i in 0..nv {
        let o = end + i * vrec;
        let p: [f64; 3] = std::array::from_fn(|k| {
            if double {
                f64::from_le_bytes(d[o + 8 * k..o + 8 * k + 8].try_into().expect("8 bytes"))
            } else {
                f32::from_bits(u32_at(o + 4 * k)) as f64
            }
        });
        vertices.push((u32_at(o + vrec - 4), p));
    }
    let mut faces = Vec::with_capacity(nf);
    let mut frags = Vec::with_capacity(nf);
    let mut tags = Vec::with_capacity(nf);
    for i in 0..nf {
        let o = end + nv * vrec + i * FACE_RECORD;
        let f: [usize; 3] = std::array::from_fn(|k| u32_at(o + 1 + 4 * k) as usize);
        if d[o] != 3 || f.iter().any(|&l| l >= nv) {
            return Err(bad("face"));
        }
        faces.push(f.map(|l| vertices[l].0));
        frags.push(u32_at(o + 13));
        tags.push(d[o + 17]);
    }
    Ok(TileData {
        tile,
        vertices,
        faces,
        frags,
        tags,
    })
}

/// Writes a tile's file (atomically and durably, as every output).
pub fn write_tile_ply(path: &Path, r: &TileResult) -> io::Result<()> {
    let layout = MeshLayout {
        format: MeshFormat::Ply,
        comment: format!("{TILE_COMMENT}{}", r.tile),
        vertices: r.vertices.len() as u64,
        faces: r.faces.len() as u64,
        double: needs_double(r.vertices.iter().flat_map(|v| &v.1)),
        vertex_ids: true,
        tile_faces: true,
        // tiles are positions only; the final output carries the attributes
        attributes: Vec::new(),
    };
    let local = |g: u32| {
        r.vertices
            .binary_search_by_key(&g, |v| v.0)
            .map(|i| i as u32)
            .map_err(|_| io::Error::other("tile face vertex missing"))
    };
    write_mesh_file(path, &layout, |enc| {
        for (g, p) in r.vertices {
            enc.vertex(p, Some(*g))?;
        }
        for ((f, &fragment), &source) in r.faces.iter().zip(r.frags).zip(r.tags) {
            let tile = TileFace { fragment, source };
            enc.face([local(f[0])?, local(f[1])?, local(f[2])?], Some(tile))?;
        }
        Ok(())
    })
    .map_err(|e| match e {
        // the stream's errors name the directory; the file's own error says the rest
        OutputError::Io { err, .. } => err,
        e => io::Error::other(e.to_string()),
    })
}
