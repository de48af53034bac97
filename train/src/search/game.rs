//! The search task played one decision at a time, for a learner outside this
//! crate (the Python `hhma.SearchEnv`): the deployed mission loop — every USV
//! computer with the `rl` planner, every UUV on π^M from its ONNX file — whose
//! π^E and π^P actions come from the caller.
//!
//! [`Mission::step`] asks its planners' actors synchronously, in the tick's
//! order (formation by formation: π^E, the blend of Eq. 11, π^P). So the
//! mission runs on a thread of its own and each of its actors hands its
//! observation over and waits for the caller's answer: the caller sees the
//! same decisions, in the same order, with the same observations as the agents
//! would, and a seed gives the episode `hhma episode --planner rl --seed` runs
//! when the caller answers as the shipped policies do.
//!
//! Rewards are the trainer's ([`Scorer`], per formation), the critic state its
//! [`CriticState`] (per formation, in the formation's frame).

use super::critic::CriticState;
use super::rewards::Scorer;
use super::SearchRewards;
use crate::TrainError;
use hhma_agents::actor::Actor;
use hhma_agents::mission::{uuv_controller, Crew, EpisodeResult, Mission};
use hhma_agents::planner::{PlannerKind, RlPlanner};
use hhma_agents::policy::{PolicyFiles, Role};
use hhma_sim::config::Scenario;
use hhma_sim::world::UUVS_PER_FORMATION;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// One decision the mission waits for.
#[derive(Clone, Debug)]
pub struct Turn {
    pub role: Role,
    pub formation: usize,
    /// The policy's observation (`role.obs_dim()` floats), as the USV built it.
    pub obs: Vec<f32>,
    /// The centralised critic's input for this decision ([`super::CRITIC_DIM`]).
    pub state: Vec<f32>,
}

/// What answering a turn led to, up to the next turn.
#[derive(Debug, Default)]
pub struct Answered {
    /// The rewards (r^E, r^P) of each formation, when the answer completed a
    /// tick; the last tick of a successful episode includes `found_bonus`.
    pub rewards: Option<Vec<(f64, f64)>>,
    /// The episode's outcome, when it ended (then there is no next turn).
    pub end: Option<EpisodeResult>,
}

/// What the mission thread tells the caller.
enum Event {
    Turn(Turn),
    Tick(Vec<(f64, f64)>),
    End(Option<Vec<(f64, f64)>>, Box<EpisodeResult>),
}

/// Shared by the mission thread and its actors.
struct Link {
    events: Sender<Event>,
    answers: Mutex<Receiver<Vec<f32>>>,
    /// Each formation's critic state before this tick's π^E acted.
    before: Mutex<Vec<CriticState>>,
    /// The rewards of the tick just stepped, sent with the next tick's first
    /// turn (or with the end, once the next sense has said whether it was won).
    pending: Mutex<Option<Vec<(f64, f64)>>>,
    /// The caller is gone: stop after the tick in progress.
    closed: AtomicBool,
}

/// One of the planners' two actors in one formation: hands the decision to
/// the caller and returns its answer.
struct Asker {
    role: Role,
    formation: usize,
    link: Arc<Link>,
}

impl Asker {
    fn state(&self, obs: &[f32]) -> Result<Vec<f32>, String> {
        let before = self.link.before.lock().map_err(|e| e.to_string())?;
        let base = &before[self.formation];
        Ok(match self.role {
            Role::Planning => {
                // π^P's critic sees the blended estimate O^E(t), which its
                // observation ends with (formation frame).
                let e = &obs[obs.len() - 4..];
                base.with_local_estimate([e[0], e[1], e[2], e[3]])
            }
            _ => base.clone(),
        }
        .as_slice()
        .to_vec())
    }
}

impl Actor for Asker {
    fn act(&mut self, obs: &[f32]) -> Result<Vec<f32>, String> {
        const CLOSED: &str = "the environment was closed";
        if self.role == Role::Estimating && self.formation == 0 {
            let done = self.link.pending.lock().map_err(|e| e.to_string())?.take();
            if let Some(rewards) = done {
                self.link
                    .events
                    .send(Event::Tick(rewards))
                    .map_err(|_| CLOSED.to_string())?;
            }
        }
        let turn = Turn {
            role: self.role,
            formation: self.formation,
            obs: obs.to_vec(),
            state: self.state(obs)?,
        };
        self.link
            .events
            .send(Event::Turn(turn))
            .map_err(|_| CLOSED.to_string())?;
        let answers = self.link.answers.lock().map_err(|e| e.to_string())?;
        answers.recv().map_err(|_| CLOSED.to_string())
    }
}

/// An episode of the search task waiting for its caller's decisions.
pub struct SearchGame {
    answers: Option<Sender<Vec<f32>>>,
    events: Receiver<Event>,
    turn: Option<Turn>,
    link: Arc<Link>,
    thread: Option<JoinHandle<()>>,
}

