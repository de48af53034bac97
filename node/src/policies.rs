//! The policy-file flags, one definition for `hhma eval/episode/sweep/run` and
//! the agent binaries, so a file means the same thing in process and over Zenoh
//! (docs/architecture.md#policy-contract: policies are files with a contract).

use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::{Backend, PolicyFiles, MODELS_DIR};
use std::path::{Path, PathBuf};

/// The policy files of a run and the engine that runs them.
#[derive(Clone, Debug, clap::Args)]
pub struct PolicyArgs {
    /// π^M for every UUV. Default: models/moving.onnx for the `rl` and
    /// `homing` planners; the sweeps drive with the geometric controller unless
    /// this is given.
    #[arg(long)]
    pub moving_policy: Option<PathBuf>,
    /// π^E of the `rl` planner.
    #[arg(long, default_value = "models/estimating.onnx")]
    pub estimating_policy: PathBuf,
    /// π^P of the `rl` planner.
    #[arg(long, default_value = "models/planning.onnx")]
    pub planning_policy: PathBuf,
    /// Inference engine: auto (ONNX Runtime, else tract), onnxruntime or tract.
    #[arg(long, default_value = "auto")]
    pub backend: Backend,
}

impl PolicyArgs {
    /// The files exactly as given: π^M only with `--moving-policy`. An agent
    /// uses this (it does not know the planner; `hhma run` passes π^M explicitly).
    pub fn given(&self) -> PolicyFiles {
        PolicyFiles {
            moving: self.moving_policy.clone(),
            estimating: self.estimating_policy.clone(),
            planning: self.planning_policy.clone(),
            backend: self.backend,
        }
    }

    /// The files `planner` runs with: the given π^M, or the shipped one for the
    /// `rl` planner (which is trained with it) and its `homing` teacher, else none.
    pub fn for_planner(&self, planner: PlannerKind) -> PolicyFiles {
        let mut files = self.given();
        if files.moving.is_none() && planner.drives_with_moving_policy() {
            files.moving = Some(Path::new(MODELS_DIR).join("moving.onnx"));
        }
        files
    }
}

/// The command-line flags that hand `files` to an agent process (`hhma run`):
/// the exact inverse of [`PolicyArgs`], so an agent loads what `hhma run`
/// resolved. π^M goes only when set: an agent without it drives geometrically.
pub fn flags(files: &PolicyFiles) -> Vec<String> {
    let path = |p: &Path| p.to_string_lossy().into_owned();
    let mut out = Vec::with_capacity(8);
    if let Some(m) = &files.moving {
        out.extend(["--moving-policy".to_string(), path(m)]);
    }
    out.extend([
        "--estimating-policy".to_string(),
        path(&files.estimating),
        "--planning-policy".to_string(),
        path(&files.planning),
        "--backend".to_string(),
        files.backend.name().to_string(),
    ]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        p: PolicyArgs,
    }

    #[test]
    fn flags_parse_back_to_the_same_files() {
        for planner in [PlannerKind::Rl, PlannerKind::Parallel] {
            let given = Cli::parse_from(["x", "--backend", "tract", "--planning-policy", "p.onnx"]);
            let files = given.p.for_planner(planner);
            let again = Cli::parse_from(std::iter::once("x".to_string()).chain(flags(&files)));
            // The agent resolves without knowing the planner: π^M travels explicitly.
            assert_eq!(again.p.given(), files);
        }
        let rl = Cli::parse_from(["x"]).p.for_planner(PlannerKind::Rl);
        assert_eq!(rl.moving.as_deref(), Some(Path::new("models/moving.onnx")));
        assert_eq!(
            Cli::parse_from(["x"])
                .p
                .for_planner(PlannerKind::Oracle)
                .moving,
            None
        );
    }
}
