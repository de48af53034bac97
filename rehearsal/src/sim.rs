//! The sim node's protocol as a state machine without IO
//! (docs/architecture.md#the-rehearsal-over-zenoh), in the manner of
//! quinn-proto: the shell hands it every received sample and liveliness change
//! with the time it arrived ([`SimCore::handle`]), wakes it at the instant it
//! asks for ([`SimCore::poll_timeout`], [`SimCore::handle_timeout`]), and
//! publishes what it yields ([`SimCore::poll_transmit`], [`SimCore::poll_line`]).
//!
//! Per episode the core owns an [`Ocean`] and drives it exactly as the
//! in-process loop does, with the vehicle computers in other processes:
//!
//! 1. sense; deliver the frames due now: each on its receiver's `rx` key
//!    ([`RxTag`]), then every vehicle's sensors ([`SensorsTag`]: in lockstep,
//!    how many frames to expect);
//! 2. collect each bound vehicle's actuators and transmitted frames for the
//!    tick (the actuators carry `frames_sent`, so the core knows when a vehicle
//!    is complete without leaning on ordering across keys);
//! 3. lockstep: when every expected vehicle is complete, or the tick timeout
//!    expires, submit the frames in vehicle and frame order, apply the commands
//!    and advance; real time: advance on the wall clock, publishing frames at
//!    their emulated arrival instants.
//!
//! A vehicle that misses a tick keeps its last command for up to
//! `hold_after` ticks, then holds. Every input is checked against the
//! scenario before it touches the world ([`crate::intake`]); whatever fails is
//! counted by cause ([`DropLog`]), never fatal.

use crate::drops::{Cause, DropLog};
use crate::intake::{self, Frame, FromVehicle};
use crate::lines::{ClockMode, RealtimeStats, SimEpisode, SimLine, Status};
use crate::tags::{self, EpisodeTag, Hello, RxTag, SensorsTag, Verdict, Welcome};
use crate::Input;
use hhma_agents::mission::{Delivered, EpisodeSpec, Ocean};
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::PolicyFiles;
use hhma_agents::tap::Tap;
use hhma_links::msg::{Actuators, Command};
use hhma_links::stats::quantile;
use hhma_links::wire;
use hhma_links::{Key, Run, VehicleId};
use hhma_sim::config::Scenario;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::time::{Duration, Instant};

/// Frames one vehicle may send in one tick (a USV sends at most four: three
/// MTP commands and its summary); more are dropped as an overflow.
pub const MAX_FRAMES_PER_TICK: u32 = 16;

/// What the sim runs, resolved and checked by its caller.
#[derive(Clone, Debug)]
pub struct SimConfig {
    pub scenario: Scenario,
    pub planner: PlannerKind,
    /// Episode `i` runs seed `first_seed + i`.
    pub first_seed: u64,
    pub episodes: u32,
    pub clock: ClockMode,
    /// Real time: simulated seconds per wall second.
    pub speed: f64,
    /// Lockstep: how long a tick waits for a vehicle.
    pub tick_timeout: Duration,
    /// How long the first tick waits for every vehicle to be bound.
    pub wait_agents: Duration,
    /// Between status lines; zero for none.
    pub status_every: Duration,
    /// Ticks a vehicle may miss in a row keeping its last command; then it holds.
    pub hold_after: u64,
    /// Keep every tick's true state and the detections for the episode line.
    pub trace: bool,
    pub run: Run,
    /// This sim process's instance id (random per start).
    pub instance: u64,
}

/// One message for the shell to publish.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Transmit {
    pub key: Key,
    pub payload: Vec<u8>,
    pub attachment: Vec<u8>,
}

/// How long a bound process must have been silent before another process may
/// take its vehicle id: Zenoh merges liveliness tokens on one key, so a
/// restarted agent's token can hide its dead predecessor's loss.
pub const TAKEOVER_SILENCE: Duration = Duration::from_secs(3);

/// Each vehicle's binding to one agent process (the hello handshake) and
/// liveliness.
#[derive(Debug, Default)]
struct Roster {
    live: BTreeSet<VehicleId>,
    bound: BTreeMap<VehicleId, u64>,
    /// When each bound process was last heard from (a hello or an input).
    heard: BTreeMap<VehicleId, Instant>,
}

