//! What the viewer shows: a `--stream DIR` (its manifest and the final tiles it lists, read
//! anew as the run adds them) or one finished mesh file (read once, shown as a single tile).
//! Only files a manifest lists under a plain name inside the directory are ever read.

use super::edges::{tile_edges, TileEdges};
use crate::io::read_mesh;
use crate::tiling::tile_file::{read_tile_ply, TileData};
use serde_json::{json, Value};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::SystemTime;

/// Why a request cannot be answered: the HTTP status and one line.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    pub status: u16,
    pub message: String,
}

fn refuse(status: u16, message: impl Into<String>) -> Refusal {
    Refusal {
        status,
        message: message.into(),
    }
}

/// File size and time: a tile rewritten by the run (final windings) is read again.
type Stamp = (u64, Option<SystemTime>);

pub enum Source {
    Stream {
        dir: PathBuf,
        /// Edge counts per tile file, with the stamp they were counted at.
        edges: Mutex<HashMap<String, (Stamp, Arc<TileEdges>)>>,
    },
    Mesh {
        name: String,
        tile: Arc<TileData>,
        edges: Arc<TileEdges>,
    },
}

impl Source {
    /// A stream directory (it may not hold a manifest yet: the run may be starting) or a mesh
    /// file, read now so that a bad file is refused before the server starts.
    pub fn open(path: &Path) -> Result<Source, String> {
        let meta = std::fs::metadata(path).map_err(|e| format!("{}: {e}", path.display()))?;
        if meta.is_dir() {
            return Ok(Source::Stream {
                dir: path.to_path_buf(),
                edges: Mutex::new(HashMap::new()),
            });
        }
        let mesh = read_mesh(path).map_err(|e| e.to_string())?;
        if mesh.faces.is_empty() {
            return Err(format!(
                "{}: the file holds no faces to view",
                path.display()
            ));
        }
        let tile = TileData {
            tile: 0,
            vertices: (0u32..).zip(mesh.vertices).collect(),
            faces: mesh.faces,
            frags: Vec::new(),
            tags: Vec::new(),
        };
        let edges = Arc::new(tile_edges(&tile.vertices, &tile.faces));
        let name = path
            .file_name()
            .map_or_else(|| "mesh".to_string(), |n| n.to_string_lossy().into_owned());
        Ok(Source::Mesh {
            name,
            tile: Arc::new(tile),
            edges,
        })
    }

    /// The stream's manifest as the run last wrote it, or one made up for a mesh file.
    pub fn manifest(&self) -> Result<Value, Refusal> {
        match self {
            Source::Stream { dir, .. } => {
                let bytes = std::fs::read(dir.join("manifest.json"))
                    .map_err(|_| refuse(503, "no manifest.json yet: is the run started?"))?;
                let m: Value = serde_json::from_slice(&bytes)
                    .map_err(|e| refuse(500, format!("manifest.json: {e}")))?;
                if m["format"] != "circmesh-tiles" {
                    return Err(refuse(
                        500,
                        "manifest.json is not a circmesh stream manifest",
                    ));
                }
                Ok(m)
            }
            Source::Mesh { name, tile, .. } => {
                let (min, max) = bounds(&tile.vertices);
                Ok(json!({
                    "format": "circmesh-mesh",
                    "grid": { "origin": min },
                    "total_tiles": 1,
                    "final_tiles": 1,
                    "total_faces": tile.faces.len(),
                    "done": true,
                    "tiles": [{
                        "id": 0, "min": min, "max": max, "points": tile.vertices.len(),
                        "vertices": tile.vertices.len(), "faces": tile.faces.len(),
                        "state": "final", "file": name,
                    }],
                }))
            }
        }
    }

