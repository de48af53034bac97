//! The vehicle agents `hhma-uuv`, `hhma-usv`, `hhma-uav`: thin Zenoh adapters
//! around the sans-IO vehicle computers of `hhma-agents`.
//!
//! An agent subscribes to its `sensors` and its two `rx` keys, declares its
//! liveliness token, and steps its computer once per tick when it holds that tick's
//! sensors and every frame the sim says it delivered ([`SensorsTag`]); in real time
//! it steps on the sensors with whatever has arrived. It then publishes its frames
//! on its `tx` keys ([`TxTag`]) and its actuators, which carry `frames_sent`. The
//! inbox is handed to the computer in the sim's delivery order, so the computer
//! sees what it would see in the in-process loop.

use crate::drops::{Cause, DropLog, Drops};
use crate::inbox::{self, Incoming, Subscription};
use crate::session::{self, ZenohArgs};
use crate::signal::{self, Stop};
use crate::tags::{self, RxTag, SensorsTag, TxTag};
use crate::usage;
use anyhow::Result;
use hhma_agents::outbox::{link_between, Outbox};
use hhma_agents::planner::{Oracle, PlannerKind};
use hhma_agents::policy::PolicyFiles;
use hhma_agents::uav::UavComputer;
use hhma_agents::usv::UsvComputer;
use hhma_agents::uuv::UuvComputer;
use hhma_links::msg::{Actuators, LinkMsg};
use hhma_links::wire::{self, Body, Envelope};
use hhma_links::{Key, Link, Run, VehicleId};
use hhma_sim::config::Scenario;
use hhma_sim::world::UUVS_PER_FORMATION;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use tokio::sync::mpsc;
use zenoh::config::WhatAmI;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;

/// Ticks of inputs an agent buffers ahead of its computer before dropping the
/// oldest: bounds memory whatever arrives.
const MAX_PENDING_TICKS: usize = 64;

/// The three kinds of vehicle computer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    Uuv,
    Usv,
    Uav,
}

impl Role {
    fn binary(self) -> &'static str {
        match self {
            Role::Uuv => "hhma-uuv",
            Role::Usv => "hhma-usv",
            Role::Uav => "hhma-uav",
        }
    }
}

/// Flags every agent takes.
#[derive(Debug, clap::Args)]
pub struct AgentArgs {
    /// Vehicle id: `f<k>/uuv<i>`, `f<k>/usv` or `uav`.
    #[arg(long)]
    pub id: String,
    /// Scenario file (TOML): the same one the sim runs.
    #[arg(long, default_value = "configs/paper.toml")]
    pub config: PathBuf,
    /// Run name (the sim's `--run`).
    #[arg(long, default_value = "hhma")]
    pub run: String,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// `hhma-uuv` flags.
#[derive(Debug, clap::Parser)]
#[command(name = "hhma-uuv", version, about = "UUV computer as a Zenoh agent")]
pub struct UuvCli {
    #[command(flatten)]
    pub common: AgentArgs,
}

/// `hhma-usv` flags.
#[derive(Debug, clap::Parser)]
#[command(name = "hhma-usv", version, about = "USV computer as a Zenoh agent")]
pub struct UsvCli {
    #[command(flatten)]
    pub common: AgentArgs,
    /// Planner for the formation (the sim's `--planner`).
    #[arg(long, default_value = "oracle")]
    pub planner: String,
}

/// `hhma-uav` flags.
#[derive(Debug, clap::Parser)]
#[command(name = "hhma-uav", version, about = "UAV computer as a Zenoh agent")]
pub struct UavCli {
    #[command(flatten)]
    pub common: AgentArgs,
}

/// An agent's last stdout line, printed on shutdown.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AgentReport {
    pub id: String,
    /// Ticks the computer stepped (all episodes).
    pub ticks: u64,
    pub dropped: Drops,
}

enum Computer {
    Uuv(UuvComputer),
    /// Boxed: the USV computer is several times the others' size.
    Usv(Box<UsvComputer>),
    Uav(UavComputer),
}

impl Computer {
    /// Steps on `body`, or `None` when the body is not this computer's sensors.
    fn step(&mut self, tick: u64, body: &Body, inbox: &[(VehicleId, LinkMsg)]) -> Option<Outbox> {
        Some(match (self, body) {
            (Computer::Uuv(c), Body::UuvSensors(s)) => {
                let msgs: Vec<LinkMsg> = inbox.iter().map(|(_, m)| m.clone()).collect();
                c.step(tick, s, &msgs)
            }
            (Computer::Usv(c), Body::UsvSensors(s)) => c.step(tick, s, inbox),
            (Computer::Uav(c), Body::UavSensors(s)) => c.step(tick, s, inbox),
            _ => return None,
        })
    }
}

