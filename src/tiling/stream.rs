//! `--stream DIR`: each finalised tile as a self-contained binary PLY (see `tile_file`) and
//! `manifest.json` (grid, tile bounds, counts and states), rewritten atomically after every
//! change. When the run ends, tiles whose fragments were flipped to make the whole mesh
//! consistently wound are rewritten, so the tiles merged equal the output.

use super::checkpoint::{DetectedTile, FinalRecord};
use super::faces_file::wound;
use super::grid::{CellBox, Grid};
use super::hooks::{TileResult, TileState};
use super::plan::TilePlan;
use super::seam::{AddedFace, SeamEdits};
use super::stream_dir::StreamDir;
use super::tile_file::{write_tile_ply, TileData};
use crate::io::atomic::write_atomically;
use std::collections::HashSet;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// One tile in the manifest.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TileEntry {
    pub id: usize,
    pub min: [f64; 3],
    pub max: [f64; 3],
    pub cells: CellBox,
    /// Points owned by the tile.
    pub points: usize,
    /// Halo width in cells (0 until planned).
    pub halo_cells: u32,
    pub state: TileState,
    pub vertices: usize,
    pub faces: usize,
    /// The tile's PLY, relative to the manifest (once final).
    pub file: Option<String>,
    /// The file was rewritten when the run ended (final windings or the seam pass changed it).
    pub rewritten: bool,
    /// Faces of the tile the seam pass removed, and faces it added to the tile.
    pub seam_pass_removed: usize,
    pub seam_pass_added: usize,
}

/// The manifest written next to the tiles.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Manifest {
    pub format: &'static str,
    pub version: u32,
    /// Identity of the run (input, model, options): `--resume` continues only the same run.
    pub run_key: String,
    pub grid: Grid,
    pub total_tiles: usize,
    pub final_tiles: usize,
    pub total_faces: usize,
    /// True once the run has finished and every tile is final.
    pub done: bool,
    pub tiles: Vec<TileEntry>,
}

/// Writes tiles and the manifest into a directory, and under `.state/` what `--resume` needs
/// (each detected tile's candidates until no unfinished tile needs them, each finalised tile's
/// record; removed when the run finishes).
pub struct TileStreamer {
    dir: PathBuf,
    /// The claimed directory: marked as circmesh's and locked while the run goes on.
    _claim: StreamDir,
    pub manifest: Manifest,
    /// Tile files that circmesh wrote there: listed by the previous run's manifest or by this
    /// run's. Only these are ever overwritten or removed.
    owned_files: HashSet<String>,
    /// Tiles found final in the directory when resuming.
    resumed: Vec<bool>,
    /// Halo widths of the resumed run.
    saved_halos: Option<Vec<u32>>,
    /// When this run (or this resumed part of it) started: the manifest's `elapsed_s`, from
    /// which a watcher estimates the time left.
    started: std::time::Instant,
}

const STATE_DIR: &str = ".state";

fn fin_path(dir: &Path, tile: usize) -> PathBuf {
    dir.join(STATE_DIR).join(format!("fin-{tile:05}.bin"))
}

fn tile_name(tile: usize) -> String {
    format!("tile-{tile:05}.ply")
}