impl Roster {
    fn ready(&self, v: &VehicleId) -> bool {
        self.live.contains(v) && self.bound.contains_key(v)
    }
}

/// What one vehicle reported for the current lockstep tick.
#[derive(Default)]
struct Report {
    actuators: Option<Actuators>,
    frames: BTreeMap<u32, Frame>,
}

impl Report {
    fn complete(&self) -> bool {
        self.actuators
            .as_ref()
            .is_some_and(|a| self.frames.len() as u64 >= a.frames_sent as u64)
    }
}

/// The per-tick state of each clock.
enum Pace {
    Lockstep {
        /// Vehicles bound and live when the tick's sensors went out.
        expected: BTreeSet<VehicleId>,
        reports: BTreeMap<VehicleId, Report>,
        deadline: Instant,
    },
    Realtime {
        started: Instant,
        /// Vehicles whose actuators for this tick arrived in time.
        fresh: BTreeSet<VehicleId>,
        /// Frames each vehicle sent this tick (bounded like lockstep's).
        sent: BTreeMap<VehicleId, u32>,
        /// (vehicle, tick, index) of the frames taken for this tick and the
        /// previous one: a second copy is a replay.
        taken: BTreeSet<(VehicleId, u64, u32)>,
        /// Per receiver, frames published so far this episode: the agent
        /// orders the frames of a step by it.
        rx_index: BTreeMap<VehicleId, u32>,
        /// Each vehicle's newest applied actuator tick (replays are dropped).
        last_applied: BTreeMap<VehicleId, u64>,
        jitter: Vec<f64>,
        frame_error: Vec<f64>,
        late: u64,
    },
}

/// One episode in progress.
struct Episode {
    number: u32,
    seed: u64,
    tag: EpisodeTag,
    ocean: Ocean,
    started: Instant,
    /// Each vehicle's latest command, applied again when it misses a tick.
    held: BTreeMap<VehicleId, Command>,
    misses: BTreeMap<VehicleId, u64>,
    silent: BTreeMap<VehicleId, u64>,
    holds: BTreeMap<VehicleId, u64>,
    /// Each vehicle's latest reported policy-fallback count (cumulative).
    fallbacks: BTreeMap<VehicleId, u64>,
    pace: Pace,
}

enum Phase {
    /// Before an episode: waiting until every vehicle is bound and live.
    Waiting {
        episode: u32,
        deadline: Instant,
    },
    Running(Box<Episode>),
    Done(Result<(), String>),
}

/// Status lines at most every `every`.
struct StatusClock {
    every: Duration,
    last: Instant,
    last_tick: u64,
}

/// The sim node's protocol state machine.
pub struct SimCore {
    cfg: SimConfig,
    scenario_hash: String,
    ids: Vec<VehicleId>,
    roster: Roster,
    drops: DropLog,
    phase: Phase,
    status: StatusClock,
    transmits: VecDeque<Transmit>,
    lines: VecDeque<SimLine>,
    /// The recorder, until the first episode's ocean takes it.
    tap: Option<Box<dyn Tap>>,
}

/// Milliseconds by which `actual` is past `scheduled` (0 when early).
fn late_ms(actual: Instant, scheduled: Instant) -> f64 {
    actual.saturating_duration_since(scheduled).as_secs_f64() * 1e3
}

impl SimCore {
    /// A sim that starts waiting for its vehicles at `now`.
    pub fn new(cfg: SimConfig, now: Instant) -> Self {
        let ids = Self::ocean(&cfg, 0).vehicles().to_vec();
        let status = StatusClock {
            every: cfg.status_every,
            last: now,
            last_tick: 0,
        };
        SimCore {
            scenario_hash: tags::scenario_hash(&cfg.scenario),
            phase: Phase::Waiting {
                episode: 0,
                deadline: now + cfg.wait_agents,
            },
            ids,
            roster: Roster::default(),
            drops: DropLog::new("hhma-sim"),
            status,
            transmits: VecDeque::new(),
            lines: VecDeque::new(),
            tap: None,
            cfg,
        }
    }

    /// Records the first episode into `tap`: everything its ocean sees, and
    /// every message this core receives or publishes (from the first hello).
    pub fn set_tap(&mut self, tap: Box<dyn Tap>) {
        self.tap = Some(tap);
    }

