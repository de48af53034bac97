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
use crate::policies::PolicyArgs;
use crate::session::{self, ZenohArgs};
use crate::signal::{self, Stop};
use crate::tags::{self, EpisodeTag, RxTag, SensorsTag, TxTag};
use crate::usage;
use anyhow::Result;
use hhma_agents::mission::uuv_controller;
use hhma_agents::outbox::{link_between, Outbox};
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::{PolicyError, PolicyFiles};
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

/// `hhma-uuv` flags. Of the policy flags it uses `--moving-policy` (π^M; without
/// it the geometric controller drives) and `--backend`.
#[derive(Debug, clap::Parser)]
#[command(name = "hhma-uuv", version, about = "UUV computer as a Zenoh agent")]
pub struct UuvCli {
    #[command(flatten)]
    pub common: AgentArgs,
    #[command(flatten)]
    pub policies: PolicyArgs,
}

/// `hhma-usv` flags. Of the policy flags it uses `--estimating-policy`,
/// `--planning-policy` (with `--planner rl`) and `--backend`.
#[derive(Debug, clap::Parser)]
#[command(name = "hhma-usv", version, about = "USV computer as a Zenoh agent")]
pub struct UsvCli {
    #[command(flatten)]
    pub common: AgentArgs,
    /// Planner for the formation (the sim's `--planner`).
    #[arg(long, default_value = "oracle")]
    pub planner: String,
    #[command(flatten)]
    pub policies: PolicyArgs,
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

    /// Policy actions replaced by a safe default so far this episode.
    fn fallbacks(&self) -> u64 {
        match self {
            Computer::Uuv(c) => c.fallbacks(),
            Computer::Usv(c) => c.fallbacks(),
            Computer::Uav(_) => 0,
        }
    }
}

/// How to build a fresh computer (at start and for every new episode, as the
/// in-process loop does): loading policy files can fail.
type Build = Box<dyn Fn() -> Result<Computer, PolicyError>>;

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
    episode: Option<EpisodeTag>,
    last_tick: Option<u64>,
    /// Whether the last sensors came from a real-time sim (no frame count).
    realtime: bool,
    pending: BTreeMap<u64, Pending>,
    drops: DropLog,
    stepped: u64,
    tx: [Publisher<'static>; 2],
    actuators: Publisher<'static>,
    /// The UAV's summaries for the HCC (`hcc/summary`).
    hcc: Option<Publisher<'static>>,
}

fn link_index(link: Link) -> usize {
    match link {
        Link::Acoustic => 0,
        Link::Rf => 1,
    }
}

impl Agent {
    /// Moves to `episode` if it is newer, or from another sim; false for a
    /// message of an older episode of this sim.
    ///
    /// # Errors
    /// The fresh computer's policy files no longer load (the agent stops).
    fn enter(&mut self, episode: EpisodeTag) -> Result<bool> {
        match self.episode {
            Some(e) if e.sim == episode.sim && episode.episode < e.episode => Ok(false),
            Some(e) if e == episode => Ok(true),
            previous => {
                // The computer built at start is fresh for the first episode.
                if previous.is_some() {
                    tracing::info!(
                        "{}: episode {} of sim {:016x} begins, fresh computer",
                        self.id,
                        episode.episode,
                        episode.sim
                    );
                    self.computer = (self.build)().map_err(|e| {
                        anyhow::anyhow!(
                            "{}: building the computer for episode {}: {e}",
                            self.id,
                            episode.episode
                        )
                    })?;
                }
                self.episode = Some(episode);
                self.last_tick = None;
                self.pending.clear();
                Ok(true)
            }
        }
    }

