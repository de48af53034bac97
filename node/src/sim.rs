//! The `hhma-sim` node: the ocean behind Zenoh.
//!
//! It owns an [`Ocean`] (world + frame emulator) per episode and drives it exactly
//! as the in-process loop does, with the vehicle computers in other processes:
//!
//! 1. sense; deliver the frames due now: publish each on its receiver's `rx` key
//!    ([`RxTag`]: delivery tick and order), then every vehicle's sensors
//!    ([`SensorsTag`]: how many frames to expect) and the clock;
//! 2. collect each vehicle's actuators and transmitted frames for the tick (the
//!    actuators carry `frames_sent`, so the sim knows when a vehicle is complete
//!    without leaning on ordering across keys);
//! 3. when every live vehicle is complete, or the tick timeout expires, submit the
//!    frames in vehicle order and frame order, apply the commands (a vehicle that
//!    missed the tick keeps its last command, and the miss is counted) and advance.
//!
//! Every message that cannot be used is counted and logged ([`DropLog`]), never fatal.
//! Output on stdout is one JSON object per line ([`SimLine`]) for `hhma run`.

use crate::drops::{Cause, DropLog, Drops};
use crate::inbox::{self, Incoming, Subscription};
use crate::session::{self, ZenohArgs, DEFAULT_ENDPOINT};
use crate::signal::{self, Stop};
use crate::tags::{self, EpisodeTag, RxTag, SensorsTag, TxTag};
use crate::usage;
use anyhow::{Context, Result};
use hhma_agents::mission::{EpisodeResult, EpisodeSpec, Ocean};
use hhma_agents::outbox::link_between;
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::PolicyFiles;
use hhma_links::msg::{Actuators, Clock, Command};
use hhma_links::wire::{self, Body, Envelope};
use hhma_links::{Key, Link, Run, VehicleId};
use hhma_sim::config::Scenario;
use hhma_sim::world::{Sensing, Snapshot, UUVS_PER_FORMATION};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use zenoh::config::WhatAmI;
use zenoh::pubsub::Publisher;
use zenoh::Session;

/// `hhma-sim` flags.
#[derive(Debug, clap::Parser)]
#[command(
    name = "hhma-sim",
    version,
    about = "The simulated ocean as a Zenoh node: world, link emulation, clock"
)]
pub struct SimArgs {
    /// Scenario file (TOML).
    #[arg(long, default_value = "configs/paper.toml")]
    pub config: PathBuf,
    /// Planner the USVs run: it fixes the UUV starts and whether the USVs are
    /// told the target (oracle). Give the USV agents the same one.
    #[arg(long, default_value = "oracle")]
    pub planner: String,
    /// First episode seed (episode i uses seed + i); default: the scenario's.
    #[arg(long)]
    pub seed: Option<u64>,
    #[arg(long, default_value_t = 1)]
    pub episodes: u64,
    /// `lockstep`: a tick ends when every live vehicle has reported it
    /// (reproducible, bit-identical to in-process). `realtime`: ticks follow the
    /// wall clock, frames arrive after their emulated delay in wall time.
    #[arg(long, value_enum, default_value = "lockstep")]
    pub clock: ClockMode,
    /// Real time: simulated seconds per wall second.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Run name: the second chunk of every key, isolating runs on one network.
    #[arg(long, default_value = "hhma")]
    pub run: String,
    /// Endpoint the sim's router listens on (router mode, the default). Ignored
    /// in client mode (`--connect`, towards a standalone zenohd).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Option<String>,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Lockstep: seconds to wait for a vehicle's tick before holding its last
    /// command and counting a miss.
    #[arg(long, default_value_t = 2.0)]
    pub tick_timeout: f64,
    /// Seconds to wait before the first tick for every vehicle's liveliness token.
    #[arg(long, default_value_t = 60.0)]
    pub wait_agents: f64,
    /// Put every tick's true state into the episode line (for trajectory plots).
    #[arg(long)]
    pub trace: bool,
    /// Seconds between status lines; 0 for none.
    #[arg(long, default_value_t = 1.0)]
    pub status_every: f64,
    /// Print the router's Zenoh configuration for `--config` and `--run` (mutual
    /// TLS and the default-deny access control of `acl`) and exit.
    #[arg(long)]
    pub print_acl: bool,
    /// Print the scenario's vehicle ids, one per line, and exit.
    #[arg(long)]
    pub print_vehicles: bool,
}

/// How ticks advance.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockMode {
    Lockstep,
    Realtime,
}

