//! The moving subtask π^M (paper Sec. IV-A): environment, presets, training
//! entry point and the reach evaluation.
//!
//! MDP as implemented:
//! - Observation (9, `hhma.obs_layout` of the moving contract, built by
//!   [`moving_observation`], the function the UUV computers run): pitch θ,
//!   ν = [u, v, w, q, r], and η^MTP − η^U in the UUV's heading frame. The
//!   paper's ε = [x, y, z, θ, ψ] also holds position and yaw; contract 2
//!   drops them so the policy cannot tie itself to the training cube.
//! - Action (5): body-axis accelerations in ±a_b (the contract's bounds).
//! - Transition: [`UuvState::step`] with `dt` = 1 s (Table I).
//! - Reward (Eq. 10): R = 0.9·R1 + 0.1·R2 + R3 with R1 = (d(t−1) − d(t))/u_max
//!   (u_max = the surge bound, 2 m/s), R2 = −(ω/π)², R3 = 10 if d(t) < 1 m.
//!   Reading of ω: the angle between the earth-frame velocity J1·[u, v, w]
//!   *after* the step and the line from the UUV's new position to the MTP,
//!   both at time t like d(t). At zero speed (|velocity| < 1e-6 m/s) the
//!   movement direction is undefined; we take ω = π/2 (R2 = −0.25): standing
//!   still counts as neither towards nor away from the MTP.
//! - Terminal when d < 1 m (Sec. V-A's terminal distance); truncated at
//!   `episode_cap` steps (default 400: the cube's diagonal, 346 m, takes 173 s
//!   at full surge, so 400 s leaves room for turning and braking).
//! - Starts: position uniform in the cube x, y ∈ [0, 200], z ∈ [−200, 0],
//!   heading uniform in [−π, π), pitch uniform within ±pitch limit, linear
//!   velocities uniform in ±`init_speed_frac`·v_b and angular rates in
//!   ±`init_speed_frac`/2·v_b (a UUV handed a new MTP is usually already
//!   moving); MTP uniform in the same cube, redrawn while closer than 1 m.

use crate::config_file::PresetConfig;
use crate::ppo::{
    evaluate, Checkpoint, Env, EvalReport, IterStats, PpoConfig, Trainer, Transition,
};
use crate::report::{self, read_json, sha256_file, write_json, RunClock, RunFacts, Throughput};
use crate::{RunOptions, TrainError};
use hhma_agents::control::{moving_observation, GeometricController, MovingController};
use hhma_agents::policy::{export_onnx, MlpPolicy, Role};
use hhma_links::msg::UuvSensors;
use hhma_links::rng::stream;
use hhma_sim::geom::Vec3;
use hhma_sim::uuv::{UuvLimits, UuvState};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The moving environment's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MovingEnvConfig {
    /// Step cap per episode (s at dt = 1 s).
    pub episode_cap: u32,
    /// Reach distance (m), Sec. V-A: 1 m.
    pub terminal_distance: f64,
    /// Scale of the random initial velocity, as a fraction of v_b.
    pub init_speed_frac: f64,
    /// UUV bounds (Table I) and integration substeps.
    pub limits: UuvLimits,
    /// Lower corner of the cube starts and MTPs are drawn from (m).
    pub cube_lo: [f64; 3],
    /// Upper corner (m).
    pub cube_hi: [f64; 3],
}

impl Default for MovingEnvConfig {
    fn default() -> Self {
        MovingEnvConfig {
            episode_cap: 400,
            terminal_distance: 1.0,
            init_speed_frac: 1.0,
            limits: UuvLimits::default(),
            cube_lo: [0.0, 0.0, -200.0],
            cube_hi: [200.0, 200.0, 0.0],
        }
    }
}

/// One UUV chasing one MTP.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MovingEnv {
    cfg: MovingEnvConfig,
    uuv: UuvState,
    mtp: [f64; 3],
    prev_d: f64,
    t: u32,
    rng: ChaCha8Rng,
}

