//! MPRL (paper Sec. IV-D, Algorithm 1): the estimating policy π^E and the
//! planning policy π^P trained at the same time with IPPO, each with its own
//! critic on the 49-dim centralised state, on the in-process mission loop —
//! the same USV and UUV computer code the agents run — with π^M frozen and
//! run from its ONNX file on ONNX Runtime, exactly as deployed.
//!
//! Per tick (Algorithm 1, lines 4–8 and 11–20), inside the USV computer's `rl`
//! planner: π^E acts on s^E(t) = (ε, κ of the three UUVs, O^E(t−1), r^E(t−1)),
//! the computer blends by Eq. 11, π^P acts on s^P(t) = (ε, ν, O^E(t), r^E(t));
//! the world then advances and both rewards are read. The samplers record
//! (observation, pre-squash action, log-probability) as they act.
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
//!   Σ_{i<j} d^{U2U}_{ij}, R3 = 10 if min d^{U2E} < 5. Distances in R1, R2
//!   are divided by `distance_scale` (the paper gives no unit scale; in
//!   metres the value loss would swamp the shared gradient clip), and each
//!   pair distance of R2 is capped at `spread_cap` (uncapped, R2 pays for
//!   parking the two far UUVs in opposite corners of the cube, which finds
//!   nothing; the paper preset keeps it uncapped).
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

use crate::net::{load_vars, save_vars, ActorCritic, Adam, AdamState};
use crate::norm::RunningNorm;
use crate::ppo::{self, gae, rows, squash, tensor, IterStats, PpoConfig, Samples, HALF_LN_2PI};
use crate::report::{self, load_average, read_json, sha256_file, write_json, write_text, RunFacts};
use crate::{RunOptions, TrainError};
use candle_core::{Device, Tensor, Var};
use hhma_agents::actor::Actor;
use hhma_agents::control::{GeometricController, MovingController, PolicyController};
use hhma_agents::mission::{run_episode, Crew, EpisodeSpec, Mission};
use hhma_agents::planner::{HomingEstimator, HomingPlanner, PlannerKind, RlPlanner};
use hhma_agents::policy::{export_onnx, Backend, MlpPolicy, Policy, PolicyFiles, Role};
use hhma_links::rng::stream;
use hhma_sim::config::{Motion, Scenario};
use hhma_sim::geom::Vec3;
use hhma_sim::sonar::{in_sector, polar, SonarConfig};
use hhma_sim::world::{Snapshot, Starts, World, UUVS_PER_FORMATION};
use rand::RngCore;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::{Arc, Mutex, RwLock};
use std::time::Instant;

pub use crate::moving::Preset;

/// Width of the centralised critics' input.
pub const CRITIC_DIM: usize = 49;

/// The reward readings' knobs (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchRewards {
    /// d_max^{E2T} of Eq. 13b (m).
    pub e2t_max: f64,
    /// Divisor of the distances in Eq. 15b/c (m).
    pub distance_scale: f64,
    /// Cap on each pair distance of Eq. 15c (m); infinite = as printed.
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

/// Cells per axis of the target-region grid the coverage reward counts.
const COVERAGE_CELLS: usize = 10;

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
}

impl SearchTrainConfig {
    /// The values of `preset`: `paper` is Table I's PPO settings and the
    /// rewards as printed (uncapped spread, no success bonus); `default` is
    /// what trained better here (see the model card).
    pub fn preset(preset: Preset) -> Self {
        let paper = PpoConfig::table_i();
        let paper_rewards = SearchRewards {
            e2t_max: 200.0,
            distance_scale: 100.0,
            spread_cap: f64::INFINITY,
            planning_terminal: 10.0,
            found_bonus: 0.0,
            approach_truth: false,
            first_detection_bonus: 0.0,
            coverage_bonus: 0.0,
        };
        let (ppo, rewards, episode_time, clone_steps) = match preset {
            Preset::Paper => (paper, paper_rewards, 640.0, 0),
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
            moving_policy: PathBuf::from("models/moving.onnx"),
            eval_episodes: 1000,
            eval_seed: 20_240_101,
            checkpoint_every: 10,
            clone_steps,
            clone_lr: 1e-3,
        }
    }
}

/// A sampling network shared by every environment's sampler for one role:
/// the learner's current actor (as its exported form) and σ.
struct SamplerNet {
    policy: MlpPolicy,
    std: Vec<f32>,
    log_std: Vec<f32>,
}

/// What a sampler records each time it acts.
#[derive(Default)]
struct Record {
    obs: Vec<f32>,
    z: Vec<f32>,
    logp: f32,
}

/// The training actor of one role in one environment: Gaussian around the
/// learner's actor, squashed like the export, recording what it did.
struct Sampler {
    net: Arc<RwLock<SamplerNet>>,
    noise: ChaCha8Rng,
    log: Arc<Mutex<Option<Record>>>,
}