/// Real-time pacing measured over an episode (milliseconds of wall time).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RealtimeStats {
    /// How late each tick started against its schedule: median and 99th percentile.
    pub tick_jitter_ms_p50: f64,
    pub tick_jitter_ms_p99: f64,
    /// How late each frame was published against its emulated arrival time.
    pub frame_delay_error_ms_p99: f64,
    pub frames: usize,
}

/// The `q` quantile of `v` (nearest rank), 0 for none.
fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let k = ((v.len() as f64 * q).ceil() as usize).clamp(1, v.len()) - 1;
    v[k]
}

/// One line of the sim's stdout.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SimLine {
    /// The session is open; agents may connect.
    Ready {
        endpoint: Option<String>,
        run: String,
    },
    /// About once per `--status-every`.
    Status(Status),
    /// An episode is over.
    Episode(Box<SimEpisode>),
}

/// Progress of the running episode.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Status {
    pub episode: u64,
    pub seed: u64,
    pub tick: u64,
    pub time: f64,
    pub live: usize,
    pub vehicles: usize,
    pub misses: u64,
    pub dropped: u64,
    /// Ticks per wall second since the previous status line.
    pub ticks_per_s: f64,
}

/// One finished episode as the sim saw it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SimEpisode {
    /// The same summary the in-process loop produces (digest included).
    pub result: EpisodeResult,
    /// Ticks each vehicle missed (no complete report before the timeout, or not live).
    pub misses: BTreeMap<String, u64>,
    pub clock: ClockMode,
    /// Real time: actuator messages that arrived after their tick and were applied
    /// to a later one.
    pub late: u64,
    /// Messages the sim dropped since it started.
    pub dropped: Drops,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub realtime: Option<RealtimeStats>,
    /// Wall time of the episode (s) and its tick rate.
    pub wall_s: f64,
    pub ticks_per_s: f64,
    /// Every tick's true state, with `--trace`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trace: Option<Vec<Snapshot>>,
    /// The sonar detections the USVs received, with their time, with
    /// `--trace` (for the trajectory plot, like the in-process one's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detections: Option<Vec<(f64, [f64; 3])>>,
}

impl SimEpisode {
    /// Missed ticks over all vehicles.
    pub fn total_misses(&self) -> u64 {
        self.misses.values().sum()
    }
}

/// What one vehicle reported for the current tick.
#[derive(Default)]
struct Report {
    actuators: Option<Actuators>,
    frames: BTreeMap<u32, (VehicleId, Vec<u8>)>,
}

impl Report {
    fn complete(&self) -> bool {
        self.actuators
            .as_ref()
            .is_some_and(|a| self.frames.len() as u64 >= a.frames_sent as u64)
    }
}

struct Node {
    session: Session,
    run: Run,
    /// This process's instance id (random): agents reset on a new one.
    instance: u64,
    _token: zenoh::liveliness::LivelinessToken,
    inbox: mpsc::UnboundedReceiver<Incoming>,
    _subs: Vec<Subscription>,
    stop: Stop,
    drops: DropLog,
    live: BTreeSet<VehicleId>,
    sensors: BTreeMap<VehicleId, Publisher<'static>>,
    rx: BTreeMap<(Link, VehicleId), Publisher<'static>>,
    clock: Publisher<'static>,
    /// Real time: deadlines sleep on a blocking thread ([`Sleeper`]).
    precise: bool,
    /// The sleeper for the current deadline, reused by every wait on it.
    sleeper: Option<Sleeper>,
}

/// A wake-up at one instant, slept on a blocking thread: tokio's timer wheel
/// has a 1 ms resolution (a sleep ends up to 1 ms late), which alone would use
/// up half the real-time clock's 2 ms budget; `std::thread::sleep` ends within
/// tens of microseconds. Only for real time: lockstep's long tick timeouts
/// would each hold a thread.
struct Sleeper {
    until: Instant,
    done: tokio::sync::oneshot::Receiver<()>,
}

impl Sleeper {
    fn new(until: Instant) -> Self {
        let (tx, done) = tokio::sync::oneshot::channel();
        if until <= Instant::now() {
            // Already due (a frame whose delay is shorter than the time it took
            // to reach the sim): no thread round trip.
            let _ = tx.send(());
        } else {
            tokio::task::spawn_blocking(move || {
                let now = Instant::now();
                if until > now {
                    std::thread::sleep(until - now);
                }
                // Nobody waits any more when the deadline moved: fine.
                let _ = tx.send(());
            });
        }
        Sleeper { until, done }
    }
}

