//! Why a cloud cannot be meshed. Each `Display` is one plain line about the cloud; the messages
//! name no command-line flags (the CLI adds the flag that changes the outcome, see `src/cli.rs`).

/// A cloud that was read but cannot be meshed as asked.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CloudError {
    /// Some points have NaN or infinite coordinates and dropping them was not requested.
    #[error("{count} point(s) have NaN or infinite coordinates (first at index {first})")]
    NonFinite { count: usize, first: usize },
    /// After removing invalid points and duplicates, too few points remain.
    #[error("needs at least K+1 = {needed} distinct points, got {got}")]
    TooFewPoints { needed: usize, got: usize },
    /// Every usable point has the same coordinates.
    #[error("all {count} points are identical")]
    AllIdentical { count: usize },
    /// Some points lie so far from the rest that they would wreck the geometry (see
    /// [`super::outliers`]); dropping them was not requested.
    #[error(
        "{count} point(s) lie more than {factor} times the cloud's size away from it (first at \
         index {first})"
    )]
    FarOutliers {
        count: usize,
        first: usize,
        factor: f64,
    },
    /// The usable points lie on one line, so no surface passes through them.
    #[error("all {count} points are collinear; a surface needs points spanning a plane")]
    Collinear { count: usize },
    /// The coordinate range does not fit in f64 arithmetic (extents overflow to infinity).
    #[error("coordinate range overflows f64 (extent {extent:e}); rescale the input")]
    ScaleOverflow { extent: f64 },
    /// Tiled meshing works in world units and supports a narrower range of scales than the
    /// in-memory path (which rescales exactly by a power of two).
    #[error(
        "coordinate extent {extent:.3e} is outside the range tiled meshing supports \
         ({min:.0e} to {max:.0e}); mesh in memory or rescale the input"
    )]
    ScaleUnsupported { extent: f64, min: f64, max: f64 },
}