impl Actor for Sampler {
    fn act(&mut self, obs: &[f32]) -> Result<Vec<f32>, String> {
        let net = self.net.read().map_err(|e| e.to_string())?;
        let mu = net.policy.pre_squash(obs);
        let (low, high) = (&net.policy.action_low, &net.policy.action_high);
        let mut rec = Record {
            obs: obs.to_vec(),
            z: Vec::with_capacity(mu.len()),
            logp: 0.0,
        };
        let mut logp = 0.0f64;
        let mut action = Vec::with_capacity(mu.len());
        for k in 0..mu.len() {
            let eps: f32 = StandardNormal.sample(&mut self.noise);
            let z = mu[k] + net.std[k] * eps;
            logp += -0.5 * (eps as f64).powi(2) - net.log_std[k] as f64 - HALF_LN_2PI;
            rec.z.push(z);
            action.push(squash(z, low[k], high[k]));
        }
        rec.logp = logp as f32;
        *self.log.lock().map_err(|e| e.to_string())? = Some(rec);
        Ok(action)
    }
}

/// One ONNX Runtime session of π^M shared by an environment's three UUVs
/// (they act one after another on the environment's thread).
#[derive(Clone)]
struct SharedPolicy(Arc<Mutex<Policy>>);

impl Actor for SharedPolicy {
    fn act(&mut self, obs: &[f32]) -> Result<Vec<f32>, String> {
        let mut p = self.0.lock().map_err(|e| e.to_string())?;
        p.act(obs)
    }
}

/// The 46 world-dependent critic inputs (all but O^E, r^E), then the estimate.
fn critic_state(world: &World, estimate: [f64; 4]) -> Vec<f32> {
    let snap = world.snapshot();
    let sc = world.scenario();
    let target = Vec3::from(snap.target);
    let mut x = Vec::with_capacity(CRITIC_DIM);
    for u in &snap.uuvs {
        x.extend(u.pose.iter().map(|&v| v as f32));
    }
    for u in &snap.uuvs {
        x.extend(u.vel.iter().map(|&v| v as f32));
    }
    for u in &snap.uuvs {
        if in_sector(&sc.sonar, &polar(&sc.sonar, u, &target)) {
            x.extend([
                1.0,
                snap.target[0] as f32,
                snap.target[1] as f32,
                snap.target[2] as f32,
            ]);
        } else {
            x.extend([0.0; 4]);
        }
    }
    x.extend(estimate.map(|v| v as f32));
    x.extend(snap.target.map(|v| v as f32));
    x
}

/// Replaces the estimate inside a critic state.
fn with_estimate(mut x: Vec<f32>, estimate: [f64; 4]) -> Vec<f32> {
    for (k, v) in estimate.iter().enumerate() {
        x[42 + k] = *v as f32;
    }
    x
}

/// The centres of the target region's coverage cells.
fn coverage_cells(sc: &Scenario) -> Vec<Vec3> {
    let (lo, hi) = sc.target_box();
    let n = COVERAGE_CELLS;
    let step = (hi - lo) / n as f64;
    let mut cells = Vec::with_capacity(n * n * n);
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let f = |c: usize| c as f64 + 0.5;
                cells.push(lo + Vec3::new(f(i) * step.x, f(j) * step.y, f(k) * step.z));
            }
        }
    }
    cells
}

/// Marks the cells inside any UUV's sonar sector; returns how many were new.
fn cover(sonar: &SonarConfig, snap: &Snapshot, cells: &[Vec3], covered: &mut [bool]) -> usize {
    let mut new = 0;
    for (cell, seen) in cells.iter().zip(covered.iter_mut()) {
        if !*seen
            && snap
                .uuvs
                .iter()
                .any(|u| in_sector(sonar, &polar(sonar, u, cell)))
        {
            *seen = true;
            new += 1;
        }
    }
    new
}

/// Whether any UUV's sonar sector holds the target (noise-free).
fn target_in_view(sonar: &SonarConfig, snap: &Snapshot) -> bool {
    let target = Vec3::from(snap.target);
    snap.uuvs
        .iter()
        .any(|u| in_sector(sonar, &polar(sonar, u, &target)))
}

/// (r^E, r^P) of a step, from the true state after it and the estimate
/// O^E(t), r^E(t).
fn rewards(cfg: &SearchRewards, snap: &Snapshot, estimate: [f64; 4]) -> (f64, f64) {
    let o = Vec3::new(estimate[0], estimate[1], estimate[2]);
    let target = Vec3::from(snap.target);
    let d = (o - target).norm();
    let slack = estimate[3] - d;
    let r2 = if slack < 0.0 {
        -0.1
    } else if slack < 5.0 {
        1.0
    } else {
        0.0
    };
    let r3 = if d <= 10.0 && slack > 0.0 { 5.0 } else { 0.0 };
    let r_e = 0.7 * (-d / cfg.e2t_max) + 0.3 * r2 + r3;

    let pos: Vec<Vec3> = snap.uuvs.iter().map(|u| u.position()).collect();
    let goal = if cfg.approach_truth { target } else { o };
    let d_min = pos
        .iter()
        .map(|p| (p - goal).norm())
        .fold(f64::INFINITY, f64::min);
    let mut spread = 0.0;
    for i in 0..pos.len() {
        for j in i + 1..pos.len() {
            spread += (pos[i] - pos[j]).norm().min(cfg.spread_cap);
        }
    }
    let terminal = if d_min < 5.0 {
        cfg.planning_terminal
    } else {
        0.0
    };
    let s = cfg.distance_scale;
    let r_p = 0.9 * (-d_min / s) + 0.1 * (spread / s) + terminal;
    (r_e, r_p)
}

