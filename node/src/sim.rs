//! The `hhma-sim` node: the Zenoh/tokio shell around a [`SimCore`]
//! (docs/architecture.md#over-zenoh-in-lockstep).
//!
//! The shell opens the session (a router by default), subscribes to the
//! vehicles' actuators, link `tx` keys, hellos and liveliness, declares the
//! publishers of every key the core writes, and loops: hand each sample to
//! the core, sleep until the core's next timeout, publish what it yields and
//! print its lines (one JSON object per stdout line, [`SimLine`], for
//! `hhma run`). Every rule of the protocol is in the core.

use crate::inbox::{self, Inbox, Incoming, Subscription};
use crate::session::{self, ZenohArgs, DEFAULT_ENDPOINT};
use crate::signal::{self, Stop};
use crate::usage;
use anyhow::{Context, Result};
use hhma_agents::planner::PlannerKind;
use hhma_links::{Key, Link, Run, VehicleId};
pub use hhma_rehearsal::lines::{ClockMode, RealtimeStats, SimEpisode, SimLine, Status};
use hhma_rehearsal::sim::{SimConfig, SimCore, Transmit};
use hhma_sim::config::Scenario;
use std::collections::HashMap;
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
    /// `lockstep`: a tick ends when every bound vehicle has reported it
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
    /// Seconds to wait before the first tick for every vehicle's agent to be
    /// live and bound (its hello answered).
    #[arg(long, default_value_t = 60.0)]
    pub wait_agents: f64,
    /// Ticks a vehicle may miss in a row keeping its last command; from then
    /// on it holds (a dead vehicle must not drive on), and the episode line
    /// counts those ticks under `held`.
    #[arg(long, default_value_t = 5)]
    pub hold_after: u64,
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
    /// Record the episode to this MCAP file (one episode only): every
    /// message on the wire, the true state, the scene and each frame's fate
    /// (docs/architecture.md#recording).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Serve the recording's channels live on this address over the Foxglove
    /// WebSocket protocol (one episode; Foxglove: Open connection, Foxglove
    /// WebSocket, ws://IP:PORT). The lockstep path never waits for it: what
    /// its queue cannot take is dropped and counted in the log.
    #[arg(long, value_name = "IP:PORT")]
    pub foxglove: Option<String>,
    /// Seconds the live view keeps serving after the episode ends.
    #[arg(long, value_name = "SECS", default_value_t = 0.0)]
    pub foxglove_linger: f64,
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

/// The session side of the sim: subscriptions feeding one inbox, and a
/// publisher for every key the core writes.
struct Shell {
    session: Session,
    _token: zenoh::liveliness::LivelinessToken,
    inbox: mpsc::Receiver<Incoming>,
    /// The subscriptions' side of `inbox`, for its shed count.
    intake: Inbox,
    _subs: Vec<Subscription>,
    stop: Stop,
    publishers: HashMap<Key, Publisher<'static>>,
    /// Real time: deadlines sleep on a blocking thread ([`Sleeper`]).
    precise: bool,
    /// The sleeper for the current deadline, reused by every wait on it.
    sleeper: Option<Sleeper>,
}