/// How to build a fresh computer (at start and for every new episode).
type Build = Box<dyn Fn() -> Computer>;

/// One tick's inputs as they arrive.
#[derive(Default)]
struct Pending {
    sensors: Option<(Body, Option<u32>)>,
    frames: BTreeMap<u32, (VehicleId, LinkMsg)>,
}

struct Agent {
    id: VehicleId,
    run: Run,
    build: Build,
    computer: Computer,
    episode: Option<u32>,
    last_tick: Option<u64>,
    /// Whether the last sensors came from a real-time sim (no frame count).
    realtime: bool,
    pending: BTreeMap<u64, Pending>,
    drops: DropLog,
    stepped: u64,
    tx: [Publisher<'static>; 2],
    actuators: Publisher<'static>,
}

fn link_index(link: Link) -> usize {
    match link {
        Link::Acoustic => 0,
        Link::Rf => 1,
    }
}

impl Agent {
    /// Moves to `episode` if it is newer; false for a message of an older one.
    fn enter(&mut self, episode: u32) -> bool {
        match self.episode {
            Some(e) if episode < e => false,
            Some(e) if episode == e => true,
            _ => {
                if self.episode.is_some() {
                    tracing::info!("{}: episode {episode} begins, fresh computer", self.id);
                }
                self.episode = Some(episode);
                self.computer = (self.build)();
                self.last_tick = None;
                self.pending.clear();
                true
            }
        }
    }

    fn is_past(&self, tick: u64) -> bool {
        self.last_tick.is_some_and(|t| tick <= t)
    }

    fn slot(&mut self, tick: u64) -> &mut Pending {
        if !self.pending.contains_key(&tick) && self.pending.len() >= MAX_PENDING_TICKS {
            if let Some((old, _)) = self.pending.pop_first() {
                let key = Key::Sensors(self.id).to_keyexpr(&self.run);
                self.drops.drop(
                    Cause::Late,
                    &key,
                    format!("inputs of tick {old} never completed"),
                );
            }
        }
        self.pending.entry(tick).or_default()
    }

    /// Files one sample; returns the tick it may have completed.
    fn intake(&mut self, key: &str, payload: &[u8], attachment: Option<&[u8]>) -> Option<u64> {
        let parsed = match Key::parse(&self.run, key) {
            Ok(k) => k,
            Err(e) => {
                self.drops.drop(Cause::UnknownKey, key, e);
                return None;
            }
        };
        let env = match wire::decode(payload) {
            Ok(env) => env,
            Err(e) => {
                self.drops.drop(Cause::Undecodable, key, e);
                return None;
            }
        };
        match parsed {
            Key::Sensors(v) if v == self.id => {
                let tag: SensorsTag = match tags::decode(attachment, "SensorsTag") {
                    Ok(t) => t,
                    Err(e) => {
                        self.drops.drop(Cause::BadTag, key, e);
                        return None;
                    }
                };
                if env.sender != self.id
                    || matches!(
                        env.body,
                        Body::Link(_) | Body::Clock(_) | Body::Actuators(_)
                    )
                {
                    self.drops.drop(
                        Cause::Mismatch,
                        key,
                        format!("expected sensors of {}", self.id),
                    );
                    return None;
                }
                if !self.enter(tag.episode) || self.is_past(env.tick) {
                    self.drops.drop(
                        Cause::Late,
                        key,
                        format!("sensors of episode {} tick {}", tag.episode, env.tick),
                    );
                    return None;
                }
                self.realtime = tag.rx_frames.is_none();
                self.slot(env.tick).sensors = Some((env.body, tag.rx_frames));
                Some(env.tick)
            }
            Key::LinkRx { dst, .. } if dst == self.id => {
                let tag: RxTag = match tags::decode(attachment, "RxTag") {
                    Ok(t) => t,
                    Err(e) => {
                        self.drops.drop(Cause::BadTag, key, e);
                        return None;
                    }
                };
                let Body::Link(msg) = env.body else {
                    self.drops
                        .drop(Cause::Mismatch, key, "expected a link message");
                    return None;
                };
                if !self.enter(tag.episode) {
                    self.drops.drop(
                        Cause::Late,
                        key,
                        format!("frame of episode {}", tag.episode),
                    );
                    return None;
                }
                // In real time a frame that arrives after its step goes to the next.
                let tick = match self.last_tick {
                    Some(last) if tag.tick <= last && self.realtime => last + 1,
                    Some(last) if tag.tick <= last => {
                        self.drops.drop(
                            Cause::Late,
                            key,
                            format!("frame for tick {}, stepped {last}", tag.tick),
                        );
                        return None;
                    }
                    _ => tag.tick,
                };
                self.slot(tick).frames.insert(tag.index, (env.sender, msg));
                Some(tick)
            }
            _ => {
                self.drops.drop(
                    Cause::UnknownKey,
                    key,
                    format!("expected {}'s sensors or rx keys", self.id),
                );
                None
            }
        }
    }

