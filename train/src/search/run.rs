//! One MPRL run: both learners over the training environments, the
//! checkpoint, the export, the evaluation through the deployed path and the
//! model card.

use super::critic::CRITIC_DIM;
use super::env::{EnvRollout, EpisodeEnd, SamplerNet, SearchEnv, Shared, SharedPolicy};
use super::SearchTrainConfig;
use crate::net::AdamState;
use crate::norm::RunningNorm;
use crate::ppo::{IterStats, Learner, PpoConfig, Rule, Segment, Spread, Teacher};
use crate::report::{self, read_json, sha256_file, write_json, RunClock, RunFacts, Throughput};
use crate::{RunOptions, TrainError};
use hhma_agents::mission::{run_episode, EpisodeSpec};
use hhma_agents::planner::{HomingRules, PlannerKind};
use hhma_agents::policy::{export_onnx, Backend, MlpPolicy, Policy, PolicyFiles, Role};
use hhma_links::rng::stream;
use hhma_sim::config::{Motion, Scenario};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::sync::{Arc, Mutex, RwLock};
use std::time::Instant;

/// The `homing` rule of `role` on each of the training scenario's
/// formations (its prior is the formation's), for cloning.
fn teacher(role: Role, sc: &Scenario) -> Teacher {
    let rule = |f| -> Rule {
        let rules = HomingRules::new(sc, f);
        match role {
            Role::Estimating => Box::new(move |o| rules.estimate(o).to_vec()),
            _ => Box::new(move |o| rules.plan(o).to_vec()),
        }
    };
    Teacher {
        rules: (0..sc.formations.len()).map(rule).collect(),
        obs_dim: role.obs_dim(),
        low: role.action_low(),
        high: role.action_high(),
    }
}

/// One IPPO learner: actor on its role's observation, critic on the
/// centralised state.
struct RoleLearner {
    role: Role,
    learner: Learner,
}

/// A learner's state in a checkpoint.
#[derive(Serialize, Deserialize)]
struct LearnerState {
    params: Vec<Vec<f32>>,
    adam: AdamState,
    norm: RunningNorm,
    /// Always there (an `Option` only to mirror [`Learner::critic_norm`]).
    critic_norm: Option<RunningNorm>,
    shuffle: ChaCha8Rng,
}

impl RoleLearner {
    fn new(role: Role, cfg: &PpoConfig, seed: u64) -> candle_core::Result<Self> {
        let learner = Learner::new(
            role.obs_dim(),
            Some(CRITIC_DIM),
            role.act_dim(),
            cfg,
            &mut stream(seed, "train.search.init", role as u64),
            stream(seed, "train.search.shuffle", role as u64),
        )?;
        Ok(RoleLearner { role, learner })
    }

    fn policy(&self) -> candle_core::Result<MlpPolicy> {
        self.learner.policy(self.role)
    }

    fn sampler_net(&self) -> candle_core::Result<SamplerNet> {
        Ok(SamplerNet {
            policy: self.policy()?,
            spread: Spread::of(&self.learner.net)?,
        })
    }

    /// This role's side of every environment's rollout as one segment each
    /// (GAE runs per environment), then the update — or, given a `teacher`,
    /// the cloning of its rule.
    fn learn(
        &mut self,
        cfg: &PpoConfig,
        rolls: &[EnvRollout],
        stats: &mut IterStats,
        teacher: Option<&Teacher>,
    ) -> candle_core::Result<()> {
        let l = &self.learner;
        let segments = rolls
            .iter()
            .map(|env| {
                let side = env.side(self.role);
                let mut reward = side.reward.clone();
                l.bootstrap(cfg.gamma, &mut reward, &side.cut, &side.finals)?;
                Ok(Segment {
                    obs: side.obs.clone(),
                    critic: side.critic.clone(),
                    z: side.z.clone(),
                    logp: side.logp.clone(),
                    value: l.values(&side.critic)?,
                    reward,
                    done: env.done.clone(),
                    last_value: l.values(&side.last)?,
                    group: env.formation,
                })
            })
            .collect::<candle_core::Result<Vec<_>>>()?;
        self.learner.learn(cfg, &segments, teacher, stats)
    }

    fn state(&self) -> candle_core::Result<LearnerState> {
        let l = &self.learner;
        Ok(LearnerState {
            params: l.params()?,
            adam: l.adam.state()?,
            norm: l.norm.clone(),
            critic_norm: l.critic_norm.clone(),
            shuffle: l.shuffle.clone(),
        })
    }

