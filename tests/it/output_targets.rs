//! What an output path may be: special files (devices, FIFOs, sockets) are refused before any
//! work; a symbolic link is written through (its target gets the mesh, the link stays a link);
//! a replaced file keeps its mode. In memory and out of core alike.
#![cfg(unix)]

use std::fs;
use std::os::unix::fs::{FileTypeExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn kitten() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply")
}

/// In memory, and tiled out of core (`--tile-points`), the two writers of a mesh.
const MODES: [&[&str]; 2] = [&[], &["--tile-points", "2000"]];

fn mesh(out: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_circmesh"))
        .args([
            "mesh",
            kitten().to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ])
        .args(["--backend", "cpu", "-q"])
        .args(extra)
        .env("XDG_RUNTIME_DIR", "/tmp")
        .output()
        .unwrap()
}

fn assert_refused(run: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("circmesh: error: cannot write to "),
        "{err}"
    );
    assert!(err.contains(needle), "{err}");
}

#[test]
fn device_output_is_refused_and_untouched() {
    // As root, a private null device (c 1 3): a regression must not replace the system's
    // /dev/null with a regular file. Otherwise /dev/null itself, which a user cannot replace.
    let dir = tempfile::tempdir().unwrap();
    let private = dir.path().join("null");
    let made = Command::new("mknod")
        .arg(&private)
        .args(["c", "1", "3"])
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    let root = Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| o.stdout.trim_ascii() == b"0");
    let null = match (made, root) {
        (true, _) => private.as_path(),
        (false, false) => Path::new("/dev/null"),
        (false, true) => panic!("root but mknod failed: refusing to test on /dev/null"),
    };
    for extra in MODES {
        let run = mesh(null, extra);
        assert_refused(&run, "a character device");
        let md = fs::symlink_metadata(null).unwrap();
        assert!(
            md.file_type().is_char_device(),
            "{} is still a device",
            null.display()
        );
    }
}

#[test]
fn fifo_and_socket_outputs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("pipe.ply");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    let sock = dir.path().join("sock.ply");
    let _listener = std::os::unix::net::UnixListener::bind(&sock).unwrap();
    for extra in MODES {
        assert_refused(&mesh(&fifo, extra), "a FIFO");
        assert!(fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
        assert_refused(&mesh(&sock, extra), "a socket");
        assert!(fs::symlink_metadata(&sock).unwrap().file_type().is_socket());
    }
    let left: Vec<_> = fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 2, "no temporaries: {left:?}");
}

#[test]
fn symlink_output_writes_through_to_its_target() {
    for extra in MODES {
        let dir = tempfile::tempdir().unwrap();
        let real_dir = dir.path().join("real");
        fs::create_dir(&real_dir).unwrap();
        let target = real_dir.join("mesh.ply");
        fs::write(&target, b"old contents").unwrap();
        let link = dir.path().join("link.ply");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        let run = mesh(&link, extra);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        assert!(
            fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink(),
            "the link stays a link"
        );
        let m = circmesh::io::read_mesh(&target).unwrap();
        assert!(!m.faces.is_empty(), "the target holds the mesh");
        let names: Vec<_> = fs::read_dir(&real_dir).unwrap().collect();
        assert_eq!(names.len(), 1, "no temporaries next to the target");
        // a link to nothing is refused
        let dangling = dir.path().join("dangling.ply");
        std::os::unix::fs::symlink(dir.path().join("missing/x.ply"), &dangling).unwrap();
        assert_refused(&mesh(&dangling, extra), "a symbolic link to a missing file");
    }
}

#[test]
fn replaced_output_keeps_its_mode() {
    for extra in MODES {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("mesh.ply");
        fs::write(&out, b"old").unwrap();
        fs::set_permissions(&out, fs::Permissions::from_mode(0o640)).unwrap();
        let run = mesh(&out, extra);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let mode = fs::metadata(&out).unwrap().permissions().mode() & 0o7777;
        assert_eq!(mode, 0o640, "mode kept, got {mode:o}");
        assert!(circmesh::io::read_mesh(&out).is_ok());
        // a new file is readable by others (tempfile alone would leave 0600)
        let fresh = dir.path().join("fresh.ply");
        assert!(mesh(&fresh, extra).status.success());
        let mode = fs::metadata(&fresh).unwrap().permissions().mode();
        assert_ne!(mode & 0o044, 0, "new output readable, got {mode:o}");
    }
}
