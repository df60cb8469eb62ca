//! The venv python that runs the independent tools (laspy, Open3D, pye57) of the format tests.

use std::path::{Path, PathBuf};

/// The interpreter and whether the tests that need it must run: `CIRCMESH_PYTHON` (set by
/// scripts/test-all) is required to work; ~/.cache/circmesh-venv/bin/python is used when
/// present, and the tests are skipped without it.
pub fn python() -> Option<(PathBuf, bool)> {
    if let Some(p) = std::env::var_os("CIRCMESH_PYTHON") {
        return Some((PathBuf::from(p), true));
    }
    let p = PathBuf::from(std::env::var_os("HOME")?).join(".cache/circmesh-venv/bin/python");
    p.exists().then_some((p, false))
}

/// Runs `tests/python/SCRIPT ARGS...`; `false` (skip) when there is no python or, unless it
/// is required, when the script fails (a venv without the tool). A required python that fails
/// panics with its stderr.
pub fn run_script(script: &str, args: &[&Path]) -> bool {
    let Some((py, required)) = python() else {
        println!("skipped: no venv python for {script}");
        return false;
    };
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/python")
        .join(script);
    let out = std::process::Command::new(&py)
        .arg(path)
        .args(args)
        .output();
    match out {
        Ok(o) if o.status.success() => true,
        Ok(o) if required => panic!(
            "{script} failed ({}): {}",
            py.display(),
            String::from_utf8_lossy(&o.stderr)
        ),
        Err(e) if required => panic!("cannot run {}: {e}", py.display()),
        _ => {
            println!("skipped: {} cannot run {script}", py.display());
            false
        }
    }
}
