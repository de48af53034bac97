//! Proximal policy optimisation (Schulman et al. 2017) over a vector of
//! environments, on candle.
//!
//! What is implemented, and the readings taken:
//! - Rollouts: `n_envs` environments stepped in lockstep, one batched forward
//!   pass of actor and critic per step, envs visited in index order (the noise
//!   stream is consumed in that order, so a seed fixes the whole run).
//! - Policy: diagonal Gaussian on the pre-squash action z, mean = actor(x),
//!   state-independent log σ. The environment receives
//!   `a = low + (tanh(z) + 1)/2 · (high − low)`, the same squash the exported
//!   graph applies to the actor mean, so the deployed action is exactly the
//!   squashed mean. Log-prob: log π(a) = log N(z; μ, σ) − log|da/dz|; the
//!   Jacobian term depends only on the stored sample z, never on the
//!   parameters, so it cancels in the PPO ratio π_new/π_old and is left out.
//!   The entropy bonus is the entropy of the Gaussian on z (the squashed
//!   distribution's entropy has no closed form).
//! - GAE(λ) advantages; a terminal step does not bootstrap; a step that hits
//!   the episode cap (truncation) bootstraps by adding γ·V(s_final) to its
//!   reward before the episode is cut.
//! - Loss = clipped surrogate + `vf_coef`·MSE(V, return) − `ent_coef`·entropy,
//!   advantages normalised per minibatch, global gradient-norm clipping over
//!   all parameters, Adam, optional linear learning-rate decay to 0.
//! - Observation normalisation: [`RunningNorm`], frozen during an iteration,
//!   merged with the iteration's observations after its update.
//!
//! Determinism: every random draw comes from a named [`hhma_links::rng`]
//! stream, all reductions are sequential in a fixed order; the same seed and
//! config give bit-identical weights (checked by a test through the ONNX bytes).

use crate::net::{load_vars, save_vars, ActorCritic, Adam, AdamState};
use crate::norm::RunningNorm;
use candle_core::{Device, Result, Tensor, Var};
use hhma_agents::policy::{MlpPolicy, Role};
use hhma_links::rng::stream;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use std::time::Instant;

/// ½·ln(2π), the Gaussian log-density constant per dimension.
pub(crate) const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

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

/// PPO hyperparameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpoConfig {
    /// Environments stepped together.
    pub n_envs: usize,
    /// Steps per environment per iteration; buffer = `n_envs · rollout_len`.
    pub rollout_len: usize,
    /// Minibatch size of the update.
    pub minibatch: usize,
    /// Passes over the buffer per iteration.
    pub epochs: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Decay the learning rate linearly to 0 over the run.
    pub lr_anneal: bool,
    /// Discount γ.
    pub gamma: f64,
    /// GAE λ.
    pub gae_lambda: f64,
    /// Surrogate clip ε.
    pub clip: f64,
    /// Value-loss weight.
    pub vf_coef: f64,
    /// Entropy-bonus weight.
    pub ent_coef: f64,
    /// Global gradient-norm limit.
    pub max_grad_norm: f64,
    /// Hidden layer widths of actor and critic.
    pub hidden: Vec<usize>,
    /// Initial log σ of the Gaussian on z.
    pub init_log_std: f64,
}

impl PpoConfig {
    /// Table I's PPO settings (lr 1e-5, clip 0.2, max grad norm 0.5, batch
    /// 64, buffer 640, γ 0.95, 10 update epochs; one environment, 64-64
    /// hidden layers, no entropy bonus where the paper is silent).
    pub fn table_i() -> Self {
        PpoConfig {
            n_envs: 1,
            rollout_len: 640,
            minibatch: 64,
            epochs: 10,
            lr: 1e-5,
            lr_anneal: false,
            gamma: 0.95,
            gae_lambda: 0.95,
            clip: 0.2,
            vf_coef: 0.5,
            ent_coef: 0.0,
            max_grad_norm: 0.5,
            hidden: vec![64, 64],
            init_log_std: 0.0,
        }
    }

    /// Samples per iteration.
    pub fn buffer(&self) -> usize {
        self.n_envs * self.rollout_len
    }