/// One role's side of one environment's rollout.
#[derive(Default)]
struct Side {
    obs: Vec<f32>,
    z: Vec<f32>,
    logp: Vec<f32>,
    critic: Vec<f32>,
    reward: Vec<f64>,
}

impl Side {
    fn push(&mut self, rec: Record, critic: Vec<f32>, reward: f64) {
        self.obs.extend(rec.obs);
        self.z.extend(rec.z);
        self.logp.push(rec.logp);
        self.critic.extend(critic);
        self.reward.push(reward);
    }
}

/// A finished training episode's figures.
#[derive(Clone, Copy)]
struct EpisodeEnd {
    return_e: f64,
    return_p: f64,
    success: bool,
    time: f64,
}

/// One environment's rollout: both sides, done flags, the critic states to
/// bootstrap truncated episodes and the last step from, and its episodes.
#[derive(Default)]
struct EnvRollout {
    e: Side,
    p: Side,
    done: Vec<bool>,
    /// (row, π^E critic state, π^P critic state) after a truncated episode.
    cut: Vec<(usize, Vec<f32>, Vec<f32>)>,
    last_e: Vec<f32>,
    last_p: Vec<f32>,
    ends: Vec<EpisodeEnd>,
}

/// One training environment: a mission with sampling actors in its `rl`
/// planner and π^M on ONNX Runtime in its UUVs.
struct SearchEnv {
    index: u64,
    episode: u64,
    mission: Mission,
    moving: SharedPolicy,
    log_e: Arc<Mutex<Option<Record>>>,
    log_p: Arc<Mutex<Option<Record>>>,
    ret: (f64, f64),
    /// A UUV has had the target in its sonar sector this episode.
    seen: bool,
    /// Target-region cells swept by a sonar this episode.
    covered: Vec<bool>,
}

/// What every environment shares.
struct Shared<'a> {
    sc: &'a Scenario,
    cfg: &'a SearchTrainConfig,
    net_e: &'a Arc<RwLock<SamplerNet>>,
    net_p: &'a Arc<RwLock<SamplerNet>>,
    /// The coverage grid's cell centres.
    cells: Vec<Vec3>,
}

impl SearchEnv {
    fn new(index: u64, episode: u64, moving: SharedPolicy, sh: &Shared) -> Self {
        let log_e = Arc::new(Mutex::new(None));
        let log_p = Arc::new(Mutex::new(None));
        let mission = Self::mission(index, episode, &moving, &log_e, &log_p, sh);
        SearchEnv {
            index,
            episode,
            mission,
            moving,
            log_e,
            log_p,
            ret: (0.0, 0.0),
            seen: false,
            covered: vec![false; COVERAGE_CELLS.pow(3)],
        }
    }

    /// Episode `episode` of environment `index`: its own world seed and noise
    /// streams, so a run is reproducible whatever thread steps it.
    fn mission(
        index: u64,
        episode: u64,
        moving: &SharedPolicy,
        log_e: &Arc<Mutex<Option<Record>>>,
        log_p: &Arc<Mutex<Option<Record>>>,
        sh: &Shared,
    ) -> Mission {
        let cfg = sh.cfg;
        let key = index << 32 | episode;
        let sampler = |net: &Arc<RwLock<SamplerNet>>, log: &Arc<Mutex<Option<Record>>>, name| {
            Box::new(Sampler {
                net: net.clone(),
                noise: stream(cfg.seed, name, key),
                log: log.clone(),
            })
        };
        let origin = sh.sc.formations[0].origin;
        let planner = RlPlanner::new(
            sampler(sh.net_e, log_e, "train.search.noise.estimating"),
            sampler(sh.net_p, log_p, "train.search.noise.planning"),
            [origin[0], origin[1]],
        );
        let brake = GeometricController {
            limits: sh.sc.uuv.clone(),
            dt: sh.sc.mission.dt,
        };
        let controllers = (0..UUVS_PER_FORMATION)
            .map(|_| {
                let c = PolicyController::new(Box::new(moving.clone()), brake.clone());
                Some(Box::new(c) as Box<dyn MovingController>)
            })
            .collect();
        let crew = Crew {
            planner: "rl".into(),
            starts: Starts::Random,
            oracle: false,
            planners: vec![Box::new(planner)],
            controllers,
        };
        let world_seed = stream(cfg.seed, "train.search.episode", key).next_u64();
        Mission::new(sh.sc, world_seed, crew, false)
    }

