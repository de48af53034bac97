//! `hhma policy`: tools for policy files made elsewhere; `adopt` turns a
//! network exported by PyTorch (or any ONNX exporter) into a contract file.

use anyhow::{bail, Result};
use hhma_agents::policy::{self, ActionScale, Role, Squash};
use hhma_node::usage;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(clap::Subcommand)]
enum Cmd {
    /// Make an exported network (e.g. `torch.onnx.export` of an SB3 actor) a
    /// policy file: contract names, dynamic batch, actions unscaled onto the
    /// role's bounds, hhma.* metadata, weights inside; then inspect it.
    Adopt(AdoptArgs),
}

#[derive(clap::Args)]
struct AdoptArgs {
    /// The exported ONNX network (its `.onnx.data`, if any, beside it).
    input: PathBuf,
    /// The slot it is for: moving, estimating or planning.
    #[arg(long, value_name = "moving|estimating|planning")]
    role: Role,
    /// What the network outputs: actions normalised to [-1, 1] (Stable-Baselines3)
    /// or already in the contract's physical units.
    #[arg(long, value_enum, default_value = "normalised")]
    action_scale: Scale,
    /// How normalised outputs are brought into [-1, 1] before the unscaling:
    /// clip (SB3's PPO; harmless after a final tanh) or tanh (a pre-squash mean).
    /// Default: clip.
    #[arg(long, value_enum)]
    squash: Option<SquashArg>,
    /// The policy file to write.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Scale {
    Normalised,
    Physical,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum SquashArg {
    Tanh,
    Clip,
}

/// A network that does not fit is a usage error (exit 2, one line); a written
/// file that then fails its inspection exits 1, like `hhma inspect`.
pub fn run(a: Args) -> Result<()> {
    match a.cmd {
        Cmd::Adopt(a) => adopt(a),
    }
}

fn adopt(a: AdoptArgs) -> Result<()> {
    let actions = match (a.action_scale, a.squash) {
        (Scale::Physical, Some(_)) => {
            return Err(usage(
                "--squash applies to normalised actions; physical ones are written unchanged",
            ))
        }
        (Scale::Physical, None) => ActionScale::Physical,
        (Scale::Normalised, Some(SquashArg::Tanh)) => ActionScale::Normalised(Squash::Tanh),
        (Scale::Normalised, _) => ActionScale::Normalised(Squash::Clip),
    };
    let adoption = policy::adopt(&a.input, a.role, actions, &a.out).map_err(usage)?;
    println!("{adoption}");
    match policy::inspect(&a.out) {
        Ok(report) => println!("{report}"),
        Err(e) => bail!("{e} (the file was written; `hhma inspect` shows the same)"),
    }
    Ok(())
}