    fn restore(&mut self, s: LearnerState) -> candle_core::Result<()> {
        let l = &mut self.learner;
        l.load(&s.params, &s.adam)?;
        l.norm = s.norm;
        l.critic_norm = s.critic_norm;
        l.shuffle = s.shuffle;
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

/// The episodes' figures of an iteration into both learners' stats.
fn episode_stats(s: &mut SearchIterStats, ends: &[EpisodeEnd]) {
    let n = ends.len() as f64;
    let mean =
        |f: &dyn Fn(&EpisodeEnd) -> f64| (n > 0.0).then(|| ends.iter().map(f).sum::<f64>() / n);
    let wins: Vec<f64> = ends.iter().filter(|e| e.success).map(|e| e.time).collect();
    s.mean_search_time = (!wins.is_empty()).then(|| wins.iter().sum::<f64>() / wins.len() as f64);
    for (st, ret) in [
        (&mut s.estimating, mean(&|e| e.return_e)),
        (&mut s.planning, mean(&|e| e.return_p)),
    ] {
        st.episodes = ends.len() as u64;
        st.mean_return = ret;
        st.success_rate = mean(&|e| f64::from(u8::from(e.success)));
        st.mean_len = mean(&|e| e.time);
    }
}

/// Trains π^E and π^P on `sc` (every formation's USV a sample of the same
/// two policies) and writes the run into
/// `opts.out_dir`: `estimating.onnx`, `planning.onnx`, `card.json`,
/// `card.md`, `curves.csv`, `curves.png`, `checkpoint.json`.
pub fn train(
    sc: &Scenario,
    cfg: &SearchTrainConfig,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&SearchIterStats),
) -> Result<SearchReport, TrainError> {
    let mut eval_sc = sc.clone();
    eval_sc.mission.motion = Motion::Kinematic;
    let mut sc = eval_sc.clone();
    sc.mission.max_time = cfg.episode_time;
    let out = &opts.out_dir;
    let mut clock = RunClock::start(out)?;
    let mut est = RoleLearner::new(Role::Estimating, &cfg.ppo, cfg.seed)?;
    let mut plan = RoleLearner::new(Role::Planning, &cfg.ppo, cfg.seed)?;
    let (mut history, mut steps, episodes) = match &opts.resume {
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
            clock.prior_secs = ck.wall_secs;
            (ck.history, ck.steps, ck.episodes)
        }
        None => (Vec::new(), 0, vec![0; cfg.ppo.n_envs]),
    };
    let net_e = Arc::new(RwLock::new(est.sampler_net()?));
    let net_p = Arc::new(RwLock::new(plan.sampler_net()?));
    let sh = Shared {
        sc: &sc,
        cfg,
        net_e: &net_e,
        net_p: &net_p,
    };
    let mut envs: Vec<SearchEnv> = (0..cfg.ppo.n_envs as u64)
        .map(|e| {
            let p = Policy::load(&cfg.moving_policy, Role::Moving, Backend::Auto)?;
            let moving = SharedPolicy(Arc::new(Mutex::new(p)));
            Ok(SearchEnv::new(e, episodes[e as usize], moving, &sh))
        })
        .collect::<Result<_, TrainError>>()?;
    let save = |est: &RoleLearner,
                plan: &RoleLearner,
                envs: &[SearchEnv],
                steps,
                history: &[SearchIterStats]| {
        write_json(
            &out.join(CHECKPOINT_FILE),
            &RunCheckpoint {
                config: cfg.clone(),
                estimating: est.state()?,
                planning: plan.state()?,
                episodes: envs.iter().map(|e| e.episode + 1).collect(),
                steps,
                history: history.to_vec(),
                wall_secs: clock.wall_secs(),
            },
        )
    };
    let buffer = cfg.ppo.buffer() as u64;
    let (teach_e, teach_p) = (teacher(Role::Estimating, &sc), teacher(Role::Planning, &sc));
    while steps < cfg.total_steps {
        let cloning = steps < cfg.clone_steps;
        let lr = if cloning {
            cfg.clone_lr
        } else {
            cfg.ppo
                .learning_rate(steps, cfg.clone_steps, cfg.total_steps)
        };
        est.learner.adam.lr = lr;
        plan.learner.adam.lr = lr;
        let t0 = Instant::now();
        let lanes: Vec<Vec<EnvRollout>> = envs
            .par_iter_mut()
            .map(|env| env.collect(cfg.ppo.rollout_len, &sh))
            .collect::<Result<_, _>>()?;
        let rolls: Vec<EnvRollout> = lanes.into_iter().flatten().collect();
        let rollout_secs = t0.elapsed().as_secs_f64();
        let mut s = SearchIterStats {
            cloning,
            ..Default::default()
        };
        let t1 = Instant::now();
        let (te, tp) = (cloning.then_some(&teach_e), cloning.then_some(&teach_p));
        est.learn(&cfg.ppo, &rolls, &mut s.estimating, te)?;
        plan.learn(&cfg.ppo, &rolls, &mut s.planning, tp)?;
        *net_e.write().map_err(config_error)? = est.sampler_net()?;
        *net_p.write().map_err(config_error)? = plan.sampler_net()?;
        let update_secs = t1.elapsed().as_secs_f64();
        steps += buffer;
        let ends: Vec<EpisodeEnd> = rolls.iter().flat_map(|r| r.ends.iter().copied()).collect();
        episode_stats(&mut s, &ends);
        let iteration = history.len() as u64 + 1;
        for st in [&mut s.estimating, &mut s.planning] {
            st.iteration = iteration;
            st.steps = steps;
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
    let wall_secs = clock.wall_secs();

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
    let throughput = Throughput {
        iterations: history.len() as u64,
        rollout_steps: buffer as f64,
        // Two learners, each with a sample per formation and tick.
        update_samples: (2 * sc.formations.len() as u64 * buffer * cfg.ppo.epochs as u64) as f64,
        rollout_secs: sum(|h| h.estimating.rollout_secs),
        update_secs: sum(|h| h.estimating.update_secs),
    };
    let rep = SearchReport {
        run: clock.facts(opts, steps, wall_secs, throughput),
        config: cfg.clone(),
        eval,
        onnx_sha256: [
            (ESTIMATING_FILE.into(), sha256_file(&files.estimating)?),
            (PLANNING_FILE.into(), sha256_file(&files.planning)?),
        ],
        moving_policy_sha256: sha256_file(&cfg.moving_policy)?,
    };
    let curve = |f: fn(&SearchIterStats) -> Option<f64>| {
        report::points(&history, |h| (h.estimating.steps, f(h)))
    };
    let title = if cfg.clone_steps > 0 {
        "estimating π^E and planning π^P (cloning the homing rules, then MPRL/IPPO)"
    } else {
        "estimating π^E and planning π^P (MPRL/IPPO from scratch)"
    };
    report::write_record(
        out,
        &rep,
        &card_md(&rep),
        &curves_csv(&history),
        title,
        &[
            ("π^E episode return", curve(|h| h.estimating.mean_return)),
            ("π^P episode return", curve(|h| h.planning.mean_return)),
            (
                "success rate, last 100 episodes",
                rolling_success(&history, SUCCESS_WINDOW),
            ),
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

/// Episodes the plotted success rate is a mean over. One or two episodes end
/// in a 640-step rollout, so a rate per iteration only flickers between 0,
/// ½ and 1 and hides the trend.
const SUCCESS_WINDOW: u64 = 100;

/// The success rate over the last `window` (or more: whole iterations)
/// episodes that ended, at each iteration where one ended.
fn rolling_success(history: &[SearchIterStats], window: u64) -> Vec<(f64, f64)> {
    let mut kept: VecDeque<(u64, f64)> = VecDeque::new();
    let (mut episodes, mut wins) = (0u64, 0.0);
    let mut points = Vec::new();
    for e in history.iter().map(|h| &h.estimating) {
        let Some(rate) = e.success_rate.filter(|_| e.episodes > 0) else {
            continue;
        };
        let won = rate * e.episodes as f64;
        kept.push_back((e.episodes, won));
        (episodes, wins) = (episodes + e.episodes, wins + won);
        while let Some(&(n, w)) = kept.front() {
            if episodes - n < window {
                break;
            }
            kept.pop_front();
            (episodes, wins) = (episodes - n, wins - w);
        }
        points.push((e.steps as f64, wins / episodes as f64));
    }
    points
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

#[cfg(test)]
mod tests {
    use super::*;

    fn iteration(steps: u64, episodes: u64, success_rate: Option<f64>) -> SearchIterStats {
        SearchIterStats {
            estimating: IterStats {
                steps,
                episodes,
                success_rate,
                ..IterStats::default()
            },
            ..SearchIterStats::default()
        }
    }

    /// The plotted rate is over the last whole iterations holding at least
    /// the window's episodes; iterations where none ended draw no point.
    #[test]
    fn rolling_success_averages_over_the_last_episodes() {
        let history = [
            iteration(10, 2, Some(1.0)),
            iteration(20, 0, None),
            iteration(30, 2, Some(0.0)),
            iteration(40, 1, Some(1.0)),
            iteration(50, 3, Some(0.0)),
        ];
        let pts = rolling_success(&history, 3);
        let expect = [(10.0, 1.0), (30.0, 0.5), (40.0, 1.0 / 3.0), (50.0, 0.0)];
        assert_eq!(pts.len(), expect.len(), "{pts:?}");
        for (p, e) in pts.iter().zip(expect) {
            assert_eq!(p.0, e.0);
            assert!((p.1 - e.1).abs() < 1e-12, "{pts:?}");
        }
    }
}
