//! A vehicle agent's protocol as a state machine without IO
//! (docs/architecture.md#the-rehearsal-over-zenoh): the `hhma-uuv`, `hhma-usv`
//! and `hhma-uav` processes are a Zenoh shell around one [`AgentCore`].
//!
//! The core says hello to the sim until a [`Welcome`] binds it (the sim's
//! answer names the sim instance, its episode and tick), then takes sensors and
//! frames from that sim only, and no welcome until it says hello again. It
//! steps its [`VehicleComputer`] once per tick when it holds that tick's
//! sensors and every frame the sim says it delivered ([`SensorsTag`]); in real
//! time it steps on the sensors with whatever has arrived. It then yields its
//! frames for the `tx` keys ([`TxTag`]) and its actuators, which carry
//! `frames_sent`. The inbox is handed to the computer in the sim's delivery
//! order, so the computer sees what it would see in the in-process loop.

use crate::drops::{Cause, DropLog, Drops};
use crate::intake::{self, MAX_HELLO_BYTES};
use crate::sim::Transmit;
use crate::tags::{
    self, ActuatorsTag, EpisodeTag, Hello, RxTag, SensorsTag, TxTag, Verdict, Welcome,
};
use crate::Input;
use hhma_agents::check::{self, MAX_FRAME_BYTES, MAX_ONBOARD_BYTES};
use hhma_agents::computer::VehicleComputer;
use hhma_agents::outbox::link_between;
use hhma_agents::policy::PolicyError;
use hhma_links::msg::{Actuators, Command, LinkMsg, Sensors};
use hhma_links::wire::{self, Body, Envelope};
use hhma_links::{Key, Run, VehicleId};
use hhma_sim::config::Scenario;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::time::{Duration, Instant};

/// Ticks of inputs an agent buffers ahead of its computer: inputs for ticks
/// further ahead are dropped, so memory is bounded whatever arrives.
pub const MAX_PENDING_TICKS: u64 = 64;
/// Frames one step may receive (the sim counts what it delivers; a USV gets a
/// few a tick).
pub const MAX_RX_FRAMES_PER_TICK: u32 = 256;
/// Hellos go out this often until a welcome answers.
const HELLO_EVERY: Duration = Duration::from_secs(1);
/// How long an agent keeps asking for an id another live process holds (that
/// process may be dying) before it gives up.
const TAKEN_GRACE: Duration = Duration::from_secs(10);

/// What an agent process is.
#[derive(Clone, Debug)]
pub struct AgentConfig {
    pub id: VehicleId,
    pub run: Run,
    pub scenario: Scenario,
    /// The USV's planner name (sent in the hello; the sim checks it).
    pub planner: Option<String>,
    /// This process's instance id (random per start).
    pub agent: u64,
}

/// Builds a fresh computer: at start and for every new episode, as the
/// in-process loop does. Loading policy files can fail.
pub type Build = Box<dyn Fn() -> Result<Box<dyn VehicleComputer>, PolicyError> + Send>;

/// Why an agent must stop.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Fatal {
    /// The sim refused the hello for good (another scenario or planner, or an
    /// id another process keeps): bad usage, exit code 2.
    #[error("{0}")]
    Refused(String),
    /// A fresh computer could not be built (its policy files stopped loading).
    #[error("{0}")]
    Build(String),
}

/// The sim this agent is bound to, as its welcome described it.
#[derive(Clone, Copy, Debug)]
struct Binding {
    sim: u64,
    episode: u32,
    tick: u64,
}

/// One tick's inputs as they arrive.
#[derive(Default)]
struct Pending {
    sensors: Option<(Sensors, Option<u32>)>,
    frames: BTreeMap<u32, (VehicleId, LinkMsg)>,
}

/// One vehicle agent's protocol state machine.
pub struct AgentCore {
    cfg: AgentConfig,
    build: Build,
    computer: Box<dyn VehicleComputer>,
    /// The computer has not stepped since it was built.
    fresh: bool,
    binding: Option<Binding>,
    episode: Option<EpisodeTag>,
    /// First tick expected of the episode (the welcome's, when joining one).
    floor: u64,
    last_tick: Option<u64>,
    /// Whether the last sensors came from a real-time sim (no frame count).
    realtime: bool,
    pending: BTreeMap<u64, Pending>,
    /// The rx indices of the frames the last step took (real time: their
    /// replays are dropped).
    consumed: BTreeSet<u32>,
    drops: DropLog,
    stepped: u64,
    hello_due: Option<Instant>,
    taken_since: Option<Instant>,
    transmits: VecDeque<Transmit>,
    fatal: Option<Fatal>,
}