    fn ocean(cfg: &SimConfig, episode: u32) -> Ocean {
        Ocean::new(&EpisodeSpec {
            scenario: &cfg.scenario,
            planner: cfg.planner,
            policies: &PolicyFiles::geometric(),
            seed: cfg.first_seed + u64::from(episode),
            record: cfg.trace,
        })
    }

    /// Every vehicle of the scenario, in processing order.
    pub fn vehicles(&self) -> &[VehicleId] {
        &self.ids
    }

    /// The scenario's fingerprint ([`tags::scenario_hash`]).
    pub fn scenario_hash(&self) -> &str {
        &self.scenario_hash
    }

    /// Drop counters so far.
    pub fn drops(&self) -> &crate::drops::Drops {
        self.drops.counts()
    }

    /// Counts `n` messages the shell shed because its inbox was full.
    pub fn shed(&mut self, n: u64) {
        self.drops.shed(n);
    }

    /// The next message to publish.
    pub fn poll_transmit(&mut self) -> Option<Transmit> {
        let t = self.transmits.pop_front()?;
        if let Some((tap, time)) = wire_tap(&mut self.phase, &mut self.tap) {
            let key = t.key.to_keyexpr(&self.cfg.run);
            tap.wire(time, &key, &t.payload, &t.attachment);
        }
        Some(t)
    }

    /// The next stdout line.
    pub fn poll_line(&mut self) -> Option<SimLine> {
        self.lines.pop_front()
    }

    /// `Some` once every episode ran (`Ok`) or the run failed (`Err`, one line).
    pub fn outcome(&self) -> Option<Result<(), String>> {
        match &self.phase {
            Phase::Done(r) => Some(r.clone()),
            _ => None,
        }
    }

    /// When the core wants [`SimCore::handle_timeout`] called.
    pub fn poll_timeout(&self) -> Option<Instant> {
        match &self.phase {
            Phase::Waiting { deadline, .. } => Some(*deadline),
            Phase::Running(ep) => match &ep.pace {
                Pace::Lockstep { deadline, .. } => Some(*deadline),
                Pace::Realtime { started, .. } => {
                    Some(wall(*started, self.realtime_next(ep), self.cfg.speed))
                }
            },
            Phase::Done(_) => None,
        }
    }

    /// Real time: the simulated instant of the next event of the tick (a
    /// frame's arrival, or the tick's end).
    fn realtime_next(&self, ep: &Episode) -> f64 {
        let end = ep.ocean.world().time() + self.cfg.scenario.mission.dt;
        ep.ocean.next_due().filter(|&at| at < end).unwrap_or(end)
    }

    /// One received message or liveliness change, at `now`.
    pub fn handle(&mut self, input: Input, now: Instant) {
        match input {
            Input::Liveliness { key, alive } => self.liveliness(&key, alive),
            Input::Sample {
                key,
                payload,
                attachment,
            } => {
                if let Some((tap, time)) = wire_tap(&mut self.phase, &mut self.tap) {
                    tap.wire(time, &key, &payload, attachment.as_deref().unwrap_or(&[]));
                }
                self.sample(&key, payload, attachment.as_deref(), now)
            }
        }
        self.progress(now);
    }

    /// The instant asked for by [`SimCore::poll_timeout`] has come.
    pub fn handle_timeout(&mut self, now: Instant) {
        let expired = self.poll_timeout().is_some_and(|t| now >= t);
        if !expired {
            return;
        }
        match &mut self.phase {
            Phase::Waiting { .. } => {
                let missing: Vec<String> = self
                    .ids
                    .iter()
                    .filter(|v| !self.roster.ready(v))
                    .map(|v| {
                        let why = if self.roster.live.contains(v) {
                            "alive but no hello"
                        } else {
                            "no liveliness token"
                        };
                        format!(
                            "{v} ({why} on {})",
                            Key::Alive(*v).to_keyexpr(&self.cfg.run)
                        )
                    })
                    .collect();
                self.phase = Phase::Done(Err(format!(
                    "after {:.0} s, vehicles not ready: {}",
                    self.cfg.wait_agents.as_secs_f64(),
                    missing.join(", ")
                )));
            }
            Phase::Running(_) => match self.cfg.clock {
                ClockMode::Lockstep => self.end_tick(now),
                ClockMode::Realtime => self.realtime_event(now),
            },
            Phase::Done(_) => {}
        }
        self.progress(now);
    }

