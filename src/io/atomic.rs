//! The one way circmesh replaces a file: write a temporary file next to the target, sync its
//! data, give it the replaced file's mode (and owner, where allowed), rename it into place and
//! sync the directory, so that a crash at any moment leaves either the old file or the whole
//! new one. Special files (devices, FIFOs, sockets) are never replaced; a symbolic link is
//! written through: its target gets the new contents and the link stays a link.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// The regular file that writing to `path` replaces or creates: `path` itself, or the target
/// of the symbolic link `path`. Refuses directories, special files and dangling links.
pub fn replace_target(path: &Path) -> io::Result<PathBuf> {
    let refuse = |what: &str| {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("it is {what}; circmesh writes only regular files"),
        )
    };
    let md = match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(path.to_path_buf()),
        Err(e) => return Err(e),
        Ok(md) => md,
    };
    let (md, target) = if md.file_type().is_symlink() {
        match std::fs::metadata(path) {
            Ok(t) => (t, std::fs::canonicalize(path)?),
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                return Err(refuse("a symbolic link to a missing file"))
            }
            Err(e) => return Err(e),
        }
    } else {
        (md, path.to_path_buf())
    };
    if md.is_file() {
        return Ok(target);
    }
    if md.is_dir() {
        return Err(refuse("a directory"));
    }
    Err(refuse(special_kind(&md)))
}

#[cfg(unix)]
fn special_kind(md: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = md.file_type();
    if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_fifo() {
        "a FIFO (named pipe)"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

#[cfg(not(unix))]
fn special_kind(_: &std::fs::Metadata) -> &'static str {
    "not a regular file"
}

/// Replaces (or creates) `path` with what `body` writes, atomically and durably (see the
/// module docs). On any error the target is unchanged and the temporary file is removed.
pub fn write_atomically(
    path: &Path,
    body: impl FnOnce(&mut BufWriter<&File>) -> io::Result<()>,
) -> io::Result<()> {
    let target = replace_target(path)?;
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let old = std::fs::metadata(&target).ok();
    let mut builder = tempfile::Builder::new();
    builder.prefix(".circmesh-").suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        // A new file is readable like any output (0644 less the umask; tempfile gives 0600).
        builder.permissions(std::fs::Permissions::from_mode(0o644));
    }
    // Registered so that Ctrl-C removes it too (see crate::cleanup).
    let (tmp, guard) = crate::cleanup::track(|| builder.tempfile_in(&dir))?;
    {
        let mut w = BufWriter::with_capacity(1 << 20, tmp.as_file());
        body(&mut w)?;
        w.flush()?;
    }
    keep_mode_and_owner(tmp.as_file(), old.as_ref())?;
    tmp.as_file().sync_all()?;
    tmp.persist(&target).map_err(|e| e.error)?;
    guard.disarm();
    sync_dir(&dir)
}

/// A replaced file keeps its permissions (and its owner and group where the process may set
/// them).
#[cfg(unix)]
fn keep_mode_and_owner(file: &File, old: Option<&std::fs::Metadata>) -> io::Result<()> {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let Some(md) = old else { return Ok(()) };
    // Owner first: changing it can clear set-id bits that the mode then restores. Not being
    // allowed to give the file away (not root) is expected and leaves it ours.
    let _ = std::os::unix::fs::fchown(file, Some(md.uid()), Some(md.gid()));
    file.set_permissions(std::fs::Permissions::from_mode(md.mode() & 0o7777))
}

#[cfg(not(unix))]
fn keep_mode_and_owner(file: &File, old: Option<&std::fs::Metadata>) -> io::Result<()> {
    match old {
        Some(md) => file.set_permissions(md.permissions()),
        None => Ok(()),
    }
}

/// Makes a rename in `dir` durable (also a directory renamed into place whole).
pub fn sync_dir(dir: &Path) -> io::Result<()> {
    #[cfg(unix)]
    {
        File::open(dir)?.sync_all()
    }
    #[cfg(not(unix))]
    {
        let _ = dir;
        Ok(())
    }
}