/// Time step (Table I: 1 s).
const DT: f64 = 1.0;

impl MovingEnv {
    /// A new environment with its own stream, already reset.
    pub fn new(cfg: MovingEnvConfig, rng: ChaCha8Rng) -> Self {
        let mut env = MovingEnv {
            cfg,
            uuv: UuvState::default(),
            mtp: [0.0; 3],
            prev_d: 0.0,
            t: 0,
            rng,
        };
        env.reset();
        env
    }

    fn distance(&self) -> f64 {
        let p = self.uuv.position();
        ((p.x - self.mtp[0]).powi(2) + (p.y - self.mtp[1]).powi(2) + (p.z - self.mtp[2]).powi(2))
            .sqrt()
    }

    /// [`Env::step`] for an action from outside the trainer (the Python
    /// package): one the moving contract refuses (NaN, infinite, out of bounds,
    /// wrong width) is replaced by the brake, as the agents' guard does; the
    /// flag says whether it was.
    pub fn step_checked(&mut self, action: &[f32]) -> (Transition, bool) {
        if Role::Moving.check_action(action).is_ok() {
            return (self.step(action), false);
        }
        let brake = GeometricController {
            limits: self.cfg.limits.clone(),
            dt: DT,
        };
        let s = UuvSensors {
            pose: self.uuv.pose,
            vel: self.uuv.vel,
            kappa: [0.0; 4],
        };
        let a = brake.hold(&s).map(|x| x as f32);
        (self.step(&a), true)
    }

    fn point_in_cube(&mut self) -> [f64; 3] {
        let (lo, hi) = (self.cfg.cube_lo, self.cfg.cube_hi);
        std::array::from_fn(|k| self.rng.random_range(lo[k]..=hi[k]))
    }
}

impl Env for MovingEnv {
    const OBS_DIM: usize = Role::Moving.obs_dim();
    const ACT_DIM: usize = Role::Moving.act_dim();
    const ACTION_LOW: &'static [f32] = Role::Moving.action_low();
    const ACTION_HIGH: &'static [f32] = Role::Moving.action_high();

    fn observe(&self, out: &mut [f32]) {
        let mtp = Vec3::from(self.mtp);
        out.copy_from_slice(&moving_observation(&self.uuv.pose, &self.uuv.vel, &mtp));
    }

    fn step(&mut self, action: &[f32]) -> Transition {
        let a: [f64; 5] = std::array::from_fn(|k| action[k] as f64);
        self.uuv.step(&a, &self.cfg.limits, DT);
        self.t += 1;
        let d = self.distance();
        let u_max = self.cfg.limits.v_bound[0];
        let r1 = (self.prev_d - d) / u_max;
        let vel = self.uuv.earth_velocity();
        let p = self.uuv.position();
        let to_mtp =
            hhma_sim::geom::Vec3::new(self.mtp[0] - p.x, self.mtp[1] - p.y, self.mtp[2] - p.z);
        let omega = if vel.norm() < 1e-6 || to_mtp.norm() < 1e-9 {
            PI / 2.0
        } else {
            (vel.dot(&to_mtp) / (vel.norm() * to_mtp.norm()))
                .clamp(-1.0, 1.0)
                .acos()
        };
        let r2 = -(omega / PI).powi(2);
        let reached = d < self.cfg.terminal_distance;
        let r3 = if reached { 10.0 } else { 0.0 };
        self.prev_d = d;
        Transition {
            reward: 0.9 * r1 + 0.1 * r2 + r3,
            terminal: reached,
            truncated: !reached && self.t >= self.cfg.episode_cap,
            success: reached,
        }
    }

