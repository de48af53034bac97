//! The vector-environment driver: `n_envs` environments stepped in lockstep
//! with one batched forward pass per step, one [`Learner`], checkpoints, and
//! the deterministic-policy evaluation.

use super::{rows, squash, IterStats, Learner, PpoConfig, Segment, Spread};
use crate::net::AdamState;
use crate::norm::RunningNorm;
use candle_core::Result;
use hhma_agents::policy::{MlpPolicy, Role};
use hhma_links::rng::stream;
use rand_chacha::ChaCha8Rng;
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use std::time::Instant;

/// What one environment step reports back to the trainer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition {
    /// Reward of the step.
    pub reward: f64,
    /// The episode ended in a terminal state (no bootstrapping).
    pub terminal: bool,
    /// The episode was cut by the step cap (bootstrapped with V).
    pub truncated: bool,
    /// The episode's goal was met (the reach criterion for π^M).
    pub success: bool,
}

/// An episodic environment in physical units. It owns its random stream, so a
/// vector of them is reproducible in any execution order and can be saved in
/// a checkpoint.
pub trait Env: Clone + Serialize + DeserializeOwned {
    /// Observation width.
    const OBS_DIM: usize;
    /// Action width.
    const ACT_DIM: usize;
    /// Lower action bounds (the squash maps z onto [low, high]).
    const ACTION_LOW: &'static [f32];
    /// Upper action bounds.
    const ACTION_HIGH: &'static [f32];
    /// Writes the current observation (`OBS_DIM` floats).
    fn observe(&self, out: &mut [f32]);
    /// Applies a physical action (`ACT_DIM` floats, inside the bounds).
    fn step(&mut self, action: &[f32]) -> Transition;
    /// Starts a new episode from the environment's own random stream.
    fn reset(&mut self);
}

/// The whole trainer state at an iteration boundary: enough to continue a run
/// bit-identically (`--resume`).
#[derive(Serialize, Deserialize)]
#[serde(bound = "E: Env")]
pub struct Checkpoint<E: Env> {
    cfg: PpoConfig,
    params: Vec<Vec<f32>>,
    adam: AdamState,
    norm: RunningNorm,
    envs: Vec<E>,
    noise: ChaCha8Rng,
    shuffle: ChaCha8Rng,
    ep_return: Vec<f64>,
    ep_len: Vec<u64>,
    steps: u64,
    iteration: u64,
}

/// A PPO learner bound to its environments.
pub struct Trainer<E: Env> {
    cfg: PpoConfig,
    learner: Learner,
    envs: Vec<E>,
    obs: Vec<f32>,
    noise: ChaCha8Rng,
    ep_return: Vec<f64>,
    ep_len: Vec<u64>,
    steps: u64,
    iteration: u64,
}

impl<E: Env> Trainer<E> {
    /// A fresh learner; network initialisation, action noise and minibatch
    /// shuffling each draw from their own stream of `seed`.
    pub fn new(cfg: PpoConfig, envs: Vec<E>, seed: u64) -> std::result::Result<Self, String> {
        cfg.validate()?;
        if envs.len() != cfg.n_envs {
            return Err(format!(
                "{} environments given, n_envs = {}",
                envs.len(),
                cfg.n_envs
            ));
        }
        let learner = Learner::new(
            E::OBS_DIM,
            None,
            E::ACT_DIM,
            &cfg,
            &mut stream(seed, "train.ppo.init", 0),
            stream(seed, "train.ppo.shuffle", 0),
        )
        .map_err(|e| e.to_string())?;
        let mut obs = vec![0.0; cfg.n_envs * E::OBS_DIM];
        for (env, row) in envs.iter().zip(obs.chunks_exact_mut(E::OBS_DIM)) {
            env.observe(row);
        }
        Ok(Trainer {
            learner,
            obs,
            noise: stream(seed, "train.ppo.noise", 0),
            ep_return: vec![0.0; cfg.n_envs],
            ep_len: vec![0; cfg.n_envs],
            envs,
            steps: 0,
            iteration: 0,
            cfg,
        })
    }

    /// Environment steps done so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The hyperparameters in force.
    pub fn config(&self) -> &PpoConfig {
        &self.cfg
    }