impl AgentCore {
    /// An agent with a freshly built computer that says hello at `now`.
    ///
    /// # Errors
    /// The computer's policy files are missing or break their contract.
    pub fn new(cfg: AgentConfig, build: Build, now: Instant) -> Result<Self, PolicyError> {
        let computer = build()?;
        let drops = DropLog::new(format!("agent {}", cfg.id));
        Ok(AgentCore {
            cfg,
            build,
            computer,
            fresh: true,
            binding: None,
            episode: None,
            floor: 0,
            last_tick: None,
            realtime: false,
            pending: BTreeMap::new(),
            consumed: BTreeSet::new(),
            drops,
            stepped: 0,
            hello_due: Some(now),
            taken_since: None,
            transmits: VecDeque::new(),
            fatal: None,
        })
    }

    /// Ticks the computer stepped (all episodes).
    pub fn stepped(&self) -> u64 {
        self.stepped
    }

    pub fn drops(&self) -> &Drops {
        self.drops.counts()
    }

    /// Counts `n` messages the shell shed because its inbox was full.
    pub fn shed(&mut self, n: u64) {
        self.drops.shed(n);
    }

    /// The instance this process says hello with: what anyone reading its
    /// tags learns (an attacker in the tests sniffs it).
    pub fn instance(&self) -> u64 {
        self.cfg.agent
    }

    /// Whether a sim has welcomed this agent.
    pub fn bound(&self) -> bool {
        self.binding.is_some()
    }

    /// Set once the agent must stop; it handles nothing more.
    pub fn fatal(&self) -> Option<&Fatal> {
        self.fatal.as_ref()
    }

    /// The next message to publish.
    pub fn poll_transmit(&mut self) -> Option<Transmit> {
        self.transmits.pop_front()
    }

    /// When the core wants [`AgentCore::handle_timeout`] called (the next hello).
    pub fn poll_timeout(&self) -> Option<Instant> {
        self.hello_due.filter(|_| self.fatal.is_none())
    }

    /// The instant asked for by [`AgentCore::poll_timeout`] has come.
    pub fn handle_timeout(&mut self, now: Instant) {
        if self.hello_due.is_some_and(|t| now >= t) && self.fatal.is_none() {
            self.say_hello(now);
        }
    }

    fn say_hello(&mut self, now: Instant) {
        let hello = Hello {
            agent: self.cfg.agent,
            scenario: tags::scenario_hash(&self.cfg.scenario),
            planner: self.cfg.planner.clone(),
        };
        self.transmits.push_back(Transmit {
            key: Key::Hello(self.cfg.id),
            payload: tags::encode(&hello),
            attachment: Vec::new(),
        });
        self.hello_due = Some(now + HELLO_EVERY);
    }

    /// One received message or liveliness change, at `now`.
    pub fn handle(&mut self, input: Input, now: Instant) {
        if self.fatal.is_some() {
            return;
        }
        match input {
            Input::Liveliness { key, alive } => match Key::parse(&self.cfg.run, &key) {
                Ok(Key::SimAlive) => self.sim_liveliness(alive, now),
                _ => self
                    .drops
                    .drop(Cause::UnknownKey, &key, "expected sim/alive"),
            },
            Input::Sample {
                key,
                payload,
                attachment,
            } => self.sample(&key, &payload, attachment.as_deref(), now),
        }
    }

    /// The sim's token came or went. When it comes the agent says hello (to
    /// a restarted sim, or after a reconnection); when it goes the agent keeps
    /// its binding — tokens also flap when a link reconnects — and says hello
    /// until a sim answers again. A restarted sim has a new instance: its
    /// sensors are refused until its welcome rebinds the agent, which drops
    /// what was buffered for the old one.
    fn sim_liveliness(&mut self, alive: bool, now: Instant) {
        if alive {
            tracing::info!("{}: the sim is up", self.cfg.id);
            self.say_hello(now);
        } else {
            // Also how every run ends: not worth more than a debug line.
            tracing::debug!(
                "{}: the sim is gone; waiting for it to come back",
                self.cfg.id
            );
            self.hello_due = Some(now + HELLO_EVERY);
        }
    }