    fn reset(&mut self) {
        let pos = self.point_in_cube();
        let lim = self.cfg.limits.clone();
        let f = self.cfg.init_speed_frac;
        let theta = self.rng.random_range(-lim.pitch_limit..=lim.pitch_limit);
        let psi = self.rng.random_range(-PI..PI);
        let vel: [f64; 5] = std::array::from_fn(|k| {
            let b = lim.v_bound[k] * if k < 3 { f } else { f / 2.0 };
            if b > 0.0 {
                self.rng.random_range(-b..=b)
            } else {
                0.0
            }
        });
        self.uuv = UuvState {
            pose: [pos[0], pos[1], pos[2], theta, psi],
            vel,
        };
        self.t = 0;
        loop {
            self.mtp = self.point_in_cube();
            self.prev_d = self.distance();
            if self.prev_d >= self.cfg.terminal_distance {
                break;
            }
        }
    }
}

/// Hyperparameter presets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// Table I as printed: lr 1e-5, clip 0.2, max grad norm 0.5, minibatch
    /// 64, buffer 640, 10 epochs, γ 0.95. One environment of 640 steps per
    /// iteration, λ = 0.95, no entropy bonus (not given in the paper).
    Paper,
    /// Our default: same γ, clip and grad norm; lr 3e-4 decaying to 0,
    /// 16 envs × 256 steps (buffer 4096), minibatch 256, 10 epochs — common
    /// PPO continuous-control settings, chosen for the 15-minute budget (with
    /// them 3 M steps reach 1000/1000 episodes). Not yet measured against the
    /// paper preset head to head; lr 1e-5 is expected to need far more steps.
    Default,
}

/// Everything a moving-policy training run depends on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MovingTrainConfig {
    /// Preset the values started from (recorded in the card).
    pub preset: Preset,
    /// Master seed of the run's streams.
    pub seed: u64,
    /// Environment steps to train for.
    pub total_steps: u64,
    /// PPO hyperparameters.
    pub ppo: PpoConfig,
    /// Environment settings.
    pub env: MovingEnvConfig,
    /// Episodes of the final deterministic evaluation (the paper: 1000).
    pub eval_episodes: u64,
    /// Seed of the evaluation episodes; kept apart from `seed` so runs with
    /// different training seeds are compared on the same 1000 episodes.
    pub eval_seed: u64,
    /// Write a checkpoint every this many iterations (and always at the end).
    pub checkpoint_every: u64,
}

impl MovingTrainConfig {
    /// The values of `preset`.
    pub fn preset(preset: Preset) -> Self {
        // Table I's PPO values; our default changes only what measurement favoured.
        let paper = PpoConfig::table_i();
        let ppo = match preset {
            Preset::Paper => paper,
            Preset::Default => PpoConfig {
                n_envs: 16,
                rollout_len: 256,
                minibatch: 256,
                lr: 3e-4,
                lr_anneal: true,
                ..paper
            },
        };
        MovingTrainConfig {
            preset,
            seed: 1,
            total_steps: 3_000_000,
            ppo,
            env: MovingEnvConfig::default(),
            eval_episodes: 1000,
            eval_seed: 20_240_001,
            checkpoint_every: 20,
        }
    }

    /// Training environments: env `e` draws from stream ("train.moving.env", e).
    pub fn train_envs(&self) -> Vec<MovingEnv> {
        (0..self.ppo.n_envs).map(|e| self.train_env(e)).collect()
    }

    /// Training environment `e` of this run's seed (what the Python package
    /// steps, so its episodes are the trainer's).
    pub fn train_env(&self, e: usize) -> MovingEnv {
        MovingEnv::new(
            self.env.clone(),
            stream(self.seed, "train.moving.env", e as u64),
        )
    }

    /// Evaluation episodes: episode `i` draws from stream ("eval.moving", i) of `eval_seed`.
    pub fn eval_envs(&self) -> Vec<MovingEnv> {
        (0..self.eval_episodes)
            .map(|i| MovingEnv::new(self.env.clone(), stream(self.eval_seed, "eval.moving", i)))
            .collect()
    }
}