/// A well-formed message from a vehicle.
enum Input {
    Actuators(VehicleId, Actuators),
    Frame {
        src: VehicleId,
        tag: TxTag,
        tick: u64,
        payload: Vec<u8>,
    },
}

impl Input {
    /// Sender and tick.
    fn origin(&self) -> (VehicleId, u64) {
        match self {
            Input::Actuators(v, a) => (*v, a.tick),
            Input::Frame { src, tick, .. } => (*src, *tick),
        }
    }
}

/// What ended a wait.
enum Wake {
    Message(Incoming),
    Deadline,
    Stop,
}

fn out(line: &SimLine) -> Result<()> {
    let mut stdout = std::io::stdout().lock();
    serde_json::to_writer(&mut stdout, line)?;
    stdout.write_all(b"\n")?;
    stdout.flush()?;
    Ok(())
}

impl Node {
    async fn open(args: &SimArgs, run: Run, ids: &[VehicleId]) -> Result<(Node, Option<String>)> {
        let client = args.zenoh.connect.is_some();
        let listen = match (&args.listen, client, &args.zenoh.zenoh_config) {
            (_, true, _) => None,
            (Some(l), false, _) => Some(l.clone()),
            (None, false, None) => Some(DEFAULT_ENDPOINT.to_string()),
            (None, false, Some(_)) => None,
        };
        let mode = if client {
            WhatAmI::Client
        } else {
            WhatAmI::Router
        };
        let cfg = session::config(&args.zenoh, mode, listen.as_deref())?;
        let session = session::open(cfg, "hhma-sim").await?;
        let (tx, inbox) = mpsc::unbounded_channel();
        let subs = vec![
            inbox::subscribe(&session, &run.actuators_all(), tx.clone()).await?,
            inbox::subscribe(&session, &run.link_tx_all(Link::Acoustic), tx.clone()).await?,
            inbox::subscribe(&session, &run.link_tx_all(Link::Rf), tx.clone()).await?,
            inbox::liveliness(&session, &run.alive_all(), tx).await?,
        ];
        let mut sensors = BTreeMap::new();
        let mut rx = BTreeMap::new();
        for &v in ids {
            sensors.insert(
                v,
                session::publisher(&session, Key::Sensors(v).to_keyexpr(&run), true).await?,
            );
            for link in [Link::Acoustic, Link::Rf] {
                let key = Key::LinkRx { link, dst: v }.to_keyexpr(&run);
                // Lockstep batches a tick's frames until the sensors flush
                // them (see `publish_tick`); real time sends each at its
                // emulated arrival time.
                let express = args.clock == ClockMode::Realtime;
                rx.insert((link, v), session::publisher(&session, key, express).await?);
            }
        }
        let clock = session::publisher(&session, Key::Clock.to_keyexpr(&run), true).await?;
        let alive = Key::SimAlive.to_keyexpr(&run);
        let token = session
            .liveliness()
            .declare_token(alive.clone())
            .await
            .map_err(|e| anyhow::anyhow!("declaring the liveliness token '{alive}': {e}"))?;
        // std's RandomState draws its keys from the OS: a fresh value per process.
        let instance = {
            use std::hash::{BuildHasher, Hasher};
            std::collections::hash_map::RandomState::new()
                .build_hasher()
                .finish()
        };
        let node = Node {
            session,
            run,
            instance,
            _token: token,
            inbox,
            _subs: subs,
            stop: signal::stop_on_signals()?,
            drops: DropLog::new("hhma-sim"),
            live: BTreeSet::new(),
            sensors,
            rx,
            clock,
            precise: args.clock == ClockMode::Realtime,
            sleeper: None,
        };
        Ok((node, listen))
    }

    async fn wait(&mut self, deadline: Option<Instant>) -> Wake {
        if let (true, Some(d)) = (self.precise, deadline) {
            if self.sleeper.as_ref().is_none_or(|s| s.until != d) {
                self.sleeper = Some(Sleeper::new(d));
            }
        }
        let sleeper = self.sleeper.as_mut().filter(|_| self.precise);
        let sleep = async {
            match (deadline, sleeper) {
                (Some(_), Some(s)) => {
                    let _ = (&mut s.done).await;
                }
                (Some(d), None) => tokio::time::sleep_until(d.into()).await,
                (None, _) => std::future::pending().await,
            }
        };
        let wake = tokio::select! {
            biased;
            _ = signal::stopped(&mut self.stop) => Wake::Stop,
            // Before the inbox: a flood of messages cannot hold a tick open.
            _ = sleep => Wake::Deadline,
            m = self.inbox.recv() => match m {
                Some(m) => Wake::Message(m),
                // All subscriptions gone: only happens while shutting down.
                None => Wake::Stop,
            },
        };
        if matches!(wake, Wake::Deadline) {
            // Its one wake-up is spent.
            self.sleeper = None;
        }
        wake
    }