    fn take(log: &Arc<Mutex<Option<Record>>>) -> Option<Record> {
        log.lock().ok().and_then(|mut l| l.take())
    }

    /// Steps until `len` samples are collected.
    fn collect(&mut self, len: usize, sh: &Shared) -> EnvRollout {
        let mut r = EnvRollout::default();
        while r.done.len() < len {
            let before = critic_state(self.mission.world(), self.mission.usv(0).estimate());
            if !self.mission.step() {
                self.end_episode(&mut r, before, sh);
                continue;
            }
            let (Some(rec_e), Some(rec_p)) = (Self::take(&self.log_e), Self::take(&self.log_p))
            else {
                // Cannot happen: the rl planner consults both samplers every tick.
                continue;
            };
            let estimate = self.mission.usv(0).estimate();
            // One snapshot of the state after the step serves every reward term.
            let snap = self.mission.world().snapshot();
            let sonar = &sh.sc.sonar;
            let (r_e, mut r_p) = rewards(&sh.cfg.rewards, &snap, estimate);
            if !self.seen && target_in_view(sonar, &snap) {
                self.seen = true;
                r_p += sh.cfg.rewards.first_detection_bonus;
            }
            if sh.cfg.rewards.coverage_bonus > 0.0 {
                let new = cover(sonar, &snap, &sh.cells, &mut self.covered);
                r_p += sh.cfg.rewards.coverage_bonus * new as f64 / sh.cells.len() as f64;
            }
            r.e.push(rec_e, before.clone(), r_e);
            r.p.push(rec_p, with_estimate(before, estimate), r_p);
            r.done.push(false);
            self.ret.0 += r_e;
            self.ret.1 += r_p;
        }
        let estimate = self.mission.usv(0).estimate();
        r.last_e = critic_state(self.mission.world(), estimate);
        r.last_p = r.last_e.clone();
        r
    }

    /// Closes the running episode (success: terminal with the bonus; time
    /// limit: truncated, bootstrapped from `final_state`) and starts the next.
    fn end_episode(&mut self, r: &mut EnvRollout, final_state: Vec<f32>, sh: &Shared) {
        let found = self.mission.world().found();
        if let Some(last) = r.done.len().checked_sub(1) {
            r.done[last] = true;
            if found.is_some() {
                let b = sh.cfg.rewards.found_bonus;
                r.e.reward[last] += b;
                r.p.reward[last] += b;
                self.ret.0 += b;
                self.ret.1 += b;
            } else {
                let est = self.mission.usv(0).estimate();
                r.cut
                    .push((last, final_state.clone(), with_estimate(final_state, est)));
            }
        }
        r.ends.push(EpisodeEnd {
            return_e: self.ret.0,
            return_p: self.ret.1,
            success: found.is_some(),
            time: found.map_or(self.mission.world().time(), |f| f.time),
        });
        self.ret = (0.0, 0.0);
        self.seen = false;
        self.covered.iter_mut().for_each(|c| *c = false);
        self.episode += 1;
        self.mission = Self::mission(
            self.index,
            self.episode,
            &self.moving,
            &self.log_e,
            &self.log_p,
            sh,
        );
    }
}

/// The rule a learner clones: its role's `homing` actor on one observation.
type Teacher = fn(&[f32]) -> Vec<f32>;

fn teacher(role: Role) -> Teacher {
    match role {
        Role::Estimating => |o| HomingEstimator::action(o).to_vec(),
        _ => |o| HomingPlanner::action(o).to_vec(),
    }
}

/// One IPPO learner: actor on its own observation, critic on the
/// centralised state, each input with its running normalisation.
struct Learner {
    role: Role,
    net: ActorCritic,
    adam: Adam,
    norm: RunningNorm,
    critic_norm: RunningNorm,
    shuffle: ChaCha8Rng,
}

/// A learner's state in a checkpoint.
#[derive(Serialize, Deserialize)]
struct LearnerState {
    params: Vec<Vec<f32>>,
    adam: AdamState,
    norm: RunningNorm,
    critic_norm: RunningNorm,
    shuffle: ChaCha8Rng,
}

fn normalised(norm: &RunningNorm, x: &[f32]) -> candle_core::Result<Tensor> {
    let mean = Tensor::new(norm.mean_f32(), &Device::Cpu)?;
    let std = Tensor::new(norm.std_f32(), &Device::Cpu)?;
    tensor(x, x.len() / mean.dims1()?)?
        .broadcast_sub(&mean)?
        .broadcast_div(&std)
}

impl Learner {
    fn new(role: Role, cfg: &PpoConfig, seed: u64) -> candle_core::Result<Self> {
        let mut init = stream(seed, "train.search.init", role as u64);
        let net = ActorCritic::new(
            role.obs_dim(),
            CRITIC_DIM,
            role.act_dim(),
            &cfg.hidden,
            cfg.init_log_std,
            &mut init,
        )?;
        let adam = Adam::new(&net.vars(), cfg.lr)?;
        Ok(Learner {
            role,
            net,
            adam,
            norm: RunningNorm::new(role.obs_dim()),
            critic_norm: RunningNorm::new(CRITIC_DIM),
            shuffle: stream(seed, "train.search.shuffle", role as u64),
        })
    }