impl PresetConfig for MovingTrainConfig {
    fn from_preset(preset: Preset) -> Self {
        MovingTrainConfig::preset(preset)
    }

    fn seed_mut(&mut self) -> &mut u64 {
        &mut self.seed
    }
}

/// File names inside a run directory.
pub const ONNX_FILE: &str = "moving.onnx";
const CHECKPOINT_FILE: &str = "checkpoint.json";

/// `checkpoint.json`: the trainer state plus what the card needs after a resume.
#[derive(Serialize, Deserialize)]
struct RunCheckpoint {
    config: MovingTrainConfig,
    trainer: Checkpoint<MovingEnv>,
    history: Vec<IterStats>,
    wall_secs: f64,
}

/// The model card (`card.json`; `card.md` renders the same fields).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainReport {
    /// How the run went.
    #[serde(flatten)]
    pub run: RunFacts,
    /// The full configuration in force.
    pub config: MovingTrainConfig,
    /// The deterministic-policy reach evaluation.
    pub eval: EvalReport,
    /// The geometric controller (the baselines' default) on the same episodes.
    #[serde(default)]
    pub geometric_eval: Option<EvalReport>,
    /// ONNX file name inside the run directory.
    pub onnx_file: String,
    /// Its sha256.
    pub onnx_sha256: String,
}

fn config_error(e: String) -> TrainError {
    TrainError::Config(e)
}

/// Trains π^M and writes the run into `opts.out_dir`: `moving.onnx`,
/// `card.json`, `card.md`, `curves.csv`, `curves.png`, `checkpoint.json`.
/// `progress` sees every iteration (see [`report::progress_bar`]).
///
/// With `opts.resume`, the run continues from that directory's checkpoint; the
/// config must equal the checkpointed one except for `total_steps`.
pub fn train(
    cfg: &MovingTrainConfig,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&IterStats),
) -> Result<TrainReport, TrainError> {
    let out = &opts.out_dir;
    let mut clock = RunClock::start(out)?;
    let (mut trainer, mut history, prior_secs) = match &opts.resume {
        Some(dir) => {
            let ck: RunCheckpoint = read_json(&dir.join(CHECKPOINT_FILE))?;
            let same_but_length = MovingTrainConfig {
                total_steps: cfg.total_steps,
                ..ck.config.clone()
            };
            if &same_but_length != cfg {
                return Err(TrainError::Config(format!(
                    "--resume {}: the config differs from the checkpointed run's in more than total_steps (checkpointed: {})",
                    dir.display(),
                    serde_json::to_string(&ck.config).unwrap_or_default()
                )));
            }
            (
                Trainer::from_checkpoint(ck.trainer).map_err(config_error)?,
                ck.history,
                ck.wall_secs,
            )
        }
        None => (
            Trainer::new(cfg.ppo.clone(), cfg.train_envs(), cfg.seed).map_err(config_error)?,
            Vec::new(),
            0.0,
        ),
    };
    clock.prior_secs = prior_secs;
    let save = |trainer: &Trainer<MovingEnv>, history: &[IterStats]| -> Result<(), TrainError> {
        let ck = RunCheckpoint {
            config: cfg.clone(),
            trainer: trainer.checkpoint()?,
            history: history.to_vec(),
            wall_secs: clock.wall_secs(),
        };
        write_json(&out.join(CHECKPOINT_FILE), &ck)
    };
    while trainer.steps() < cfg.total_steps {
        let s = trainer.iterate(cfg.total_steps)?;
        progress(&s);
        let iteration = s.iteration;
        history.push(s);
        if cfg.checkpoint_every > 0 && iteration % cfg.checkpoint_every == 0 {
            save(&trainer, &history)?;
        }
    }
    save(&trainer, &history)?;
    let wall_secs = clock.wall_secs();

    let policy = trainer.policy(Role::Moving)?;
    let onnx = out.join(ONNX_FILE);
    // Only seed-determined values: the same run gives the same bytes.
    let meta = [
        ("hhma.train.trainer", "hhma-train PPO (candle)".to_string()),
        (
            "hhma.train.preset",
            format!("{:?}", cfg.preset).to_lowercase(),
        ),
        ("hhma.train.seed", cfg.seed.to_string()),
        ("hhma.train.steps", trainer.steps().to_string()),
    ]
    .map(|(k, v)| (k.to_string(), v));
    export_onnx(&policy, &onnx, &meta)?;
    let eval = evaluate_policy(cfg, &policy);
    let geometric_eval = Some(evaluate_geometric(cfg));

    let sum = |f: fn(&IterStats) -> f64| history.iter().map(f).sum::<f64>();
    let buffer = cfg.ppo.buffer() as f64;
    let throughput = Throughput {
        iterations: history.len() as u64,
        rollout_steps: buffer,
        update_samples: buffer * cfg.ppo.epochs as f64,
        rollout_secs: sum(|h| h.rollout_secs),
        update_secs: sum(|h| h.update_secs),
    };
    let rep = TrainReport {
        run: clock.facts(opts, trainer.steps(), wall_secs, throughput),
        config: cfg.clone(),
        eval,
        geometric_eval,
        onnx_file: ONNX_FILE.into(),
        onnx_sha256: sha256_file(&onnx)?,
    };
    let curve = |f: fn(&IterStats) -> Option<f64>| report::points(&history, |h| (h.steps, f(h)));
    report::write_record(
        out,
        &rep,
        &card_md(&rep),
        &report::curves_csv(&history),
        "moving policy π^M (PPO)",
        &[
            ("episode return", curve(|h| h.mean_return)),
            ("reach rate", curve(|h| h.success_rate)),
        ],
        None,
    )?;
    Ok(rep)
}

