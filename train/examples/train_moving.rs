//! Trains the moving policy from the command line until `hhma train moving`
//! is wired in the launcher; same options, same library call.
//!
//! `cargo run --release -p hhma-train --example train_moving -- --out train/runs/moving [--preset default|paper] [--config FILE] [--steps N] [--envs N] [--seed S] [--resume DIR]`

use clap::Parser;
use hhma_train::moving::{train, MovingTrainConfig, Preset};
use hhma_train::{report::progress_bar, RunOptions};
use std::path::PathBuf;

#[derive(Parser)]
struct Args {
    /// TOML config (keys override the preset it names).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Preset when no config file is given.
    #[arg(long, value_parser = ["default", "paper"], default_value = "default")]
    preset: String,
    /// Environment steps.
    #[arg(long)]
    steps: Option<u64>,
    /// Parallel environments.
    #[arg(long)]
    envs: Option<usize>,
    /// Master seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Continue the run in this directory.
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let mut cfg = match &a.config {
        Some(p) => MovingTrainConfig::from_toml(&std::fs::read_to_string(p)?)?,
        None => MovingTrainConfig::preset(if a.preset == "paper" {
            Preset::Paper
        } else {
            Preset::Default
        }),
    };
    cfg.total_steps = a.steps.unwrap_or(cfg.total_steps);
    cfg.ppo.n_envs = a.envs.unwrap_or(cfg.ppo.n_envs);
    cfg.seed = a.seed.unwrap_or(cfg.seed);
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    let opts = RunOptions {
        out_dir: a.out,
        resume: a.resume,
        command,
    };
    let rep = train(&cfg, &opts, &mut progress_bar(cfg.total_steps))?;
    println!(
        "reach {:.2} % of {} episodes, mean time to reach {:.1} s, wall {:.0} s, rollout {:.0} steps/s, update {:.0} samples/s",
        100.0 * rep.eval.success_rate,
        rep.eval.episodes,
        rep.eval.mean_steps_to_success.unwrap_or(f64::NAN),
        rep.wall_secs,
        rep.rollout_steps_per_sec,
        rep.update_samples_per_sec
    );
    Ok(())
}