    /// Steps tick `t` if its inputs are complete, and publishes the outcome.
    async fn try_step(&mut self, t: u64) -> Result<()> {
        let ready = self.pending.get(&t).is_some_and(|p| match &p.sensors {
            Some((_, Some(n))) => p.frames.len() as u64 >= *n as u64,
            Some((_, None)) => true,
            None => false,
        });
        if !ready {
            return Ok(());
        }
        // Everything up to t is consumed now: earlier frames (real time) first.
        let later = self.pending.split_off(&(t + 1));
        let mine = std::mem::replace(&mut self.pending, later);
        let mut sensors = None;
        let mut inbox = Vec::new();
        for (tick, p) in mine {
            inbox.extend(p.frames.into_values());
            if tick == t {
                sensors = p.sensors;
            }
        }
        let Some((body, _)) = sensors else {
            return Ok(());
        };
        self.last_tick = Some(t);
        let Some(outbox) = self.computer.step(t, &body, &inbox) else {
            let key = Key::Sensors(self.id).to_keyexpr(&self.run);
            self.drops.drop(
                Cause::Mismatch,
                &key,
                format!("sensors of another kind of vehicle than {}", self.id),
            );
            return Ok(());
        };
        self.stepped += 1;
        let mut sent = 0u32;
        for o in outbox.frames {
            let Some(link) = link_between(self.id, o.dst) else {
                continue;
            };
            let tag = tags::encode(&TxTag {
                dst: o.dst,
                index: sent,
            });
            let publisher = &self.tx[link_index(link)];
            publisher
                .put(wire::encode_link(t, self.id, &o.msg))
                .attachment(tag)
                .await
                .map_err(|e| anyhow::anyhow!("publishing on '{}': {e}", publisher.key_expr()))?;
            sent += 1;
        }
        let env = Envelope {
            tick: t,
            sender: self.id,
            body: Body::Actuators(Actuators {
                tick: t,
                frames_sent: sent,
                command: outbox.command,
            }),
        };
        self.actuators
            .put(wire::encode(&env))
            .await
            .map_err(|e| anyhow::anyhow!("publishing on '{}': {e}", self.actuators.key_expr()))
    }
}

async fn publisher(session: &zenoh::Session, key: String) -> Result<Publisher<'static>> {
    session
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Block)
        .express(true)
        .await
        .map_err(|e| anyhow::anyhow!("declaring a publisher on '{key}': {e}"))
}

/// Checks `--id` against the binary's role and the scenario.
fn vehicle(role: Role, id: &str, sc: &Scenario) -> Result<VehicleId> {
    let v: VehicleId = id.parse().map_err(|e| usage(format!("--id {id}: {e}")))?;
    let ok_role = matches!(
        (role, v),
        (Role::Uuv, VehicleId::Uuv { .. })
            | (Role::Usv, VehicleId::Usv { .. })
            | (Role::Uav, VehicleId::Uav)
    );
    if !ok_role {
        return Err(usage(format!(
            "--id {id}: {} runs a {:?} computer",
            role.binary(),
            role
        )));
    }
    let in_scenario = match v {
        VehicleId::Uav => true,
        VehicleId::Usv { f } => (f as usize) < sc.formations.len(),
        VehicleId::Uuv { f, i } => {
            (f as usize) < sc.formations.len() && (1..=UUVS_PER_FORMATION as u8).contains(&i)
        }
    };
    if !in_scenario {
        return Err(usage(format!(
            "--id {id}: the scenario has {} formation(s) of {UUVS_PER_FORMATION} UUVs",
            sc.formations.len()
        )));
    }
    Ok(v)
}

