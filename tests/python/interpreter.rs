//! The Python that runs the scripts beside this file, for the tests of both
//! the root crate (tests/common) and hhma-agents (agents/tests), which include
//! it with `#[path]`.

use std::path::{Path, PathBuf};
use std::process::Command;

/// `ROOT/.venv/bin/python` when scripts/setup-python.sh made it, else
/// `python3`; `None` if neither runs.
pub fn python(root: &Path) -> Option<PathBuf> {
    let venv = root.join(".venv/bin/python");
    let candidate = if venv.is_file() {
        venv
    } else {
        PathBuf::from("python3")
    };
    let runs = Command::new(&candidate)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    runs.then_some(candidate)
}

/// Runs `ROOT/tests/python/SCRIPT ARGS` and returns its stdout; panics with
/// its output when it fails, pointing at scripts/setup-python.sh when the
/// interpreter lacks the pinned packages (the scripts' exit code 3).
pub fn run_script<S: AsRef<std::ffi::OsStr>>(
    python: &Path,
    root: &Path,
    script: &str,
    args: &[S],
) -> String {
    let out = Command::new(python)
        .arg(root.join("tests/python").join(script))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", python.display()));
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(
        out.status.code() != Some(3),
        "{} lacks the pinned packages: run scripts/setup-python.sh\n{stderr}",
        python.display()
    );
    assert!(
        out.status.success(),
        "{script} {:?} failed:\n{stdout}\n{stderr}",
        args.iter().map(|a| a.as_ref()).collect::<Vec<_>>()
    );
    stdout.into_owned()
}
