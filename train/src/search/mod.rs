//! MPRL (paper Sec. IV-D, Algorithm 1): the estimating policy π^E and the
//! planning policy π^P trained at the same time with IPPO, each with its own
//! critic on the 49-dim centralised state, on the in-process mission loop —
//! the same USV and UUV computer code the agents run — with π^M frozen and
//! run from its ONNX file on ONNX Runtime, exactly as deployed.
//!
//! Per tick (Algorithm 1, lines 4–8 and 11–20), inside the USV computer's `rl`
//! planner: π^E acts on s^E(t) = (ε, κ of the three UUVs, O^E(t−1), r^E(t−1)),
//! the computer blends by Eq. 11, π^P acts on s^P(t) = (ε, ν, O^E(t), r^E(t));
//! the world then advances and both rewards are read. A sampler's draw comes
//! with its record (pre-squash action, log-probability), which the sampler
//! files with the observation for the rollout; a tick without exactly one
//! record per sampler fails the run.
//!
//! Readings, as implemented:
//! - Critic inputs (49): ε (15), ν (15), sig (12), O^E and r^E (4), η^T (3),
//!   from the world's true state. π^E's critic sees O^E(t−1), r^E(t−1) and
//!   π^P's sees O^E(t), r^E(t) (the timing Algorithm 1 prescribes). sig is
//!   the noise-free sonar signal [β, η^T if detected else 0] — the critic is
//!   privileged anyway and this lets the bootstrap state of a rollout's last
//!   step be formed without sensing (which would consume the sonar stream).
//!   That bootstrap uses O^E(t) for π^P's critic too (O^E(t+1) is not known
//!   before π^E acts at t+1).
//! - Eq. 13 (read as in docs/architecture.md#subtasks-and-rewards): R^E = 0.7·R1 + 0.3·R2 + R3 with
//!   R1 = −d^{E2T}/d_max^{E2T} (the printed +d would reward a bad estimate),
//!   R2 = −0.1 if r − d < 0 (target outside the sphere), 1 if 0 ≤ r − d < 5,
//!   0 if r − d ≥ 5, R3 = 5 if d ≤ 10 and r − d > 0.
//! - Eq. 15: R^P = 0.9·R1 + 0.1·R2 + R3 with R1 = −min_i d^{U2E}_i, R2 =
//!   Σ_{i<j} d^{U2U}_{ij}, R3 = 10 if min d^{U2E} < 5. The default preset
//!   divides the distances in R1, R2 by `distance_scale` = 100 (the paper
//!   gives no unit scale; in metres the value loss would swamp the shared
//!   gradient clip) and caps each pair distance of R2 at `spread_cap`
//!   (uncapped, R2 pays for parking the two far UUVs in opposite corners of
//!   the cube, which finds nothing). The paper preset keeps metres (scale 1)
//!   and no cap: Eq. 15 as printed.
//! - The paper preset starts each training episode from a random O^E(0),
//!   r^E(0) (`random_initial_estimate`, uniform over π^E's action bounds), as
//!   the paper initialises it, and trains against its own π^M
//!   ([`PAPER_MOVING_POLICY`]); the default preset starts from the scenario's
//!   prior, as evaluation and deployment do.
//! - Default preset only (measured to train better, see the model card):
//!   Eq. 15b measures the distance to the true target (`approach_truth`),
//!   R3^P is off (a per-tick bonus near the goal pays for not finishing),
//!   π^P gets `first_detection_bonus` once when the target first enters a
//!   sonar sector and `coverage_bonus` for sweeping the target region (a
//!   10×10×10 grid of cells, each paid once per episode when it first enters
//!   a sonar sector), and both get `found_bonus` at success.
//! - Default preset only: the first `clone_steps` ticks clone the `homing`
//!   rules (hhma-agents' planner of that name) by DAgger — the learners act
//!   with their own sampling networks, the rules label every observation they
//!   met, the actors' squashed means regress on the labels and the critics on
//!   the rollouts' returns — and MPRL fine-tunes from there with a small σ
//!   and learning rate. MPRL from scratch with these rewards plateaued at
//!   15–30 % training success over 3 M ticks (the previous model card).
//! - Episodes end at mission success (terminal: no bootstrap) or at
//!   `episode_time` (truncated: bootstrapped); `found_bonus` is added to both
//!   policies' reward of the step that led to success.
//!
//! Modules: `env` (a training mission and the rollout it collects), `game`
//! (the same task one decision at a time, for outside learners), `rewards`
//! (Eq. 13, Eq. 15 and the bonuses), `critic` (the critic state's layout),
//! `run` (both learners through [`crate::ppo`]'s one learner, checkpoint,
//! export, evaluation, card). This module holds the run's settings.

mod critic;
mod env;
mod game;
mod rewards;
mod run;

pub use crate::moving::Preset;
pub use critic::CRITIC_DIM;
pub use game::{Answered, SearchGame, Turn};
pub use run::{
    evaluate, progress_bar, train, SearchEval, SearchIterStats, SearchReport, ESTIMATING_FILE,
    PLANNING_FILE,
};

use crate::ppo::PpoConfig;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The π^M the paper preset trains against: `hhma train moving --preset
/// paper`'s own (models/README.md has the command), so the paper's recipe
/// runs end to end under one preset.
pub const PAPER_MOVING_POLICY: &str = "models/paper/moving.onnx";