impl Shell {
    async fn open(args: &SimArgs, run: &Run, ids: &[VehicleId]) -> Result<(Shell, Option<String>)> {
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
        let mut cfg = session::config(&args.zenoh, mode, listen.as_deref())?;
        if !client {
            observers_drop(&mut cfg, run)?;
            if let Some(warning) = crate::exposure::open_warning(&cfg) {
                tracing::warn!("{warning}");
            }
        }
        let session = session::open(cfg, "hhma-sim").await?;
        let (tx, inbox) = Inbox::new();
        let subs = vec![
            inbox::subscribe(&session, &run.actuators_all(), tx.clone()).await?,
            inbox::subscribe(&session, &run.link_tx_all(Link::Acoustic), tx.clone()).await?,
            inbox::subscribe(&session, &run.link_tx_all(Link::Rf), tx.clone()).await?,
            inbox::subscribe(&session, &run.hello_all(), tx.clone()).await?,
            inbox::liveliness(&session, &run.alive_all(), tx.clone()).await?,
        ];
        let realtime = args.clock == ClockMode::Realtime;
        let mut publishers = HashMap::new();
        for &v in ids {
            // Lockstep batches a tick's frames until the express sensors flush
            // them: they reach the vehicle's session in one write. Real time
            // sends each frame at its emulated arrival time.
            let mut keys = vec![(Key::Sensors(v), true), (Key::Welcome(v), true)];
            for link in [Link::Acoustic, Link::Rf] {
                keys.push((Key::LinkRx { link, dst: v }, realtime));
            }
            for (key, express) in keys {
                let p = session::publisher(&session, key.to_keyexpr(run), express).await?;
                publishers.insert(key, p);
            }
        }
        let alive = Key::SimAlive.to_keyexpr(run);
        let token = session
            .liveliness()
            .declare_token(alive.clone())
            .await
            .map_err(|e| anyhow::anyhow!("declaring the liveliness token '{alive}': {e}"))?;
        let shell = Shell {
            session,
            _token: token,
            inbox,
            intake: tx,
            _subs: subs,
            stop: signal::stop_on_signals()?,
            publishers,
            precise: realtime,
            sleeper: None,
        };
        Ok((shell, listen))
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

    /// The messages already waiting in the inbox, and no more (a flood that
    /// keeps arriving is read after the deadline).
    fn queued(&mut self) -> Vec<Incoming> {
        let n = self.inbox.len();
        (0..n).map_while(|_| self.inbox.try_recv().ok()).collect()
    }

    async fn publish(&self, t: Transmit) -> Result<()> {
        let Some(p) = self.publishers.get(&t.key) else {
            // The core only writes keys of the scenario's vehicles.
            anyhow::bail!("no publisher for {:?}", t.key);
        };
        p.put(t.payload)
            .attachment(t.attachment)
            .await
            .map_err(|e| anyhow::anyhow!("publishing on '{}': {e}", p.key_expr()))
    }
}

/// The router's copies of what the vehicles send the sim (actuators, link
/// `tx` frames, hellos) drop instead of blocking when they leave it: the sim
/// reads them inside the router, so a copy that leaves goes to an observer,
/// and an observer that stopped reading must not hold a vehicle's link into
/// the router (docs/architecture.md#trust-boundary). Added to any QoS rules a
/// `--zenoh-config` file has.
fn observers_drop(cfg: &mut zenoh::Config, run: &Run) -> Result<()> {
    let mut rules: Vec<serde_json::Value> = cfg
        .get_json("qos/network")
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default();
    rules.push(serde_json::json!({
        "id": "hhma-observers-drop",
        "messages": ["put"],
        "flows": ["egress"],
        "key_exprs": [
            run.actuators_all(),
            run.link_tx_all(Link::Acoustic),
            run.link_tx_all(Link::Rf),
            run.hello_all(),
        ],
        "overwrite": { "congestion_control": "drop" },
    }));
    let rules = serde_json::to_string(&rules)?;
    cfg.insert_json5("qos/network", &rules)
        .map_err(|e| anyhow::anyhow!("zenoh config key 'qos/network' = {rules}: {e}"))
}

fn secs(name: &str, v: f64) -> Result<Duration> {
    Duration::try_from_secs_f64(v).map_err(|_| {
        usage(format!(
            "--{name} {v}: expected a non-negative number of seconds"
        ))
    })
}

/// The core's configuration from the flags, checked.
fn config(args: &SimArgs) -> Result<SimConfig> {
    let scenario = Scenario::from_file(&args.config).map_err(usage)?;
    let planner: PlannerKind = args.planner.parse().map_err(usage)?;
    let run = Run::new(args.run.clone()).map_err(usage)?;
    crate::checks::run_flags(args.episodes, args.speed, args.tick_timeout)?;
    let episodes = u32::try_from(args.episodes).map_err(|_| {
        usage(format!(
            "--episodes {}: at most {}",
            args.episodes,
            u32::MAX
        ))
    })?;
    if args.hold_after == 0 {
        return Err(usage("--hold-after must be at least 1"));
    }
    // std's RandomState draws its keys from the OS: a fresh value per process.
    let instance = {
        use std::hash::{BuildHasher, Hasher};
        std::collections::hash_map::RandomState::new()
            .build_hasher()
            .finish()
    };
    Ok(SimConfig {
        first_seed: args.seed.unwrap_or(scenario.seed),
        scenario,
        planner,
        episodes,
        clock: args.clock,
        speed: args.speed,
        tick_timeout: secs("tick-timeout", args.tick_timeout)?,
        wait_agents: secs("wait-agents", args.wait_agents)?,
        status_every: secs("status-every", args.status_every)?,
        hold_after: args.hold_after,
        trace: args.trace,
        run,
        instance,
    })
}

/// What the sim's recording can say of its run: the agents load the
/// policies, so it names only the scenario, the seed and the planner.
fn run_info(cfg: &SimConfig) -> hhma_record::RunInfo {
    hhma_record::RunInfo {
        seed: Some(cfg.first_seed),
        planner: Some(cfg.planner.name().to_string()),
        ..hhma_record::RunInfo::scenario(&cfg.scenario)
    }
}

/// Runs the sim node to the end of its episodes.
pub async fn run(args: SimArgs) -> Result<()> {
    if args.print_acl || args.print_vehicles {
        return crate::acl::print(&args.config, &args.run, args.print_acl);
    }
    let cfg = config(&args)?;
    if cfg.episodes > 1 {
        if args.record.is_some() {
            return Err(usage("--record records one episode: drop --episodes"));
        }
        if args.foxglove.is_some() {
            return Err(usage("--foxglove serves one episode: drop --episodes"));
        }
    }
    let linger = secs("foxglove-linger", args.foxglove_linger)?;
    let live = match &args.foxglove {
        Some(addr) => Some(hhma_record::LiveView::serve(addr).await.map_err(usage)?),
        None => None,
    };
    let foxglove = live.as_ref().map(hhma_record::LiveView::url);
    let recorder = match (&args.record, live) {
        (None, None) => None,
        (file, live) => Some(
            hhma_record::Recorder::start(&run_info(&cfg), file.as_deref(), live).map_err(usage)?,
        ),
    };
    if let Some(url) = &foxglove {
        // stdout is the SimLines'; `hhma run` prints the line from `Ready`.
        eprintln!("foxglove: serving {url}");
    }
    let run = cfg.run.clone();
    let mut core = SimCore::new(cfg, Instant::now());
    if let Some(r) = &recorder {
        core.set_tap(r.tap(hhma_record::WhenFull::Drop));
    }
    let (mut shell, endpoint) = Shell::open(&args, &run, core.vehicles()).await?;
    out(&SimLine::Ready {
        endpoint,
        run: run.as_str().to_string(),
        scenario: core.scenario_hash().to_string(),
        foxglove,
    })?;
    let result = loop {
        while let Some(t) = core.poll_transmit() {
            shell.publish(t).await?;
        }
        while let Some(line) = core.poll_line() {
            out(&line)?;
        }
        if let Some(outcome) = core.outcome() {
            break outcome.map_err(|e| anyhow::anyhow!(e));
        }
        let wake = shell.wait(core.poll_timeout()).await;
        core.shed(shell.intake.take_shed());
        match wake {
            Wake::Message(m) => core.handle(m, Instant::now()),
            Wake::Deadline => {
                // What arrived before the deadline counts as in time, even
                // when the loop itself was late to read it (a publication
                // blocked behind a congested subscriber, a loaded machine).
                let now = Instant::now();
                for m in shell.queued() {
                    core.handle(m, now);
                }
                core.handle_timeout(now);
            }
            Wake::Stop => break Err(anyhow::anyhow!("interrupted")),
        }
    };
    let Shell {
        session, mut stop, ..
    } = shell;
    // The episode's tap went with its ocean; a run cut short drops the core's.
    drop(core);
    if let Some(r) = recorder {
        let done = r.finish()?;
        if let Some(stats) = &done.file {
            tracing::info!(
                "recording: {} messages, {} dropped, {} bytes",
                stats.messages,
                stats.dropped,
                stats.bytes
            );
        }
        if let Some(live) = done.live {
            tracing::info!(
                "live view: {} messages, {} dropped (queue full)",
                live.messages(),
                done.dropped
            );
            if result.is_ok() {
                tokio::select! {
                    () = tokio::time::sleep(linger) => {}
                    () = signal::stopped(&mut stop) => {}
                }
            }
            live.close();
        }
    }
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the Zenoh session: {e}"))?;
    result
}

/// `hhma-sim`'s main: parses flags, runs, maps errors to exit codes.
pub fn main() -> std::process::ExitCode {
    crate::init_logging();
    let args: SimArgs = crate::parse_args();
    crate::exit_code(crate::block_on(run(args)))
}

/// The tokio runtime every node runs on (Zenoh 1.x needs the multi-threaded one).
pub fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the tokio runtime")
}
