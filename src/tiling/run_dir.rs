//! The run directory of the tile steps (`steps`): one directory that every process of a
//! distributed run sees, each file written whole through `io::atomic` (or, for the spill
//! files, a whole directory renamed into place), so a step never reads another's partial
//! output, and a step whose output is there and valid need not run again.
//!
//! ```text
//! RUN/plan.json            plan: points digest, run key, grid, tiles, far-outlier limit
//! RUN/points/N.bin         spill: tile N's points (the directory appears whole, by rename)
//! RUN/schedule.json        spill: halo widths and every step's exact dependencies
//! RUN/detect/tile-N.bin    detect N: candidates (sealed `checkpoint::DetectedTile`)
//! RUN/final/tile-N.bin     finalise N: final faces, fragments, carried triangles (sealed
//!                          `checkpoint::FinalRecord`)
//! RUN/sweep/after-N.bin    finalise N: the sweep's state for step N + 1 (written before
//!                          final/tile-N.bin; sealed `sweep_state::SweepState`)
//! ```
//!
//! Coordinates are stored as their bits, so a plan read back is the plan written.

use super::checkpoint::{DetectedTile, FinalRecord};
use super::grid::{CellBox, Grid, TileBox};
use super::plan::TilePlan;
use super::schedule::Schedule;
use super::sweep_state::SweepState;
use crate::cloud::outliers::FarLimit;
use crate::pipeline::MeshError;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

const FORMAT: &str = "circmesh-run-dir 1";

/// What the plan step learnt about the input, and the tiles.
#[derive(Debug, Clone)]
pub struct RunPlan {
    /// Identity of the input, model and options (`identity::run_key`).
    pub key: String,
    /// `identity::PointDigest::summary` of the input.
    pub digest: String,
    pub points: u64,
    /// Points the run may use (finite, not far outliers).
    pub usable_max: u64,
    pub exact_in_f32: bool,
    /// The far-outlier limit and the points beyond it (left out of the run).
    pub far: Option<(FarLimit, u64)>,
    pub plan: TilePlan,
}

fn bits3(p: [f64; 3]) -> Value {
    json!(p.map(f64::to_bits))
}

fn cellbox(b: &CellBox) -> Value {
    json!({"lo": b.lo, "hi": b.hi})
}

impl RunPlan {
    fn to_json(&self) -> Value {
        let g = &self.plan.grid;
        let tiles: Vec<Value> = self
            .plan
            .tiles
            .iter()
            .map(|t| json!({"cells": cellbox(&t.cells), "points": t.points}))
            .collect();
        json!({
            "format": FORMAT,
            "key": self.key,
            "digest": self.digest,
            "points": self.points,
            "usable_max": self.usable_max,
            "exact_in_f32": self.exact_in_f32,
            "far": self.far.map(|(l, n)| json!({
                "min_bits": bits3(l.min), "max_bits": bits3(l.max), "count": n})),
            "grid": {"origin_bits": bits3(g.origin), "cell_bits": g.cell.to_bits(),
                     "dims": g.dims},
            "tiles": tiles,
        })
    }

    fn from_json(v: &Value) -> Option<RunPlan> {
        let u64_of = |v: &Value| v.as_u64();
        let arr3 = |v: &Value| -> Option<[u64; 3]> {
            let a = v.as_array().filter(|a| a.len() == 3)?;
            Some([u64_of(&a[0])?, u64_of(&a[1])?, u64_of(&a[2])?])
        };
        let f3 = |v: &Value| arr3(v).map(|a| a.map(f64::from_bits));
        let u3 = |v: &Value| -> Option<[u32; 3]> {
            let a = arr3(v)?;
            Some([
                u32::try_from(a[0]).ok()?,
                u32::try_from(a[1]).ok()?,
                u32::try_from(a[2]).ok()?,
            ])
        };
        if v["format"].as_str() != Some(FORMAT) {
            return None;
        }
        let g = &v["grid"];
        let grid = Grid {
            origin: f3(&g["origin_bits"])?,
            cell: f64::from_bits(u64_of(&g["cell_bits"])?),
            dims: u3(&g["dims"])?,
        };
        let mut tiles = Vec::new();
        for t in v["tiles"].as_array()? {
            let cells = CellBox {
                lo: u3(&t["cells"]["lo"])?,
                hi: u3(&t["cells"]["hi"])?,
            };
            let inside = (0..3).all(|k| cells.lo[k] < cells.hi[k] && cells.hi[k] <= grid.dims[k]);
            if !inside {
                return None;
            }
            tiles.push(TileBox {
                cells,
                points: usize::try_from(u64_of(&t["points"])?).ok()?,
            });
        }
        let far = match &v["far"] {
            Value::Null => None,
            f => Some((
                FarLimit {
                    min: f3(&f["min_bits"])?,
                    max: f3(&f["max_bits"])?,
                },
                u64_of(&f["count"])?,
            )),
        };
        let cells_ok = grid.cell > 0.0 && grid.cell.is_finite() && grid.n_cells() > 0;
        if !cells_ok || grid.n_cells() > super::options::MAX_GRID_CELLS || tiles.is_empty() {
            return None;
        }
        Some(RunPlan {
            key: v["key"].as_str()?.to_string(),
            digest: v["digest"].as_str()?.to_string(),
            points: u64_of(&v["points"])?,
            usable_max: u64_of(&v["usable_max"])?,
            exact_in_f32: v["exact_in_f32"].as_bool()?,
            far,
            plan: TilePlan::of_tiles(grid, tiles),
        })
    }
}