fn card_md(r: &TrainReport) -> String {
    let c = &r.config;
    let opt = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:.2}"));
    format!(
        "# Moving policy π^M — model card\n\n\
         - file: `{}` (sha256 `{}`)\n\
         - role: moving (9 obs → 5 accelerations, contract of hhma-agents)\n\
         {}\n\
         ## Evaluation ({} episodes, deterministic policy)\n\n\
         - reach rate (d < {} m within {} steps): {:.2} %\n\
         - mean time to reach: {} s\n\
         - mean return: {:.2}\n\
         - geometric controller on the same episodes: reach {} %, mean time to reach {} s\n\n\
         ## Hyperparameters\n\n```json\n{}\n```\n",
        r.onnx_file,
        r.onnx_sha256,
        r.run
            .markdown(&format!("{:?}", c.preset), c.seed, c.eval_seed),
        r.eval.episodes,
        c.env.terminal_distance,
        c.env.episode_cap,
        100.0 * r.eval.success_rate,
        opt(r.eval.mean_steps_to_success),
        r.eval.mean_return,
        opt(r.geometric_eval.as_ref().map(|g| 100.0 * g.success_rate)),
        opt(r
            .geometric_eval
            .as_ref()
            .and_then(|g| g.mean_steps_to_success)),
        serde_json::to_string_pretty(c).unwrap_or_default()
    )
}

/// The reach evaluation of a deterministic policy on `cfg.eval_episodes`
/// seeded episodes (reach = d < 1 m within the step cap).
pub fn evaluate_policy(cfg: &MovingTrainConfig, policy: &MlpPolicy) -> EvalReport {
    evaluate(|obs| policy.forward(obs), cfg.eval_envs())
}