async fn run(role: Role, args: AgentArgs, planner: Option<String>) -> Result<()> {
    let sc = Scenario::from_file(&args.config).map_err(usage)?;
    let id = vehicle(role, &args.id, &sc)?;
    let run = Run::new(args.run.clone()).map_err(usage)?;
    let build: Build = match (role, id) {
        (Role::Usv, VehicleId::Usv { f }) => {
            let name = planner.unwrap_or_else(|| "oracle".to_string());
            let kind: PlannerKind = name.parse().map_err(usage)?;
            if kind.needs_policies() {
                return Err(usage(
                    "--planner rl: the Zenoh agents take no policy files yet; run it in process (hhma episode/eval --planner rl)",
                ));
            }
            // Only the rl planner loads files, so building the others cannot fail.
            let files = PolicyFiles::geometric();
            kind.build(&sc, f as usize, &files).map_err(usage)?;
            Box::new(move || {
                let planner = kind
                    .build(&sc, f as usize, &files)
                    .unwrap_or_else(|_| Box::new(Oracle));
                Computer::Usv(Box::new(UsvComputer::new(f, &sc, planner)))
            })
        }
        (Role::Uuv, _) => Box::new(move || Computer::Uuv(UuvComputer::new(id, &sc, None))),
        _ => Box::new(move || Computer::Uav(UavComputer::new(&sc))),
    };
    let mut stop: Stop = signal::stop_on_signals()?;
    let cfg = session::config(&args.zenoh, WhatAmI::Client, None)?;
    let what = format!("{} {id}", role.binary());
    // Waiting for the router can take forever: let a signal end it.
    let session = tokio::select! {
        s = session::open(cfg, &what) => s?,
        _ = signal::stopped(&mut stop) => return Ok(()),
    };
    let (txc, mut rx) = mpsc::unbounded_channel();
    let subs: Vec<Subscription> = vec![
        inbox::subscribe(&session, &Key::Sensors(id).to_keyexpr(&run), txc.clone()).await?,
        inbox::subscribe(
            &session,
            &Key::LinkRx {
                link: Link::Acoustic,
                dst: id,
            }
            .to_keyexpr(&run),
            txc.clone(),
        )
        .await?,
        inbox::subscribe(
            &session,
            &Key::LinkRx {
                link: Link::Rf,
                dst: id,
            }
            .to_keyexpr(&run),
            txc,
        )
        .await?,
    ];
    let tx = [
        publisher(
            &session,
            Key::LinkTx {
                link: Link::Acoustic,
                src: id,
            }
            .to_keyexpr(&run),
        )
        .await?,
        publisher(
            &session,
            Key::LinkTx {
                link: Link::Rf,
                src: id,
            }
            .to_keyexpr(&run),
        )
        .await?,
    ];
    let actuators = publisher(&session, Key::Actuators(id).to_keyexpr(&run)).await?;
    let alive = Key::Alive(id).to_keyexpr(&run);
    let token = session
        .liveliness()
        .declare_token(alive.clone())
        .await
        .map_err(|e| anyhow::anyhow!("declaring the liveliness token '{alive}': {e}"))?;
    tracing::info!("{what}: alive on '{alive}'");
    let mut agent = Agent {
        id,
        run,
        computer: build(),
        build,
        episode: None,
        last_tick: None,
        realtime: false,
        pending: BTreeMap::new(),
        drops: DropLog::new(what.clone()),
        stepped: 0,
        tx,
        actuators,
    };
    loop {
        tokio::select! {
            biased;
            _ = signal::stopped(&mut stop) => break,
            m = rx.recv() => match m {
                Some(Incoming::Sample { key, payload, attachment }) => {
                    if let Some(t) = agent.intake(&key, &payload, attachment.as_deref()) {
                        agent.try_step(t).await?;
                    }
                }
                Some(Incoming::Liveliness { .. }) => {}
                None => break,
            },
        }
    }
    drop(subs);
    token
        .undeclare()
        .await
        .map_err(|e| anyhow::anyhow!("undeclaring '{alive}': {e}"))?;
    let report = AgentReport {
        id: id.to_string(),
        ticks: agent.stepped,
        dropped: agent.drops.counts().clone(),
    };
    let Agent { tx, actuators, .. } = agent;
    drop((tx, actuators));
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the Zenoh session: {e}"))?;
    let mut stdout = std::io::stdout().lock();
    serde_json::to_writer(&mut stdout, &report)?;
    stdout.write_all(b"\n")?;
    Ok(())
}

/// A binary's main: parses its flags, runs until SIGINT/SIGTERM, prints an
/// [`AgentReport`] and maps errors to exit codes.
pub fn main(role: Role) -> std::process::ExitCode {
    use clap::Parser;
    crate::init_logging();
    let (args, planner) = match role {
        Role::Uuv => (UuvCli::parse().common, None),
        Role::Usv => {
            let c = UsvCli::parse();
            (c.common, Some(c.planner))
        }
        Role::Uav => (UavCli::parse().common, None),
    };
    crate::exit_code(crate::sim::runtime().and_then(|rt| rt.block_on(run(role, args, planner))))
}