    async fn put(
        &self,
        publisher: &Publisher<'static>,
        payload: Vec<u8>,
        tag: Vec<u8>,
    ) -> Result<()> {
        publisher
            .put(payload)
            .attachment(tag)
            .await
            .map_err(|e| anyhow::anyhow!("publishing on '{}': {e}", publisher.key_expr()))
    }

    /// Liveliness changes; anything else under `alive` is not ours.
    fn liveliness(&mut self, key: &str, alive: bool) {
        match Key::parse(&self.run, key) {
            // The sim's own token (or a stale one of an earlier sim).
            Ok(Key::SimAlive) => {}
            Ok(Key::Alive(v)) => {
                if alive {
                    tracing::info!("{v} is alive");
                    self.live.insert(v);
                } else {
                    tracing::warn!("{v} lost its liveliness token");
                    self.live.remove(&v);
                }
            }
            Ok(_) => self
                .drops
                .drop(Cause::UnknownKey, key, "expected <vehicle>/alive"),
            Err(e) => self.drops.drop(Cause::UnknownKey, key, e),
        }
    }

    /// Reads an actuator message or a transmitted frame; anything malformed is
    /// counted and dropped here.
    fn input(&mut self, key: &str, payload: &[u8], attachment: Option<&[u8]>) -> Option<Input> {
        let (parsed, env) = inbox::open(&self.run, &mut self.drops, key, payload)?;
        match parsed {
            Key::Actuators(v) => {
                let Body::Actuators(a) = env.body else {
                    self.drops
                        .drop(Cause::Mismatch, key, "expected an Actuators body");
                    return None;
                };
                if env.sender != v || a.tick != env.tick {
                    self.drops.drop(
                        Cause::Mismatch,
                        key,
                        format!(
                            "actuators of {v} for tick {} in an envelope of {} tick {}",
                            a.tick, env.sender, env.tick
                        ),
                    );
                    return None;
                }
                Some(Input::Actuators(v, a))
            }
            Key::LinkTx { link, src } => {
                if !matches!(env.body, Body::Link(_)) || env.sender != src {
                    self.drops.drop(
                        Cause::Mismatch,
                        key,
                        format!("expected a link message from {src}"),
                    );
                    return None;
                }
                let tag: TxTag = inbox::tag(&mut self.drops, key, attachment, "TxTag")?;
                if link_between(src, tag.dst) != Some(link) {
                    self.drops.drop(
                        Cause::Mismatch,
                        key,
                        format!("no {} link from {src} to {}", link.as_str(), tag.dst),
                    );
                    return None;
                }
                Some(Input::Frame {
                    src,
                    tag,
                    tick: env.tick,
                    payload: payload.to_vec(),
                })
            }
            _ => {
                self.drops.drop(
                    Cause::UnknownKey,
                    key,
                    "expected actuators or a link tx key",
                );
                None
            }
        }
    }

    /// Lockstep intake: files a well-formed input for `tick` into `reports`.
    fn intake(
        &mut self,
        key: &str,
        payload: &[u8],
        attachment: Option<&[u8]>,
        tick: u64,
        reports: &mut BTreeMap<VehicleId, Report>,
    ) {
        let Some(input) = self.input(key, payload, attachment) else {
            return;
        };
        let (v, t) = input.origin();
        if t != tick {
            return self
                .drops
                .drop(Cause::Late, key, format!("input of tick {t}, now {tick}"));
        }
        let Some(r) = reports.get_mut(&v) else {
            return self.drops.drop(
                Cause::Mismatch,
                key,
                format!("{v} is not a vehicle of this scenario"),
            );
        };
        match input {
            Input::Actuators(_, a) => r.actuators = Some(a),
            Input::Frame { tag, payload, .. } => {
                r.frames.insert(tag.index, (tag.dst, payload));
            }
        }
    }