    fn sample(&mut self, key: &str, payload: &[u8], attachment: Option<&[u8]>, now: Instant) {
        let id = self.cfg.id;
        match Key::parse(&self.cfg.run, key) {
            Ok(Key::Welcome(v)) if v == id => self.welcome(key, payload, now),
            Ok(Key::Sensors(v)) if v == id => self.sensors(key, payload, attachment),
            Ok(Key::LinkRx { link, dst }) if dst == id => {
                self.frame(key, link, payload, attachment)
            }
            Ok(Key::HccOverride) if id == VehicleId::Uav => self.operator(key, payload),
            Ok(_) => self.drops.drop(
                Cause::UnknownKey,
                key,
                format!("expected {id}'s welcome, sensors or rx keys"),
            ),
            Err(e) => self.drops.drop(Cause::UnknownKey, key, e),
        }
    }

    fn welcome(&mut self, key: &str, payload: &[u8], now: Instant) {
        if payload.len() > MAX_HELLO_BYTES {
            let why = format!("{} bytes", payload.len());
            return self.drops.drop(Cause::Oversize, key, why);
        }
        let w: Welcome = match tags::decode(Some(payload), "Welcome") {
            Ok(w) => w,
            Err(e) => return self.drops.drop(Cause::Undecodable, key, e),
        };
        if w.agent != self.cfg.agent {
            let why = format!("a welcome for agent {:016x}", w.agent);
            return self.drops.drop(Cause::Unbound, key, why);
        }
        if self.hello_due.is_none() {
            // Bound, and not asking: the binding stands until the sim's token
            // comes back and this agent says hello again. Anyone who read the
            // instances could have sent this welcome (a refusal would make
            // the agent exit, another sim's acceptance would cut it off); a
            // repeated answer from its sim changes nothing.
            let same = self.binding.is_some_and(|b| b.sim == w.sim);
            if !(same && w.verdict == Verdict::Accepted) {
                let why = format!(
                    "a welcome from sim {:016x} this agent did not ask for",
                    w.sim
                );
                self.drops.drop(Cause::Unbound, key, why);
            }
            return;
        }
        match w.verdict {
            Verdict::Accepted => {
                if self.binding.is_none_or(|b| b.sim != w.sim) {
                    tracing::info!(
                        "{}: joined sim {:016x} at episode {} tick {}",
                        self.cfg.id,
                        w.sim,
                        w.episode,
                        w.tick
                    );
                    self.episode = None;
                    self.pending.clear();
                }
                self.binding = Some(Binding {
                    sim: w.sim,
                    episode: w.episode,
                    tick: w.tick,
                });
                self.hello_due = None;
                self.taken_since = None;
            }
            Verdict::Mismatch(why) => self.fatal = Some(Fatal::Refused(why)),
            Verdict::Taken(why) => {
                let since = *self.taken_since.get_or_insert(now);
                if now.saturating_duration_since(since) >= TAKEN_GRACE {
                    self.fatal = Some(Fatal::Refused(why));
                } else {
                    self.drops.drop(Cause::Unbound, key, why);
                }
            }
        }
    }

    /// Whether `tag` names this agent's sim and its current or next episode;
    /// entering the next one builds a fresh computer.
    fn admit(&mut self, key: &str, tag: EpisodeTag) -> bool {
        let Some(b) = self.binding else {
            self.drops
                .drop(Cause::Unbound, key, "no sim has welcomed this agent yet");
            return false;
        };
        if tag.sim != b.sim {
            let why = format!("from sim {:016x}, bound to {:016x}", tag.sim, b.sim);
            self.drops.drop(Cause::Unbound, key, why);
            return false;
        }
        let next = |e: u32| e.checked_add(1) == Some(tag.episode);
        let enter = match self.episode {
            Some(e) if e == tag => return true,
            Some(e) => next(e.episode),
            None => tag.episode == b.episode || next(b.episode),
        };
        if !enter {
            let why = format!(
                "episode {}, this agent is in {}",
                tag.episode,
                self.episode.map_or(b.episode, |e| e.episode)
            );
            self.drops.drop(Cause::OutOfWindow, key, why);
            return false;
        }
        if !self.fresh {
            tracing::info!(
                "{}: episode {} begins, fresh computer",
                self.cfg.id,
                tag.episode
            );
            match (self.build)() {
                Ok(c) => {
                    self.computer = c;
                    self.fresh = true;
                }
                Err(e) => {
                    let why = format!(
                        "{}: building the computer for episode {}: {e}",
                        self.cfg.id, tag.episode
                    );
                    self.fatal = Some(Fatal::Build(why));
                    return false;
                }
            }
        }
        self.floor = if tag.episode == b.episode { b.tick } else { 0 };
        self.episode = Some(tag);
        self.last_tick = None;
        self.pending.clear();
        self.consumed.clear();
        true
    }