    fn liveliness(&mut self, key: &str, alive: bool) {
        match Key::parse(&self.cfg.run, key) {
            Ok(Key::SimAlive) => {}
            Ok(Key::Alive(v)) if self.ids.contains(&v) => {
                if alive {
                    tracing::info!("{v} is alive");
                    self.roster.live.insert(v);
                } else {
                    // Not waited for until its token is back. The binding stays:
                    // a token also flaps when a link reconnects, and a process
                    // that is really gone falls silent, so after
                    // TAKEOVER_SILENCE another may say hello for the id.
                    tracing::warn!("{v} lost its liveliness token");
                    self.roster.live.remove(&v);
                }
            }
            Ok(Key::Alive(v)) => self.drops.drop(
                Cause::NotInScenario,
                key,
                format!("{v} is not a vehicle of the scenario"),
            ),
            Ok(_) => self
                .drops
                .drop(Cause::UnknownKey, key, "expected <vehicle>/alive"),
            Err(e) => self.drops.drop(Cause::UnknownKey, key, e),
        }
    }

    fn sample(&mut self, key: &str, payload: Vec<u8>, attachment: Option<&[u8]>, now: Instant) {
        if let Ok(Key::Hello(v)) = Key::parse(&self.cfg.run, key) {
            return self.hello(key, v, &payload, now);
        }
        let Some(input) = intake::from_vehicle(
            &self.cfg.run,
            &self.cfg.scenario,
            &mut self.drops,
            key,
            payload,
            attachment,
        ) else {
            return;
        };
        let (v, agent, t) = input.origin();
        if self.roster.bound.get(&v) != Some(&agent) {
            let why = format!("{v} is not bound to agent {agent:016x}");
            return self.drops.drop(Cause::Unbound, key, why);
        }
        self.roster.heard.insert(v, now);
        let Phase::Running(ep) = &mut self.phase else {
            return self
                .drops
                .drop(Cause::Late, key, "input before the episode's first tick");
        };
        let tick = ep.ocean.world().tick();
        match &mut ep.pace {
            Pace::Lockstep { reports, .. } => {
                if t != tick {
                    let cause = if t < tick {
                        Cause::Late
                    } else {
                        Cause::OutOfWindow
                    };
                    return self
                        .drops
                        .drop(cause, key, format!("input of tick {t}, now {tick}"));
                }
                let r = reports.entry(v).or_default();
                match input {
                    FromVehicle::Actuators { actuators, .. } => r.actuators = Some(actuators),
                    FromVehicle::Frame { index, frame, .. } => {
                        if index >= MAX_FRAMES_PER_TICK {
                            let why = format!(
                                "frame index {index}, at most {MAX_FRAMES_PER_TICK} a tick"
                            );
                            return self.drops.drop(Cause::Overflow, key, why);
                        }
                        if r.frames.contains_key(&index) {
                            let why = format!("a second frame {index} of {v} in tick {tick}");
                            return self.drops.drop(Cause::Mismatch, key, why);
                        }
                        r.frames.insert(index, frame);
                    }
                }
            }
            Pace::Realtime {
                started,
                fresh,
                sent,
                taken,
                last_applied,
                late,
                ..
            } => {
                // Inputs of this tick or the previous one; anything older, newer
                // or not after the vehicle's last applied tick is a replay or
                // from another clock.
                if t > tick || t.saturating_add(1) < tick {
                    let why = format!("input of tick {t}, now {tick}");
                    return self.drops.drop(Cause::OutOfWindow, key, why);
                }
                match input {
                    FromVehicle::Actuators { actuators, .. } => {
                        if last_applied.get(&v).is_some_and(|&last| t <= last) {
                            let why = format!("actuators of tick {t} after those of a later one");
                            return self.drops.drop(Cause::OutOfWindow, key, why);
                        }
                        last_applied.insert(v, t);
                        ep.held.insert(v, actuators.command);
                        ep.fallbacks.insert(v, actuators.policy_fallbacks);
                        if t == tick {
                            fresh.insert(v);
                        } else {
                            *late += 1;
                        }
                    }
                    FromVehicle::Frame { index, frame, .. } => {
                        let n = sent.entry(v).or_default();
                        if *n >= MAX_FRAMES_PER_TICK {
                            let why =
                                format!("more than {MAX_FRAMES_PER_TICK} frames in tick {tick}");
                            return self.drops.drop(Cause::Overflow, key, why);
                        }
                        if !taken.insert((v, t, index)) {
                            let why = format!("a replay of frame {index} of {v}'s tick {t}");
                            return self.drops.drop(Cause::OutOfWindow, key, why);
                        }
                        *n += 1;
                        let end = ep.ocean.world().time() + self.cfg.scenario.mission.dt;
                        // Sent now, in simulated time, as far as the link can tell.
                        let at = (now.saturating_duration_since(*started).as_secs_f64()
                            * self.cfg.speed)
                            .min(end);
                        ep.ocean
                            .submit_at(v, frame.dst, frame.msg, frame.payload, at);
                    }
                }
            }
        }
    }