    fn policy(&self) -> candle_core::Result<MlpPolicy> {
        self.net
            .to_policy(self.role, self.norm.mean_f32(), self.norm.std_f32())
    }

    fn sampler_net(&self) -> candle_core::Result<SamplerNet> {
        let log_std: Vec<f32> = self.net.log_std.to_vec1()?;
        Ok(SamplerNet {
            policy: self.policy()?,
            std: log_std.iter().map(|l| l.exp()).collect(),
            log_std,
        })
    }

    fn values(&self, critic: &[f32]) -> candle_core::Result<Vec<f32>> {
        if critic.is_empty() {
            return Ok(Vec::new());
        }
        rows(
            &self
                .net
                .critic
                .forward(&normalised(&self.critic_norm, critic)?)?,
        )
    }

    /// GAE per environment, then the PPO update over all samples — or, with
    /// a `teacher`, cloning its actions on the same observations; the
    /// normalisations take in this rollout afterwards (before, when cloning:
    /// the first rollouts' raw physical units would saturate the tanh layers
    /// the labels must be fitted through).
    fn learn(
        &mut self,
        cfg: &PpoConfig,
        rolls: &[EnvRollout],
        stats: &mut IterStats,
        teacher: Option<Teacher>,
    ) -> candle_core::Result<()> {
        let (mut obs, mut z, mut logp, mut critic, mut adv, mut ret) =
            (vec![], vec![], vec![], vec![], vec![], vec![]);
        let mine = self.role == Role::Estimating;
        for env in rolls {
            let (side, last) = if mine {
                (&env.e, &env.last_e)
            } else {
                (&env.p, &env.last_p)
            };
            let value = self.values(&side.critic)?;
            let last_v = self.values(last)?;
            let mut reward = side.reward.clone();
            let cut_states: Vec<f32> = env
                .cut
                .iter()
                .flat_map(|(_, e, p)| if mine { e } else { p })
                .copied()
                .collect();
            for ((row, _, _), v) in env.cut.iter().zip(self.values(&cut_states)?) {
                reward[*row] += cfg.gamma * v as f64;
            }
            let (a, r) = gae(
                &reward,
                &value,
                &env.done,
                &last_v,
                cfg.gamma,
                cfg.gae_lambda,
            );
            adv.extend(a);
            ret.extend(r);
            obs.extend_from_slice(&side.obs);
            z.extend_from_slice(&side.z);
            logp.extend_from_slice(&side.logp);
            critic.extend_from_slice(&side.critic);
        }
        if teacher.is_some() {
            self.norm.update(&obs);
            self.critic_norm.update(&critic);
        }
        let actor_obs = normalised(&self.norm, &obs)?;
        let critic_obs = normalised(&self.critic_norm, &critic)?;
        let samples = Samples {
            actor_obs: &actor_obs,
            critic_obs: &critic_obs,
            z: &z,
            logp: &logp,
            adv,
            ret,
        };
        match teacher {
            Some(teacher) => {
                let (low, high) = (self.role.action_low(), self.role.action_high());
                let n = self.role.obs_dim();
                let target: Vec<f32> = obs
                    .chunks(n)
                    .flat_map(|o| {
                        let a = teacher(o);
                        (0..a.len())
                            .map(|k| (a[k] - low[k]) / (high[k] - low[k]))
                            .collect::<Vec<_>>()
                    })
                    .collect();
                let target = tensor(&target, obs.len() / n)?;
                ppo::imitate(
                    &self.net,
                    &mut self.adam,
                    cfg,
                    &mut self.shuffle,
                    &samples,
                    &target,
                    stats,
                )?;
            }
            None => {
                ppo::update(
                    &self.net,
                    &mut self.adam,
                    cfg,
                    &mut self.shuffle,
                    &samples,
                    stats,
                )?;
                self.norm.update(&obs);
                self.critic_norm.update(&critic);
            }
        }
        Ok(())
    }

    fn state(&self) -> candle_core::Result<LearnerState> {
        Ok(LearnerState {
            params: save_vars(&self.net.vars())?,
            adam: self.adam.state()?,
            norm: self.norm.clone(),
            critic_norm: self.critic_norm.clone(),
            shuffle: self.shuffle.clone(),
        })
    }

    fn restore(&mut self, s: LearnerState) -> candle_core::Result<()> {
        let vars: Vec<&Var> = self.net.vars();
        load_vars(&vars, &s.params)?;
        self.adam.load(&s.adam)?;
        self.norm = s.norm;
        self.critic_norm = s.critic_norm;
        self.shuffle = s.shuffle;
        Ok(())
    }
}

/// File names inside a run directory.
pub const ESTIMATING_FILE: &str = "estimating.onnx";
pub const PLANNING_FILE: &str = "planning.onnx";
const CHECKPOINT_FILE: &str = "checkpoint.json";