impl TileStreamer {
    /// Writes the initial manifest (every tile pending) into the claimed directory. With
    /// `resume`, an unfinished run of the same `run_key` found there is continued: its final
    /// tiles stay final and its saved work is offered to the engine; another run found there
    /// (or a finished one) is replaced, removing only the files its manifest lists.
    pub fn new(
        claim: StreamDir,
        plan: &TilePlan,
        run_key: String,
        resume: bool,
    ) -> io::Result<TileStreamer> {
        let dir = claim.path().to_path_buf();
        let old = read_old_manifest(&dir);
        let tiles = plan
            .tiles
            .iter()
            .enumerate()
            .map(|(id, t)| {
                let (min, max) = plan.grid.bounds(&t.cells);
                TileEntry {
                    id,
                    min,
                    max,
                    cells: t.cells,
                    points: t.points,
                    halo_cells: 0,
                    state: TileState::Pending,
                    vertices: 0,
                    faces: 0,
                    file: None,
                    rewritten: false,
                    seam_pass_removed: 0,
                    seam_pass_added: 0,
                }
            })
            .collect();
        let owned_files = old.as_ref().map(listed_tile_files).unwrap_or_default();
        let mut s = TileStreamer {
            dir: dir.clone(),
            _claim: claim,
            owned_files,
            manifest: Manifest {
                format: "circmesh-tiles",
                version: 2,
                run_key,
                grid: plan.grid.clone(),
                total_tiles: plan.tiles.len(),
                final_tiles: 0,
                total_faces: 0,
                done: false,
                tiles,
            },
            resumed: vec![false; plan.tiles.len()],
            saved_halos: None,
            started: std::time::Instant::now(),
        };
        let adopted = match (&old, resume) {
            (Some(old), true) => s.adopt_saved_run(old),
            _ => false,
        };
        if !adopted {
            s.clear_saved_run(old.as_ref())?;
        }
        std::fs::create_dir_all(dir.join(STATE_DIR))?;
        s.write_manifest()?;
        Ok(s)
    }

    /// Takes over the final tiles of the unfinished run in the directory, when it is this run.
    fn adopt_saved_run(&mut self, old: &serde_json::Value) -> bool {
        let same = old["run_key"].as_str() == Some(self.manifest.run_key.as_str())
            && old["done"] == false
            && old["tiles"].as_array().map(|t| t.len()) == Some(self.manifest.tiles.len());
        if !same {
            return false;
        }
        let old_tiles = old["tiles"].as_array().cloned().unwrap_or_default();
        let halos: Vec<u32> = old_tiles
            .iter()
            .map(|t| t["halo_cells"].as_u64().unwrap_or(0) as u32)
            .collect();
        if halos.iter().all(|&h| h > 0) {
            self.saved_halos = Some(halos);
        }
        for (e, o) in self.manifest.tiles.iter_mut().zip(&old_tiles) {
            let name = tile_name(e.id);
            // a record that is missing, corrupt or inconsistent makes the tile pending: it
            // is recomputed (deterministically, so the result is the same)
            let final_files = self.dir.join(&name).is_file()
                && std::fs::read(fin_path(&self.dir, e.id))
                    .is_ok_and(|b| FinalRecord::decode(&b).is_ok());
            if o["state"] == "final" && final_files && self.owned_files.contains(&name) {
                e.state = TileState::Final;
                e.faces = o["faces"].as_u64().unwrap_or(0) as usize;
                e.vertices = o["vertices"].as_u64().unwrap_or(0) as usize;
                e.file = Some(name);
                self.resumed[e.id] = true;
                self.manifest.final_tiles += 1;
                self.manifest.total_faces += e.faces;
            }
        }
        true
    }

    /// Removes the tiles and saved state of an earlier run in the directory: only the tile
    /// files its manifest lists and the state records of its tiles.
    fn clear_saved_run(&mut self, old: Option<&serde_json::Value>) -> io::Result<()> {
        if let Some(old) = old {
            self.remove_state(old_tile_count(old))?;
        }
        for name in std::mem::take(&mut self.owned_files) {
            remove_if_present(&self.dir.join(&name))?;
        }
        self.resumed.iter_mut().for_each(|r| *r = false);
        self.saved_halos = None;
        Ok(())
    }

    /// Tiles taken over from the saved run.
    pub fn resumed_tiles(&self) -> usize {
        self.resumed.iter().filter(|&&r| r).count()
    }

    pub fn saved_halos(&self) -> Option<Vec<u32>> {
        self.saved_halos.clone()
    }

    fn det_path(&self, tile: usize) -> PathBuf {
        self.dir.join(STATE_DIR).join(format!("det-{tile:05}.bin"))
    }

    fn fin_path(&self, tile: usize) -> PathBuf {
        fin_path(&self.dir, tile)
    }

    /// The saved detection of a tile (a file that does not decode counts as absent).
    pub fn saved_detection(&self, tile: usize) -> Option<DetectedTile> {
        if self.saved_halos.is_none() && !self.resumed.iter().any(|&r| r) {
            return None;
        }
        let b = std::fs::read(self.det_path(tile)).ok()?;
        DetectedTile::decode(&b).ok()
    }