    /// A hello binds the vehicle to the process that sent it, unless another
    /// live process holds it (and was heard within [`TAKEOVER_SILENCE`]) or
    /// the scenario or planner differ. A binding that stands is never undone
    /// by a hello: a refusal in the name of the bound process is not sent.
    fn hello(&mut self, key: &str, v: VehicleId, payload: &[u8], now: Instant) {
        if !self.ids.contains(&v) {
            return self.drops.drop(
                Cause::NotInScenario,
                key,
                format!("{v} is not a vehicle of the scenario"),
            );
        }
        if payload.len() > crate::intake::MAX_HELLO_BYTES {
            return self
                .drops
                .drop(Cause::Oversize, key, format!("{} bytes", payload.len()));
        }
        let hello: Hello = match tags::decode(Some(payload), "Hello") {
            Ok(h) => h,
            Err(e) => return self.drops.drop(Cause::Undecodable, key, e),
        };
        let planner = self.cfg.planner.name();
        let verdict = if hello.scenario != self.scenario_hash {
            Verdict::Mismatch(format!(
                "{v}'s scenario {} differs from the sim's {}: start every process with the same --config file",
                hello.scenario, self.scenario_hash
            ))
        } else if matches!(v, VehicleId::Usv { .. }) && hello.planner.as_deref() != Some(planner) {
            Verdict::Mismatch(format!(
                "{v} runs planner '{}', the sim '{planner}': give both the same --planner",
                hello.planner.as_deref().unwrap_or("none")
            ))
        } else {
            let recent = self
                .roster
                .heard
                .get(&v)
                .is_some_and(|&t| now.saturating_duration_since(t) < TAKEOVER_SILENCE);
            match self.roster.bound.get(&v) {
                Some(&holder)
                    if holder != hello.agent && self.roster.live.contains(&v) && recent =>
                {
                    Verdict::Taken(format!(
                        "{v} is already run by another agent process ({holder:016x})"
                    ))
                }
                _ => Verdict::Accepted,
            }
        };
        if matches!(verdict, Verdict::Mismatch(_))
            && self.roster.bound.get(&v) == Some(&hello.agent)
        {
            // The bound process proved its scenario and planner when it was
            // bound, and a process never changes them: anyone who read its
            // instance could have sent this, and the refusal would make the
            // real process exit. Counted, not answered.
            let why = format!(
                "a hello of {v}'s bound process {:016x} with another scenario or planner",
                hello.agent
            );
            return self.drops.drop(Cause::Mismatch, key, why);
        }
        match &verdict {
            Verdict::Accepted => {
                if self.roster.bound.insert(v, hello.agent) != Some(hello.agent) {
                    tracing::info!("{v}: bound to agent {:016x}", hello.agent);
                }
                self.roster.heard.insert(v, now);
            }
            Verdict::Mismatch(why) => self.drops.drop(Cause::Mismatch, key, why),
            Verdict::Taken(why) => self.drops.drop(Cause::Unbound, key, why),
        }
        let (episode, tick) = match &self.phase {
            Phase::Running(ep) => (ep.number, ep.ocean.world().tick()),
            Phase::Waiting { episode, .. } => (*episode, 0),
            Phase::Done(_) => (self.cfg.episodes, 0),
        };
        let welcome = Welcome {
            agent: hello.agent,
            sim: self.cfg.instance,
            episode,
            tick,
            verdict,
        };
        self.transmits.push_back(Transmit {
            key: Key::Welcome(v),
            payload: tags::encode(&welcome),
            attachment: Vec::new(),
        });
    }