/// Figures of one MPRL iteration: each learner's, and the episodes'.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct SearchIterStats {
    pub estimating: IterStats,
    pub planning: IterStats,
    /// Mean search time of the successful episodes that ended (s).
    pub mean_search_time: Option<f64>,
    /// This iteration cloned the `homing` rules instead of MPRL.
    #[serde(default)]
    pub cloning: bool,
}

/// `checkpoint.json`. Environments are not saved: a resumed run starts fresh
/// episodes at the episode counters it stopped at.
#[derive(Serialize, Deserialize)]
struct RunCheckpoint {
    config: SearchTrainConfig,
    estimating: LearnerState,
    planning: LearnerState,
    episodes: Vec<u64>,
    steps: u64,
    history: Vec<SearchIterStats>,
    wall_secs: f64,
}

/// The search evaluation of the exported files, through the deployed path.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SearchEval {
    pub episodes: u64,
    pub successes: u64,
    pub success_rate: f64,
    pub mean_search_time: Option<f64>,
    pub policy_fallbacks: u64,
}

/// The model card of a search run (`card.json`; `card.md` renders it).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SearchReport {
    /// How the run went.
    #[serde(flatten)]
    pub run: RunFacts,
    pub config: SearchTrainConfig,
    pub eval: SearchEval,
    pub onnx_sha256: [(String, String); 2],
    pub moving_policy_sha256: String,
}

fn config_error(e: impl std::fmt::Display) -> TrainError {
    TrainError::Config(e.to_string())
}