    /// The current deterministic policy as it will be exported for `role`
    /// (whose contract must have this environment's widths and bounds).
    pub fn policy(&self, role: Role) -> Result<MlpPolicy> {
        self.learner.policy(role)
    }

    /// One iteration: a rollout of `buffer()` steps, then `epochs` passes of
    /// minibatch updates. `total_steps` is the run's length, for the
    /// learning-rate schedule.
    pub fn iterate(&mut self, total_steps: u64) -> Result<IterStats> {
        self.learner.adam.lr = self.cfg.learning_rate(self.steps, 0, total_steps);
        let t0 = Instant::now();
        let mut stats = IterStats::default();
        let roll = self.rollout(&mut stats)?;
        let t1 = Instant::now();
        self.learner
            .learn(&self.cfg, std::slice::from_ref(&roll), None, &mut stats)?;
        self.steps += self.cfg.buffer() as u64;
        self.iteration += 1;
        stats.iteration = self.iteration;
        stats.steps = self.steps;
        stats.rollout_secs = (t1 - t0).as_secs_f64();
        stats.update_secs = t1.elapsed().as_secs_f64();
        Ok(stats)
    }

    /// `rollout_len` lockstep steps of every environment: one batched forward
    /// pass of actor and critic per step, the envs drawing their noise in
    /// index order.
    fn rollout(&mut self, stats: &mut IterStats) -> Result<Segment> {
        let (n, od, ad, len) = (
            self.cfg.n_envs,
            E::OBS_DIM,
            E::ACT_DIM,
            self.cfg.rollout_len,
        );
        let (low, high) = (E::ACTION_LOW, E::ACTION_HIGH);
        let spread = Spread::of(&self.learner.net)?;
        let mut r = Segment {
            obs: Vec::with_capacity(n * len * od),
            critic: Vec::new(),
            z: Vec::with_capacity(n * len * ad),
            logp: Vec::with_capacity(n * len),
            value: Vec::with_capacity(n * len),
            reward: Vec::with_capacity(n * len),
            done: Vec::with_capacity(n * len),
            last_value: Vec::new(),
            group: 0,
        };
        let (mut returns, mut successes, mut lens) = (0.0, 0u64, 0u64);
        for _ in 0..len {
            let mu = rows(
                &self
                    .learner
                    .net
                    .actor
                    .forward(&self.learner.normalised(&self.obs)?)?,
            )?;
            r.value.extend(self.learner.values(&self.obs)?);
            r.obs.extend_from_slice(&self.obs);
            // Buffer rows and final observations of the episodes cut by the cap.
            let (mut cut, mut finals) = (Vec::new(), Vec::new());
            for e in 0..n {
                let draw = spread.draw(&mu[e * ad..(e + 1) * ad], low, high, &mut self.noise);
                r.z.extend_from_slice(&draw.z);
                r.logp.push(draw.logp);
                let tr = self.envs[e].step(&draw.action);
                self.ep_return[e] += tr.reward;
                self.ep_len[e] += 1;
                let obs_e = &mut self.obs[e * od..(e + 1) * od];
                if tr.truncated && !tr.terminal {
                    self.envs[e].observe(obs_e);
                    cut.push(r.reward.len());
                    finals.extend_from_slice(obs_e);
                }
                r.reward.push(tr.reward);
                r.done.push(tr.terminal || tr.truncated);
                if tr.terminal || tr.truncated {
                    stats.episodes += 1;
                    returns += self.ep_return[e];
                    lens += self.ep_len[e];
                    successes += u64::from(tr.success);
                    self.ep_return[e] = 0.0;
                    self.ep_len[e] = 0;
                    self.envs[e].reset();
                }
                self.envs[e].observe(obs_e);
            }
            self.learner
                .bootstrap(self.cfg.gamma, &mut r.reward, &cut, &finals)?;
        }
        r.last_value = self.learner.values(&self.obs)?;
        let eps = stats.episodes as f64;
        let per_episode = |x: f64| (stats.episodes > 0).then(|| x / eps);
        stats.mean_return = per_episode(returns);
        stats.success_rate = per_episode(successes as f64);
        stats.mean_len = per_episode(lens as f64);
        Ok(r)
    }

