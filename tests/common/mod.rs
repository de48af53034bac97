//! Helpers shared by the integration tests that drive the `hhma` binary.

pub mod nodes;

use std::path::PathBuf;
use std::process::{Command, Output};

/// Runs `hhma` with `args` from the repository root.
pub fn hhma(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hhma"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("hhma runs")
}

/// A fresh, empty temporary directory private to this test process.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "hhma-{}-{}-{name}",
        env!("CARGO_CRATE_NAME"),
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