/// Trains π^E and π^P on `sc` (one formation) and writes the run into
/// `opts.out_dir`: `estimating.onnx`, `planning.onnx`, `card.json`,
/// `card.md`, `curves.csv`, `curves.png`, `checkpoint.json`.
pub fn train(
    sc: &Scenario,
    cfg: &SearchTrainConfig,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&SearchIterStats),
) -> Result<SearchReport, TrainError> {
    let started = Instant::now();
    let load_start = load_average();
    if sc.formations.len() != 1 {
        return Err(config_error(format!(
            "MPRL trains one basic formation; the scenario has {} (formations)",
            sc.formations.len()
        )));
    }
    let mut eval_sc = sc.clone();
    eval_sc.mission.motion = Motion::Kinematic;
    let mut sc = eval_sc.clone();
    sc.mission.max_time = cfg.episode_time;
    let out = &opts.out_dir;
    std::fs::create_dir_all(out).map_err(|source| TrainError::Io {
        path: out.clone(),
        source,
    })?;
    let mut est = Learner::new(Role::Estimating, &cfg.ppo, cfg.seed)?;
    let mut plan = Learner::new(Role::Planning, &cfg.ppo, cfg.seed)?;
    let (mut history, mut steps, prior_secs, episodes) = match &opts.resume {
        Some(dir) => {
            let ck: RunCheckpoint = read_json(&dir.join(CHECKPOINT_FILE))?;
            let same_but_length = SearchTrainConfig {
                total_steps: cfg.total_steps,
                ..ck.config.clone()
            };
            if &same_but_length != cfg {
                return Err(config_error(format!(
                    "--resume {}: the config differs from the checkpointed run's in more than total_steps",
                    dir.display()
                )));
            }
            est.restore(ck.estimating)?;
            plan.restore(ck.planning)?;
            (ck.history, ck.steps, ck.wall_secs, ck.episodes)
        }
        None => (Vec::new(), 0, 0.0, vec![0; cfg.ppo.n_envs]),
    };
    let net_e = Arc::new(RwLock::new(est.sampler_net()?));
    let net_p = Arc::new(RwLock::new(plan.sampler_net()?));
    let sh = Shared {
        sc: &sc,
        cfg,
        net_e: &net_e,
        net_p: &net_p,
        cells: coverage_cells(&sc),
    };
    let mut envs: Vec<SearchEnv> = (0..cfg.ppo.n_envs as u64)
        .map(|e| {
            let p = Policy::load(&cfg.moving_policy, Role::Moving, Backend::Auto)?;
            let moving = SharedPolicy(Arc::new(Mutex::new(p)));
            Ok(SearchEnv::new(e, episodes[e as usize], moving, &sh))
        })
        .collect::<Result<_, TrainError>>()?;
    let save =
        |est: &Learner, plan: &Learner, envs: &[SearchEnv], steps, history: &[SearchIterStats]| {
            write_json(
                &out.join(CHECKPOINT_FILE),
                &RunCheckpoint {
                    config: cfg.clone(),
                    estimating: est.state()?,
                    planning: plan.state()?,
                    episodes: envs.iter().map(|e| e.episode + 1).collect(),
                    steps,
                    history: history.to_vec(),
                    wall_secs: prior_secs + started.elapsed().as_secs_f64(),
                },
            )
        };
    let buffer = cfg.ppo.buffer() as u64;
    while steps < cfg.total_steps {
        let cloning = steps < cfg.clone_steps;
        let lr = if cloning {
            cfg.clone_lr
        } else if cfg.ppo.lr_anneal {
            let done = (steps - cfg.clone_steps) as f64;
            let span = cfg.total_steps.saturating_sub(cfg.clone_steps).max(1) as f64;
            cfg.ppo.lr * (1.0 - done / span).max(0.0)
        } else {
            cfg.ppo.lr
        };
        est.adam.lr = lr;
        plan.adam.lr = lr;
        let t0 = Instant::now();
        let rolls: Vec<EnvRollout> = envs
            .par_iter_mut()
            .map(|env| env.collect(cfg.ppo.rollout_len, &sh))
            .collect();
        let rollout_secs = t0.elapsed().as_secs_f64();
        let mut s = SearchIterStats {
            cloning,
            ..Default::default()
        };
        let t1 = Instant::now();
        let rules = |role| cloning.then(|| teacher(role));
        est.learn(&cfg.ppo, &rolls, &mut s.estimating, rules(Role::Estimating))?;
        plan.learn(&cfg.ppo, &rolls, &mut s.planning, rules(Role::Planning))?;
        *net_e.write().map_err(config_error)? = est.sampler_net()?;
        *net_p.write().map_err(config_error)? = plan.sampler_net()?;
        let update_secs = t1.elapsed().as_secs_f64();
        steps += buffer;
        let ends: Vec<EpisodeEnd> = rolls.iter().flat_map(|r| r.ends.iter().copied()).collect();
        let n = ends.len() as f64;
        let mean =
            |f: &dyn Fn(&EpisodeEnd) -> f64| (n > 0.0).then(|| ends.iter().map(f).sum::<f64>() / n);
        let wins: Vec<f64> = ends.iter().filter(|e| e.success).map(|e| e.time).collect();
        s.mean_search_time =
            (!wins.is_empty()).then(|| wins.iter().sum::<f64>() / wins.len() as f64);
        let iteration = history.len() as u64 + 1;
        for (st, ret) in [
            (&mut s.estimating, mean(&|e| e.return_e)),
            (&mut s.planning, mean(&|e| e.return_p)),
        ] {
            st.iteration = iteration;
            st.steps = steps;
            st.episodes = ends.len() as u64;
            st.mean_return = ret;
            st.success_rate = mean(&|e| f64::from(u8::from(e.success)));
            st.mean_len = mean(&|e| e.time);
            st.rollout_secs = rollout_secs;
            st.update_secs = update_secs;
        }
        progress(&s);
        history.push(s);
        if cfg.checkpoint_every > 0 && iteration.is_multiple_of(cfg.checkpoint_every) {
            save(&est, &plan, &envs, steps, &history)?;
        }
    }
    save(&est, &plan, &envs, steps, &history)?;
    let wall_secs = prior_secs + started.elapsed().as_secs_f64();

    let meta = |role: &str| {
        [
            (
                "hhma.train.trainer",
                "hhma-train MPRL/IPPO (candle)".to_string(),
            ),
            (
                "hhma.train.preset",
                format!("{:?}", cfg.preset).to_lowercase(),
            ),
            ("hhma.train.seed", cfg.seed.to_string()),
            ("hhma.train.steps", steps.to_string()),
            ("hhma.train.partner", role.to_string()),
        ]
        .map(|(k, v)| (k.to_string(), v))
    };
    let files = PolicyFiles {
        moving: Some(cfg.moving_policy.clone()),
        estimating: out.join(ESTIMATING_FILE),
        planning: out.join(PLANNING_FILE),
        backend: Backend::Auto,
    };
    export_onnx(&est.policy()?, &files.estimating, &meta(PLANNING_FILE))?;
    export_onnx(&plan.policy()?, &files.planning, &meta(ESTIMATING_FILE))?;
    let eval = evaluate(&eval_sc, &files, cfg.eval_episodes, cfg.eval_seed)?;
    let sum = |f: fn(&SearchIterStats) -> f64| history.iter().map(f).sum::<f64>();
    let iters = history.len() as f64;
    let rep = SearchReport {
        run: RunFacts {
            command: opts.command.clone(),
            steps,
            iterations: history.len() as u64,
            wall_secs,
            rollout_steps_per_sec: buffer as f64 * iters / sum(|h| h.estimating.rollout_secs),
            update_samples_per_sec: 2.0 * (buffer * cfg.ppo.epochs as u64) as f64 * iters
                / sum(|h| h.estimating.update_secs),
            load_average: [load_start, load_average()],
            cores: std::thread::available_parallelism().map_or(0, |n| n.get()),
            resumed_from: opts.resume.as_ref().map(|p| p.display().to_string()),
        },
        config: cfg.clone(),
        eval,
        onnx_sha256: [
            (ESTIMATING_FILE.into(), sha256_file(&files.estimating)?),
            (PLANNING_FILE.into(), sha256_file(&files.planning)?),
        ],
        moving_policy_sha256: sha256_file(&cfg.moving_policy)?,
    };
    write_json(&out.join("card.json"), &rep)?;
    write_text(&out.join("card.md"), &card_md(&rep))?;
    write_text(&out.join("curves.csv"), &curves_csv(&history))?;
    let pts = |f: &dyn Fn(&SearchIterStats) -> Option<f64>| -> Vec<(f64, f64)> {
        history
            .iter()
            .filter_map(|h| f(h).map(|v| (h.estimating.steps as f64, v)))
            .collect()
    };
    report::plot_curves(
        &out.join("curves.png"),
        "estimating π^E and planning π^P (cloning the homing rules, then MPRL/IPPO)",
        &[
            ("π^E episode return", pts(&|h| h.estimating.mean_return)),
            ("π^P episode return", pts(&|h| h.planning.mean_return)),
            ("search success rate", pts(&|h| h.estimating.success_rate)),
        ],
        (cfg.clone_steps > 0).then_some((cfg.clone_steps as f64, "cloning → MPRL")),
    )?;
    Ok(rep)
}