    /// A final tile of the manifest, read from its file.
    pub fn tile(&self, manifest: &Value, id: u64) -> Result<Arc<TileData>, Refusal> {
        match self {
            Source::Mesh { tile, .. } if id == 0 => Ok(tile.clone()),
            Source::Mesh { .. } => Err(refuse(404, format!("no tile {id}"))),
            Source::Stream { dir, .. } => {
                let name = final_tile_file(manifest, id)?;
                let path = checked_path(dir, &name)?;
                let t = read_tile_ply(&path).map_err(|e| refuse(500, e.to_string()))?;
                if t.tile as u64 != id {
                    return Err(refuse(
                        500,
                        format!("{name} holds tile {}, not {id}", t.tile),
                    ));
                }
                Ok(Arc::new(t))
            }
        }
    }

    /// Edge counts of every final tile (tile id, counts).
    pub fn final_tile_edges(
        &self,
        manifest: &Value,
    ) -> Result<Vec<(u32, Arc<TileEdges>)>, Refusal> {
        let (dir, cache) = match self {
            Source::Mesh { edges, .. } => return Ok(vec![(0, edges.clone())]),
            Source::Stream { dir, edges } => (dir, edges),
        };
        let mut out = Vec::new();
        for id in final_ids(manifest) {
            let name = final_tile_file(manifest, id)?;
            let path = checked_path(dir, &name)?;
            let meta = std::fs::metadata(&path).map_err(|e| refuse(404, format!("{name}: {e}")))?;
            let stamp = (meta.len(), meta.modified().ok());
            let cached = cache.lock().expect("edge cache").get(&name).cloned();
            let edges = match cached {
                Some((s, e)) if s == stamp => e,
                _ => {
                    let t = read_tile_ply(&path).map_err(|e| refuse(500, e.to_string()))?;
                    let e = Arc::new(tile_edges(&t.vertices, &t.faces));
                    cache
                        .lock()
                        .expect("edge cache")
                        .insert(name, (stamp, e.clone()));
                    e
                }
            };
            out.push((id as u32, edges));
        }
        Ok(out)
    }
}

/// Ids of the manifest's final tiles.
pub fn final_ids(manifest: &Value) -> Vec<u64> {
    manifest["tiles"]
        .as_array()
        .map(Vec::as_slice)
        .unwrap_or_default()
        .iter()
        .filter(|t| t["state"] == "final" && t["file"].is_string())
        .filter_map(|t| t["id"].as_u64())
        .collect()
}

/// The file a final tile's manifest entry names.
fn final_tile_file(manifest: &Value, id: u64) -> Result<String, Refusal> {
    let tiles = manifest["tiles"]
        .as_array()
        .map(Vec::as_slice)
        .unwrap_or_default();
    let t = tiles
        .iter()
        .find(|t| t["id"].as_u64() == Some(id))
        .ok_or_else(|| refuse(404, format!("no tile {id} in the manifest")))?;
    match (&t["state"], t["file"].as_str()) {
        (s, Some(f)) if s == "final" => Ok(f.to_string()),
        _ => Err(refuse(404, format!("tile {id} is not final yet"))),
    }
}

/// The path of a file the manifest lists, only when it is a plain name of a regular file in
/// the directory: a hand-edited manifest cannot make the server read anything else.
fn checked_path(dir: &Path, name: &str) -> Result<PathBuf, Refusal> {
    let plain = Path::new(name).file_name().is_some_and(|n| n == name)
        && !name.contains(['/', '\\'])
        && name != ".."
        && !name.starts_with('.');
    if !plain {
        return Err(refuse(
            403,
            format!("{name:?} is not a file name inside the stream directory"),
        ));
    }
    let path = dir.join(name);
    match std::fs::symlink_metadata(&path) {
        Ok(m) if m.file_type().is_file() => Ok(path),
        Ok(_) => Err(refuse(403, format!("{name} is not a regular file"))),
        Err(e) => Err(refuse(404, format!("{name}: {e}"))),
    }
}

fn bounds(vertices: &[(u32, [f64; 3])]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for (_, p) in vertices {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}
