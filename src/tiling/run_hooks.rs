//! The engine hooks of a run: the tile progress bar, the `--stream` writer (which also keeps
//! what `--resume` needs), the sink of the final faces and the abort-after-N-tiles test hook.

use super::checkpoint::{DetectedTile, FinalRecord};
use super::hooks::{Hooks, TileResult, TileState};
use super::options::TileOptions;
use super::plan::TilePlan;
use super::seam::SeamEdits;
use super::stream::TileStreamer;
use super::stream_dir::StreamDir;
use crate::pipeline::MeshError;
use crate::progress::Progress;
use std::path::Path;

/// Where a run's finalised tiles go (the caller's face list or faces file).
pub(crate) type FaceSink<'a> = dyn FnMut(&TileResult) -> std::io::Result<()> + 'a;

/// The engine hooks of a run: the tile progress bar, the `--stream` writer (which also keeps
/// what `--resume` needs) and the sink of the final faces.
pub(crate) struct RunHooks<'a> {
    bar: indicatif::ProgressBar,
    n_tiles: usize,
    done_tiles: usize,
    pub usable: usize,
    streamer: Option<TileStreamer>,
    pub sink: Option<&'a mut FaceSink<'a>>,
    /// See [`TileOptions::abort_after_tiles`].
    abort_after: Option<usize>,
    finalised_here: usize,
}

impl<'a> RunHooks<'a> {
    pub(crate) fn new(
        topts: &TileOptions,
        claim: Option<StreamDir>,
        plan: &TilePlan,
        key: String,
        progress: &Progress,
        usable: u64,
    ) -> Result<RunHooks<'a>, MeshError> {
        let streamer = match claim {
            Some(c) => {
                let d = c.path().to_path_buf();
                Some(TileStreamer::new(c, plan, key, topts.resume).map_err(|e| stream_err(&d, e))?)
            }
            None => None,
        };
        if let Some(s) = &streamer {
            if s.resumed_tiles() > 0 {
                progress.note(&format!(
                    "resuming: {} of {} tiles already final",
                    s.resumed_tiles(),
                    plan.tiles.len()
                ));
            }
        }
        Ok(RunHooks {
            bar: progress.tile_bar(usable, plan.tiles.len()),
            n_tiles: plan.tiles.len(),
            done_tiles: 0,
            usable: 0,
            streamer,
            sink: None,
            abort_after: topts.abort_after_tiles,
            finalised_here: 0,
        })
    }

    /// Ends the bar; returns the stream writer, finished by [`finish_stream`] once the seam
    /// pass is done.
    pub(crate) fn end(self) -> Option<TileStreamer> {
        self.bar.finish_and_clear();
        self.streamer
    }
}

/// Ends the stream: the seam pass's edits and the final windings applied to the tiles, the
/// manifest done.
pub(crate) fn finish_stream(
    streamer: Option<TileStreamer>,
    flips: &[bool],
    edits: &SeamEdits,
) -> Result<(), MeshError> {
    if let Some(mut s) = streamer {
        let d = s.dir().to_path_buf();
        s.finish(flips, edits).map_err(|e| stream_err(&d, e))?;
    }
    Ok(())
}

impl Hooks for RunHooks<'_> {
    fn detected(&mut self, tile: usize, det: &DetectedTile, resumed: bool) -> std::io::Result<()> {
        self.done_tiles += 1;
        self.usable += det.owned;
        self.bar.inc(det.owned as u64);
        self.bar
            .set_message(format!("tile {}/{}", self.done_tiles, self.n_tiles));
        match self.streamer.as_mut() {
            Some(s) => s
                .detected(tile, det, resumed)
                .map_err(|e| naming_dir(s.dir(), e)),
            None => Ok(()),
        }
    }

    fn finalised(
        &mut self,
        r: &TileResult,
        rec: &FinalRecord,
        _states: &[TileState],
        halo: &[u32],
        resumed: bool,
    ) -> std::io::Result<()> {
        if let Some(sink) = self.sink.as_mut() {
            sink(r)?;
        }
        if let Some(s) = self.streamer.as_mut() {
            s.finalised(r, rec, halo, resumed)
                .map_err(|e| naming_dir(s.dir(), e))?;
        }
        if !resumed {
            self.finalised_here += 1;
            if self.abort_after == Some(self.finalised_here) {
                std::process::abort();
            }
        }
        Ok(())
    }

    fn saved_halos(&mut self) -> Option<Vec<u32>> {
        self.streamer.as_ref().and_then(|s| s.saved_halos())
    }

    fn saved_detection(&mut self, tile: usize) -> Option<DetectedTile> {
        self.streamer.as_ref().and_then(|s| s.saved_detection(tile))
    }

    fn has_saved_final(&mut self, tile: usize) -> bool {
        self.streamer
            .as_ref()
            .is_some_and(|s| s.has_saved_final(tile))
    }

    fn saved_final(&mut self, tile: usize) -> std::io::Result<Option<FinalRecord>> {
        match self.streamer.as_ref() {
            Some(s) => s.saved_final(tile),
            None => Ok(None),
        }
    }

    fn detection_consumed(&mut self, tile: usize) -> std::io::Result<()> {
        match self.streamer.as_mut() {
            Some(s) => s.detection_consumed(tile),
            None => Ok(()),
        }
    }
}

/// A `--stream` failure as one line naming the directory.
/// `e` with the stream directory in its message (a file that vanished names no path itself).
fn naming_dir(dir: &Path, e: std::io::Error) -> std::io::Error {
    let shown = dir.display().to_string();
    if e.to_string().contains(&shown) {
        return e;
    }
    std::io::Error::new(e.kind(), format!("stream directory {shown}: {e}"))
}

pub(crate) fn stream_err(dir: &Path, e: std::io::Error) -> MeshError {
    MeshError::Stream(format!("stream directory {}: {e}", dir.display()))
}
