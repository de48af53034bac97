//! One PPO learner, whoever steps its environments: the Gaussian it samples
//! with, its input normalisations, the truncation bootstrap, GAE and the
//! update (or behaviour cloning) over a rollout's segments.

use super::update::{gae, imitate, update, Samples};
use super::{rows, squash, tensor, IterStats, PpoConfig, HALF_LN_2PI};
use crate::net::{load_vars, save_vars, ActorCritic, Adam, AdamState};
use crate::norm::RunningNorm;
use candle_core::{Device, Result, Tensor};
use hhma_agents::policy::{MlpPolicy, Role};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// σ and log σ of a learner's Gaussian, read once per rollout.
#[derive(Clone, Debug)]
pub(crate) struct Spread {
    std: Vec<f32>,
    log_std: Vec<f32>,
}

/// One draw of the Gaussian policy: the squashed action the environment
/// receives, and the pre-squash sample z and its log-probability the update
/// needs.
#[derive(Clone, Debug)]
pub(crate) struct Draw {
    pub action: Vec<f32>,
    pub z: Vec<f32>,
    pub logp: f32,
}

impl Spread {
    pub(crate) fn of(net: &ActorCritic) -> Result<Self> {
        let log_std: Vec<f32> = net.log_std.to_vec1()?;
        Ok(Spread {
            std: log_std.iter().map(|l| l.exp()).collect(),
            log_std,
        })
    }

    /// z = μ + σ·ε with ε from `noise`, one dimension after another; the
    /// log-probability leaves out the squash's Jacobian (see the module docs).
    pub(crate) fn draw(
        &self,
        mu: &[f32],
        low: &[f32],
        high: &[f32],
        noise: &mut ChaCha8Rng,
    ) -> Draw {
        let mut d = Draw {
            action: Vec::with_capacity(mu.len()),
            z: Vec::with_capacity(mu.len()),
            logp: 0.0,
        };
        let mut logp = 0.0f64;
        for k in 0..mu.len() {
            let eps: f32 = noise.sample(StandardNormal);
            let z = mu[k] + self.std[k] * eps;
            logp += -0.5 * (eps as f64).powi(2) - self.log_std[k] as f64 - HALF_LN_2PI;
            d.z.push(z);
            d.action.push(squash(z, low[k], high[k]));
        }
        d.logp = logp as f32;
        d
    }
}

/// One learner's samples from the environments stepped together, in `[t][env]`
/// order (`last_value.len()` environments), inputs raw; the rewards of steps
/// cut by a time limit already carry their bootstrap ([`Learner::bootstrap`]).
pub(crate) struct Segment {
    pub obs: Vec<f32>,
    /// The centralised critic's inputs; empty when the critic reads `obs`.
    pub critic: Vec<f32>,
    pub z: Vec<f32>,
    pub logp: Vec<f32>,
    pub value: Vec<f32>,
    pub reward: Vec<f64>,
    pub done: Vec<bool>,
    /// V of the state after each environment's last step.
    pub last_value: Vec<f32>,
    /// Which of a [`Teacher`]'s rules labels these rows (MPRL: the formation
    /// whose USV made them; 0 where there is one).
    pub group: usize,
}

/// A rule's action (physical units) for one observation row.
pub(crate) type Rule = Box<dyn Fn(&[f32]) -> Vec<f32> + Send + Sync>;

/// The rules a learner clones, one per [`Segment::group`] (the homing rules
/// read the scenario's prior, which differs per formation), with the widths
/// and bounds of its role.
pub(crate) struct Teacher {
    pub rules: Vec<Rule>,
    pub obs_dim: usize,
    pub low: &'static [f32],
    pub high: &'static [f32],
}

impl Teacher {
    /// The rules' actions for every segment's rows, in order, as fractions
    /// of the action range.
    fn targets(&self, segments: &[Segment]) -> Result<Tensor> {
        let (low, high) = (self.low, self.high);
        let mut target = Vec::new();
        let mut rows = 0;
        for s in segments {
            let rule = &self.rules[s.group];
            for o in s.obs.chunks(self.obs_dim) {
                let a = rule(o);
                target.extend((0..a.len()).map(|k| (a[k] - low[k]) / (high[k] - low[k])));
                rows += 1;
            }
        }
        tensor(&target, rows)
    }
}

/// One PPO learner: actor-critic, Adam, the running normalisation of each
/// network input and the minibatch shuffle stream. The moving trainer has
/// one, MPRL one per role; both learn through [`Learner::learn`].
pub(crate) struct Learner {
    pub net: ActorCritic,
    pub adam: Adam,
    /// The actor's input normalisation.
    pub norm: RunningNorm,
    /// A centralised critic's own normalisation; `None` when the critic reads
    /// the actor's observation.
    pub critic_norm: Option<RunningNorm>,
    pub shuffle: ChaCha8Rng,
}

fn normalised(norm: &RunningNorm, x: &[f32]) -> Result<Tensor> {
    let mean = Tensor::new(norm.mean_f32(), &Device::Cpu)?;
    let std = Tensor::new(norm.std_f32(), &Device::Cpu)?;
    tensor(x, x.len() / mean.dims1()?)?
        .broadcast_sub(&mean)?
        .broadcast_div(&std)
}

impl Learner {
    /// Fresh networks from `init` (actor, then critic); `critic_dim` is the
    /// width of a centralised critic's input, `None` for the observation.
    pub fn new(
        obs_dim: usize,
        critic_dim: Option<usize>,
        act_dim: usize,
        cfg: &PpoConfig,
        init: &mut ChaCha8Rng,
        shuffle: ChaCha8Rng,
    ) -> Result<Self> {
        let net = ActorCritic::new(
            obs_dim,
            critic_dim.unwrap_or(obs_dim),
            act_dim,
            &cfg.hidden,
            cfg.init_log_std,
            init,
        )?;
        let adam = Adam::new(&net.vars(), cfg.lr)?;
        Ok(Learner {
            net,
            adam,
            norm: RunningNorm::new(obs_dim),
            critic_norm: critic_dim.map(RunningNorm::new),
            shuffle,
        })
    }