    /// Waits until every vehicle of `ids` is alive, at most `timeout`.
    async fn await_vehicles(&mut self, ids: &[VehicleId], timeout: Duration) -> Result<()> {
        let deadline = Instant::now() + timeout;
        while ids.iter().any(|v| !self.live.contains(v)) {
            match self.wait(Some(deadline)).await {
                Wake::Message(Incoming::Liveliness { key, alive }) => self.liveliness(&key, alive),
                Wake::Message(Incoming::Sample {
                    key,
                    payload,
                    attachment,
                }) => {
                    // Nothing is due before the first tick: a stale agent's leftovers.
                    if self.input(&key, &payload, attachment.as_deref()).is_some() {
                        self.drops
                            .drop(Cause::Late, &key, "input before the episode's first tick");
                    }
                }
                Wake::Deadline => {
                    let missing: Vec<String> = ids
                        .iter()
                        .filter(|v| !self.live.contains(v))
                        .map(|v| format!("{v} (key {})", Key::Alive(*v).to_keyexpr(&self.run)))
                        .collect();
                    anyhow::bail!(
                        "no liveliness token after {:.0} s from: {}",
                        timeout.as_secs_f64(),
                        missing.join(", ")
                    );
                }
                Wake::Stop => anyhow::bail!("interrupted while waiting for the vehicles"),
            }
        }
        Ok(())
    }

    /// Publishes deliveries on their receivers' `rx` keys for step `tick`,
    /// numbering them per receiver with `index`.
    async fn publish_rx(
        &self,
        episode: EpisodeTag,
        tick: u64,
        deliveries: Vec<hhma_agents::mission::Delivered>,
        index: &mut BTreeMap<VehicleId, u32>,
    ) -> Result<()> {
        for d in deliveries {
            let i = index.entry(d.dst).or_default();
            let tag = tags::encode(&RxTag {
                episode,
                tick,
                index: *i,
            });
            *i += 1;
            self.put(&self.rx[&(d.link, d.dst)], d.payload, tag).await?;
        }
        Ok(())
    }

    /// Publishes the tick's deliveries, sensors and clock. In lockstep
    /// (`counted`), each vehicle's sensors say how many frames it was sent.
    ///
    /// In lockstep the `rx` publishers batch and each vehicle's express sensors
    /// message flushes its frames: they reach its session in one write instead
    /// of one each (Zenoh batches per session and priority, and an express
    /// message sends the batch it joins at once).
    #[allow(clippy::too_many_arguments)]
    async fn publish_tick(
        &self,
        episode: EpisodeTag,
        tick: u64,
        now: f64,
        sensing: &Sensing,
        deliveries: Vec<hhma_agents::mission::Delivered>,
        ids: &[VehicleId],
        counted: bool,
    ) -> Result<()> {
        let mut count: BTreeMap<VehicleId, u32> = BTreeMap::new();
        self.publish_rx(episode, tick, deliveries, &mut count)
            .await?;
        for &v in ids {
            let body = sensors_body(sensing, v);
            let env = Envelope {
                tick,
                sender: v,
                body,
            };
            let tag = SensorsTag {
                episode,
                rx_frames: counted.then(|| count.get(&v).copied().unwrap_or(0)),
            };
            self.put(&self.sensors[&v], wire::encode(&env), tags::encode(&tag))
                .await?;
        }
        // Clock envelopes have no vehicle sender; they name the UAV, the one
        // vehicle every scenario has, and receivers ignore the field.
        let env = Envelope {
            tick,
            sender: VehicleId::Uav,
            body: Body::Clock(Clock { tick, time: now }),
        };
        self.put(&self.clock, wire::encode(&env), tags::encode(&episode))
            .await
    }
}

/// Vehicle `v`'s sensor body out of the tick's sensing.
fn sensors_body(s: &Sensing, v: VehicleId) -> Body {
    match v {
        VehicleId::Uav => Body::UavSensors(s.uav),
        VehicleId::Usv { f } => Body::UsvSensors(s.usvs[f as usize]),
        VehicleId::Uuv { f, i } => {
            Body::UuvSensors(s.uuvs[f as usize * UUVS_PER_FORMATION + i as usize - 1])
        }
    }
}

fn secs(name: &str, v: f64) -> Result<Duration> {
    Duration::try_from_secs_f64(v).map_err(|_| {
        usage(format!(
            "--{name} {v}: expected a non-negative number of seconds"
        ))
    })
}

