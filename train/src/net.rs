//! The actor-critic networks on candle tensors, and Adam.
//!
//! Shapes are chosen so that the actor converts to the deployed
//! [`MlpPolicy`](hhma_agents::policy::MlpPolicy) without any reshaping: weights
//! are row-major `[out][in]` (ONNX `Gemm` with `transB = 1`), hidden layers use
//! tanh, and the output layer is linear (the export adds the tanh squash).

use candle_core::{DType, Device, Result, Tensor, Var};
use hhma_agents::policy::{Dense, MlpPolicy, Role};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// One affine layer `y = x Wᵀ + b`, `W` stored `[out][in]`.
pub struct Linear {
    w: Var,
    b: Var,
}

/// A tanh MLP with a linear output layer.
pub struct Mlp {
    layers: Vec<Linear>,
}

impl Mlp {
    /// `sizes` = [input, hidden…, output]. Weights are uniform in ±1/√fan_in
    /// (PyTorch's default), the output layer's scaled by `out_gain`; biases 0.
    /// PPO practice: a small actor `out_gain` (0.01) starts the policy with
    /// near-zero means so the first rollouts explore around the neutral action.
    pub fn new(sizes: &[usize], out_gain: f64, rng: &mut ChaCha8Rng) -> Result<Self> {
        let n = sizes.len() - 1;
        let layers = (0..n)
            .map(|l| {
                let (fan_in, out) = (sizes[l], sizes[l + 1]);
                let bound = 1.0 / (fan_in as f64).sqrt() * if l + 1 == n { out_gain } else { 1.0 };
                let w: Vec<f32> = (0..out * fan_in)
                    .map(|_| rng.random_range(-bound..bound) as f32)
                    .collect();
                Ok(Linear {
                    w: Var::from_tensor(&Tensor::from_vec(w, (out, fan_in), &Device::Cpu)?)?,
                    b: Var::zeros(out, DType::F32, &Device::Cpu)?,
                })
            })
            .collect::<Result<_>>()?;
        Ok(Mlp { layers })
    }

    /// Forward pass on a `[batch, in]` tensor.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let last = self.layers.len() - 1;
        let mut h = x.clone();
        for (i, l) in self.layers.iter().enumerate() {
            h = h
                .matmul(&l.w.as_tensor().t()?)?
                .broadcast_add(l.b.as_tensor())?;
            if i < last {
                h = h.tanh()?;
            }
        }
        Ok(h)
    }

    /// The trainable variables in a fixed order (w0, b0, w1, b1, …): the
    /// optimiser, the gradient norm and the checkpoints all rely on that order.
    pub fn vars(&self) -> Vec<&Var> {
        self.layers.iter().flat_map(|l| [&l.w, &l.b]).collect()
    }

    /// The layers as export [`Dense`] values.
    pub fn dense(&self) -> Result<Vec<Dense>> {
        self.layers
            .iter()
            .map(|l| {
                let (outputs, inputs) = l.w.dims2()?;
                Ok(Dense {
                    inputs,
                    outputs,
                    weight: l.w.flatten_all()?.to_vec1()?,
                    bias: l.b.to_vec1()?,
                })
            })
            .collect()
    }
}

/// Actor (mean of the pre-squash Gaussian), critic (state value) and the
/// state-independent log standard deviation of the Gaussian.
pub struct ActorCritic {
    /// obs → z mean (pre-squash).
    pub actor: Mlp,
    /// obs → V(s).
    pub critic: Mlp,
    /// log σ per action dimension.
    pub log_std: Var,
}

impl ActorCritic {
    /// Fresh networks with `hidden` layers for both actor and critic; the
    /// critic's input may differ from the actor's (a centralised critic).
    pub fn new(
        obs_dim: usize,
        critic_dim: usize,
        act_dim: usize,
        hidden: &[usize],
        init_log_std: f64,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let sizes = |input, out| [&[input][..], hidden, &[out]].concat();
        Ok(ActorCritic {
            actor: Mlp::new(&sizes(obs_dim, act_dim), 0.01, rng)?,
            critic: Mlp::new(&sizes(critic_dim, 1), 1.0, rng)?,
            log_std: Var::from_tensor(&Tensor::full(init_log_std as f32, act_dim, &Device::Cpu)?)?,
        })
    }

    /// Every trainable variable, in checkpoint order: actor, critic, log σ.
    pub fn vars(&self) -> Vec<&Var> {
        let mut v = self.actor.vars();
        v.extend(self.critic.vars());
        v.push(&self.log_std);
        v
    }