    pub fn has_saved_final(&self, tile: usize) -> bool {
        self.resumed.get(tile).copied().unwrap_or(false)
    }

    /// The saved finalisation of a tile taken over from the saved run. It was checked when
    /// the run was taken over, so failing to read it now is an error, not a reason to
    /// recompute (the neighbours' detections may have been skipped because of it).
    pub fn saved_final(&self, tile: usize) -> io::Result<Option<FinalRecord>> {
        if !self.has_saved_final(tile) {
            return Ok(None);
        }
        let path = self.fin_path(tile);
        let b = std::fs::read(&path)?;
        FinalRecord::decode(&b)
            .map(Some)
            .map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", path.display())))
    }

    /// Drops a saved detection that no unfinished tile needs any more.
    pub fn detection_consumed(&mut self, tile: usize) -> io::Result<()> {
        remove_if_present(&self.det_path(tile))
    }

    /// The stream directory, for messages.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Saves a tile's detection (unless it came from the saved run) and marks it detected.
    pub fn detected(&mut self, tile: usize, det: &DetectedTile, resumed: bool) -> io::Result<()> {
        if !resumed {
            let bytes = det.encode();
            write_atomically(&self.det_path(tile), |w| w.write_all(&bytes))?;
        }
        if self.manifest.tiles[tile].state == TileState::Pending {
            self.manifest.tiles[tile].state = TileState::Detected;
        }
        self.write_manifest()
    }

    /// Saves a finalised tile's record and PLY (unless it came from the saved run) and updates
    /// the manifest. The record goes first: a tile counts as final on resume only with both.
    pub fn finalised(
        &mut self,
        r: &TileResult,
        rec: &FinalRecord,
        halo: &[u32],
        resumed: bool,
    ) -> io::Result<()> {
        let name = tile_name(r.tile);
        for (e, &h) in self.manifest.tiles.iter_mut().zip(halo) {
            e.halo_cells = h;
        }
        if resumed {
            return self.write_manifest();
        }
        let path = self.dir.join(&name);
        if !self.owned_files.contains(&name) && std::fs::symlink_metadata(&path).is_ok() {
            return Err(io::Error::new(
                io::ErrorKind::AlreadyExists,
                format!(
                    "{} was not written by circmesh; refusing to replace it",
                    path.display()
                ),
            ));
        }
        let bytes = rec.encode();
        write_atomically(&self.fin_path(r.tile), |w| w.write_all(&bytes))?;
        write_tile_ply(&path, r)?;
        self.owned_files.insert(name.clone());
        let e = &mut self.manifest.tiles[r.tile];
        e.state = TileState::Final;
        e.faces = r.faces.len();
        e.vertices = r.vertices.len();
        e.file = Some(name);
        self.manifest.final_tiles += 1;
        self.manifest.total_faces += r.faces.len();
        self.write_manifest()
    }

    /// Applies the seam pass's edits and the run's final fragment flips to the tiles and marks
    /// the run finished. Each tile is rebuilt from its saved record (not from its file, which a
    /// run killed in here may already have rewritten), so finishing again gives the same files.
    pub fn finish(&mut self, flips: &[bool], edits: &SeamEdits) -> io::Result<()> {
        let mut added: Vec<Vec<AddedFace>> = vec![Vec::new(); self.manifest.tiles.len()];
        for a in edits.added() {
            if let Some(list) = added.get_mut(a.tile as usize) {
                list.push(a);
            }
        }
        for (id, added) in added.iter().enumerate() {
            if self.manifest.tiles[id].file.is_none() {
                continue;
            }
            let path = self.fin_path(id);
            let rec = FinalRecord::decode(&std::fs::read(&path)?)
                .map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
            let t = finished_tile(id, &rec, added, flips, edits);
            let e = &mut self.manifest.tiles[id];
            e.seam_pass_removed = rec.faces.len() + added.len() - t.faces.len();
            e.seam_pass_added = added.len();
            e.rewritten = t.faces != rec.faces || t.frags != rec.frags;
            if e.rewritten {
                write_tile_ply(&self.dir.join(tile_name(id)), &t.as_result())?;
            }
            self.manifest.total_faces = self.manifest.total_faces + t.faces.len() - e.faces;
            e.faces = t.faces.len();
            e.vertices = t.vertices.len();
        }
        self.manifest.done = true;
        self.write_manifest()?;
        self.remove_state(self.manifest.tiles.len())
    }