/// The files of one run directory.
#[derive(Debug, Clone)]
pub struct RunDir {
    root: PathBuf,
}

fn run_err(root: &Path, what: impl std::fmt::Display) -> MeshError {
    MeshError::Tiling(format!("run directory {}: {what}", root.display()))
}

impl RunDir {
    pub fn new(root: &Path) -> RunDir {
        RunDir {
            root: root.to_path_buf(),
        }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    fn plan_path(&self) -> PathBuf {
        self.root.join("plan.json")
    }

    fn schedule_path(&self) -> PathBuf {
        self.root.join("schedule.json")
    }

    pub fn points_dir(&self) -> PathBuf {
        self.root.join("points")
    }

    fn detect_path(&self, t: usize) -> PathBuf {
        self.root.join("detect").join(format!("tile-{t:05}.bin"))
    }

    fn final_path(&self, t: usize) -> PathBuf {
        self.root.join("final").join(format!("tile-{t:05}.bin"))
    }

    fn sweep_path(&self, t: usize) -> PathBuf {
        self.root.join("sweep").join(format!("after-{t:05}.bin"))
    }

    pub(crate) fn err(&self, what: impl std::fmt::Display) -> MeshError {
        run_err(&self.root, what)
    }

    fn write(&self, path: &Path, bytes: &[u8]) -> Result<(), MeshError> {
        self.write_with(path, |w| std::io::Write::write_all(w, bytes))
    }

    /// Writes `path` atomically (its folder made first), failures naming the file.
    pub(crate) fn write_with(
        &self,
        path: &Path,
        body: impl FnOnce(&mut std::io::BufWriter<&std::fs::File>) -> std::io::Result<()>,
    ) -> Result<(), MeshError> {
        let res = match path.parent() {
            Some(d) => std::fs::create_dir_all(d),
            None => Ok(()),
        };
        res.and_then(|_| crate::io::atomic::write_atomically(path, body))
            .map_err(|e| self.err(format!("writing {}: {e}", path.display())))
    }

    /// Bytes of `path`, `None` when it does not exist.
    fn read(&self, path: &Path) -> Result<Option<Vec<u8>>, MeshError> {
        match std::fs::read(path) {
            Ok(b) => Ok(Some(b)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(self.err(format!("reading {}: {e}", path.display()))),
        }
    }

    /// The plan, `None` when there is none yet; a plan file that does not parse is an error
    /// (the directory's other files would be of an unknown run).
    pub fn plan(&self) -> Result<Option<RunPlan>, MeshError> {
        let Some(b) = self.read(&self.plan_path())? else {
            return Ok(None);
        };
        let v: Option<Value> = serde_json::from_slice(&b).ok();
        match v.as_ref().and_then(RunPlan::from_json) {
            Some(p) => Ok(Some(p)),
            None => Err(self.err("plan.json is not a circmesh run plan")),
        }
    }

    /// The plan, which must be there and be of run `key`.
    pub fn plan_of(&self, key: &str) -> Result<RunPlan, MeshError> {
        match self.plan()? {
            Some(p) if p.key == key => Ok(p),
            Some(_) => Err(self.err(
                "planned for another input, model or options (plan again in a new directory)",
            )),
            None => Err(self.err("no plan.json (run the plan step first)")),
        }
    }

    pub fn write_plan(&self, p: &RunPlan) -> Result<(), MeshError> {
        std::fs::create_dir_all(&self.root).map_err(|e| self.err(e))?;
        let text = serde_json::to_vec_pretty(&p.to_json()).map_err(|e| self.err(e))?;
        self.write(&self.plan_path(), &text)
    }

    /// The schedule of this run, `None` when the spill step has not finished (or left a
    /// file that is not this run's schedule: it is planned again).
    pub fn schedule(&self, plan: &RunPlan) -> Result<Option<Schedule>, MeshError> {
        let Some(b) = self.read(&self.schedule_path())? else {
            return Ok(None);
        };
        let v: Option<Value> = serde_json::from_slice(&b).ok();
        let halos: Option<Vec<u32>> = v.as_ref().and_then(|v| {
            (v["key"].as_str() == Some(plan.key.as_str())).then_some(())?;
            v["tiles"]
                .as_array()?
                .iter()
                .map(|t| t["halo_cells"].as_u64().and_then(|m| u32::try_from(m).ok()))
                .collect()
        });
        match halos {
            Some(h) if h.len() == plan.plan.tiles.len() && h.iter().all(|&m| m >= 1) => {
                Ok(Some(Schedule::new(&plan.plan, h)))
            }
            _ => Ok(None),
        }
    }

    /// The schedule, which must be there.
    pub fn schedule_of(&self, plan: &RunPlan) -> Result<Schedule, MeshError> {
        self.schedule(plan)?
            .ok_or_else(|| self.err("no schedule.json (run the spill step first)"))
    }

    pub fn write_schedule(&self, plan: &RunPlan, s: &Schedule) -> Result<(), MeshError> {
        let mut v = s.to_json();
        v["key"] = plan.key.clone().into();
        v["format"] = FORMAT.into();
        let text = serde_json::to_vec_pretty(&v).map_err(|e| self.err(e))?;
        self.write(&self.schedule_path(), &text)
    }

    /// Tile `t`'s detection, `None` when absent or not a valid record (a record that does
    /// not decode is redone, as `--resume` does).
    pub fn detection(&self, t: usize) -> Result<Option<DetectedTile>, MeshError> {
        Ok(self
            .read(&self.detect_path(t))?
            .and_then(|b| DetectedTile::decode(&b).ok()))
    }

    pub fn write_detection(
        &self,
        t: usize,
        det: &DetectedTile,
        before_publish: &dyn Fn(),
    ) -> Result<(), MeshError> {
        let bytes = det.encode();
        self.write_with(&self.detect_path(t), |w| {
            std::io::Write::write_all(w, &bytes)?;
            before_publish();
            Ok(())
        })
    }

    /// Tile `t`'s final record, `None` when absent or not valid.
    pub fn final_record(&self, t: usize) -> Result<Option<FinalRecord>, MeshError> {
        Ok(self
            .read(&self.final_path(t))?
            .and_then(|b| FinalRecord::decode(&b).ok()))
    }

    pub fn write_final(&self, t: usize, rec: &FinalRecord) -> Result<(), MeshError> {
        self.write(&self.final_path(t), &rec.encode())
    }

    /// The sweep's state after tile `t`, `None` when absent or damaged (then the next
    /// finalisation replays every earlier record instead).
    pub fn sweep_state(&self, t: usize) -> Result<Option<SweepState>, MeshError> {
        Ok(self
            .read(&self.sweep_path(t))?
            .and_then(|b| SweepState::decode(&b).ok()))
    }

    pub fn write_sweep_state(&self, t: usize, s: &SweepState) -> Result<(), MeshError> {
        self.write(&self.sweep_path(t), &s.encode())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::Bbox;

    #[test]
    fn a_plan_reads_back_bit_for_bit() {
        let pts: Vec<[f64; 3]> = (0..500)
            .map(|i| {
                let t = i as f64 * 0.1;
                [t.sin() * 0.3, t.cos() + 1e-17, t * 1e-3]
            })
            .collect();
        let bbox = Bbox::of(&pts).unwrap();
        let grid = Grid::new(&bbox, 200);
        let mut counts = vec![0u32; grid.n_cells()];
        for p in &pts {
            counts[grid.cell_index(p)] += 1;
        }
        let plan = TilePlan::new(grid, &counts, 60);
        let rp = RunPlan {
            key: "k".into(),
            digest: "500 abc".into(),
            points: 500,
            usable_max: 499,
            exact_in_f32: false,
            far: Some((
                FarLimit {
                    min: [-0.1, 0.2, f64::MIN_POSITIVE],
                    max: [1.0 / 3.0, 2.0, 3.0],
                },
                1,
            )),
            plan,
        };
        let json = rp.to_json();
        let back = RunPlan::from_json(&json).unwrap();
        assert_eq!(back.plan.grid, rp.plan.grid);
        assert_eq!(back.plan.tiles, rp.plan.tiles);
        assert_eq!(back.plan.cell_tile, rp.plan.cell_tile);
        assert_eq!(back.far, rp.far);
        assert_eq!(
            (
                back.key,
                back.digest,
                back.points,
                back.usable_max,
                back.exact_in_f32
            ),
            (rp.key, rp.digest, rp.points, rp.usable_max, rp.exact_in_f32)
        );
        // a tile outside the grid is refused
        let mut bad = json;
        bad["tiles"][0]["cells"]["hi"][0] = json!(1u64 << 31);
        assert!(RunPlan::from_json(&bad).is_none());
    }
}
