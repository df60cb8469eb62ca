//! Process-wide registry of temporary files and directories, removed on Ctrl-C / SIGTERM.
//!
//! Every temporary path a run creates (the writer's `.circmesh-*.tmp` file, `--stream` temp
//! files, the spill directory, the tiled faces file) is registered here while it exists. Normal
//! and error paths remove their temporaries through RAII ([`TempGuard`], `tempfile`'s own drop),
//! but a signal ends the process without running destructors: the handler installed by
//! [`install_signal_handler`] removes every registered path, prints one line and exits with 130.
//!
//! Creation and registration happen under one lock ([`track`]), and the handler keeps that lock
//! until the process exits, so no temporary can be created unseen between the handler's sweep
//! and the exit. Destinations are only ever reached by renaming a finished temporary into
//! place, so an interrupted run leaves nothing partial at them.

use std::collections::BTreeMap;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard, Once};

/// Exit status after SIGINT/SIGTERM/SIGHUP (128 + SIGINT, as shells report Ctrl-C).
pub const INTERRUPTED_EXIT: i32 = 130;

/// The line printed on stderr when a signal interrupts a run.
pub const INTERRUPTED_MESSAGE: &str = "circmesh: interrupted; partial outputs removed";

struct Registry {
    next: u64,
    paths: BTreeMap<u64, PathBuf>,
}

static REGISTRY: Mutex<Registry> = Mutex::new(Registry {
    next: 0,
    paths: BTreeMap::new(),
});

fn registry() -> MutexGuard<'static, Registry> {
    // A panic while the lock was held leaves the map itself consistent.
    REGISTRY.lock().unwrap_or_else(|e| e.into_inner())
}

/// A registered temporary path: removed (file or directory tree) and unregistered on drop,
/// unless [`TempGuard::disarm`] was called after the path was renamed into place.
#[derive(Debug)]
#[must_use = "dropping the guard removes the path at once"]
pub struct TempGuard {
    id: u64,
    path: PathBuf,
    armed: bool,
}

impl TempGuard {
    /// The registered path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Unregisters the path without removing it (call once it was renamed into place).
    pub fn disarm(mut self) {
        self.armed = false;
        registry().paths.remove(&self.id);
    }
}

impl Drop for TempGuard {
    fn drop(&mut self) {
        if self.armed {
            let mut reg = registry();
            remove_path(&self.path);
            reg.paths.remove(&self.id);
        }
    }
}

fn insert(reg: &mut Registry, path: PathBuf) -> TempGuard {
    let id = reg.next;
    reg.next += 1;
    reg.paths.insert(id, path.clone());
    TempGuard {
        id,
        path,
        armed: true,
    }
}

/// Registers an existing temporary path. Prefer [`track`], which also covers the moment
/// between creating the path and registering it.
pub fn register(path: impl Into<PathBuf>) -> TempGuard {
    insert(&mut registry(), path.into())
}

/// Creates a temporary (with `make`, e.g. `|| builder.tempfile_in(dir)`) and registers its
/// path, both under the registry lock. Keep the guard alive as long as the temporary; it is
/// dropped after or together with it.
pub fn track<T: AsRef<Path>>(make: impl FnOnce() -> io::Result<T>) -> io::Result<(T, TempGuard)> {
    let mut reg = registry();
    let made = make()?;
    let guard = insert(&mut reg, made.as_ref().to_path_buf());
    Ok((made, guard))
}

/// Paths registered now (for tests and diagnostics).
pub fn registered() -> Vec<PathBuf> {
    registry().paths.values().cloned().collect()
}

fn remove_path(path: &Path) {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => {
            // A file created inside the directory during the sweep makes one pass fail.
            for _ in 0..3 {
                if std::fs::remove_dir_all(path).is_ok() || !path.exists() {
                    break;
                }
            }
        }
        Ok(_) => {
            let _ = std::fs::remove_file(path);
        }
        Err(_) => {}
    }
}

/// Removes every registered path and returns the lock, still held, so that nothing new is
/// registered until the caller is done (the signal handler exits while holding it).
fn sweep(matching: impl Fn(&Path) -> bool) -> MutexGuard<'static, Registry> {
    let mut reg = registry();
    reg.paths.retain(|_, path| {
        let hit = matching(path);
        if hit {
            remove_path(path);
        }
        !hit
    });
    reg
}

/// Removes every registered path now (what the signal handler does before exiting).
pub fn remove_all() {
    drop(sweep(|_| true));
}

/// Installs, once per process, the SIGINT/SIGTERM/SIGHUP handler: remove every registered
/// path, print [`INTERRUPTED_MESSAGE`] on stderr and exit with [`INTERRUPTED_EXIT`].
pub fn install_signal_handler() -> Result<(), String> {
    static ONCE: Once = Once::new();
    let mut result = Ok(());
    ONCE.call_once(|| {
        result = ctrlc::set_handler(|| {
            let _held = sweep(|_| true);
            // Start a fresh line in case a progress bar was being drawn.
            use std::io::IsTerminal;
            let nl = if io::stderr().is_terminal() { "\n" } else { "" };
            crate::progress::say(&format!("{nl}{INTERRUPTED_MESSAGE}"));
            std::process::exit(INTERRUPTED_EXIT);
        })
        .map_err(|e| format!("cannot install the interrupt handler: {e}"));
    });
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guards_remove_on_drop_and_disarm_keeps() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.tmp");
        std::fs::write(&a, b"x").unwrap();
        let g = register(&a);
        assert!(registered().contains(&a));
        drop(g);
        assert!(!a.exists());
        assert!(!registered().contains(&a));

        let (file, g) = track(|| tempfile::NamedTempFile::new_in(dir.path())).unwrap();
        let p = file.path().to_path_buf();
        let kept = dir.path().join("kept.ply");
        file.persist(&kept).unwrap();
        g.disarm();
        assert!(kept.exists() && !p.exists());
        assert!(!registered().contains(&p));
    }

    #[test]
    fn remove_all_removes_files_and_directory_trees() {
        let dir = tempfile::tempdir().unwrap();
        let (file, g1) = track(|| tempfile::NamedTempFile::new_in(dir.path())).unwrap();
        let (sub, g2) = track(|| tempfile::tempdir_in(dir.path())).unwrap();
        std::fs::write(sub.path().join("0.bin"), b"spill").unwrap();
        let (fp, sp) = (file.path().to_path_buf(), sub.path().to_path_buf());
        // What remove_all does, limited to this test's paths (tests run concurrently).
        drop(sweep(|p| p.starts_with(dir.path())));
        assert!(!fp.exists() && !sp.exists());
        assert!(!registered().contains(&fp) && !registered().contains(&sp));
        // Late drops of the guards and temporaries are harmless.
        drop((g1, g2, file, sub));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
