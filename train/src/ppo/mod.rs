//! Proximal policy optimisation (Schulman et al. 2017) on candle: the one
//! `Learner` (Gaussian sampling, observation normalisation, truncation
//! bootstrap, GAE, the update, behaviour cloning, the learning-rate schedule)
//! that both the vector-environment [`Trainer`] here and MPRL
//! ([`crate::search`]) drive.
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
//! - Observation normalisation: [`crate::norm::RunningNorm`], frozen during an iteration,
//!   merged with the iteration's observations after its update.
//!
//! Modules: `learner` (one learner: sampling, normalisation, bootstrap,
//! GAE, update or cloning), `update` (the gradient steps), `vector` (the
//! vector-environment driver π^M trains with, and the reach evaluation).
//!
//! Determinism: every random draw comes from a named [`hhma_links::rng`]
//! stream, all reductions are sequential in a fixed order; the same seed and
//! config give bit-identical weights (checked by a test through the ONNX bytes).

mod learner;
mod update;
mod vector;

pub(crate) use learner::{Draw, Learner, Rule, Segment, Spread, Teacher};
pub use vector::{evaluate, Checkpoint, Env, EvalReport, Trainer, Transition};

use candle_core::{Device, Result, Tensor};
use serde::{Deserialize, Serialize};

/// ½·ln(2π), the Gaussian log-density constant per dimension.
pub(crate) const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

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

    /// The learning rate at `steps` of a phase running from `start` to `end`
    /// steps: `lr`, with `lr_anneal` decayed linearly to 0 over the phase.
    pub fn learning_rate(&self, steps: u64, start: u64, end: u64) -> f64 {
        if !self.lr_anneal {
            return self.lr;
        }
        let done = (steps - start) as f64;
        let span = end.saturating_sub(start).max(1) as f64;
        self.lr * (1.0 - done / span).max(0.0)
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
