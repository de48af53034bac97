//! The gradient side of PPO: GAE(λ), the clipped-surrogate update and
//! behaviour cloning, both as shuffled minibatch passes with a clipped
//! global gradient norm.

use super::{tensor, IterStats, PpoConfig, HALF_LN_2PI};
use crate::net::{ActorCritic, Adam};
use candle_core::{Device, Result, Tensor};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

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