/// Runs the sim node to the end of its episodes.
pub async fn run(args: SimArgs) -> Result<()> {
    if args.print_acl || args.print_vehicles {
        return crate::acl::print(&args.config, &args.run, args.print_acl);
    }
    let sc = Scenario::from_file(&args.config).map_err(usage)?;
    let planner: PlannerKind = args.planner.parse().map_err(usage)?;
    let run = Run::new(args.run.clone()).map_err(usage)?;
    if args.episodes == 0 {
        return Err(usage("--episodes must be at least 1"));
    }
    let tick_timeout = secs("tick-timeout", args.tick_timeout)?;
    if !(args.speed.is_finite() && args.speed > 0.0) {
        return Err(usage(format!(
            "--speed {}: expected a factor > 0",
            args.speed
        )));
    }
    let wait_agents = secs("wait-agents", args.wait_agents)?;
    let status_every = secs("status-every", args.status_every)?;
    let first_seed = args.seed.unwrap_or(sc.seed);
    let ids = Ocean::new(&EpisodeSpec {
        scenario: &sc,
        planner,
        policies: &PolicyFiles::geometric(),
        seed: first_seed,
        record: false,
    })
    .vehicles()
    .to_vec();
    let (mut node, endpoint) = Node::open(&args, run.clone(), &ids).await?;
    out(&SimLine::Ready {
        endpoint,
        run: run.as_str().to_string(),
    })?;
    let mut result = Ok(());
    for e in 0..args.episodes {
        let spec = EpisodeSpec {
            scenario: &sc,
            planner,
            policies: &PolicyFiles::geometric(),
            seed: first_seed + e,
            record: args.trace,
        };
        let pace = Pace {
            episode: e,
            wait_agents,
            status_every,
        };
        let outcome = match args.clock {
            ClockMode::Lockstep => {
                lockstep_episode(&mut node, &spec, &pace, &ids, tick_timeout).await
            }
            ClockMode::Realtime => {
                realtime_episode(&mut node, &spec, &pace, &ids, args.speed).await
            }
        };
        match outcome {
            Ok(ep) => out(&SimLine::Episode(Box::new(ep)))?,
            Err(err) => {
                result = Err(err);
                break;
            }
        }
    }
    let Node { session, .. } = node;
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the Zenoh session: {e}"))?;
    result
}

/// Per-episode settings shared by both clocks.
struct Pace {
    episode: u64,
    wait_agents: Duration,
    status_every: Duration,
}

/// Status lines at most every `every`.
struct StatusClock {
    every: Duration,
    last: Instant,
    last_tick: u64,
}

impl StatusClock {
    fn new(every: Duration) -> Self {
        StatusClock {
            every,
            last: Instant::now(),
            last_tick: 0,
        }
    }

    fn tick(
        &mut self,
        node: &Node,
        spec: &EpisodeSpec,
        episode: u64,
        tick: u64,
        misses: &BTreeMap<VehicleId, u64>,
    ) -> Result<()> {
        if self.every.is_zero() || self.last.elapsed() < self.every {
            return Ok(());
        }
        let elapsed = self.last.elapsed().as_secs_f64();
        out(&SimLine::Status(Status {
            episode,
            seed: spec.seed,
            tick,
            time: tick as f64 * spec.scenario.mission.dt,
            live: node.live.len(),
            vehicles: misses.len(),
            misses: misses.values().sum(),
            dropped: node.drops.counts().total(),
            ticks_per_s: (tick + 1 - self.last_tick) as f64 / elapsed,
        }))?;
        self.last = Instant::now();
        self.last_tick = tick + 1;
        Ok(())
    }
}

/// One episode in progress, whatever the clock: the ocean and the per-vehicle
/// bookkeeping (held commands, misses, policy fallbacks) both clocks keep.
struct Episode<'s> {
    spec: &'s EpisodeSpec<'s>,
    number: u64,
    tag: EpisodeTag,
    ocean: Ocean,
    ids: &'s [VehicleId],
    started: Instant,
    status: StatusClock,
    /// Each vehicle's latest command, applied again when it misses a tick.
    held: BTreeMap<VehicleId, Command>,
    misses: BTreeMap<VehicleId, u64>,
    /// Each vehicle's latest reported policy-fallback count (cumulative).
    fallbacks: BTreeMap<VehicleId, u64>,
}

