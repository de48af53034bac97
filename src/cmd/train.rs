//! `hhma train moving|search`: the offline trainers of hhma-train behind the
//! launcher, with the scenario, link preset, preset, seed and resume options.

use crate::args::link_preset;
use anyhow::Result;
use clap::ValueEnum;
use hhma_node::usage;
use hhma_sim::config::Scenario;
use hhma_train::config_file::PresetConfig;
use hhma_train::moving::{MovingTrainConfig, Preset};
use hhma_train::{moving, search, RunOptions};
use std::path::PathBuf;

#[derive(Clone, Copy, ValueEnum)]
pub enum What {
    /// The moving policy π^M (PPO, paper Sec. IV-A).
    Moving,
    /// π^E and π^P together (MPRL with IPPO, paper Sec. IV-D).
    Search,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum PresetArg {
    /// Table I's values (and the rewards as printed).
    Paper,
    /// What trained better here (see the model cards).
    Default,
}

#[derive(clap::Args)]
pub struct Args {
    what: What,
    /// Scenario file: UUV bounds, sonar, regions, links.
    #[arg(long, default_value = "configs/paper.toml")]
    config: PathBuf,
    /// Environment steps (default: the preset's).
    #[arg(long)]
    steps: Option<u64>,
    /// Environments stepped together (default: the preset's).
    #[arg(long)]
    envs: Option<usize>,
    /// Seed of the run's streams (default: the preset's or the file's, 1).
    #[arg(long)]
    seed: Option<u64>,
    #[arg(long, value_enum, default_value = "default")]
    preset: PresetArg,
    /// Training settings (TOML) over the preset: any key of the card's
    /// `config`, e.g. `[rewards]` then `found_bonus = 0.0`; a `preset` key in
    /// the file overrides `--preset`, unknown keys are refused. Flags given
    /// beside it win over the file.
    #[arg(long)]
    train_config: Option<PathBuf>,
    /// Train over a link preset: a name in configs/links/ (ideal, paper,
    /// lossy, harsh, physical) or a TOML file (search only).
    #[arg(long)]
    links: Option<String>,
    /// π^M the search runs with (search only; default: the preset's or the
    /// file's — models/moving.onnx, models/paper/moving.onnx for `paper`).
    #[arg(long)]
    moving_policy: Option<PathBuf>,
    /// Ticks of cloning the `homing` rules before MPRL (search only; default:
    /// the preset's — 500 000 for `default`, 0 for `paper`).
    #[arg(long)]
    clone_steps: Option<u64>,
    /// Evaluation episodes after training (default: the preset's, 1000).
    #[arg(long)]
    eval_episodes: Option<u64>,
    /// Continue the run in this directory (same settings, more steps).
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
}

/// The preset's values, or `--train-config` over them, then `--seed`.
fn config<C: PresetConfig>(a: &Args, preset: Preset) -> Result<C> {
    let mut cfg = match &a.train_config {
        Some(file) => C::load(file, preset).map_err(usage)?,
        None => C::from_preset(preset),
    };
    if let Some(seed) = a.seed {
        *cfg.seed_mut() = seed;
    }
    Ok(cfg)
}

pub fn run(a: Args) -> Result<()> {
    let mut sc = Scenario::from_file(&a.config).map_err(usage)?;
    if let Some(name) = &a.links {
        sc.links = link_preset(name)?;
    }
    let preset = match a.preset {
        PresetArg::Paper => Preset::Paper,
        PresetArg::Default => Preset::Default,
    };
    let opts = RunOptions {
        out_dir: a.out.clone(),
        resume: a.resume.clone(),
        // As a user would retype it, whatever path the binary was started from.
        command: std::iter::once("hhma".to_string())
            .chain(std::env::args().skip(1))
            .collect::<Vec<_>>()
            .join(" "),
    };
    match a.what {
        What::Moving => {
            if a.links.is_some() {
                return Err(usage("--links applies to `hhma train search` only: π^M is trained on one UUV, without links"));
            }
            if a.clone_steps.is_some() {
                return Err(usage(
                    "--clone-steps applies to `hhma train search` only: π^M has no teacher",
                ));
            }
            let mut cfg: MovingTrainConfig = config(&a, preset)?;
            cfg.env.limits = sc.uuv.clone();
            cfg.total_steps = a.steps.unwrap_or(cfg.total_steps);
            cfg.ppo.n_envs = a.envs.unwrap_or(cfg.ppo.n_envs);
            cfg.eval_episodes = a.eval_episodes.unwrap_or(cfg.eval_episodes);
            let rep = moving::train(
                &cfg,
                &opts,
                &mut hhma_train::report::progress_bar(cfg.total_steps),
            )?;
            println!(
                "moving policy: reach {:.2} % of {} episodes, mean time to reach {:.1} s; {} steps in {:.0} s (rollout {:.0} steps/s, update {:.0} samples/s); wrote {}",
                100.0 * rep.eval.success_rate,
                rep.eval.episodes,
                rep.eval.mean_steps_to_success.unwrap_or(f64::NAN),
                rep.run.steps,
                rep.run.wall_secs,
                rep.run.rollout_steps_per_sec,
                rep.run.update_samples_per_sec,
                a.out.join(moving::ONNX_FILE).display()
            );
        }
        What::Search => {
            let mut cfg: search::SearchTrainConfig = config(&a, preset)?;
            cfg.total_steps = a.steps.unwrap_or(cfg.total_steps);
            cfg.ppo.n_envs = a.envs.unwrap_or(cfg.ppo.n_envs);
            cfg.eval_episodes = a.eval_episodes.unwrap_or(cfg.eval_episodes);
            if let Some(p) = &a.moving_policy {
                cfg.moving_policy = p.clone();
            }
            cfg.clone_steps = a.clone_steps.unwrap_or(cfg.clone_steps);
            let rep = search::train(&sc, &cfg, &opts, &mut search::progress_bar(cfg.total_steps))?;
            println!(
                "search policies: success {:.2} % of {} episodes, mean search time {} s; {} steps in {:.0} s (rollout {:.0} steps/s, update {:.0} samples/s); wrote {}/{{{},{}}}",
                100.0 * rep.eval.success_rate,
                rep.eval.episodes,
                rep.eval.mean_search_time.map_or("–".into(), |t| format!("{t:.2}")),
                rep.run.steps,
                rep.run.wall_secs,
                rep.run.rollout_steps_per_sec,
                rep.run.update_samples_per_sec,
                a.out.display(),
                search::ESTIMATING_FILE,
                search::PLANNING_FILE
            );
        }
    }
    Ok(())
}
