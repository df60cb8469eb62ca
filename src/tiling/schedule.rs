//! The exact dependencies of the run-directory steps (`steps`), derived from the plan and the
//! halos the way the engine (`engine`) schedules one process's sweep, so that a task graph
//! built from them reproduces that sweep:
//!
//! * **Detect tile t** reads the spill files of the tiles its halo region meets.
//! * **Finalise tile i** runs after tile i - 1 is final and reads the detections the sweep
//!   still holds when it finalises i: the sweep finalises i right after detecting tile
//!   `d(i) = max over t <= i of max(reached_by[t])`, and a detection j <= d(i) is still held
//!   unless every tile near j is final (< i). It reads every earlier final record: the winding
//!   fragments (`fragments`) are one union-find over the whole surface, numbered in
//!   finalisation order, and the triangles a tile hands on may go to any later tile.
//!   Of those records only the tiles in `fixed` still lend their faces to i's selection (the
//!   rest were released: every tile two steps from them was final before i).
//!
//! Finalisations cannot run side by side without changing the result, even for tiles whose
//! halos do not touch: a tile's selection reads the fragment roots of the fixed faces around
//! it, and a union made by any earlier tile can change those roots (fragments join across the
//! whole surface); fragment ids are handed out in finalisation order, and `settled` vertices
//! depend on which tiles are detected at that point of the sweep.

use super::grid::CellBox;
use super::plan::{Halos, Relations, TilePlan};

/// What each step of a run directory needs.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// Halo width of each tile, in cells.
    pub halo_cells: Vec<u32>,
    pub regions: Vec<CellBox>,
    /// Per tile, the tiles whose spill files its detection reads.
    pub spill_reads: Vec<Vec<u32>>,
    /// Per tile, the detections its finalisation reads.
    pub detections: Vec<Vec<u32>>,
    /// Per tile, the earlier tiles whose final faces its selection still sees.
    pub fixed: Vec<Vec<u32>>,
    /// Per tile, the last tile detected before the sweep finalises it (`d(i)`).
    pub detected_before: Vec<u32>,
}

impl Schedule {
    pub fn new(plan: &TilePlan, halo_cells: Vec<u32>) -> Schedule {
        let nt = plan.tiles.len();
        let halos = Halos {
            cells: halo_cells,
            growths: 0,
        };
        let rel = Relations::new(plan, &halos);
        let spill_reads = rel
            .regions
            .iter()
            .map(|r| {
                (0..nt as u32)
                    .filter(|&t| plan.tiles[t as usize].cells.intersects(r))
                    .collect()
            })
            .collect();
        let mut detected_before = Vec::with_capacity(nt);
        let mut d = 0u32;
        for reach in &rel.reached_by {
            d = d.max(reach.iter().copied().max().unwrap_or(0));
            detected_before.push(d);
        }
        let last_near = |t: usize| rel.near[t].iter().copied().max().unwrap_or(t as u32);
        let detections = (0..nt)
            .map(|i| {
                (0..=detected_before[i])
                    .filter(|&j| last_near(j as usize) >= i as u32)
                    .collect()
            })
            .collect();
        // tile f's faces are released right after the sweep finalises the last tile two
        // steps from it (or f itself)
        let released_after: Vec<u32> = (0..nt)
            .map(|f| {
                rel.near[f]
                    .iter()
                    .map(|&g| last_near(g as usize))
                    .fold(f as u32, u32::max)
            })
            .collect();
        let fixed = (0..nt)
            .map(|i| {
                (0..i as u32)
                    .filter(|&f| released_after[f as usize] >= i as u32)
                    .collect()
            })
            .collect();
        Schedule {
            halo_cells: halos.cells,
            regions: rel.regions,
            spill_reads,
            detections,
            fixed,
            detected_before,
        }
    }

    pub fn tiles(&self) -> usize {
        self.halo_cells.len()
    }

    /// The schedule as JSON (written to the run directory for task graphs to read).
    pub fn to_json(&self) -> serde_json::Value {
        let tiles: Vec<serde_json::Value> = (0..self.tiles())
            .map(|t| {
                serde_json::json!({
                    "tile": t,
                    "halo_cells": self.halo_cells[t],
                    "spill_reads": self.spill_reads[t],
                    "finalise_after": t.checked_sub(1),
                    "detections": self.detections[t],
                    "fixed": self.fixed[t],
                    "detected_before": self.detected_before[t],
                })
            })
            .collect();
        serde_json::json!({ "tiles": tiles })
    }
}
