//! One MPRL training environment: a mission whose `rl` planner acts with the
//! learners' sampling networks and whose UUVs run π^M on ONNX Runtime, and
//! the rollout it collects for both learners.

use super::critic::CriticState;
use super::rewards::Scorer;
use super::SearchTrainConfig;
use crate::ppo::{Draw, Spread};
use crate::TrainError;
use hhma_agents::actor::Actor;
use hhma_agents::mission::{moving_controller, Crew, Mission};
use hhma_agents::planner::{Planner, RlPlanner};
use hhma_agents::policy::{frame_origin, MlpPolicy, Policy, Role};
use hhma_links::rng::stream;
use hhma_sim::config::Scenario;
use hhma_sim::world::{Starts, UUVS_PER_FORMATION};
use rand::{Rng, RngCore};
use rand_chacha::ChaCha8Rng;
use std::borrow::Cow;
use std::sync::{Arc, Mutex, RwLock};

/// A sampling network shared by every environment's sampler for one role:
/// the learner's current actor (as its exported form) and σ.
pub(crate) struct SamplerNet {
    pub policy: MlpPolicy,
    pub spread: Spread,
}

/// What a sampler did when it acted: its observation and its draw.
struct Record {
    obs: Vec<f32>,
    draw: Draw,
}

/// Where a sampler leaves its records for the rollout: the mission's planner
/// owns the sampler as an [`Actor`] that answers only the action, so this is
/// the way back to the trainer.
#[derive(Clone, Default)]
struct RecordSlot(Arc<Mutex<Vec<Record>>>);

impl RecordSlot {
    fn put(&self, rec: Record) -> Result<(), String> {
        self.0.lock().map_err(|e| e.to_string())?.push(rec);
        Ok(())
    }

    /// The one record of the tick just stepped: the `rl` planner consults
    /// each sampler exactly once per tick, so anything else is a bug.
    fn take(&self, role: Role) -> Result<Record, TrainError> {
        let mut slot = self
            .0
            .lock()
            .map_err(|e| TrainError::Rollout(e.to_string()))?;
        let recs = std::mem::take(&mut *slot);
        let n = recs.len();
        match <[Record; 1]>::try_from(recs) {
            Ok([rec]) => Ok(rec),
            Err(_) => Err(TrainError::Rollout(format!(
                "the {role} sampler acted {n} times in one tick, not once"
            ))),
        }
    }
}

/// The training actor of one role in one environment: Gaussian around the
/// learner's actor, squashed like the export, recording what it did.
struct Sampler {
    net: Arc<RwLock<SamplerNet>>,
    noise: ChaCha8Rng,
    slot: RecordSlot,
}

impl Actor for Sampler {
    fn act(&mut self, obs: &[f32]) -> Result<Vec<f32>, String> {
        let net = self.net.read().map_err(|e| e.to_string())?;
        let mu = net.policy.pre_squash(obs);
        let (low, high) = (&net.policy.action_low, &net.policy.action_high);
        let draw = net.spread.draw(&mu, low, high, &mut self.noise);
        let action = draw.action.clone();
        self.slot.put(Record {
            obs: obs.to_vec(),
            draw,
        })?;
        Ok(action)
    }
}

/// One ONNX Runtime session of π^M shared by an environment's three UUVs
/// (they act one after another on the environment's thread).
#[derive(Clone)]
pub(crate) struct SharedPolicy(pub Arc<Mutex<Policy>>);

impl Actor for SharedPolicy {
    fn act(&mut self, obs: &[f32]) -> Result<Vec<f32>, String> {
        let mut p = self.0.lock().map_err(|e| e.to_string())?;
        p.act(obs)
    }
}

/// One role's side of one environment's rollout.
#[derive(Default)]
pub(crate) struct Side {
    pub obs: Vec<f32>,
    pub z: Vec<f32>,
    pub logp: Vec<f32>,
    pub critic: Vec<f32>,
    pub reward: Vec<f64>,
    /// Rows whose episode the time limit cut, and their final critic states.
    pub cut: Vec<usize>,
    pub finals: Vec<f32>,
    /// The critic state after the rollout's last step.
    pub last: Vec<f32>,
}