    /// The sim's liveliness token came or went. Inputs buffered for the old sim
    /// will never complete: they are dropped. The next sensors name the sim's
    /// instance, which resets the computer if it is a new one.
    fn sim_liveliness(&mut self, alive: bool) {
        if alive {
            tracing::info!("{}: the sim is up", self.id);
        } else {
            // Also how every run ends: not a warning.
            tracing::info!("{}: the sim is gone; waiting for it to come back", self.id);
            self.pending.clear();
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
    fn intake(
        &mut self,
        key: &str,
        payload: &[u8],
        attachment: Option<&[u8]>,
    ) -> Result<Option<u64>> {
        let Some((parsed, env)) = inbox::open(&self.run, &mut self.drops, key, payload) else {
            return Ok(None);
        };
        match parsed {
            Key::Sensors(v) if v == self.id => self.sensors(key, env, attachment),
            Key::LinkRx { dst, .. } if dst == self.id => self.frame(key, env, attachment),
            Key::HccOverride if self.id == VehicleId::Uav => {
                self.operator(key, env);
                Ok(None)
            }
            _ => {
                self.drops.drop(
                    Cause::UnknownKey,
                    key,
                    format!("expected {}'s sensors or rx keys", self.id),
                );
                Ok(None)
            }
        }
    }

    fn sensors(
        &mut self,
        key: &str,
        env: Envelope,
        attachment: Option<&[u8]>,
    ) -> Result<Option<u64>> {
        let Some(tag) = inbox::tag::<SensorsTag>(&mut self.drops, key, attachment, "SensorsTag")
        else {
            return Ok(None);
        };
        if env.sender != self.id
            || matches!(
                env.body,
                Body::Link(_) | Body::Clock(_) | Body::Actuators(_)
            )
        {
            let why = format!("expected sensors of {}", self.id);
            self.drops.drop(Cause::Mismatch, key, why);
            return Ok(None);
        }
        if !self.enter(tag.episode)? || self.is_past(env.tick) {
            let why = format!(
                "sensors of episode {} tick {}",
                tag.episode.episode, env.tick
            );
            self.drops.drop(Cause::Late, key, why);
            return Ok(None);
        }
        self.realtime = tag.rx_frames.is_none();
        self.slot(env.tick).sensors = Some((env.body, tag.rx_frames));
        Ok(Some(env.tick))
    }

    /// An operator override from the HCC: the UAV computer sends it on to the
    /// USV at its next step.
    fn operator(&mut self, key: &str, env: Envelope) {
        let (Body::Link(LinkMsg::Override(o)), Computer::Uav(uav)) = (env.body, &mut self.computer)
        else {
            return self
                .drops
                .drop(Cause::Mismatch, key, "expected an operator Override");
        };
        if uav.relay(o) {
            tracing::info!("{}: relaying the operator's {o:?}", self.id);
        } else {
            let why = format!(
                "override for formation {}, not in the scenario",
                o.formation
            );
            self.drops.drop(Cause::Mismatch, key, why);
        }
    }

    fn frame(
        &mut self,
        key: &str,
        env: Envelope,
        attachment: Option<&[u8]>,
    ) -> Result<Option<u64>> {
        let Some(tag) = inbox::tag::<RxTag>(&mut self.drops, key, attachment, "RxTag") else {
            return Ok(None);
        };
        let Body::Link(msg) = env.body else {
            self.drops
                .drop(Cause::Mismatch, key, "expected a link message");
            return Ok(None);
        };
        if !self.enter(tag.episode)? {
            let why = format!("frame of episode {}", tag.episode.episode);
            self.drops.drop(Cause::Late, key, why);
            return Ok(None);
        }
        // In real time a frame that arrives after its step goes to the next.
        let tick = match self.last_tick {
            Some(last) if tag.tick <= last && self.realtime => last + 1,
            Some(last) if tag.tick <= last => {
                let why = format!("frame for tick {}, stepped {last}", tag.tick);
                self.drops.drop(Cause::Late, key, why);
                return Ok(None);
            }
            _ => tag.tick,
        };
        self.slot(tick).frames.insert(tag.index, (env.sender, msg));
        Ok(Some(tick))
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
        // The UAV's summary for the HCC rides in the same batch, before the
        // actuators that flush it.
        if let (Some(hcc), Computer::Uav(uav)) = (&self.hcc, &self.computer) {
            let env = Envelope {
                tick: t,
                sender: self.id,
                body: Body::Link(LinkMsg::Hcc(uav.hcc_summary(t))),
            };
            hcc.put(wire::encode(&env))
                .await
                .map_err(|e| anyhow::anyhow!("publishing on '{}': {e}", hcc.key_expr()))?;
        }
        let env = Envelope {
            tick: t,
            sender: self.id,
            body: Body::Actuators(Actuators {
                tick: t,
                frames_sent: sent,
                command: outbox.command,
                policy_fallbacks: self.computer.fallbacks(),
            }),
        };
        self.actuators
            .put(wire::encode(&env))
            .await
            .map_err(|e| anyhow::anyhow!("publishing on '{}': {e}", self.actuators.key_expr()))
    }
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

/// What the binary's flags say to build, beyond the common ones.
struct Spec {
    /// The USV's planner (`None` for the other roles).
    planner: Option<String>,
    files: PolicyFiles,
}

async fn run(role: Role, args: AgentArgs, spec: Spec) -> Result<()> {
    let sc = Scenario::from_file(&args.config).map_err(usage)?;
    let id = vehicle(role, &args.id, &sc)?;
    let run = Run::new(args.run.clone()).map_err(usage)?;
    let files = spec.files;
    let build: Build = match id {
        VehicleId::Usv { f } => {
            let name = spec.planner.unwrap_or_else(|| "oracle".to_string());
            let kind: PlannerKind = name.parse().map_err(usage)?;
            Box::new(move || {
                let planner = kind.build(&sc, f as usize, &files)?;
                Ok(Computer::Usv(Box::new(UsvComputer::new(f, &sc, planner))))
            })
        }
        VehicleId::Uuv { .. } => Box::new(move || {
            let controller = uuv_controller(&sc, &files)?;
            Ok(Computer::Uuv(UuvComputer::new(id, &sc, controller)))
        }),
        VehicleId::Uav => Box::new(move || Ok(Computer::Uav(UavComputer::new(&sc)))),
    };
    // A policy file that is missing or breaks its contract is refused here, once,
    // before the agent joins: exit code 2 and the contract in one line.
    let computer = build().map_err(usage)?;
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
            txc.clone(),
        )
        .await?,
        // The sim's token: its loss is logged, and the agent waits (its session
        // keeps retrying the router) for the sim that comes back.
        inbox::liveliness(&session, &Key::SimAlive.to_keyexpr(&run), txc.clone()).await?,
    ];
    let txc_hcc = txc;
    // The frames are batched: the express actuators that follow each tick's
    // frames flush them, one write to the sim per tick instead of one each.
    // The frames are batched: the express actuators that follow each tick's
    // frames flush them, one write to the sim per tick instead of one each.
    let tx_key = |link| Key::LinkTx { link, src: id }.to_keyexpr(&run);
    let tx = [
        session::publisher(&session, tx_key(Link::Acoustic), false).await?,
        session::publisher(&session, tx_key(Link::Rf), false).await?,
    ];
    let actuators = session::publisher(&session, Key::Actuators(id).to_keyexpr(&run), true).await?;
    let mut subs = subs;
    let hcc = match id {
        VehicleId::Uav => {
            subs.push(
                inbox::subscribe(&session, &Key::HccOverride.to_keyexpr(&run), txc_hcc).await?,
            );
            let key = Key::HccSummary.to_keyexpr(&run);
            // Best effort (a slow HCC must never hold a lockstep tick) and
            // batched: it leaves with the UAV's actuators.
            let p = session
                .declare_publisher(key.clone())
                .congestion_control(CongestionControl::Drop)
                .await
                .map_err(|e| anyhow::anyhow!("declaring a publisher on '{key}': {e}"))?;
            Some(p)
        }
        _ => None,
    };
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
        computer,
        build,
        episode: None,
        last_tick: None,
        realtime: false,
        pending: BTreeMap::new(),
        drops: DropLog::new(what.clone()),
        stepped: 0,
        tx,
        actuators,
        hcc,
    };
    loop {
        tokio::select! {
            biased;
            _ = signal::stopped(&mut stop) => break,
            m = rx.recv() => match m {
                Some(Incoming::Sample { key, payload, attachment }) => {
                    if let Some(t) = agent.intake(&key, &payload, attachment.as_deref())? {
                        agent.try_step(t).await?;
                    }
                }
                Some(Incoming::Liveliness { alive, .. }) => agent.sim_liveliness(alive),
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
    let Agent {
        tx, actuators, hcc, ..
    } = agent;
    drop((tx, actuators, hcc));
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
    let (args, spec) = match role {
        Role::Uuv => {
            let c = UuvCli::parse();
            let files = c.policies.given();
            (
                c.common,
                Spec {
                    planner: None,
                    files,
                },
            )
        }
        Role::Usv => {
            let c = UsvCli::parse();
            let files = c.policies.given();
            let planner = Some(c.planner);
            (c.common, Spec { planner, files })
        }
        // The UAV runs no policy.
        Role::Uav => {
            let files = PolicyFiles::geometric();
            (
                UavCli::parse().common,
                Spec {
                    planner: None,
                    files,
                },
            )
        }
    };
    crate::exit_code(crate::block_on(run(role, args, spec)))
}