/// Runs `episodes` seeded `rl` episodes with `files` through
/// [`run_episode`], the path `hhma eval` takes.
pub fn evaluate(
    sc: &Scenario,
    files: &PolicyFiles,
    episodes: u64,
    seed: u64,
) -> Result<SearchEval, TrainError> {
    let results = (0..episodes)
        .into_par_iter()
        .map(|i| {
            run_episode(&EpisodeSpec {
                scenario: sc,
                planner: PlannerKind::Rl,
                policies: files,
                seed: seed + i,
                record: false,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let wins: Vec<f64> = results
        .iter()
        .filter(|r| r.success)
        .map(|r| r.time)
        .collect();
    Ok(SearchEval {
        episodes,
        successes: wins.len() as u64,
        success_rate: wins.len() as f64 / episodes.max(1) as f64,
        mean_search_time: (!wins.is_empty()).then(|| wins.iter().sum::<f64>() / wins.len() as f64),
        policy_fallbacks: results.iter().map(|r| r.policy_fallbacks).sum(),
    })
}

fn curves_csv(history: &[SearchIterStats]) -> String {
    let opt = |v: Option<f64>| v.map(|v| format!("{v:.6}")).unwrap_or_default();
    let mut s = String::from(
        "iteration,steps,phase,episodes,success_rate,mean_search_time,return_estimating,return_planning,\
         policy_loss_estimating,policy_loss_planning,value_loss_estimating,value_loss_planning,\
         entropy_estimating,entropy_planning,rollout_secs,update_secs\n",
    );
    for h in history {
        let (e, p) = (&h.estimating, &h.planning);
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.4},{:.4}\n",
            e.iteration,
            e.steps,
            if h.cloning { "clone" } else { "mprl" },
            e.episodes,
            opt(e.success_rate),
            opt(h.mean_search_time),
            opt(e.mean_return),
            opt(p.mean_return),
            e.policy_loss,
            p.policy_loss,
            e.value_loss,
            p.value_loss,
            e.entropy,
            p.entropy,
            e.rollout_secs,
            e.update_secs
        ));
    }
    s
}

fn card_md(r: &SearchReport) -> String {
    let c = &r.config;
    let opt = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:.2}"));
    format!(
        "# Estimating π^E and planning π^P — model card\n\n\
         - files: `{}` (sha256 `{}`), `{}` (sha256 `{}`)\n\
         - roles: estimating (31 → 5: O′, r′, λ) and planning (34 → 9: three MTPs), contracts of hhma-agents\n\
         - trained with the frozen moving policy `{}` (sha256 `{}`)\n\
         {}\n\
         ## Evaluation ({} episodes through `run_episode`, the `hhma eval --planner rl` path)\n\n\
         - success rate: {:.2} %\n\
         - mean search time of the successful episodes: {} s\n\
         - policy fallbacks: {}\n\n\
         ## Configuration\n\n```json\n{}\n```\n",
        ESTIMATING_FILE,
        r.onnx_sha256[0].1,
        PLANNING_FILE,
        r.onnx_sha256[1].1,
        c.moving_policy.display(),
        r.moving_policy_sha256,
        r.run.markdown(&format!("{:?}", c.preset), c.seed, c.eval_seed),
        r.eval.episodes,
        100.0 * r.eval.success_rate,
        opt(r.eval.mean_search_time),
        r.eval.policy_fallbacks,
        serde_json::to_string_pretty(c).unwrap_or_default()
    )
}

/// A progress callback: a bar over `total_steps` with both policies' latest
/// episode return, the search success rate and mean search time.
pub fn progress_bar(total_steps: u64) -> impl FnMut(&SearchIterStats) {
    let bar = report::steps_bar(total_steps);
    move |s: &SearchIterStats| {
        let msg = format!(
            "{}R^E {}  R^P {}  success {} %  time {} s",
            if s.cloning { "cloning  " } else { "" },
            report::figure(s.estimating.mean_return, 1.0),
            report::figure(s.planning.mean_return, 1.0),
            report::figure(s.estimating.success_rate, 100.0),
            report::figure(s.mean_search_time, 1.0)
        );
        report::advance(&bar, s.estimating.steps, msg);
    }
}