impl Side {
    fn push(&mut self, rec: Record, critic: &CriticState, reward: f64) {
        self.obs.extend(rec.obs);
        self.z.extend(rec.draw.z);
        self.logp.push(rec.draw.logp);
        self.critic.extend_from_slice(critic.as_slice());
        self.reward.push(reward);
    }

    fn cut(&mut self, row: usize, final_state: &CriticState) {
        self.cut.push(row);
        self.finals.extend_from_slice(final_state.as_slice());
    }
}

/// A finished training episode's figures.
#[derive(Clone, Copy)]
pub(crate) struct EpisodeEnd {
    pub return_e: f64,
    pub return_p: f64,
    pub success: bool,
    pub time: f64,
}

/// The name of a per-formation stream: formation 0 keeps the name it had
/// when MPRL trained one formation, so those runs draw what they drew.
fn lane_stream(base: &str, f: usize) -> Cow<'_, str> {
    if f == 0 {
        Cow::Borrowed(base)
    } else {
        Cow::Owned(format!("{base}.f{f}"))
    }
}

/// The random O^E(0), r^E(0) of formation `f` in episode `key` when the run
/// asks for one (earth frame, for the formation whose frame starts at
/// `origin`): uniform over π^E's action bounds, from its own stream so every
/// other draw stays in place.
fn initial_estimate(
    cfg: &SearchTrainConfig,
    key: u64,
    f: usize,
    origin: [f64; 2],
) -> Option<[f64; 4]> {
    if !cfg.random_initial_estimate {
        return None;
    }
    let mut rng = stream(
        cfg.seed,
        &lane_stream("train.search.initial-estimate", f),
        key,
    );
    let (low, high) = (
        Role::Estimating.action_low(),
        Role::Estimating.action_high(),
    );
    let [x, y, z, r]: [f64; 4] =
        std::array::from_fn(|k| rng.random_range(f64::from(low[k])..=f64::from(high[k])));
    Some([x + origin[0], y + origin[1], z, r])
}

/// One formation's rollout in one environment (a lane: GAE runs per lane):
/// both sides, the done flags, and — in formation 0's lane only, since an
/// episode ends for every formation at once — its episodes.
#[derive(Default)]
pub(crate) struct EnvRollout {
    pub e: Side,
    pub p: Side,
    pub done: Vec<bool>,
    pub ends: Vec<EpisodeEnd>,
    /// The formation whose USV made these samples.
    pub formation: usize,
}

impl EnvRollout {
    /// The side of `role` (estimating or planning).
    pub fn side(&self, role: Role) -> &Side {
        if role == Role::Estimating {
            &self.e
        } else {
            &self.p
        }
    }
}

/// What every environment shares.
pub(crate) struct Shared<'a> {
    pub sc: &'a Scenario,
    pub cfg: &'a SearchTrainConfig,
    pub net_e: &'a Arc<RwLock<SamplerNet>>,
    pub net_p: &'a Arc<RwLock<SamplerNet>>,
}

/// One formation's learning side in an environment: where its samplers
/// leave their records, its reward scorer and its running returns.
struct Lane {
    slot_e: RecordSlot,
    slot_p: RecordSlot,
    scorer: Scorer,
    ret: (f64, f64),
}

/// One training environment: a mission with sampling actors in every
/// formation's `rl` planner (the learners' shared networks) and π^M on ONNX
/// Runtime in its UUVs.
pub(crate) struct SearchEnv {
    index: u64,
    /// The running episode's number.
    pub episode: u64,
    mission: Mission,
    moving: SharedPolicy,
    lanes: Vec<Lane>,
}

