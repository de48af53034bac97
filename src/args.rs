//! The flags the episode commands share: the scenario with its overrides and
//! seed, and the planners' policy files — each checked once, up front.

use anyhow::Result;
use clap::{Args, ValueEnum};
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::{PolicyFiles, Role};
use hhma_links::LinkConfig;
use hhma_node::policies::PolicyArgs;
use hhma_node::usage;
use hhma_sim::config::{parse_value, Motion, Scenario};
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, ValueEnum)]
enum MotionArg {
    Ideal,
    Kinematic,
}

/// What the episodes run in: the scenario, the seed they start from, the policy files.
#[derive(Args)]
pub struct EpisodeArgs {
    /// Scenario file (TOML).
    #[arg(long, default_value = "configs/paper.toml")]
    pub config: PathBuf,
    /// Episode time limit in seconds (overrides `mission.max_time`).
    #[arg(long)]
    max_time: Option<f64>,
    /// UUV motion: through the kinematics, or ideal point masses (overrides `mission.motion`).
    #[arg(long, value_enum)]
    motion: Option<MotionArg>,
    /// First episode seed (episode i uses seed + i); default: the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Link preset: a name in configs/links/ (ideal, paper, lossy, harsh,
    /// physical, and the modems whoi-micromodem, nanomodem, evologics-s2c) or a
    /// TOML file (replaces the scenario's `[links]`).
    #[arg(long)]
    links: Option<String>,
    /// Set one scenario key, e.g. `--set sonar.range=40` or
    /// `--set mission.motion=ideal` (repeatable; applied after `--links`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    #[command(flatten)]
    policies: PolicyArgs,
}

impl EpisodeArgs {
    /// The scenario file with the overrides applied; a bad file or value is a usage error.
    pub fn load(&self) -> Result<Scenario> {
        let mut sc = Scenario::from_file(&self.config).map_err(usage)?;
        if let Some(t) = self.max_time {
            sc = sc
                .with_number("mission.max_time", t, Path::new("--max-time"))
                .map_err(usage)?;
        }
        if let Some(m) = self.motion {
            sc.mission.motion = match m {
                MotionArg::Ideal => Motion::Ideal,
                MotionArg::Kinematic => Motion::Kinematic,
            };
        }
        if let Some(name) = &self.links {
            sc.links = link_preset(name)?;
        }
        for kv in &self.set {
            let (key, value) = kv.split_once('=').ok_or_else(|| {
                usage(format!(
                    "--set {kv:?}: expected KEY=VALUE, e.g. sonar.range=40"
                ))
            })?;
            sc = sc
                .with_value(key.trim(), parse_value(value), Path::new("--set"))
                .map_err(usage)?;
        }
        Ok(sc)
    }

    /// `--seed`, or the seed of `sc` (as [`EpisodeArgs::load`] returned it).
    pub fn seed(&self, sc: &Scenario) -> u64 {
        self.seed.unwrap_or(sc.seed)
    }

    /// `all` or a comma-separated list of planners, each with its files, every file
    /// loaded once so a missing or mismatched one fails before any episode runs.
    pub fn planners(&self, list: &str) -> Result<Vec<(PlannerKind, PolicyFiles)>> {
        let kinds: Vec<PlannerKind> = if list == "all" {
            PlannerKind::ALL.to_vec()
        } else {
            list.split(',')
                .map(|p| p.trim().parse::<PlannerKind>().map_err(usage))
                .collect::<Result<_>>()?
        };
        kinds
            .into_iter()
            .map(|p| resolve(p, &self.policies))
            .collect()
    }

    /// One planner by name, with its files checked as [`EpisodeArgs::planners`] does.
    pub fn planner(&self, name: &str) -> Result<(PlannerKind, PolicyFiles)> {
        planner(name, &self.policies)
    }
}

/// A link preset by name (a file in configs/links/) or path (ending `.toml`).
pub fn link_preset(name: &str) -> Result<LinkConfig> {
    LinkConfig::preset(name).map_err(usage)
}

/// The name `--motion` takes for the scenario's UUV motion.
pub fn motion_name(sc: &Scenario) -> &'static str {
    match sc.mission.motion {
        Motion::Ideal => "ideal",
        Motion::Kinematic => "kinematic",
    }
}

/// One planner by name with its files from `files`, checked as
/// [`EpisodeArgs::planners`] does.
pub fn planner(name: &str, files: &PolicyArgs) -> Result<(PlannerKind, PolicyFiles)> {
    resolve(name.parse().map_err(usage)?, files)
}

fn resolve(planner: PlannerKind, files: &PolicyArgs) -> Result<(PlannerKind, PolicyFiles)> {
    let policies = files.for_planner(planner);
    let load = |role| policies.load(role).map(drop).map_err(usage);
    if policies.moving.is_some() {
        load(Role::Moving)?;
    }
    if planner.needs_policies() {
        load(Role::Estimating)?;
        load(Role::Planning)?;
    }
    Ok((planner, policies))
}