    /// Moves on as far as the inputs allow: starts an episode once every
    /// vehicle is ready, ends a lockstep tick once every expected vehicle is
    /// complete.
    fn progress(&mut self, now: Instant) {
        loop {
            match &self.phase {
                Phase::Waiting { episode, .. } => {
                    if !self.ids.iter().all(|v| self.roster.ready(v)) {
                        return;
                    }
                    let episode = *episode;
                    self.start_episode(episode, now);
                }
                Phase::Running(ep) => {
                    let Pace::Lockstep {
                        expected, reports, ..
                    } = &ep.pace
                    else {
                        return;
                    };
                    let waiting = expected.iter().any(|v| {
                        self.roster.ready(v) && !reports.get(v).is_some_and(Report::complete)
                    });
                    if waiting {
                        return;
                    }
                    self.end_tick(now);
                }
                Phase::Done(_) => return,
            }
        }
    }

    fn start_episode(&mut self, number: u32, now: Instant) {
        let mut ocean = Self::ocean(&self.cfg, number);
        if let Some(tap) = self.tap.take() {
            ocean.set_tap(tap);
        }
        let pace = match self.cfg.clock {
            ClockMode::Lockstep => Pace::Lockstep {
                expected: BTreeSet::new(),
                reports: BTreeMap::new(),
                deadline: now,
            },
            ClockMode::Realtime => Pace::Realtime {
                started: now,
                fresh: BTreeSet::new(),
                sent: BTreeMap::new(),
                taken: BTreeSet::new(),
                rx_index: BTreeMap::new(),
                last_applied: BTreeMap::new(),
                jitter: Vec::new(),
                frame_error: Vec::new(),
                late: 0,
            },
        };
        let ids = &self.ids;
        let ep = Episode {
            number,
            seed: self.cfg.first_seed + u64::from(number),
            tag: EpisodeTag {
                sim: self.cfg.instance,
                episode: number,
            },
            ocean,
            started: now,
            held: ids.iter().map(|&v| (v, Command::Hold)).collect(),
            misses: ids.iter().map(|&v| (v, 0)).collect(),
            silent: BTreeMap::new(),
            holds: ids.iter().map(|&v| (v, 0)).collect(),
            fallbacks: BTreeMap::new(),
            pace,
        };
        self.status.last = now;
        self.status.last_tick = 0;
        self.phase = Phase::Running(Box::new(ep));
        self.begin_tick(now);
    }

    /// Senses the tick and publishes its deliveries and sensors, or ends the
    /// episode when the world is done.
    fn begin_tick(&mut self, now: Instant) {
        let Phase::Running(ep) = &mut self.phase else {
            return;
        };
        let Some(sensing) = ep.ocean.sense() else {
            return self.end_episode(now);
        };
        let (tick, t) = (ep.ocean.world().tick(), ep.ocean.world().time());
        let due = ep.ocean.deliver(t);
        let counted = match &mut ep.pace {
            Pace::Lockstep {
                expected,
                reports,
                deadline,
            } => {
                // A vehicle that binds during the tick missed its sensors: it is
                // waited for from the next tick on.
                *expected = self
                    .ids
                    .iter()
                    .filter(|v| self.roster.ready(v))
                    .copied()
                    .collect();
                reports.clear();
                *deadline = now + self.cfg.tick_timeout;
                let mut count = BTreeMap::new();
                rx(&mut self.transmits, ep.tag, tick, due, &mut count);
                Some(count)
            }
            Pace::Realtime {
                started,
                fresh,
                sent,
                taken,
                rx_index,
                jitter,
                ..
            } => {
                jitter.push(late_ms(now, wall(*started, t, self.cfg.speed)));
                fresh.clear();
                sent.clear();
                taken.retain(|&(_, sent_at, _)| sent_at.saturating_add(1) >= tick);
                rx(&mut self.transmits, ep.tag, tick, due, rx_index);
                None
            }
        };
        for &v in &self.ids {
            let Some(sensors) = sensing.of(v) else {
                continue;
            };
            let tag = SensorsTag {
                episode: ep.tag,
                rx_frames: counted.as_ref().map(|c| c.get(&v).copied().unwrap_or(0)),
            };
            self.transmits.push_back(Transmit {
                key: Key::Sensors(v),
                payload: wire::encode(&wire::Envelope {
                    tick,
                    sender: v,
                    body: sensors.into(),
                }),
                attachment: tags::encode(&tag),
            });
        }
    }