    /// Removes the state records of tiles `0..tiles` and then `.state/` itself when nothing
    /// else is left in it.
    fn remove_state(&self, tiles: usize) -> io::Result<()> {
        for tile in 0..tiles {
            remove_if_present(&self.det_path(tile))?;
            remove_if_present(&self.fin_path(tile))?;
        }
        match std::fs::remove_dir(self.dir.join(STATE_DIR)) {
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
            // something that is not ours is in there: leave it
            Err(e) if e.kind() == io::ErrorKind::DirectoryNotEmpty => Ok(()),
            r => r,
        }
    }

    fn write_manifest(&self) -> io::Result<()> {
        #[derive(serde::Serialize)]
        struct Written<'a> {
            #[serde(flatten)]
            manifest: &'a Manifest,
            /// Seconds since this run started.
            elapsed_s: f64,
        }
        let written = Written {
            manifest: &self.manifest,
            elapsed_s: self.started.elapsed().as_secs_f64(),
        };
        let json = serde_json::to_vec_pretty(&written).map_err(io::Error::other)?;
        write_atomically(&self.dir.join("manifest.json"), |w| w.write_all(&json))
    }
}

/// A tile as the run leaves it: its record's faces without those the seam pass removed, then
/// those it added to the tile, each wound by its fragment's final flip; the vertices of these.
fn finished_tile(
    id: usize,
    rec: &FinalRecord,
    added: &[AddedFace],
    flips: &[bool],
    edits: &SeamEdits,
) -> TileData {
    let mut t = TileData {
        tile: id,
        ..Default::default()
    };
    let mut coords: Vec<(u32, [f64; 3])> = rec.vertices.clone();
    for ((f, &fr), &tag) in rec.faces.iter().zip(&rec.frags).zip(&rec.tags) {
        if !edits.is_removed(f) {
            t.faces.push(wound(*f, fr, flips));
            t.frags.push(fr);
            t.tags.push(tag);
        }
    }
    for a in added {
        t.faces.push(wound(a.face, a.frag, flips));
        t.frags.push(a.frag);
        t.tags.push(a.tag);
        coords.extend(a.face.iter().copied().zip(a.coords));
    }
    coords.sort_unstable_by_key(|c| c.0);
    coords.dedup_by_key(|c| c.0);
    let mut used: Vec<u32> = t.faces.iter().flatten().copied().collect();
    used.sort_unstable();
    used.dedup();
    t.vertices = coords
        .into_iter()
        .filter(|c| used.binary_search(&c.0).is_ok())
        .collect();
    t
}

/// The manifest of an earlier run in `dir`, when there is one that parses.
fn read_old_manifest(dir: &Path) -> Option<serde_json::Value> {
    let bytes = std::fs::read(dir.join("manifest.json")).ok()?;
    let old: serde_json::Value = serde_json::from_slice(&bytes).ok()?;
    (old["format"] == "circmesh-tiles").then_some(old)
}

/// Tiles of an earlier run's manifest (bounded: a hand-edited count cannot make us loop).
fn old_tile_count(old: &serde_json::Value) -> usize {
    old["tiles"].as_array().map_or(0, |t| t.len())
}

/// The tile files an earlier run's manifest lists under the names circmesh gives them.
fn listed_tile_files(old: &serde_json::Value) -> HashSet<String> {
    let tiles = old["tiles"]
        .as_array()
        .map(Vec::as_slice)
        .unwrap_or_default();
    tiles
        .iter()
        .enumerate()
        .filter_map(|(i, t)| {
            let name = tile_name(i);
            (t["file"].as_str() == Some(name.as_str())).then_some(name)
        })
        .collect()
}

fn remove_if_present(path: &Path) -> io::Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}