/// The reward readings' knobs (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchRewards {
    /// d_max^{E2T} of Eq. 13b (m).
    pub e2t_max: f64,
    /// Divisor of the distances in Eq. 15b/c (m).
    pub distance_scale: f64,
    /// Cap on each pair distance of Eq. 15c (m); infinite = as printed
    /// (JSON has no infinity: checkpoints and cards write it as `null`).
    #[serde(deserialize_with = "null_is_infinite")]
    pub spread_cap: f64,
    /// R3^P of Eq. 15d.
    pub planning_terminal: f64,
    /// Added to both rewards on the step that led to mission success.
    pub found_bonus: f64,
    /// Measure Eq. 15b's distance to the true target instead of the estimate
    /// (the critic is privileged; the actor still sees only the estimate).
    pub approach_truth: bool,
    /// Added to π^P's reward once per episode, on the first step after which
    /// a UUV's sonar sector contains the target.
    pub first_detection_bonus: f64,
    /// π^P's reward for sweeping the target region with the sonars: this
    /// times the fraction of the region's cells that entered a sonar sector
    /// for the first time this episode.
    pub coverage_bonus: f64,
}

/// A number, or `null` for infinity: serde_json writes a non-finite float as
/// `null`, so without this a run whose cap is infinite could not be resumed.
fn null_is_infinite<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
}

/// One MPRL run's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchTrainConfig {
    pub preset: Preset,
    pub seed: u64,
    pub total_steps: u64,
    /// PPO settings of both learners (IPPO: same settings, separate networks).
    pub ppo: PpoConfig,
    pub rewards: SearchRewards,
    /// Training episodes are cut after this long (s).
    pub episode_time: f64,
    /// The frozen moving policy the UUVs run.
    pub moving_policy: PathBuf,
    /// Evaluation episodes of the exported policies (through `run_episode`).
    pub eval_episodes: u64,
    pub eval_seed: u64,
    /// Iterations between checkpoints (0: only at the end).
    pub checkpoint_every: u64,
    /// The first this many of `total_steps` clone the `homing` rules
    /// (DAgger: the learners' own rollouts, labelled by the rules) instead of
    /// MPRL; 0 trains by MPRL from scratch, as the paper does.
    #[serde(default)]
    pub clone_steps: u64,
    /// Adam's learning rate while cloning (constant).
    #[serde(default)]
    pub clone_lr: f64,
    /// Start each training episode from a random estimate O^E(0), r^E(0)
    /// (uniform over π^E's action bounds, as the paper initialises it)
    /// instead of the scenario's prior, which evaluation and deployment use.
    #[serde(default)]
    pub random_initial_estimate: bool,
}

impl crate::config_file::PresetConfig for SearchTrainConfig {
    fn from_preset(preset: Preset) -> Self {
        SearchTrainConfig::preset(preset)
    }

    fn seed_mut(&mut self) -> &mut u64 {
        &mut self.seed
    }
}

impl SearchTrainConfig {
    /// The values of `preset`: `paper` is Table I's PPO settings and the
    /// rewards as printed (uncapped spread, no success bonus); `default` is
    /// what trained better here (see the model card).
    pub fn preset(preset: Preset) -> Self {
        let paper = PpoConfig::table_i();
        let paper_rewards = SearchRewards {
            e2t_max: 200.0,
            distance_scale: 1.0,
            spread_cap: f64::INFINITY,
            planning_terminal: 10.0,
            found_bonus: 0.0,
            approach_truth: false,
            first_detection_bonus: 0.0,
            coverage_bonus: 0.0,
        };
        let (ppo, rewards, episode_time, clone_steps) = match preset {
            Preset::Paper => (paper, paper_rewards.clone(), 640.0, 0),
            Preset::Default => (
                PpoConfig {
                    n_envs: 16,
                    rollout_len: 256,
                    minibatch: 512,
                    epochs: 5,
                    lr_anneal: true,
                    gamma: 0.99,
                    lr: 1e-4,
                    init_log_std: -2.5,
                    ..paper
                },
                SearchRewards {
                    distance_scale: 100.0,
                    spread_cap: 120.0,
                    planning_terminal: 0.0,
                    found_bonus: 20.0,
                    approach_truth: true,
                    first_detection_bonus: 5.0,
                    coverage_bonus: 20.0,
                    ..paper_rewards
                },
                300.0,
                500_000,
            ),
        };
        SearchTrainConfig {
            preset,
            seed: 1,
            total_steps: 2_000_000,
            ppo,
            rewards,
            episode_time,
            moving_policy: PathBuf::from(match preset {
                Preset::Paper => PAPER_MOVING_POLICY,
                Preset::Default => "models/moving.onnx",
            }),
            eval_episodes: 1000,
            eval_seed: 20_240_101,
            checkpoint_every: 10,
            clone_steps,
            clone_lr: 1e-3,
            random_initial_estimate: preset == Preset::Paper,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_presets_survive_a_json_round_trip_as_checkpoints_store_them() {
        for preset in [Preset::Paper, Preset::Default] {
            let cfg = SearchTrainConfig::preset(preset);
            let json = serde_json::to_string(&cfg).unwrap();
            let back: SearchTrainConfig = serde_json::from_str(&json).unwrap();
            assert_eq!(back, cfg, "{preset:?}: {json}");
        }
        assert!(SearchTrainConfig::preset(Preset::Paper)
            .rewards
            .spread_cap
            .is_infinite());
    }
}