    /// Lockstep: submits the complete reports' frames in vehicle and frame
    /// order, applies their commands, and advances.
    fn end_tick(&mut self, now: Instant) {
        let Phase::Running(ep) = &mut self.phase else {
            return;
        };
        let Pace::Lockstep { reports, .. } = &mut ep.pace else {
            return;
        };
        let mut reports = std::mem::take(reports);
        let mut fresh = BTreeSet::new();
        let run = &self.cfg.run;
        for &v in &self.ids {
            let Some(r) = reports.remove(&v).filter(Report::complete) else {
                continue;
            };
            let a = r.actuators.expect("complete reports have actuators");
            let extra = r.frames.len().saturating_sub(a.frames_sent as usize);
            if extra > 0 {
                let key = Key::Actuators(v).to_keyexpr(run);
                self.drops.drop(
                    Cause::Overflow,
                    &key,
                    format!(
                        "{extra} frame(s) beyond the {} {v} announced",
                        a.frames_sent
                    ),
                );
            }
            for (_, f) in r.frames.into_iter().take(a.frames_sent as usize) {
                ep.ocean.submit(v, f.dst, f.msg, f.payload);
            }
            ep.held.insert(v, a.command);
            ep.fallbacks.insert(v, a.policy_fallbacks);
            fresh.insert(v);
        }
        self.advance(&fresh, now);
    }

    /// Real time: a frame's arrival instant or the tick's end has come.
    fn realtime_event(&mut self, now: Instant) {
        let Phase::Running(ep) = &self.phase else {
            return;
        };
        let next = self.realtime_next(ep);
        let end = ep.ocean.world().time() + self.cfg.scenario.mission.dt;
        if next >= end {
            let Phase::Running(ep) = &mut self.phase else {
                return;
            };
            let Pace::Realtime { fresh, .. } = &mut ep.pace else {
                return;
            };
            let fresh = std::mem::take(fresh);
            return self.advance(&fresh, now);
        }
        let Phase::Running(ep) = &mut self.phase else {
            return;
        };
        let due = ep.ocean.deliver(next);
        let tick = ep.ocean.world().tick();
        let Pace::Realtime {
            started,
            rx_index,
            frame_error,
            ..
        } = &mut ep.pace
        else {
            return;
        };
        frame_error.extend(
            due.iter()
                .map(|d| late_ms(now, wall(*started, d.at, self.cfg.speed))),
        );
        // Due inside this tick: for the receiver's next step.
        rx(&mut self.transmits, ep.tag, tick + 1, due, rx_index);
    }

    /// Applies every vehicle's command for one dt — counting a miss for each
    /// vehicle not in `fresh`, holding one silent for `hold_after` ticks — then
    /// begins the next tick.
    fn advance(&mut self, fresh: &BTreeSet<VehicleId>, now: Instant) {
        let Phase::Running(ep) = &mut self.phase else {
            return;
        };
        for v in &self.ids {
            let silent = ep.silent.entry(*v).or_default();
            if fresh.contains(v) {
                *silent = 0;
            } else {
                *ep.misses.entry(*v).or_default() += 1;
                *silent += 1;
                if *silent >= self.cfg.hold_after {
                    ep.held.insert(*v, Command::Hold);
                    *ep.holds.entry(*v).or_default() += 1;
                }
            }
        }
        let tick = ep.ocean.world().tick();
        ep.ocean.advance(&ep.held);
        self.status_line(tick, now);
        self.begin_tick(now);
    }