impl SearchEnv {
    pub fn new(index: u64, episode: u64, moving: SharedPolicy, sh: &Shared) -> Self {
        let lanes: Vec<Lane> = (0..sh.sc.formations.len())
            .map(|f| Lane {
                slot_e: RecordSlot::default(),
                slot_p: RecordSlot::default(),
                scorer: Scorer::new(sh.sc, f),
                ret: (0.0, 0.0),
            })
            .collect();
        let mission = Self::mission(index, episode, &moving, &lanes, sh);
        SearchEnv {
            index,
            episode,
            mission,
            moving,
            lanes,
        }
    }

    /// Episode `episode` of environment `index`: its own world seed and noise
    /// streams, so a run is reproducible whatever thread steps it.
    fn mission(
        index: u64,
        episode: u64,
        moving: &SharedPolicy,
        lanes: &[Lane],
        sh: &Shared,
    ) -> Mission {
        let cfg = sh.cfg;
        let key = index << 32 | episode;
        let sampler = |net: &Arc<RwLock<SamplerNet>>, slot: &RecordSlot, name: &str, f| {
            Box::new(Sampler {
                net: net.clone(),
                noise: stream(cfg.seed, &lane_stream(name, f), key),
                slot: slot.clone(),
            })
        };
        let formations = &sh.sc.formations;
        let planners = lanes
            .iter()
            .enumerate()
            .map(|(f, lane)| {
                Box::new(RlPlanner::for_formation(
                    sampler(sh.net_e, &lane.slot_e, "train.search.noise.estimating", f),
                    sampler(sh.net_p, &lane.slot_p, "train.search.noise.planning", f),
                    sh.sc,
                    f,
                )) as Box<dyn Planner>
            })
            .collect();
        let controllers = (0..formations.len() * UUVS_PER_FORMATION)
            .map(|_| Some(moving_controller(sh.sc, Box::new(moving.clone()))))
            .collect();
        let crew = Crew {
            planner: "rl".into(),
            starts: Starts::Random,
            oracle: false,
            planners,
            controllers,
        };
        let world_seed = stream(cfg.seed, "train.search.episode", key).next_u64();
        let mut mission = Mission::new(sh.sc, world_seed, crew, false);
        for f in 0..formations.len() {
            if let Some(e) = initial_estimate(cfg, key, f, frame_origin(sh.sc, f)) {
                mission.usv_mut(f).set_estimate(e);
            }
        }
        mission
    }

    /// Each formation's critic state now.
    fn states(&self) -> Vec<CriticState> {
        (0..self.lanes.len())
            .map(|f| CriticState::of(self.mission.world(), f, self.mission.usv(f).estimate()))
            .collect()
    }

    /// Steps until `len` samples are collected: one lane per formation.
    pub fn collect(&mut self, len: usize, sh: &Shared) -> Result<Vec<EnvRollout>, TrainError> {
        let mut rolls: Vec<EnvRollout> = (0..self.lanes.len())
            .map(|formation| EnvRollout {
                formation,
                ..EnvRollout::default()
            })
            .collect();
        while rolls[0].done.len() < len {
            let before = self.states();
            if !self.mission.step() {
                self.end_episode(&mut rolls, &before, sh);
                continue;
            }
            let snap = self.mission.world().snapshot();
            for (f, (lane, r)) in self.lanes.iter_mut().zip(&mut rolls).enumerate() {
                let rec_e = lane.slot_e.take(Role::Estimating)?;
                let rec_p = lane.slot_p.take(Role::Planning)?;
                let estimate = self.mission.usv(f).estimate();
                let (r_e, r_p) = lane
                    .scorer
                    .tick(&sh.cfg.rewards, &sh.sc.sonar, &snap, estimate);
                r.e.push(rec_e, &before[f], r_e);
                r.p.push(rec_p, &before[f].with_estimate(estimate), r_p);
                r.done.push(false);
                lane.ret.0 += r_e;
                lane.ret.1 += r_p;
            }
        }
        // π^P's bootstrap state keeps O^E(t) too: O^E(t+1) is not known
        // before π^E acts at t+1.
        for (r, last) in rolls.iter_mut().zip(self.states()) {
            r.e.last = last.as_slice().to_vec();
            r.p.last = last.as_slice().to_vec();
        }
        Ok(rolls)
    }

