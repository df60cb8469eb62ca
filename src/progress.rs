//! Progress bars on stderr (only when it is a terminal and not quiet) and stage timing for the
//! end-of-run summary line.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// How a run reports its progress.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verbosity {
    Quiet,
    Normal,
    Verbose,
}

/// A request to stop a run, shared between the run and whoever may stop it (another thread, a
/// signal watcher). A run asks [`Progress::cancelled`] between detection batches and tiles and
/// then returns `MeshError::Cancelled`, dropping its temporaries and writing nothing.
#[derive(Debug, Clone, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks every run holding this flag to stop at its next check.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Creates progress bars for long stages (hidden when stderr is not a terminal or when quiet)
/// and carries the run's [`Cancel`] flag to the places where a run can stop.
#[derive(Debug, Clone)]
pub struct Progress {
    verbosity: Verbosity,
    terminal: bool,
    cancel: Option<Cancel>,
}

impl Progress {
    pub fn new(verbosity: Verbosity) -> Self {
        Progress {
            verbosity,
            terminal: std::io::stderr().is_terminal(),
            cancel: None,
        }
    }

    /// A progress reporter that never draws (library use, tests).
    pub fn hidden() -> Self {
        Progress {
            verbosity: Verbosity::Quiet,
            terminal: false,
            cancel: None,
        }
    }

    /// The same reporter, for a run that stops once `cancel` is set.
    pub fn with_cancel(mut self, cancel: Cancel) -> Self {
        self.cancel = Some(cancel);
        self
    }

    /// The cancel flag this reporter carries, for parts of a run that outlive it.
    pub fn cancel_flag(&self) -> Option<Cancel> {
        self.cancel.clone()
    }

    /// Whether the run was asked to stop (see [`Cancel`]).
    pub fn cancelled(&self) -> bool {
        self.cancel.as_ref().is_some_and(Cancel::is_cancelled)
    }

    pub fn verbosity(&self) -> Verbosity {
        self.verbosity
    }

    /// A bar over `total` items of `unit` (e.g. "points"), with rate and ETA.
    pub fn bar(&self, stage: &str, total: u64, unit: &str) -> ProgressBar {
        if self.verbosity == Verbosity::Quiet || !self.terminal {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
        let template = format!(
            "{{prefix:>9}} [{{bar:32}}] {{human_pos}}/{{human_len}} {unit} {{per_sec}} eta {{eta}}"
        );
        if let Ok(style) = ProgressStyle::with_template(&template) {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_prefix(stage.to_string());
        bar
    }

    /// A bar over the `total` points of `tiles` tiles (message: the current tile), with rate
    /// and ETA.
    pub fn tile_bar(&self, total: u64, tiles: usize) -> ProgressBar {
        if self.verbosity == Verbosity::Quiet || !self.terminal {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
        let template = "{prefix:>9} [{bar:32}] {human_pos}/{human_len} points {per_sec} \
                        eta {eta} {msg}";
        if let Ok(style) = ProgressStyle::with_template(template) {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_prefix("tiles");
        bar.set_message(format!("tile 0/{tiles}"));
        bar
    }

    /// Prints a note to stderr unless quiet.
    pub fn note(&self, line: &str) {
        if self.verbosity != Verbosity::Quiet {
            say(&format!("circmesh: {line}"));
        }
    }

    /// Prints a verbose detail line to stderr.
    pub fn detail(&self, line: &str) {
        if self.verbosity == Verbosity::Verbose {
            say(line);
        }
    }
}

/// Writes a line to stderr; a closed stderr (`2>&-`, a dead pipe) is not worth a panic, so
/// the line is dropped.
pub fn say(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{line}");
}

/// Wall time of each named stage, in the order they ran.
#[derive(Debug, Clone, Default)]
pub struct StageTimes {
    stages: Vec<(&'static str, f64)>,
}

impl StageTimes {
    /// Runs `f` as stage `name`, recording its wall time.
    pub fn time<T>(&mut self, name: &'static str, f: impl FnOnce() -> T) -> T {
        let start = Instant::now();
        let out = f();
        self.add(name, start.elapsed().as_secs_f64());
        out
    }

    /// Adds `seconds` to stage `name` (stages that run in several pieces accumulate).
    pub fn add(&mut self, name: &'static str, seconds: f64) {
        match self.stages.iter_mut().find(|(n, _)| *n == name) {
            Some((_, s)) => *s += seconds,
            None => self.stages.push((name, seconds)),
        }
    }

    pub fn total(&self) -> f64 {
        self.stages.iter().map(|(_, s)| s).sum()
    }

    pub fn stages(&self) -> &[(&'static str, f64)] {
        &self.stages
    }
}

impl std::fmt::Display for StageTimes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let parts: Vec<String> = self
            .stages
            .iter()
            .map(|(n, s)| format!("{n} {s:.2}s"))
            .collect();
        write!(f, "{}", parts.join(", "))
    }
}

/// Peak resident set size of this process (VmHWM in /proc/self/status), in bytes; `None` where
/// /proc is not available.
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
