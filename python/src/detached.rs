//! Runs a library call on a worker thread with the GIL released, while the calling thread
//! waits and asks Python for pending signals every few milliseconds: Ctrl-C sets the run's
//! cancel flag, the run stops at its next check, and the caller gets `KeyboardInterrupt`.
//! (Python runs signal handlers only on the main thread, and only when it asks; a call made
//! from another thread is simply never interrupted.)

use circmesh::progress::{Cancel, Progress};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use std::time::Duration;

/// How often the waiting thread asks Python for signals.
const SIGNAL_POLL: Duration = Duration::from_millis(20);

/// Runs `work` with `progress` carrying a fresh cancel flag, on `threads` rayon workers when
/// given (the global pool otherwise), with the GIL released.
pub fn run<T: Send>(
    py: Python<'_>,
    progress: Progress,
    threads: Option<usize>,
    work: impl FnOnce(&Progress) -> PyResult<T> + Send,
) -> PyResult<T> {
    let pool = match threads {
        Some(n) => Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| PyRuntimeError::new_err(format!("threads={n}: {e}")))?,
        ),
        None => None,
    };
    let cancel = Cancel::new();
    let progress = progress.with_cancel(cancel.clone());
    py.detach(|| {
        std::thread::scope(|s| {
            let worker = s.spawn(|| match &pool {
                Some(pool) => pool.install(|| work(&progress)),
                None => work(&progress),
            });
            let mut interrupt = None;
            while !worker.is_finished() {
                std::thread::park_timeout(SIGNAL_POLL);
                if interrupt.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        // stop the run; its error is replaced by the signal's exception
                        cancel.cancel();
                        interrupt = Some(e);
                    }
                }
            }
            let result = worker.join().unwrap_or_else(|panic| {
                let what = panic
                    .downcast_ref::<String>()
                    .map(String::as_str)
                    .or_else(|| panic.downcast_ref::<&str>().copied())
                    .unwrap_or("unknown panic");
                Err(PyRuntimeError::new_err(format!(
                    "circmesh: internal error: {what}"
                )))
            });
            match interrupt {
                Some(e) => Err(e),
                None => result,
            }
        })
    })
}
