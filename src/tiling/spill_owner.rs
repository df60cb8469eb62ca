//! Who owns a spill directory, and removal of the ones whose owner died.
//!
//! A run's spill directory (`circmesh-spill-*`, GBs for a large scan) is removed on every exit
//! path circmesh sees, but a process killed outright (SIGKILL, the OOM killer, a power cut) runs
//! no code at all and leaves it in the temporary directory for good. Each spill directory
//! therefore holds `owner.lock`, locked (`flock`) by its run for its whole life: the kernel
//! drops that lock when the process dies however it died. A later run sweeps the directory it
//! spills into and removes the spill directories whose lock it can take.
//!
//! Only directories circmesh made are touched: the name prefix, an `owner.lock` file, and no
//! entry other than the lock and `N.bin` tile files; anything else is left alone.

use std::fs::{self, File, TryLockError};
use std::io;
use std::path::Path;

/// Name prefix of spill directories.
pub const PREFIX: &str = "circmesh-spill-";
const LOCK: &str = "owner.lock";

/// Creates `dir/owner.lock` and holds its exclusive lock until the returned file is dropped.
///
/// The lock is taken on a temporary name and then renamed into place, so a concurrent sweep
/// never finds an `owner.lock` that is not yet locked.
pub fn claim(dir: &Path) -> io::Result<File> {
    let pending = dir.join("owner.lock.new");
    let file = File::create(&pending)?;
    file.lock()?;
    fs::rename(&pending, dir.join(LOCK))?;
    Ok(file)
}

/// Removes the spill directories in `parent` whose owning run has died; returns how many.
/// Errors (unreadable entries, a directory removed meanwhile) skip that entry.
pub fn sweep_stale(parent: &Path) -> usize {
    let Ok(entries) = fs::read_dir(parent) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let is_dir = entry.file_type().is_ok_and(|t| t.is_dir());
        let name = entry.file_name();
        if !is_dir || !name.to_string_lossy().starts_with(PREFIX) {
            continue;
        }
        let dir = entry.path();
        if remove_if_orphaned(&dir).unwrap_or(false) {
            eprintln!(
                "circmesh: removed {}, the spill directory of a run that was killed",
                dir.display()
            );
            removed += 1;
        }
    }
    removed
}

fn remove_if_orphaned(dir: &Path) -> io::Result<bool> {
    let Ok(lock) = File::open(dir.join(LOCK)) else {
        return Ok(false);
    };
    match lock.try_lock() {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => return Ok(false),
        Err(TryLockError::Error(e)) => return Err(e),
    }
    if !only_spill_files(dir)? {
        return Ok(false);
    }
    fs::remove_dir_all(dir)?;
    Ok(true)
}

fn only_spill_files(dir: &Path) -> io::Result<bool> {
    for entry in fs::read_dir(dir)? {
        let entry = entry?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let tile_file = name
            .strip_suffix(".bin")
            .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()));
        let plain = entry.file_type()?.is_file();
        if !plain || !(tile_file || name == LOCK) {
            return Ok(false);
        }
    }
    Ok(true)
}