    /// The deterministic deployment policy for `role`.
    pub fn policy(&self, role: Role) -> Result<MlpPolicy> {
        self.net
            .to_policy(role, self.norm.mean_f32(), self.norm.std_f32())
    }

    /// Actor inputs behind the frozen normalisation.
    pub fn normalised(&self, obs: &[f32]) -> Result<Tensor> {
        normalised(&self.norm, obs)
    }

    fn critic_normalised(&self, x: &[f32]) -> Result<Tensor> {
        normalised(self.critic_norm.as_ref().unwrap_or(&self.norm), x)
    }

    /// V of each critic-input row, in one batched forward pass.
    pub fn values(&self, critic: &[f32]) -> Result<Vec<f32>> {
        if critic.is_empty() {
            return Ok(Vec::new());
        }
        rows(&self.net.critic.forward(&self.critic_normalised(critic)?)?)
    }

    /// Adds γ·V(s_final) to the reward of every row in `cut` (steps whose
    /// episode the time limit cut; `finals` their final critic inputs, row
    /// after row), so a truncation is not mistaken for a terminal state.
    pub fn bootstrap(
        &self,
        gamma: f64,
        reward: &mut [f64],
        cut: &[usize],
        finals: &[f32],
    ) -> Result<()> {
        for (&row, v) in cut.iter().zip(self.values(finals)?) {
            reward[row] += gamma * v as f64;
        }
        Ok(())
    }

    /// GAE per segment, then the PPO update over all samples — or, with a
    /// `teacher`, cloning its actions on the same observations. The
    /// normalisations take in the samples afterwards (before, when cloning:
    /// the first rollouts' raw physical units would saturate the tanh layers
    /// the labels must be fitted through).
    pub fn learn(
        &mut self,
        cfg: &PpoConfig,
        segments: &[Segment],
        teacher: Option<&Teacher>,
        stats: &mut IterStats,
    ) -> Result<()> {
        let (mut obs, mut critic, mut z, mut logp, mut adv, mut ret) =
            (vec![], vec![], vec![], vec![], vec![], vec![]);
        for s in segments {
            let (a, r) = gae(
                &s.reward,
                &s.value,
                &s.done,
                &s.last_value,
                cfg.gamma,
                cfg.gae_lambda,
            );
            adv.extend(a);
            ret.extend(r);
            obs.extend_from_slice(&s.obs);
            critic.extend_from_slice(&s.critic);
            z.extend_from_slice(&s.z);
            logp.extend_from_slice(&s.logp);
        }
        if teacher.is_some() {
            self.take_in(&obs, &critic);
        }
        let actor_obs = self.normalised(&obs)?;
        let critic_obs = match self.critic_norm {
            Some(_) => Some(self.critic_normalised(&critic)?),
            None => None,
        };
        let samples = Samples {
            actor_obs: &actor_obs,
            critic_obs: critic_obs.as_ref().unwrap_or(&actor_obs),
            z: &z,
            logp: &logp,
            adv,
            ret,
        };
        match teacher {
            Some(t) => imitate(
                &self.net,
                &mut self.adam,
                cfg,
                &mut self.shuffle,
                &samples,
                &t.targets(segments)?,
                stats,
            ),
            None => {
                update(
                    &self.net,
                    &mut self.adam,
                    cfg,
                    &mut self.shuffle,
                    &samples,
                    stats,
                )?;
                self.take_in(&obs, &critic);
                Ok(())
            }
        }
    }

    /// Merges a rollout's inputs into the normalisations.
    fn take_in(&mut self, obs: &[f32], critic: &[f32]) {
        self.norm.update(obs);
        if let Some(n) = &mut self.critic_norm {
            n.update(critic);
        }
    }

    /// The weights, for a checkpoint.
    pub fn params(&self) -> Result<Vec<Vec<f32>>> {
        save_vars(&self.net.vars())
    }

    /// Restores weights and Adam's moments saved by [`Learner::params`] and
    /// [`Adam::state`].
    pub fn load(&mut self, params: &[Vec<f32>], adam: &AdamState) -> Result<()> {
        load_vars(&self.net.vars(), params)?;
        self.adam.load(adam)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn segment(obs: Vec<f32>, group: usize) -> Segment {
        Segment {
            obs,
            critic: Vec::new(),
            z: Vec::new(),
            logp: Vec::new(),
            value: Vec::new(),
            reward: Vec::new(),
            done: Vec::new(),
            last_value: Vec::new(),
            group,
        }
    }

    /// Each segment's rows are labelled by its own group's rule (formation
    /// 1's samples by formation 1's homing rules), in the segments' order.
    #[test]
    fn each_segment_is_labelled_by_its_groups_rule() {
        let teacher = Teacher {
            rules: vec![
                Box::new(|o: &[f32]| vec![o[0]]),
                Box::new(|o: &[f32]| vec![-o[0]]),
            ],
            obs_dim: 1,
            low: &[-10.0],
            high: &[10.0],
        };
        let segments = [segment(vec![2.0, 4.0], 0), segment(vec![2.0], 1)];
        let t: Vec<Vec<f32>> = teacher.targets(&segments).unwrap().to_vec2().unwrap();
        assert_eq!(t, [[0.6], [0.7], [0.4]]);
    }
}