    /// Whether `tick` is one this agent may still step, not too far ahead.
    fn in_window(&mut self, key: &str, tick: u64) -> bool {
        let lo = match self.last_tick {
            Some(t) => t.saturating_add(1),
            None => self.floor,
        };
        if tick < lo {
            self.drops
                .drop(Cause::Late, key, format!("tick {tick}, expecting {lo} on"));
            return false;
        }
        if tick - lo >= MAX_PENDING_TICKS {
            let why = format!("tick {tick}, more than {MAX_PENDING_TICKS} ahead of {lo}");
            self.drops.drop(Cause::OutOfWindow, key, why);
            return false;
        }
        true
    }

    fn sensors(&mut self, key: &str, payload: &[u8], attachment: Option<&[u8]>) {
        let Some((_, env)) = intake::open(
            &self.cfg.run,
            &mut self.drops,
            key,
            payload,
            MAX_ONBOARD_BYTES,
        ) else {
            return;
        };
        let Some(tag) = intake::tag::<SensorsTag>(&mut self.drops, key, attachment, "SensorsTag")
        else {
            return;
        };
        let sensors = env.body.sensors().filter(|_| env.sender == self.cfg.id);
        let Some(sensors) = sensors else {
            let why = format!("expected sensors of {}", self.cfg.id);
            return self.drops.drop(Cause::Mismatch, key, why);
        };
        if tag.rx_frames.is_some_and(|n| n > MAX_RX_FRAMES_PER_TICK) {
            let why = format!(
                "{} frames announced, at most {MAX_RX_FRAMES_PER_TICK}",
                tag.rx_frames.unwrap_or(0)
            );
            return self.drops.drop(Cause::Overflow, key, why);
        }
        if !self.admit(key, tag.episode) || !self.in_window(key, env.tick) {
            return;
        }
        self.realtime = tag.rx_frames.is_none();
        self.pending.entry(env.tick).or_default().sensors = Some((sensors, tag.rx_frames));
        self.try_step(env.tick);
    }

    /// The envelope of a frame-sized sample (a link frame or an override).
    fn open_frame(&mut self, key: &str, payload: &[u8]) -> Option<hhma_links::wire::Envelope> {
        let run = &self.cfg.run;
        intake::open(run, &mut self.drops, key, payload, MAX_FRAME_BYTES).map(|(_, env)| env)
    }

    fn frame(
        &mut self,
        key: &str,
        link: hhma_links::Link,
        payload: &[u8],
        attachment: Option<&[u8]>,
    ) {
        let Some(env) = self.open_frame(key, payload) else {
            return;
        };
        let Some(tag) = intake::tag::<RxTag>(&mut self.drops, key, attachment, "RxTag") else {
            return;
        };
        let Body::Link(msg) = env.body else {
            return self
                .drops
                .drop(Cause::Mismatch, key, "expected a link message");
        };
        match check::link_frame(&self.cfg.scenario, env.sender, self.cfg.id, env.tick, &msg) {
            Err(e) => return self.drops.drop(intake::cause(&e), key, e),
            Ok(l) if l != link => {
                let why = format!("a {} frame on the {} key", l.as_str(), link.as_str());
                return self.drops.drop(Cause::IllegalLink, key, why);
            }
            Ok(_) => {}
        }
        if env.tick > tag.tick {
            let why = format!("sent at tick {} for delivery at {}", env.tick, tag.tick);
            return self.drops.drop(Cause::OutOfWindow, key, why);
        }
        if !self.admit(key, tag.episode) {
            return;
        }
        // In real time a frame that arrives after its step goes to the next;
        // one for an earlier step, or one the last step already had, is a
        // replay.
        let tick = match self.last_tick {
            Some(last) if tag.tick <= last && self.realtime => {
                if tag.tick < last || self.consumed.contains(&tag.index) {
                    let why = format!(
                        "a replay: frame {} for step {}, after step {last}",
                        tag.index, tag.tick
                    );
                    return self.drops.drop(Cause::OutOfWindow, key, why);
                }
                last.saturating_add(1)
            }
            _ => tag.tick,
        };
        if !self.in_window(key, tick) {
            return;
        }
        let slot = self.pending.entry(tick).or_default();
        if slot.frames.len() as u32 >= MAX_RX_FRAMES_PER_TICK {
            let why = format!("more than {MAX_RX_FRAMES_PER_TICK} frames for tick {tick}");
            return self.drops.drop(Cause::Overflow, key, why);
        }
        if slot.frames.insert(tag.index, (env.sender, msg)).is_some() {
            let why = format!("a second frame {} for tick {tick}", tag.index);
            self.drops.drop(Cause::Mismatch, key, why);
        }
        self.try_step(tick);
    }

