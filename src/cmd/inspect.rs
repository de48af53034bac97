//! `hhma inspect`: ONNX policy files against their contract, run on both backends.

use anyhow::Result;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// ONNX policy files.
    #[arg(required = true)]
    files: Vec<PathBuf>,
}

/// A file that breaks its policy contract: exit code 1, after every file is reported.
pub fn run(a: Args) -> Result<()> {
    let mut bad = 0;
    for f in &a.files {
        match hhma_agents::policy::inspect(f) {
            Ok(report) => println!("{report}"),
            Err(e) => {
                eprintln!("error: {e}");
                bad += 1;
            }
        }
    }
    if bad > 0 {
        anyhow::bail!(
            "{bad} of {} file(s) violate their policy contract",
            a.files.len()
        );
    }
    Ok(())
}