    /// Everything needed to continue this run exactly.
    pub fn checkpoint(&self) -> Result<Checkpoint<E>> {
        Ok(Checkpoint {
            cfg: self.cfg.clone(),
            params: self.learner.params()?,
            adam: self.learner.adam.state()?,
            norm: self.learner.norm.clone(),
            envs: self.envs.clone(),
            noise: self.noise.clone(),
            shuffle: self.learner.shuffle.clone(),
            ep_return: self.ep_return.clone(),
            ep_len: self.ep_len.clone(),
            steps: self.steps,
            iteration: self.iteration,
        })
    }

    /// A learner continuing from `ck` (its config is the checkpoint's).
    pub fn from_checkpoint(ck: Checkpoint<E>) -> std::result::Result<Self, String> {
        let mut t = Trainer::new(ck.cfg, ck.envs, 0)?;
        t.learner
            .load(&ck.params, &ck.adam)
            .map_err(|e| e.to_string())?;
        t.learner.norm = ck.norm;
        t.learner.shuffle = ck.shuffle;
        t.noise = ck.noise;
        t.ep_return = ck.ep_return;
        t.ep_len = ck.ep_len;
        t.steps = ck.steps;
        t.iteration = ck.iteration;
        Ok(t)
    }

    /// The network's own deterministic action (squashed actor mean) for `obs`
    /// rows, computed with candle: the reference the export is tested against.
    pub fn deterministic_action(&self, obs: &[f32]) -> Result<Vec<f32>> {
        let (ad, low, high) = (E::ACT_DIM, E::ACTION_LOW, E::ACTION_HIGH);
        let z = rows(
            &self
                .learner
                .net
                .actor
                .forward(&self.learner.normalised(obs)?)?,
        )?;
        Ok(z.iter()
            .enumerate()
            .map(|(i, &z)| squash(z, low[i % ad], high[i % ad]))
            .collect())
    }
}

impl<E: Env> Checkpoint<E> {
    /// The hyperparameters the checkpointed run uses.
    pub fn config(&self) -> &PpoConfig {
        &self.cfg
    }
}

/// Figures of a deterministic-policy evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// Episodes run.
    pub episodes: u64,
    /// Episodes that met the goal.
    pub successes: u64,
    /// `successes / episodes`.
    pub success_rate: f64,
    /// Mean steps (= seconds at dt = 1 s) of the successful episodes.
    pub mean_steps_to_success: Option<f64>,
    /// Mean undiscounted return.
    pub mean_return: f64,
}

/// Runs each environment for one episode under the deterministic `policy`,
/// called once per step on the rows of all still-running episodes (for a
/// deployed policy: [`MlpPolicy::forward`], exactly the function the ONNX file
/// computes).
pub fn evaluate<E: Env>(
    mut policy: impl FnMut(&[f32]) -> Vec<f32>,
    mut envs: Vec<E>,
) -> EvalReport {
    let (od, ad) = (E::OBS_DIM, E::ACT_DIM);
    let mut active: Vec<usize> = (0..envs.len()).collect();
    let mut steps = vec![0u64; envs.len()];
    let (mut ret, mut successes, mut success_steps) = (0.0, 0u64, 0u64);
    let mut obs = Vec::new();
    while !active.is_empty() {
        obs.resize(active.len() * od, 0.0);
        for (row, &e) in active.iter().enumerate() {
            envs[e].observe(&mut obs[row * od..(row + 1) * od]);
        }
        let act = policy(&obs);
        let mut still = Vec::with_capacity(active.len());
        for (row, &e) in active.iter().enumerate() {
            let tr = envs[e].step(&act[row * ad..(row + 1) * ad]);
            steps[e] += 1;
            ret += tr.reward;
            if tr.success {
                successes += 1;
                success_steps += steps[e];
            }
            if !(tr.terminal || tr.truncated) {
                still.push(e);
            }
        }
        active = still;
    }
    let n = envs.len() as u64;
    EvalReport {
        episodes: n,
        successes,
        success_rate: successes as f64 / n.max(1) as f64,
        mean_steps_to_success: (successes > 0).then(|| success_steps as f64 / successes as f64),
        mean_return: ret / n.max(1) as f64,
    }
}