impl<'s> Episode<'s> {
    /// Builds the episode's ocean, then waits for every vehicle's token.
    async fn start(
        node: &mut Node,
        spec: &'s EpisodeSpec<'s>,
        pace: &Pace,
        ids: &'s [VehicleId],
    ) -> Result<Episode<'s>> {
        let ocean = Ocean::new(spec);
        node.await_vehicles(ids, pace.wait_agents).await?;
        let episode = u32::try_from(pace.episode).context("more than 2³² episodes")?;
        Ok(Episode {
            spec,
            number: pace.episode,
            tag: EpisodeTag {
                sim: node.instance,
                episode,
            },
            ocean,
            ids,
            started: Instant::now(),
            status: StatusClock::new(pace.status_every),
            held: ids.iter().map(|&v| (v, Command::Hold)).collect(),
            misses: ids.iter().map(|&v| (v, 0)).collect(),
            fallbacks: BTreeMap::new(),
        })
    }

    /// Takes `v`'s actuators as its command from now on.
    fn apply(&mut self, v: VehicleId, a: &Actuators) {
        self.held.insert(v, a.command);
        self.fallbacks.insert(v, a.policy_fallbacks);
    }

    /// Applies every vehicle's command for one dt — counting a miss for each
    /// vehicle not in `fresh` — and prints a status line when one is due.
    fn advance(&mut self, node: &Node, tick: u64, fresh: &BTreeSet<VehicleId>) -> Result<()> {
        let mut commands = Vec::with_capacity(self.ids.len());
        for v in self.ids {
            if !fresh.contains(v) {
                *self.misses.entry(*v).or_default() += 1;
            }
            commands.push(self.held[v]);
        }
        self.ocean.advance(&commands);
        self.status
            .tick(node, self.spec, self.number, tick, &self.misses)
    }

    /// The episode's line: the ocean's result with the fallbacks the agents
    /// reported, and the transport's counters.
    fn finish(
        self,
        node: &Node,
        clock: ClockMode,
        late: u64,
        realtime: Option<RealtimeStats>,
    ) -> SimEpisode {
        let wall_s = self.started.elapsed().as_secs_f64();
        let mut result = self.ocean.finish();
        result.policy_fallbacks = self.fallbacks.values().sum();
        let trace = self.spec.record.then(|| std::mem::take(&mut result.trace));
        let detections = self
            .spec
            .record
            .then(|| std::mem::take(&mut result.detections));
        SimEpisode {
            ticks_per_s: result.ticks as f64 / wall_s.max(1e-9),
            result,
            misses: self
                .misses
                .into_iter()
                .map(|(v, n)| (v.to_string(), n))
                .collect(),
            clock,
            late,
            dropped: node.drops.counts().clone(),
            realtime,
            wall_s,
            trace,
            detections,
        }
    }
}

async fn lockstep_episode(
    node: &mut Node,
    spec: &EpisodeSpec<'_>,
    pace: &Pace,
    ids: &[VehicleId],
    tick_timeout: Duration,
) -> Result<SimEpisode> {
    let mut ep = Episode::start(node, spec, pace, ids).await?;
    while let Some(sensing) = ep.ocean.sense() {
        let (tick, now) = (ep.ocean.world().tick(), ep.ocean.world().time());
        let deliveries = ep.ocean.deliver(now);
        // A vehicle that joins during the tick missed its sensors: wait for it
        // from the next tick on.
        let expected = node.live.clone();
        node.publish_tick(ep.tag, tick, now, &sensing, deliveries, ids, true)
            .await?;
        let mut reports: BTreeMap<VehicleId, Report> =
            ids.iter().map(|&v| (v, Report::default())).collect();
        let deadline = Instant::now() + tick_timeout;
        loop {
            let waiting = ids
                .iter()
                .any(|v| expected.contains(v) && node.live.contains(v) && !reports[v].complete());
            if !waiting {
                break;
            }
            match node.wait(Some(deadline)).await {
                Wake::Message(Incoming::Sample {
                    key,
                    payload,
                    attachment,
                }) => node.intake(&key, &payload, attachment.as_deref(), tick, &mut reports),
                Wake::Message(Incoming::Liveliness { key, alive }) => node.liveliness(&key, alive),
                Wake::Deadline => break,
                Wake::Stop => anyhow::bail!("interrupted at tick {tick} of episode {}", ep.number),
            }
        }
        // Frames go to the emulator in the ocean's vehicle order (formation by
        // formation, not VehicleId order), then frame order, as the in-process
        // loop submits them.
        let mut fresh = BTreeSet::new();
        for &v in ids {
            let r = reports.remove(&v).unwrap_or_default();
            if !r.complete() {
                continue;
            }
            let a = r.actuators.expect("complete reports have actuators");
            for (_, (dst, payload)) in r.frames.into_iter().take(a.frames_sent as usize) {
                ep.ocean.submit(v, dst, payload);
            }
            ep.apply(v, &a);
            fresh.insert(v);
        }
        ep.advance(node, tick, &fresh)?;
    }
    Ok(ep.finish(node, ClockMode::Lockstep, 0, None))
}