    /// The deterministic deployment policy: the actor's mean, squashed into
    /// the role's action bounds, behind the frozen observation normalisation.
    pub fn to_policy(
        &self,
        role: Role,
        obs_mean: Vec<f32>,
        obs_std: Vec<f32>,
    ) -> Result<MlpPolicy> {
        Ok(MlpPolicy {
            role,
            obs_mean,
            obs_std,
            layers: self.actor.dense()?,
            action_low: role.action_low().to_vec(),
            action_high: role.action_high().to_vec(),
        })
    }
}

/// Adam (Kingma & Ba) with bias correction; own implementation rather than
/// `candle_nn::AdamW` because checkpoints must carry the moment estimates to
/// make `--resume` continue exactly where a run stopped.
pub struct Adam {
    /// Step size.
    pub lr: f64,
    t: u64,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
}

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
/// 1e-5 as in the PPO reference implementations (not Adam's 1e-8): steadier
/// on the tiny gradients of the late phase.
const ADAM_EPS: f64 = 1e-5;

impl Adam {
    /// Zero moments shaped like `vars`.
    pub fn new(vars: &[&Var], lr: f64) -> Result<Self> {
        let zeros = || {
            vars.iter()
                .map(|v| v.zeros_like())
                .collect::<Result<Vec<_>>>()
        };
        Ok(Adam {
            lr,
            t: 0,
            m: zeros()?,
            v: zeros()?,
        })
    }

    /// One update of `vars` with `grads` (same order).
    pub fn step(&mut self, vars: &[&Var], grads: &[Tensor]) -> Result<()> {
        self.t += 1;
        let c1 = 1.0 - BETA1.powi(self.t as i32);
        let c2 = 1.0 - BETA2.powi(self.t as i32);
        for (i, (var, g)) in vars.iter().zip(grads).enumerate() {
            // Gradients computed from tracked weights carry an op graph; without
            // detaching, the moments would chain every step's graph together
            // (memory growth and a stack overflow when the chain is dropped).
            let g = g.detach();
            self.m[i] = (self.m[i].affine(BETA1, 0.0)? + g.affine(1.0 - BETA1, 0.0)?)?.detach();
            self.v[i] =
                (self.v[i].affine(BETA2, 0.0)? + g.sqr()?.affine(1.0 - BETA2, 0.0)?)?.detach();
            let denom = self.v[i]
                .affine(1.0 / c2, 0.0)?
                .sqrt()?
                .affine(1.0, ADAM_EPS)?;
            let delta = self.m[i].affine(self.lr / c1, 0.0)?.div(&denom)?;
            var.set(&var.as_tensor().sub(&delta)?.detach())?;
        }
        Ok(())
    }

    /// Serialisable moments and step count.
    pub fn state(&self) -> Result<AdamState> {
        let flat = |ts: &[Tensor]| {
            ts.iter()
                .map(|t| t.flatten_all()?.to_vec1())
                .collect::<Result<Vec<Vec<f32>>>>()
        };
        Ok(AdamState {
            t: self.t,
            m: flat(&self.m)?,
            v: flat(&self.v)?,
        })
    }

    /// Restores moments saved by [`Adam::state`] for the same variables.
    pub fn load(&mut self, s: &AdamState) -> Result<()> {
        self.t = s.t;
        for (dst, src) in [(&mut self.m, &s.m), (&mut self.v, &s.v)] {
            for (t, values) in dst.iter_mut().zip(src) {
                *t = Tensor::from_vec(values.clone(), t.shape(), &Device::Cpu)?;
            }
        }
        Ok(())
    }
}

/// Adam's moments in a checkpoint.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AdamState {
    t: u64,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
}

/// Values of `vars` flattened, for checkpoints.
pub fn save_vars(vars: &[&Var]) -> Result<Vec<Vec<f32>>> {
    vars.iter().map(|v| v.flatten_all()?.to_vec1()).collect()
}

/// Restores values saved by [`save_vars`]; fails on a shape mismatch.
pub fn load_vars(vars: &[&Var], values: &[Vec<f32>]) -> Result<()> {
    if vars.len() != values.len() {
        candle_core::bail!(
            "checkpoint has {} tensors, the network {}",
            values.len(),
            vars.len()
        );
    }
    for (var, vals) in vars.iter().zip(values) {
        var.set(&Tensor::from_vec(vals.clone(), var.shape(), &Device::Cpu)?)?;
    }
    Ok(())
}