    /// An operator override from the HCC: checked against the scenario, then
    /// the UAV computer sends it on to the USV at its next step.
    fn operator(&mut self, key: &str, payload: &[u8]) {
        let Some(env) = self.open_frame(key, payload) else {
            return;
        };
        let Body::Link(LinkMsg::Override(o)) = env.body else {
            return self
                .drops
                .drop(Cause::Mismatch, key, "expected an operator Override");
        };
        if let Err(e) = check::operator_override(&self.cfg.scenario, &o) {
            return self.drops.drop(intake::cause(&e), key, e);
        }
        if self.computer.relay(o) {
            tracing::debug!("{}: relaying the operator's {o:?}", self.cfg.id);
        } else {
            self.drops
                .drop(Cause::Mismatch, key, "this computer relays no overrides");
        }
    }

    /// Steps tick `t` if its inputs are complete, and queues the outcome.
    fn try_step(&mut self, t: u64) {
        let ready = self.pending.get(&t).is_some_and(|p| match &p.sensors {
            Some((_, Some(n))) => p.frames.len() as u64 >= *n as u64,
            Some((_, None)) => true,
            None => false,
        });
        if !ready {
            return;
        }
        // Everything up to t is consumed now: earlier frames (real time) first.
        let later = match t.checked_add(1) {
            Some(next) => self.pending.split_off(&next),
            None => BTreeMap::new(),
        };
        let mine = std::mem::replace(&mut self.pending, later);
        let mut sensors = None;
        let mut inbox = Vec::new();
        self.consumed.clear();
        for (tick, p) in mine {
            self.consumed.extend(p.frames.keys());
            inbox.extend(p.frames.into_values());
            if tick == t {
                sensors = p.sensors;
            }
        }
        let Some((sensors, _)) = sensors else {
            return;
        };
        self.last_tick = Some(t);
        let id = self.cfg.id;
        let Some(mut outbox) = self.computer.step(t, &sensors, &inbox) else {
            let key = Key::Sensors(id).to_keyexpr(&self.cfg.run);
            let why = format!("sensors of another kind of vehicle than {id}");
            return self.drops.drop(Cause::Mismatch, &key, why);
        };
        self.fresh = false;
        self.stepped += 1;
        if let Err(e) = check::command(id, &outbox.command) {
            // Never reaches an actuator: the vehicle holds instead.
            tracing::error!("{id}: the computer's command was refused ({e}); holding");
            outbox.command = Command::Hold;
        }
        let mut sent = 0u32;
        for o in outbox.frames {
            let Some(link) = link_between(id, o.dst) else {
                continue;
            };
            self.transmits.push_back(Transmit {
                key: Key::LinkTx { link, src: id },
                payload: wire::encode_link(t, id, &o.msg),
                attachment: tags::encode(&TxTag {
                    agent: self.cfg.agent,
                    dst: o.dst,
                    index: sent,
                }),
            });
            sent += 1;
        }
        // The UAV's summary for the HCC rides in the same batch, before the
        // actuators that flush it.
        if let Some(summary) = self.computer.hcc_summary(t) {
            self.transmits.push_back(Transmit {
                key: Key::HccSummary,
                payload: wire::encode(&Envelope {
                    tick: t,
                    sender: id,
                    body: Body::Link(LinkMsg::Hcc(summary)),
                }),
                attachment: Vec::new(),
            });
        }
        self.transmits.push_back(Transmit {
            key: Key::Actuators(id),
            payload: wire::encode_actuators(
                id,
                Actuators {
                    tick: t,
                    frames_sent: sent,
                    command: outbox.command,
                    policy_fallbacks: self.computer.fallbacks(),
                },
            ),
            attachment: tags::encode(&ActuatorsTag {
                agent: self.cfg.agent,
            }),
        });
    }
}