    fn validate(&self) -> std::result::Result<(), String> {
        let positive = [
            ("n_envs", self.n_envs),
            ("rollout_len", self.rollout_len),
            ("minibatch", self.minibatch),
            ("epochs", self.epochs),
        ];
        for (key, v) in positive {
            if v == 0 {
                return Err(format!("{key} = 0, must be ≥ 1"));
            }
        }
        let unit = [("gamma", self.gamma), ("gae_lambda", self.gae_lambda)];
        for (key, v) in unit {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{key} = {v}, must be in [0, 1]"));
            }
        }
        if !(self.lr > 0.0 && self.clip > 0.0 && self.max_grad_norm > 0.0) {
            return Err(format!(
                "lr = {}, clip = {}, max_grad_norm = {}: all must be > 0",
                self.lr, self.clip, self.max_grad_norm
            ));
        }
        Ok(())
    }
}

/// Figures of one iteration, for the progress bar and `curves.csv`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct IterStats {
    /// Iteration number, from 1.
    pub iteration: u64,
    /// Environment steps done so far.
    pub steps: u64,
    /// Episodes that ended in this iteration's rollout.
    pub episodes: u64,
    /// Their mean undiscounted return (`None` when none ended).
    pub mean_return: Option<f64>,
    /// Their success fraction (`None` when none ended).
    pub success_rate: Option<f64>,
    /// Their mean length in steps (`None` when none ended).
    pub mean_len: Option<f64>,
    /// Mean clipped-surrogate loss over the update.
    pub policy_loss: f64,
    /// Mean value loss over the update.
    pub value_loss: f64,
    /// Gaussian entropy at the end of the update.
    pub entropy: f64,
    /// Mean approximate KL(old‖new) over the update's minibatches.
    pub approx_kl: f64,
    /// Seconds spent collecting the rollout.
    pub rollout_secs: f64,
    /// Seconds spent in the update.
    pub update_secs: f64,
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
    net: ActorCritic,
    adam: Adam,
    norm: RunningNorm,
    envs: Vec<E>,
    obs: Vec<f32>,
    noise: ChaCha8Rng,
    shuffle: ChaCha8Rng,
    ep_return: Vec<f64>,
    ep_len: Vec<u64>,
    steps: u64,
    iteration: u64,
}

/// The buffer of one rollout, env-major within each time step (`[t][env]`).
struct Rollout {
    obs: Vec<f32>,
    z: Vec<f32>,
    logp: Vec<f32>,
    value: Vec<f32>,
    reward: Vec<f64>,
    done: Vec<bool>,
    last_value: Vec<f32>,
}

pub(crate) fn tensor(values: &[f32], rows: usize) -> Result<Tensor> {
    Tensor::from_slice(values, (rows, values.len() / rows), &Device::Cpu)
}

pub(crate) fn rows(t: &Tensor) -> Result<Vec<f32>> {
    t.flatten_all()?.to_vec1()
}