/// The same reach evaluation for the deterministic [`GeometricController`]
/// (the controller the baselines drive with), for the card's comparison.
pub fn evaluate_geometric(cfg: &MovingTrainConfig) -> EvalReport {
    let mut c = GeometricController {
        limits: cfg.env.limits.clone(),
        dt: DT,
    };
    evaluate(
        |obs| {
            obs.chunks_exact(Role::Moving.obs_dim())
                .flat_map(|row| {
                    // The controller is as blind to position and yaw as the
                    // observation: put the UUV at the origin facing +x.
                    let f = |k: usize| row[k] as f64;
                    let s = UuvSensors {
                        pose: [0.0, 0.0, 0.0, f(0), 0.0],
                        vel: std::array::from_fn(|k| f(1 + k)),
                        kappa: [0.0; 4],
                    };
                    let mtp = Vec3::new(f(6), f(7), f(8));
                    c.accel(&s, &mtp, 0.0).map(|a| a as f32)
                })
                .collect()
        },
        cfg.eval_envs(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env() -> MovingEnv {
        MovingEnv::new(MovingEnvConfig::default(), stream(3, "test", 0))
    }

    #[test]
    fn starts_lie_in_the_cube_and_away_from_the_mtp() {
        let mut e = env();
        for _ in 0..200 {
            e.reset();
            let p = e.uuv.position();
            assert!((0.0..=200.0).contains(&p.x) && (-200.0..=0.0).contains(&p.z));
            let mut obs = [0.0f32; 9];
            e.observe(&mut obs);
            assert!(obs[0].abs() as f64 <= PI / 4.0 + 1e-6);
            let d = (obs[6].powi(2) + obs[7].powi(2) + obs[8].powi(2)).sqrt();
            assert!(d >= 1.0);
        }
    }

    #[test]
    fn reward_follows_eq_10() {
        let mut e = env();
        // At rest, level, heading +x, MTP 10 m ahead: full surge closes 0.2 m in
        // the first second (mean velocity 0.2 m/s) and moves straight at it.
        e.uuv = UuvState::at_rest(hhma_sim::geom::Vec3::new(50.0, 50.0, -50.0), 0.0);
        e.mtp = [60.0, 50.0, -50.0];
        e.prev_d = 10.0;
        let tr = e.step(&[0.4, 0.0, 0.0, 0.0, 0.0]);
        let expected_r1 = 0.2 / 2.0;
        assert!(
            (tr.reward - 0.9 * expected_r1).abs() < 1e-9,
            "ω = 0 so R2 = 0: {}",
            tr.reward
        );
        // Zero speed: ω read as π/2.
        e.uuv.vel = [0.0; 5];
        let tr = e.step(&[0.0; 5]);
        assert!((tr.reward - 0.1 * -0.25).abs() < 1e-9);
        // Within 1 m: terminal with the bonus.
        e.uuv = UuvState::at_rest(hhma_sim::geom::Vec3::new(59.5, 50.0, -50.0), 0.0);
        e.prev_d = 0.5;
        let tr = e.step(&[0.0; 5]);
        assert!(tr.terminal && tr.success && (tr.reward - (10.0 - 0.025)).abs() < 1e-9);
    }

    #[test]
    fn the_step_cap_truncates() {
        let mut e = MovingEnv::new(
            MovingEnvConfig {
                episode_cap: 3,
                ..Default::default()
            },
            stream(1, "test", 1),
        );
        let ends: Vec<bool> = (0..3).map(|_| e.step(&[0.0; 5]).truncated).collect();
        assert_eq!(ends, [false, false, true]);
    }

    #[test]
    fn toml_overrides_keep_the_preset_for_the_rest() {
        let c = MovingTrainConfig::from_toml(
            "preset = \"paper\"\nseed = 9\n[ppo]\nlr = 0.001\n",
            Preset::Default,
        )
        .unwrap();
        let mut want = MovingTrainConfig::preset(Preset::Paper);
        want.seed = 9;
        want.ppo.lr = 0.001;
        assert_eq!(c, want);
        assert!(
            MovingTrainConfig::from_toml("[ppo]\nlearning_rate = 1.0\n", Preset::Default).is_err(),
            "unknown keys are refused"
        );
    }
}