impl SearchGame {
    /// Episode `seed` of `sc` (the world `hhma episode --planner rl --seed
    /// seed` runs), its UUVs driven as `policies.moving` says, scored by
    /// `rewards`; returns once the first decision is waiting.
    ///
    /// # Errors
    /// The moving policy does not load.
    pub fn start(
        sc: &Scenario,
        policies: &PolicyFiles,
        rewards: &SearchRewards,
        seed: u64,
    ) -> Result<Self, TrainError> {
        let controllers = (0..sc.formations.len() * UUVS_PER_FORMATION)
            .map(|_| uuv_controller(sc, policies))
            .collect::<Result<Vec<_>, _>>()?;
        let (answer_tx, answer_rx) = channel();
        let (event_tx, event_rx) = channel();
        let link = Arc::new(Link {
            events: event_tx,
            answers: Mutex::new(answer_rx),
            before: Mutex::new(Vec::new()),
            pending: Mutex::new(None),
            closed: AtomicBool::new(false),
        });
        let asker = |role, formation| -> Box<dyn Actor> {
            Box::new(Asker {
                role,
                formation,
                link: link.clone(),
            })
        };
        let planners = (0..sc.formations.len())
            .map(|f| {
                Box::new(RlPlanner::for_formation(
                    asker(Role::Estimating, f),
                    asker(Role::Planning, f),
                    sc,
                    f,
                )) as Box<dyn hhma_agents::planner::Planner>
            })
            .collect();
        let kind = PlannerKind::Rl;
        let crew = Crew {
            planner: kind.name().into(),
            starts: kind.starts(sc),
            oracle: kind.needs_oracle(),
            planners,
            controllers,
        };
        let mission = Mission::new(sc, seed, crew, false);
        let scorers = (0..sc.formations.len())
            .map(|f| Scorer::new(sc, f))
            .collect();
        let (sc, rewards, shared) = (sc.clone(), rewards.clone(), link.clone());
        let thread = std::thread::Builder::new()
            .name("hhma-search-game".into())
            .spawn(move || play(mission, &sc, &rewards, scorers, &shared))
            .map_err(|e| TrainError::Rollout(format!("cannot start the mission thread: {e}")))?;
        let mut game = SearchGame {
            answers: Some(answer_tx),
            events: event_rx,
            turn: None,
            link,
            thread: Some(thread),
        };
        let first = game.receive()?;
        debug_assert!(first.rewards.is_none());
        Ok(game)
    }

    /// The decision the mission waits for; `None` once the episode is over.
    pub fn turn(&self) -> Option<&Turn> {
        self.turn.as_ref()
    }

    /// Answers the waiting decision with `action` (the policy's output; the
    /// planner's guard replaces a refused one by its safe default, as on the
    /// vehicles) and runs the mission up to the next one.
    ///
    /// # Errors
    /// No decision is waiting (the episode is over), or the mission thread
    /// failed.
    pub fn answer(&mut self, action: Vec<f32>) -> Result<Answered, TrainError> {
        self.send(action)?;
        self.receive()
    }

    /// The first half of [`SearchGame::answer`]: hands `action` to the
    /// mission thread, which runs on while the caller answers other games;
    /// [`SearchGame::receive`] then waits for what it led to.
    ///
    /// # Errors
    /// As [`SearchGame::answer`].
    pub fn send(&mut self, action: Vec<f32>) -> Result<(), TrainError> {
        if self.turn.take().is_none() {
            return Err(TrainError::Rollout(
                "the episode is over: reset it before acting".into(),
            ));
        }
        match self.answers.as_ref().map(|tx| tx.send(action)) {
            Some(Ok(())) => Ok(()),
            _ => Err(self.failed()),
        }
    }

    /// The second half of [`SearchGame::answer`]: reads the mission
    /// thread's events up to the next decision or the end.
    ///
    /// # Errors
    /// The mission thread failed.
    pub fn receive(&mut self) -> Result<Answered, TrainError> {
        let mut out = Answered::default();
        loop {
            match self.events.recv() {
                Ok(Event::Tick(r)) => out.rewards = Some(r),
                Ok(Event::Turn(t)) => {
                    self.turn = Some(t);
                    return Ok(out);
                }
                Ok(Event::End(r, result)) => {
                    out.rewards = r;
                    out.end = Some(*result);
                    return Ok(out);
                }
                Err(_) => return Err(self.failed()),
            }
        }
    }

    /// Why the mission thread stopped talking.
    fn failed(&mut self) -> TrainError {
        let why = match self.thread.take().map(JoinHandle::join) {
            Some(Err(panic)) => panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "it panicked".into()),
            _ => "it stopped".into(),
        };
        TrainError::Rollout(format!("the mission thread failed: {why}"))
    }
}

impl Drop for SearchGame {
    /// Stops the mission thread: the flag ends its loop after the tick in
    /// progress, and the closed answer channel fails any decision it waits
    /// for (the planner then falls back, and the tick completes).
    fn drop(&mut self) {
        self.link.closed.store(true, Ordering::Relaxed);
        self.answers = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The mission thread: ticks until the episode ends or the caller is gone,
/// scoring each tick after it and leaving the score for the next turn.
fn play(
    mut mission: Mission,
    sc: &Scenario,
    rewards: &SearchRewards,
    mut scorers: Vec<Scorer>,
    link: &Link,
) {
    let formations = sc.formations.len();
    while !link.closed.load(Ordering::Relaxed) {
        let before = (0..formations)
            .map(|f| CriticState::of(mission.world(), f, mission.usv(f).estimate()))
            .collect();
        if let Ok(mut slot) = link.before.lock() {
            *slot = before;
        }
        if !mission.step() {
            let won = mission.world().found().is_some();
            let last = link.pending.lock().ok().and_then(|mut p| p.take());
            let last = last.map(|mut r| {
                if won {
                    let b = rewards.found_bonus;
                    r.iter_mut().for_each(|(e, p)| (*e, *p) = (*e + b, *p + b));
                }
                r
            });
            let _ = link
                .events
                .send(Event::End(last, Box::new(mission.finish())));
            return;
        }
        let snap = mission.world().snapshot();
        let scores = scorers
            .iter_mut()
            .enumerate()
            .map(|(f, s)| s.tick(rewards, &sc.sonar, &snap, mission.usv(f).estimate()))
            .collect();
        match link.pending.lock() {
            Ok(mut p) => *p = Some(scores),
            Err(_) => return,
        }
    }
}