    /// Closes the running episode in every lane (success: terminal with the
    /// bonus for every formation; time limit: truncated, bootstrapped from
    /// `finals`) and starts the next. The episode's returns are the mean of
    /// the formations'.
    fn end_episode(&mut self, rolls: &mut [EnvRollout], finals: &[CriticState], sh: &Shared) {
        let found = self.mission.world().found();
        let b = sh.cfg.rewards.found_bonus;
        for (f, (lane, r)) in self.lanes.iter_mut().zip(rolls.iter_mut()).enumerate() {
            let Some(last) = r.done.len().checked_sub(1) else {
                continue;
            };
            r.done[last] = true;
            if found.is_some() {
                r.e.reward[last] += b;
                r.p.reward[last] += b;
                lane.ret.0 += b;
                lane.ret.1 += b;
            } else {
                let est = self.mission.usv(f).estimate();
                r.e.cut(last, &finals[f]);
                r.p.cut(last, &finals[f].with_estimate(est));
            }
        }
        let n = self.lanes.len() as f64;
        rolls[0].ends.push(EpisodeEnd {
            return_e: self.lanes.iter().map(|l| l.ret.0).sum::<f64>() / n,
            return_p: self.lanes.iter().map(|l| l.ret.1).sum::<f64>() / n,
            success: found.is_some(),
            time: found.map_or(self.mission.world().time(), |f| f.time),
        });
        for lane in &mut self.lanes {
            lane.ret = (0.0, 0.0);
            lane.scorer.reset();
        }
        self.episode += 1;
        self.mission = Self::mission(self.index, self.episode, &self.moving, &self.lanes, sh);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::moving::Preset;

    #[test]
    fn the_paper_preset_draws_each_episodes_first_estimate_within_the_bounds() {
        let default = SearchTrainConfig::preset(Preset::Default);
        assert_eq!(
            initial_estimate(&default, 7, 0, [0.0, 0.0]),
            None,
            "the prior"
        );
        let paper = SearchTrainConfig::preset(Preset::Paper);
        let (low, high) = (
            Role::Estimating.action_low(),
            Role::Estimating.action_high(),
        );
        let draws: Vec<[f64; 4]> = (0..200)
            .map(|key| initial_estimate(&paper, key, 0, [200.0, 0.0]).unwrap())
            .collect();
        for e in &draws {
            let local = [e[0] - 200.0, e[1], e[2], e[3]];
            for k in 0..4 {
                let (lo, hi) = (f64::from(low[k]), f64::from(high[k]));
                assert!((lo..=hi).contains(&local[k]), "{e:?} field {k}");
            }
        }
        // Spread over the bounds, not one point: each field's draws span
        // more than half its range.
        for k in 0..4 {
            let (min, max) = draws
                .iter()
                .fold((f64::MAX, f64::MIN), |(a, b), e| (a.min(e[k]), b.max(e[k])));
            assert!(max - min > 0.5 * f64::from(high[k] - low[k]), "field {k}");
        }
        assert_eq!(
            initial_estimate(&paper, 3, 0, [0.0; 2]),
            initial_estimate(&paper, 3, 0, [0.0; 2])
        );
    }

    #[test]
    fn a_tick_without_exactly_one_record_is_an_error() {
        let rec = || Record {
            obs: vec![1.0],
            draw: Draw {
                action: vec![0.5],
                z: vec![0.1],
                logp: -1.0,
            },
        };
        let slot = RecordSlot::default();
        assert!(slot.take(Role::Planning).is_err(), "missing");
        slot.put(rec()).unwrap();
        assert_eq!(slot.take(Role::Planning).unwrap().obs, [1.0]);
        slot.put(rec()).unwrap();
        slot.put(rec()).unwrap();
        assert!(slot.take(Role::Planning).is_err(), "two");
        assert!(slot.take(Role::Planning).is_err(), "drained");
    }
}