/// Milliseconds by which `actual` is past `scheduled` (0 when early).
fn late_ms(actual: Instant, scheduled: Instant) -> f64 {
    actual.saturating_duration_since(scheduled).as_secs_f64() * 1e3
}

async fn realtime_episode(
    node: &mut Node,
    spec: &EpisodeSpec<'_>,
    pace: &Pace,
    ids: &[VehicleId],
    speed: f64,
) -> Result<SimEpisode> {
    let mut ep = Episode::start(node, spec, pace, ids).await?;
    let dt = spec.scenario.mission.dt;
    let started = ep.started;
    // Wall instant of simulated time `t`.
    let wall = |t: f64| started + Duration::from_secs_f64(t / speed);
    let mut rx_index: BTreeMap<VehicleId, u32> = BTreeMap::new();
    let (mut jitter, mut frame_error) = (Vec::new(), Vec::new());
    let mut late = 0u64;
    while let Some(sensing) = ep.ocean.sense() {
        let (tick, now) = (ep.ocean.world().tick(), ep.ocean.world().time());
        jitter.push(late_ms(Instant::now(), wall(now)));
        let due = ep.ocean.deliver(now);
        node.publish_rx(ep.tag, tick, due, &mut rx_index).await?;
        node.publish_tick(ep.tag, tick, now, &sensing, Vec::new(), ids, false)
            .await?;
        let end = now + dt;
        let mut fresh: BTreeSet<VehicleId> = BTreeSet::new();
        loop {
            // Frames due inside this tick go out at their arrival time, for the
            // receiver's next step; the rest wait for a later tick.
            let next = ep.ocean.next_due().filter(|&at| at < end).unwrap_or(end);
            match node.wait(Some(wall(next))).await {
                Wake::Message(Incoming::Sample {
                    key,
                    payload,
                    attachment,
                }) => {
                    let Some(input) = node.input(&key, &payload, attachment.as_deref()) else {
                        continue;
                    };
                    let (v, t) = input.origin();
                    if !ep.held.contains_key(&v) || t > tick {
                        node.drops.drop(
                            Cause::Mismatch,
                            &key,
                            format!("{v} tick {t} is not of this episode up to tick {tick}"),
                        );
                        continue;
                    }
                    match input {
                        Input::Actuators(_, a) => {
                            ep.apply(v, &a);
                            if t == tick {
                                fresh.insert(v);
                            } else {
                                late += 1;
                            }
                        }
                        Input::Frame { tag, payload, .. } => {
                            // Sent now, in simulated time, as far as the link can tell.
                            let sent = (started.elapsed().as_secs_f64() * speed).min(end);
                            ep.ocean.submit_at(v, tag.dst, payload, sent);
                        }
                    }
                }
                Wake::Message(Incoming::Liveliness { key, alive }) => node.liveliness(&key, alive),
                Wake::Deadline if next >= end => break,
                Wake::Deadline => {
                    let due = ep.ocean.deliver(next);
                    let sent = Instant::now();
                    frame_error.extend(due.iter().map(|d| late_ms(sent, wall(d.at))));
                    node.publish_rx(ep.tag, tick + 1, due, &mut rx_index)
                        .await?;
                }
                Wake::Stop => anyhow::bail!("interrupted at tick {tick} of episode {}", ep.number),
            }
        }
        ep.advance(node, tick, &fresh)?;
    }
    let frames = frame_error.len();
    let stats = RealtimeStats {
        tick_jitter_ms_p50: quantile(&mut jitter, 0.5),
        tick_jitter_ms_p99: quantile(&mut jitter, 0.99),
        frame_delay_error_ms_p99: quantile(&mut frame_error, 0.99),
        frames,
    };
    Ok(ep.finish(node, ClockMode::Realtime, late, Some(stats)))
}

/// `hhma-sim`'s main: parses flags, runs, maps errors to exit codes.
pub fn main() -> std::process::ExitCode {
    use clap::Parser;
    crate::init_logging();
    let args = SimArgs::parse();
    crate::exit_code(crate::block_on(run(args)))
}

/// The tokio runtime every node runs on (Zenoh 1.x needs the multi-threaded one).
pub fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the tokio runtime")
}
