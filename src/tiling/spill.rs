//! Per-tile spill files: pass 2 of ingestion writes each point `(global index, x, y, z)` into
//! the file of its tile, in a temporary directory removed when the source is dropped (also on
//! error, and on Ctrl-C through crate::cleanup; after a kill, by the next run's sweep in
//! super::spill_owner), or into a directory the caller keeps (the run directory of `steps`).
//! A halo region is gathered by reading the files of the tiles it overlaps.

use super::grid::{CellBox, Grid};
use super::plan::TilePlan;
use super::source::{HaloPoints, TileSource};
use super::spill_owner;
use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

const RECORD: usize = 4 + 3 * 8;

/// Where the spill files are.
enum SpillDir {
    /// Removed when dropped; the guard registers it for removal on Ctrl-C (crate::cleanup)
    /// and is dropped after it.
    Temporary {
        dir: tempfile::TempDir,
        _guard: crate::cleanup::TempGuard,
        /// The held lock that marks `dir` as this live run's (see super::spill_owner).
        _owner: File,
    },
    /// The caller's.
    Kept(PathBuf),
}

impl SpillDir {
    fn path(&self) -> &Path {
        match self {
            SpillDir::Temporary { dir, .. } => dir.path(),
            SpillDir::Kept(p) => p,
        }
    }
}

/// The spill file of tile `t` in `dir`.
pub fn spill_file(dir: &Path, t: usize) -> PathBuf {
    dir.join(format!("{t}.bin"))
}

/// Spill files of the tiles of a plan.
pub struct SpillSource {
    dir: SpillDir,
    tile_cells: Vec<CellBox>,
    cell_tile: Vec<u32>,
    /// Spilled bytes in all.
    pub bytes: u64,
}

/// Writes the spill files while the input streams past.
pub struct SpillWriter {
    source: SpillSource,
    writers: Vec<BufWriter<File>>,
}

impl SpillWriter {
    /// A temporary directory (in `std::env::temp_dir()` unless `in_dir` is given) with one
    /// file per tile.
    pub fn new(plan: &TilePlan, in_dir: Option<&std::path::Path>) -> io::Result<SpillWriter> {
        let parent = in_dir.map_or_else(std::env::temp_dir, |d| d.to_path_buf());
        spill_owner::sweep_stale(&parent);
        let mut b = tempfile::Builder::new();
        b.prefix(spill_owner::PREFIX);
        let (dir, guard) = crate::cleanup::track(|| b.tempdir_in(&parent))?;
        let owner = spill_owner::claim(dir.path())?;
        let dir = SpillDir::Temporary {
            dir,
            _guard: guard,
            _owner: owner,
        };
        SpillWriter::in_dir(plan, dir)
    }

    /// Spill files in `dir` (an existing, empty directory), which the caller keeps.
    pub fn kept(plan: &TilePlan, dir: &Path) -> io::Result<SpillWriter> {
        SpillWriter::in_dir(plan, SpillDir::Kept(dir.to_path_buf()))
    }

    fn in_dir(plan: &TilePlan, dir: SpillDir) -> io::Result<SpillWriter> {
        let writers = (0..plan.tiles.len())
            .map(|t| {
                File::create(spill_file(dir.path(), t))
                    .map(|f| BufWriter::with_capacity(1 << 16, f))
            })
            .collect::<io::Result<Vec<_>>>()?;
        Ok(SpillWriter {
            source: SpillSource::in_dir(plan, dir),
            writers,
        })
    }

    /// Spills a finite point with global index `gid` (non-finite points are skipped).
    pub fn push(&mut self, grid: &Grid, gid: u32, p: &[f64; 3]) -> io::Result<()> {
        if !p.iter().all(|c| c.is_finite()) {
            return Ok(());
        }
        let t = self.source.cell_tile[grid.cell_index(p)];
        if t == u32::MAX {
            return Ok(());
        }
        let mut rec = [0u8; RECORD];
        rec[..4].copy_from_slice(&gid.to_le_bytes());
        for k in 0..3 {
            rec[4 + 8 * k..12 + 8 * k].copy_from_slice(&p[k].to_le_bytes());
        }
        self.source.bytes += RECORD as u64;
        self.writers[t as usize].write_all(&rec)
    }

    /// Flushes the files (and syncs them when the directory is kept: it must outlive a
    /// crash once the caller publishes it).
    pub fn finish(self) -> io::Result<SpillSource> {
        let kept = matches!(self.source.dir, SpillDir::Kept(_));
        for w in self.writers {
            let f = w.into_inner().map_err(|e| e.into_error())?;
            if kept {
                f.sync_all()?;
            }
        }
        Ok(self.source)
    }
}

impl SpillSource {
    fn in_dir(plan: &TilePlan, dir: SpillDir) -> SpillSource {
        SpillSource {
            dir,
            tile_cells: plan.tiles.iter().map(|t| t.cells).collect(),
            cell_tile: plan.cell_tile.clone(),
            bytes: 0,
        }
    }

    /// The spill files of `plan` that an earlier [`SpillWriter::kept`] wrote into `dir`.
    pub fn open_kept(plan: &TilePlan, dir: &Path) -> SpillSource {
        SpillSource::in_dir(plan, SpillDir::Kept(dir.to_path_buf()))
    }
}

impl TileSource for SpillSource {
    fn gather(&mut self, grid: &Grid, b: &CellBox) -> io::Result<HaloPoints> {
        let mut out = HaloPoints::default();
        let mut buf = vec![0u8; RECORD * 4096];
        for (t, cells) in self.tile_cells.iter().enumerate() {
            if !cells.intersects(b) {
                continue;
            }
            let inside = cells.lo.iter().zip(&b.lo).all(|(a, b)| a >= b)
                && cells.hi.iter().zip(&b.hi).all(|(a, b)| a <= b);
            let mut r = BufReader::new(File::open(spill_file(self.dir.path(), t))?);
            loop {
                let n = read_full(&mut r, &mut buf)?;
                for rec in buf[..n - n % RECORD].chunks_exact(RECORD) {
                    let gid = u32::from_le_bytes(rec[..4].try_into().expect("4 bytes"));
                    let p: [f64; 3] = std::array::from_fn(|k| {
                        f64::from_le_bytes(rec[4 + 8 * k..12 + 8 * k].try_into().expect("8"))
                    });
                    if !inside && !b.contains(grid.cell_of(&p)) {
                        continue;
                    }
                    out.idx.push(gid);
                    out.pts.push(p);
                    out.usable.push(true);
                }
                if n < buf.len() {
                    break;
                }
            }
        }
        out.sort();
        out.mark_duplicates();
        Ok(out)
    }
}

fn read_full<R: Read>(r: &mut R, buf: &mut [u8]) -> io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match r.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}
