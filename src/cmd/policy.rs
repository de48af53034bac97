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
    /// Default: clip. With physical actions only clip applies: each component
    /// clamped onto the role's bounds (default: written unchanged).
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
/// file that then fails its inspection exits 1, like `hhma inspect`. A file
/// most of whose probe actions fall outside the role's bounds would brake on
/// every such tick, so it is removed and refused (exit 2) with the fix.
pub fn run(a: Args) -> Result<()> {
    match a.cmd {
        Cmd::Adopt(a) => adopt(a),
    }
}

fn adopt(a: AdoptArgs) -> Result<()> {
    let actions =
        match (a.action_scale, a.squash) {
            (Scale::Physical, Some(SquashArg::Tanh)) => return Err(usage(
                "--squash tanh gives actions in [-1, 1]: use it with --action-scale normalised; \
                 physical actions take --squash clip (onto the role's bounds) or none",
            )),
            (Scale::Physical, Some(SquashArg::Clip)) => ActionScale::Physical { clip: true },
            (Scale::Physical, None) => ActionScale::Physical { clip: false },
            (Scale::Normalised, Some(SquashArg::Tanh)) => ActionScale::Normalised(Squash::Tanh),
            (Scale::Normalised, _) => ActionScale::Normalised(Squash::Clip),
        };
    let adoption = policy::adopt(&a.input, a.role, actions, &a.out).map_err(usage)?;
    println!("{adoption}");
    let report = match policy::inspect(&a.out) {
        Ok(report) => report,
        Err(e) => bail!("{e} (the file was written; `hhma inspect` shows the same)"),
    };
    println!("{report}");
    let (out, rows) = (report.rows_out_of_bounds, report.rows);
    if out == 0 {
        return Ok(());
    }
    let what = format!(
        "{out} of {rows} probe actions fall outside the {} policy's bounds (first: {}); \
         on a vehicle each is replaced by the brake",
        a.role,
        report.first_violation.as_deref().unwrap_or("?"),
    );
    let fix = "a torch.onnx.export of an SB3 actor has no clip (SB3 clips in predict()): \
               adopt with --squash clip, or train on actions rescaled to [-1, 1] and adopt with \
               --action-scale normalised";
    if out * 2 > rows {
        std::fs::remove_file(&a.out)?;
        return Err(usage(format!(
            "{}: {what}; {} not kept. Fix: {fix}",
            a.input.display(),
            a.out.display()
        )));
    }
    eprintln!("warning: {what}. If that is not intended: {fix}");
    Ok(())
}
