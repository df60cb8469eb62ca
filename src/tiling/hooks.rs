//! What the engine reports as it goes and asks of an earlier, killed run: the [`Hooks`] trait,
//! with the tile states and finalised tiles it passes. The run's implementation (progress bar,
//! `--stream` writer, face sink) is `run_hooks::RunHooks`.

use super::checkpoint::{DetectedTile, FinalRecord};
use super::sweep_state::SweepState;

/// Where a tile is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TileState {
    Pending,
    Detected,
    Final,
}

/// One finalised tile: its faces (global vertex indices) and the coordinates of their vertices.
pub struct TileResult<'a> {
    pub tile: usize,
    pub faces: &'a [[u32; 3]],
    /// Winding fragment of each face (see `fragments`; flips come at the end of the run).
    pub frags: &'a [u32],
    /// Source of each face (`crate::mesh::complete`'s tags).
    pub tags: &'a [u8],
    /// `(global index, coordinates)` of every vertex of `faces`, ascending.
    pub vertices: &'a [(u32, [f64; 3])],
}

/// What a run reports as it goes, and where it finds the work of an earlier, killed run.
pub trait Hooks {
    /// After each detection (or reuse of a saved one).
    fn detected(&mut self, tile: usize, det: &DetectedTile, resumed: bool) -> std::io::Result<()>;
    /// After each finalisation (or reuse of a saved one), in sweep order, with every tile's
    /// state and the halo widths.
    fn finalised(
        &mut self,
        r: &TileResult,
        rec: &FinalRecord,
        states: &[TileState],
        halo: &[u32],
        resumed: bool,
    ) -> std::io::Result<()>;
    /// Halo widths of an earlier run of the same plan.
    fn saved_halos(&mut self) -> Option<Vec<u32>> {
        None
    }
    /// A saved detection of `tile`.
    fn saved_detection(&mut self, _tile: usize) -> Option<DetectedTile> {
        None
    }
    /// Whether a finalisation of `tile` was saved.
    fn has_saved_final(&mut self, _tile: usize) -> bool {
        false
    }
    /// A saved finalisation of `tile`.
    fn saved_final(&mut self, _tile: usize) -> std::io::Result<Option<FinalRecord>> {
        Ok(None)
    }
    /// Whether the run ends right after tile `tile` was finalised (a run-directory step
    /// finalises one tile and stops).
    fn stop_after(&mut self, _tile: usize) -> bool {
        false
    }
    /// The sweep's state after the tiles whose saved finalisations are offered (a
    /// run-directory step continuing the previous step's sweep); the engine starts from it
    /// and the saved finalisations then carry neither fragment logs nor handed-on triangles.
    fn saved_sweep(&mut self) -> Option<SweepState> {
        None
    }
    /// The sweep's state when it stops after `tile` (see [`Hooks::stop_after`]).
    fn stopped(&mut self, _tile: usize, _state: SweepState) -> std::io::Result<()> {
        Ok(())
    }
    /// A tile's detection is no longer needed (every tile that owns its candidates is final).
    fn detection_consumed(&mut self, _tile: usize) -> std::io::Result<()> {
        Ok(())
    }
}