/// The deployment squash `low + (tanh(z) + 1) · (high − low)/2`, written with
/// the same f32 operations in the same order as
/// [`MlpPolicy::forward`](hhma_agents::policy::MlpPolicy::forward).
pub(crate) fn squash(z: f32, low: f32, high: f32) -> f32 {
    low + (z.tanh() + 1.0) * (0.5 * (high - low))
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
        let err = |e: candle_core::Error| e.to_string();
        let mut init = stream(seed, "train.ppo.init", 0);
        let net = ActorCritic::new(
            E::OBS_DIM,
            E::OBS_DIM,
            E::ACT_DIM,
            &cfg.hidden,
            cfg.init_log_std,
            &mut init,
        )
        .map_err(err)?;
        let adam = Adam::new(&net.vars(), cfg.lr).map_err(err)?;
        let mut obs = vec![0.0; cfg.n_envs * E::OBS_DIM];
        for (env, row) in envs.iter().zip(obs.chunks_exact_mut(E::OBS_DIM)) {
            env.observe(row);
        }
        Ok(Trainer {
            net,
            adam,
            norm: RunningNorm::new(E::OBS_DIM),
            obs,
            noise: stream(seed, "train.ppo.noise", 0),
            shuffle: stream(seed, "train.ppo.shuffle", 0),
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
        self.net
            .to_policy(role, self.norm.mean_f32(), self.norm.std_f32())
    }

    /// One iteration: a rollout of `buffer()` steps, then `epochs` passes of
    /// minibatch updates. `total_steps` is the run's length, for the
    /// learning-rate schedule.
    pub fn iterate(&mut self, total_steps: u64) -> Result<IterStats> {
        if self.cfg.lr_anneal {
            let frac = 1.0 - self.steps as f64 / total_steps.max(1) as f64;
            self.adam.lr = self.cfg.lr * frac.max(0.0);
        }
        let t0 = Instant::now();
        let mut stats = IterStats::default();
        let roll = self.rollout(&mut stats)?;
        let t1 = Instant::now();
        self.update(&roll, &mut stats)?;
        self.norm.update(&roll.obs);
        self.steps += self.cfg.buffer() as u64;
        self.iteration += 1;
        stats.iteration = self.iteration;
        stats.steps = self.steps;
        stats.rollout_secs = (t1 - t0).as_secs_f64();
        stats.update_secs = t1.elapsed().as_secs_f64();
        Ok(stats)
    }

    fn normalised(&self, obs: &[f32]) -> Result<Tensor> {
        let mean = Tensor::new(self.norm.mean_f32(), &Device::Cpu)?;
        let std = Tensor::new(self.norm.std_f32(), &Device::Cpu)?;
        tensor(obs, obs.len() / E::OBS_DIM)?
            .broadcast_sub(&mean)?
            .broadcast_div(&std)
    }

    fn rollout(&mut self, stats: &mut IterStats) -> Result<Rollout> {
        let (n, od, ad, len) = (
            self.cfg.n_envs,
            E::OBS_DIM,
            E::ACT_DIM,
            self.cfg.rollout_len,
        );
        let (low, high) = (E::ACTION_LOW, E::ACTION_HIGH);
        let log_std: Vec<f32> = self.net.log_std.to_vec1()?;
        let std: Vec<f32> = log_std.iter().map(|l| l.exp()).collect();
        let mut r = Rollout {
            obs: Vec::with_capacity(n * len * od),
            z: Vec::with_capacity(n * len * ad),
            logp: Vec::with_capacity(n * len),
            value: Vec::with_capacity(n * len),
            reward: Vec::with_capacity(n * len),
            done: Vec::with_capacity(n * len),
            last_value: Vec::new(),
        };
        let (mut returns, mut successes, mut lens) = (0.0, 0u64, 0u64);
        let mut action = vec![0.0f32; ad];
        for _ in 0..len {
            let x = self.normalised(&self.obs)?;
            let mu = rows(&self.net.actor.forward(&x)?)?;
            r.value.extend(rows(&self.net.critic.forward(&x)?)?);
            r.obs.extend_from_slice(&self.obs);
            // (buffer row, final observation) of episodes cut by the cap.
            let mut cut: Vec<(usize, Vec<f32>)> = Vec::new();
            for e in 0..n {
                let mut logp = 0.0f64;
                for k in 0..ad {
                    let eps: f32 = self.noise.sample(StandardNormal);
                    let z = mu[e * ad + k] + std[k] * eps;
                    r.z.push(z);
                    logp += -0.5 * (eps as f64).powi(2) - log_std[k] as f64 - HALF_LN_2PI;
                    action[k] = squash(z, low[k], high[k]);
                }
                r.logp.push(logp as f32);
                let tr = self.envs[e].step(&action);
                self.ep_return[e] += tr.reward;
                self.ep_len[e] += 1;
                let obs_e = &mut self.obs[e * od..(e + 1) * od];
                if tr.truncated && !tr.terminal {
                    self.envs[e].observe(obs_e);
                    cut.push((r.reward.len(), obs_e.to_vec()));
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
            if !cut.is_empty() {
                let finals: Vec<f32> = cut.iter().flat_map(|(_, o)| o.iter().copied()).collect();
                let v = rows(&self.net.critic.forward(&self.normalised(&finals)?)?)?;
                for ((row, _), v) in cut.iter().zip(v) {
                    r.reward[*row] += self.cfg.gamma * v as f64;
                }
            }
        }
        r.last_value = rows(&self.net.critic.forward(&self.normalised(&self.obs)?)?)?;
        let eps = stats.episodes as f64;
        let per_episode = |x: f64| (stats.episodes > 0).then(|| x / eps);
        stats.mean_return = per_episode(returns);
        stats.success_rate = per_episode(successes as f64);
        stats.mean_len = per_episode(lens as f64);
        Ok(r)
    }

    fn update(&mut self, r: &Rollout, stats: &mut IterStats) -> Result<()> {
        let (adv, ret) = gae(
            &r.reward,
            &r.value,
            &r.done,
            &r.last_value,
            self.cfg.gamma,
            self.cfg.gae_lambda,
        );
        let obs = self.normalised(&r.obs)?;
        let samples = Samples {
            actor_obs: &obs,
            critic_obs: &obs,
            z: &r.z,
            logp: &r.logp,
            adv,
            ret,
        };
        update(
            &self.net,
            &mut self.adam,
            &self.cfg,
            &mut self.shuffle,
            &samples,
            stats,
        )
    }

    /// Everything needed to continue this run exactly.
    pub fn checkpoint(&self) -> Result<Checkpoint<E>> {
        Ok(Checkpoint {
            cfg: self.cfg.clone(),
            params: save_vars(&self.net.vars())?,
            adam: self.adam.state()?,
            norm: self.norm.clone(),
            envs: self.envs.clone(),
            noise: self.noise.clone(),
            shuffle: self.shuffle.clone(),
            ep_return: self.ep_return.clone(),
            ep_len: self.ep_len.clone(),
            steps: self.steps,
            iteration: self.iteration,
        })
    }

    /// A learner continuing from `ck` (its config is the checkpoint's).
    pub fn from_checkpoint(ck: Checkpoint<E>) -> std::result::Result<Self, String> {
        let mut t = Trainer::new(ck.cfg, ck.envs, 0)?;
        let vars: Vec<&Var> = t.net.vars();
        let err = |e: candle_core::Error| e.to_string();
        load_vars(&vars, &ck.params).map_err(err)?;
        t.adam.load(&ck.adam).map_err(err)?;
        t.norm = ck.norm;
        t.noise = ck.noise;
        t.shuffle = ck.shuffle;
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
        let z = rows(&self.net.actor.forward(&self.normalised(obs)?)?)?;
        Ok(z.iter()
            .enumerate()
            .map(|(i, &z)| squash(z, low[i % ad], high[i % ad]))
            .collect())
    }
}

/// GAE(λ) over a buffer of `last_value.len()` environments in `[t][env]`
/// order: (advantages, returns) in the same order. A done step does not
/// bootstrap; the last step of each environment bootstraps with `last_value`.
pub(crate) fn gae(
    reward: &[f64],
    value: &[f32],
    done: &[bool],
    last_value: &[f32],
    gamma: f64,
    lambda: f64,
) -> (Vec<f32>, Vec<f32>) {
    let n = last_value.len();
    let len = reward.len() / n;
    let mut adv = vec![0.0f32; n * len];
    for (e, &last) in last_value.iter().enumerate() {
        let mut acc = 0.0f64;
        for t in (0..len).rev() {
            let i = t * n + e;
            let next_v = if t + 1 == len { last } else { value[i + n] } as f64;
            let cont = if done[i] { 0.0 } else { 1.0 };
            let delta = reward[i] + gamma * next_v * cont - value[i] as f64;
            acc = delta + gamma * lambda * cont * acc;
            adv[i] = acc as f32;
        }
    }
    let ret = adv.iter().zip(value).map(|(a, v)| a + v).collect();
    (adv, ret)
}

/// One rollout's samples for an update: normalised actor and critic inputs
/// (they differ for a centralised critic), pre-squash actions, their
/// log-probabilities, advantages and returns, all in buffer order.
pub(crate) struct Samples<'a> {
    pub actor_obs: &'a Tensor,
    pub critic_obs: &'a Tensor,
    pub z: &'a [f32],
    pub logp: &'a [f32],
    pub adv: Vec<f32>,
    pub ret: Vec<f32>,
}

/// `cfg.epochs` passes of shuffled minibatch PPO steps over `s`; fills the
/// loss, KL and entropy figures of `stats`.
pub(crate) fn update(
    net: &ActorCritic,
    adam: &mut Adam,
    cfg: &PpoConfig,
    shuffle: &mut ChaCha8Rng,
    s: &Samples,
    stats: &mut IterStats,
) -> Result<()> {
    let big_n = s.adv.len();
    let z = tensor(s.z, big_n)?;
    let old_logp = Tensor::from_slice(s.logp, big_n, &Device::Cpu)?;
    let adv = Tensor::from_slice(&s.adv, big_n, &Device::Cpu)?;
    let ret = Tensor::from_slice(&s.ret, big_n, &Device::Cpu)?;
    let (mut pl, mut vl, mut kl, mut batches) = (0.0, 0.0, 0.0, 0.0);
    for_each_minibatch(cfg, shuffle, big_n, |sel| {
        let gather = |t: &Tensor| t.index_select(sel, 0);
        let (p, v, k) = minibatch_step(
            net,
            adam,
            cfg,
            &gather(s.actor_obs)?,
            &gather(s.critic_obs)?,
            &gather(&z)?,
            &gather(&old_logp)?,
            &gather(&adv)?,
            &gather(&ret)?,
        )?;
        pl += p;
        vl += v;
        kl += k;
        batches += 1.0;
        Ok(())
    })?;
    stats.policy_loss = pl / batches;
    stats.value_loss = vl / batches;
    stats.approx_kl = kl / batches;
    let log_std_sum = net.log_std.sum_all()?.to_scalar::<f32>()? as f64;
    stats.entropy = log_std_sum + net.log_std.dims1()? as f64 * (0.5 + HALF_LN_2PI);
    Ok(())
}

/// One gradient step; returns (surrogate loss, value loss, approx KL).
#[allow(clippy::too_many_arguments)]
fn minibatch_step(
    net: &ActorCritic,
    adam: &mut Adam,
    cfg: &PpoConfig,
    actor_obs: &Tensor,
    critic_obs: &Tensor,
    z: &Tensor,
    old_logp: &Tensor,
    adv: &Tensor,
    ret: &Tensor,
) -> Result<(f64, f64, f64)> {
    let m = adv.dims1()? as f64;
    let adv_mean = adv.mean_all()?;
    let adv_std = (adv
        .broadcast_sub(&adv_mean)?
        .sqr()?
        .sum_all()?
        .to_scalar::<f32>()? as f64
        / m)
        .sqrt();
    let adv = adv
        .broadcast_sub(&adv_mean)?
        .affine(1.0 / (adv_std + 1e-8), 0.0)?;

    let log_std = net.log_std.as_tensor();
    let mu = net.actor.forward(actor_obs)?;
    let diff = (z - mu)?.broadcast_div(&log_std.exp()?)?;
    let logp = diff
        .sqr()?
        .affine(-0.5, -HALF_LN_2PI)?
        .broadcast_sub(log_std)?
        .sum(1)?;
    let log_ratio = (&logp - old_logp)?;
    let ratio = log_ratio.exp()?;
    let c = cfg.clip;
    let surr = ratio
        .mul(&adv)?
        .minimum(&ratio.clamp(1.0 - c, 1.0 + c)?.mul(&adv)?)?;
    let policy_loss = surr.mean_all()?.neg()?;
    let v = net.critic.forward(critic_obs)?.squeeze(1)?;
    let value_loss = (v - ret)?.sqr()?.mean_all()?;
    let entropy = log_std.sum_all()?;
    let loss = ((&policy_loss + value_loss.affine(cfg.vf_coef, 0.0)?)?
        - entropy.affine(cfg.ent_coef, 0.0)?)?;

    descend(net, adam, cfg, &loss)?;
    // Approximate KL(old‖new) with the low-variance estimator (r − 1) − log r.
    let kl = ((&ratio - 1.0)? - &log_ratio)?
        .mean_all()?
        .to_scalar::<f32>()? as f64;
    let scalar = |t: &Tensor| t.to_scalar::<f32>().map(f64::from);
    Ok((scalar(&policy_loss)?, scalar(&value_loss)?, kl))
}

/// `cfg.epochs` passes over `n` rows, each a Fisher–Yates shuffle from the
/// `shuffle` stream cut into `cfg.minibatch`-row index tensors handed to `step`.
fn for_each_minibatch(
    cfg: &PpoConfig,
    shuffle: &mut ChaCha8Rng,
    n: usize,
    mut step: impl FnMut(&Tensor) -> Result<()>,
) -> Result<()> {
    let mut idx: Vec<u32> = (0..n as u32).collect();
    for _ in 0..cfg.epochs {
        for i in (1..n).rev() {
            idx.swap(i, shuffle.random_range(0..=i));
        }
        for chunk in idx.chunks(cfg.minibatch) {
            step(&Tensor::from_slice(chunk, chunk.len(), &Device::Cpu)?)?;
        }
    }
    Ok(())
}

/// One Adam step down `loss`, the gradient's global norm clipped to
/// `cfg.max_grad_norm`.
fn descend(net: &ActorCritic, adam: &mut Adam, cfg: &PpoConfig, loss: &Tensor) -> Result<()> {
    let grads = loss.backward()?;
    let vars = net.vars();
    let mut g: Vec<Tensor> = vars
        .iter()
        .map(|v| grads.get(v).cloned().map_or_else(|| v.zeros_like(), Ok))
        .collect::<Result<_>>()?;
    let mut sq = 0.0f64;
    for t in &g {
        sq += t.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
    }
    let norm = sq.sqrt();
    if norm > cfg.max_grad_norm {
        let s = cfg.max_grad_norm / (norm + 1e-6);
        g = g.iter().map(|t| t.affine(s, 0.0)).collect::<Result<_>>()?;
    }
    adam.step(&vars, &g)
}

/// Behaviour cloning with the PPO update's loop: `cfg.epochs` passes of
/// shuffled minibatch steps that pull the actor's squashed mean, as a
/// fraction of the action range, towards `target` (`[N, act_dim]` in [0, 1])
/// by mean squared error, and regress the critic on `s.ret` as PPO does, so
/// the critic is ready when reinforcement learning takes over. σ is left
/// alone. Fills `stats.policy_loss` (the cloning loss) and `stats.value_loss`.
pub(crate) fn imitate(
    net: &ActorCritic,
    adam: &mut Adam,
    cfg: &PpoConfig,
    shuffle: &mut ChaCha8Rng,
    s: &Samples,
    target: &Tensor,
    stats: &mut IterStats,
) -> Result<()> {
    let big_n = s.ret.len();
    let ret = Tensor::from_slice(&s.ret, big_n, &Device::Cpu)?;
    let (mut cl, mut vl, mut batches) = (0.0, 0.0, 0.0);
    for_each_minibatch(cfg, shuffle, big_n, |sel| {
        let gather = |t: &Tensor| t.index_select(sel, 0);
        let fraction = net
            .actor
            .forward(&gather(s.actor_obs)?)?
            .tanh()?
            .affine(0.5, 0.5)?;
        let clone_loss = (fraction - gather(target)?)?.sqr()?.mean_all()?;
        let v = net.critic.forward(&gather(s.critic_obs)?)?.squeeze(1)?;
        let value_loss = (v - gather(&ret)?)?.sqr()?.mean_all()?;
        let loss = (&clone_loss + value_loss.affine(cfg.vf_coef, 0.0)?)?;
        descend(net, adam, cfg, &loss)?;
        cl += clone_loss.to_scalar::<f32>()? as f64;
        vl += value_loss.to_scalar::<f32>()? as f64;
        batches += 1.0;
        Ok(())
    })?;
    stats.policy_loss = cl / batches;
    stats.value_loss = vl / batches;
    Ok(())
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