    fn status_line(&mut self, tick: u64, now: Instant) {
        let Phase::Running(ep) = &self.phase else {
            return;
        };
        let s = &mut self.status;
        let elapsed = now.saturating_duration_since(s.last);
        if s.every.is_zero() || elapsed < s.every {
            return;
        }
        self.lines.push_back(SimLine::Status(Status {
            episode: u64::from(ep.number),
            seed: ep.seed,
            tick,
            time: tick as f64 * self.cfg.scenario.mission.dt,
            live: self.roster.live.len(),
            vehicles: self.ids.len(),
            misses: ep.misses.values().sum(),
            dropped: self.drops.counts().total(),
            ticks_per_s: (tick + 1).saturating_sub(s.last_tick) as f64
                / elapsed.as_secs_f64().max(1e-9),
        }));
        s.last = now;
        s.last_tick = tick + 1;
    }

    fn end_episode(&mut self, now: Instant) {
        let phase = std::mem::replace(&mut self.phase, Phase::Done(Ok(())));
        let Phase::Running(ep) = phase else {
            self.phase = phase;
            return;
        };
        let ep = *ep;
        let wall_s = now.saturating_duration_since(ep.started).as_secs_f64();
        let mut result = ep.ocean.finish(ep.fallbacks.values().sum());
        let trace = self.cfg.trace.then(|| std::mem::take(&mut result.trace));
        let detections = self
            .cfg
            .trace
            .then(|| std::mem::take(&mut result.detections));
        let (late, realtime) = match ep.pace {
            Pace::Lockstep { .. } => (0, None),
            Pace::Realtime {
                mut jitter,
                mut frame_error,
                late,
                ..
            } => {
                let stats = RealtimeStats {
                    tick_jitter_ms_p50: quantile(&mut jitter, 0.5).unwrap_or(0.0),
                    tick_jitter_ms_p99: quantile(&mut jitter, 0.99).unwrap_or(0.0),
                    frame_delay_error_ms_p99: quantile(&mut frame_error, 0.99).unwrap_or(0.0),
                    frames: frame_error.len(),
                };
                (late, Some(stats))
            }
        };
        let named =
            |m: BTreeMap<VehicleId, u64>| m.into_iter().map(|(v, n)| (v.to_string(), n)).collect();
        self.lines.push_back(SimLine::Episode(Box::new(SimEpisode {
            ticks_per_s: result.ticks as f64 / wall_s.max(1e-9),
            result,
            misses: named(ep.misses),
            held: named(ep.holds),
            clock: self.cfg.clock,
            late,
            dropped: self.drops.counts().clone(),
            realtime,
            wall_s,
            trace,
            detections,
        })));
        let next = ep.number + 1;
        if next < self.cfg.episodes {
            self.phase = Phase::Waiting {
                episode: next,
                deadline: now + self.cfg.wait_agents,
            };
        }
    }
}

/// The recorder and the sim time to stamp a message with (0 before the
/// episode).
fn wire_tap<'a>(
    phase: &'a mut Phase,
    pending: &'a mut Option<Box<dyn Tap>>,
) -> Option<(&'a mut (dyn Tap + 'static), f64)> {
    match phase {
        Phase::Running(ep) => {
            let t = ep.ocean.world().time();
            ep.ocean.tap().map(|tap| (tap, t))
        }
        _ => pending.as_deref_mut().map(|tap| (tap, 0.0)),
    }
}

/// Wall instant of simulated time `t` in an episode started at `started`.
fn wall(started: Instant, t: f64, speed: f64) -> Instant {
    started + Duration::from_secs_f64((t / speed).max(0.0))
}

/// Queues deliveries on their receivers' `rx` keys for step `tick`,
/// numbering them per receiver with `index`.
fn rx(
    out: &mut VecDeque<Transmit>,
    episode: EpisodeTag,
    tick: u64,
    deliveries: Vec<Delivered>,
    index: &mut BTreeMap<VehicleId, u32>,
) {
    for d in deliveries {
        let i = index.entry(d.dst).or_default();
        out.push_back(Transmit {
            key: Key::LinkRx {
                link: d.link,
                dst: d.dst,
            },
            payload: d.payload,
            attachment: tags::encode(&RxTag {
                episode,
                tick,
                index: *i,
            }),
        });
        *i += 1;
    }
}
