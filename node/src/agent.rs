//! The vehicle agents `hhma-uuv`, `hhma-usv`, `hhma-uav`: the Zenoh/tokio
//! shell around an [`AgentCore`] (docs/architecture.md#the-rehearsal-over-zenoh).
//!
//! An agent builds its vehicle computer (refusing bad policy files before it
//! joins), subscribes to its `sensors`, `welcome` and two `rx` keys and the
//! sim's liveliness, declares its own liveliness token, and loops: hand each
//! sample to the core, wake it for its next hello, publish what it yields.
//! The handshake, the tick assembly and every check of what arrives are the
//! core's.

use crate::inbox::{self, Subscription};
use crate::policies::PolicyArgs;
use crate::session::{self, ZenohArgs};
use crate::signal::{self, Stop};
use crate::usage;
use anyhow::Result;
use hhma_agents::computer::VehicleComputer;
use hhma_agents::mission::uuv_controller;
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::PolicyFiles;
use hhma_agents::uav::UavComputer;
use hhma_agents::usv::UsvComputer;
use hhma_agents::uuv::UuvComputer;
use hhma_links::{Key, Link, Run, VehicleId};
use hhma_rehearsal::agent::{AgentConfig, AgentCore, Build, Fatal};
use hhma_rehearsal::drops::Drops;
use hhma_rehearsal::sim::Transmit;
use hhma_sim::config::Scenario;
use hhma_sim::world::UUVS_PER_FORMATION;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;
use zenoh::config::WhatAmI;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;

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
    if !hhma_agents::check::in_scenario(sc, v) {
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

/// How to build the computer of `id`, fresh for every episode.
fn builder(
    id: VehicleId,
    sc: &Scenario,
    planner: Option<PlannerKind>,
    files: PolicyFiles,
) -> Build {
    let sc = sc.clone();
    match id {
        VehicleId::Usv { f } => {
            let kind = planner.unwrap_or(PlannerKind::Oracle);
            Box::new(move || {
                let planner = kind.build(&sc, f as usize, &files)?;
                Ok(Box::new(UsvComputer::new(f, &sc, planner)) as Box<dyn VehicleComputer>)
            })
        }
        VehicleId::Uuv { .. } => Box::new(move || {
            let controller = uuv_controller(&sc, &files)?;
            Ok(Box::new(UuvComputer::new(id, &sc, controller)) as Box<dyn VehicleComputer>)
        }),
        VehicleId::Uav => {
            Box::new(move || Ok(Box::new(UavComputer::new(&sc)) as Box<dyn VehicleComputer>))
        }
    }
}

/// A random id per process start (std's RandomState draws its keys from the OS).
fn instance() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    std::collections::hash_map::RandomState::new()
        .build_hasher()
        .finish()
}

async fn publishers(
    session: &zenoh::Session,
    run: &Run,
    id: VehicleId,
) -> Result<HashMap<Key, Publisher<'static>>> {
    let mut out = HashMap::new();
    // The frames are batched: the express actuators that follow each tick's
    // frames flush them, one write to the sim per tick instead of one each.
    for (key, express) in [
        (
            Key::LinkTx {
                link: Link::Acoustic,
                src: id,
            },
            false,
        ),
        (
            Key::LinkTx {
                link: Link::Rf,
                src: id,
            },
            false,
        ),
        (Key::Actuators(id), true),
        (Key::Hello(id), true),
    ] {
        out.insert(
            key,
            session::publisher(session, key.to_keyexpr(run), express).await?,
        );
    }
    if id == VehicleId::Uav {
        let key = Key::HccSummary.to_keyexpr(run);
        // Telemetry: best effort, so a slow HCC can never hold a lockstep
        // tick; batched, it leaves with the UAV's actuators.
        let p = session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Drop)
            .await
            .map_err(|e| anyhow::anyhow!("declaring a publisher on '{key}': {e}"))?;
        out.insert(Key::HccSummary, p);
    }
    Ok(out)
}

async fn publish(publishers: &HashMap<Key, Publisher<'static>>, t: Transmit) -> Result<()> {
    let Some(p) = publishers.get(&t.key) else {
        anyhow::bail!("no publisher for {:?}", t.key);
    };
    let put = p.put(t.payload);
    let put = if t.attachment.is_empty() {
        put
    } else {
        put.attachment(t.attachment)
    };
    put.await
        .map_err(|e| anyhow::anyhow!("publishing on '{}': {e}", p.key_expr()))
}

async fn run(role: Role, args: AgentArgs, spec: Spec) -> Result<()> {
    let sc = Scenario::from_file(&args.config).map_err(usage)?;
    let id = vehicle(role, &args.id, &sc)?;
    let run = Run::new(args.run.clone()).map_err(usage)?;
    let planner = match (id, &spec.planner) {
        (VehicleId::Usv { .. }, p) => {
            let name = p.clone().unwrap_or_else(|| "oracle".to_string());
            Some(name.parse::<PlannerKind>().map_err(usage)?)
        }
        _ => None,
    };
    let cfg = AgentConfig {
        id,
        run: run.clone(),
        planner: planner.map(|p| p.name().to_string()),
        scenario: sc.clone(),
        agent: instance(),
    };
    // A policy file that is missing or breaks its contract is refused here, once,
    // before the agent joins: exit code 2 and the contract in one line.
    let mut core = AgentCore::new(cfg, builder(id, &sc, planner, spec.files), Instant::now())
        .map_err(usage)?;
    let mut stop: Stop = signal::stop_on_signals()?;
    let zcfg = session::config(&args.zenoh, WhatAmI::Client, None)?;
    let what = format!("{} {id}", role.binary());
    // Waiting for the router can take forever: let a signal end it.
    let session = tokio::select! {
        s = session::open(zcfg, &what) => s?,
        _ = signal::stopped(&mut stop) => return Ok(()),
    };
    let (txc, mut rx) = inbox::Inbox::new();
    let mut keys = vec![
        Key::Sensors(id),
        Key::Welcome(id),
        Key::LinkRx {
            link: Link::Acoustic,
            dst: id,
        },
        Key::LinkRx {
            link: Link::Rf,
            dst: id,
        },
    ];
    if id == VehicleId::Uav {
        keys.push(Key::HccOverride);
    }
    let mut subs: Vec<Subscription> = Vec::new();
    for k in keys {
        subs.push(inbox::subscribe(&session, &k.to_keyexpr(&run), txc.clone()).await?);
    }
    // The sim's token: when it comes the agent says hello; when it goes the
    // agent waits (its session keeps retrying the router) for the sim that
    // comes back.
    subs.push(inbox::liveliness(&session, &Key::SimAlive.to_keyexpr(&run), txc.clone()).await?);
    let publishers = publishers(&session, &run, id).await?;
    let alive = Key::Alive(id).to_keyexpr(&run);
    let token = session
        .liveliness()
        .declare_token(alive.clone())
        .await
        .map_err(|e| anyhow::anyhow!("declaring the liveliness token '{alive}': {e}"))?;
    tracing::info!("{what}: alive on '{alive}'");
    let result = loop {
        while let Some(t) = core.poll_transmit() {
            publish(&publishers, t).await?;
        }
        match core.fatal() {
            Some(Fatal::Refused(why)) => {
                break Err(usage(format!("{id}: the sim refused this agent: {why}")))
            }
            Some(Fatal::Build(why)) => break Err(anyhow::anyhow!("{why}")),
            None => {}
        }
        let sleep = async {
            match core.poll_timeout() {
                Some(t) => tokio::time::sleep_until(t.into()).await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            biased;
            _ = signal::stopped(&mut stop) => break Ok(()),
            m = rx.recv() => match m {
                Some(m) => core.handle(m, Instant::now()),
                None => break Ok(()),
            },
            _ = sleep => core.handle_timeout(Instant::now()),
        }
        core.shed(txc.take_shed());
    };
    drop(subs);
    token
        .undeclare()
        .await
        .map_err(|e| anyhow::anyhow!("undeclaring '{alive}': {e}"))?;
    let report = AgentReport {
        id: id.to_string(),
        ticks: core.stepped(),
        dropped: core.drops().clone(),
    };
    drop(publishers);
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the Zenoh session: {e}"))?;
    let mut stdout = std::io::stdout().lock();
    serde_json::to_writer(&mut stdout, &report)?;
    stdout.write_all(b"\n")?;
    result
}

/// A binary's main: parses its flags, runs until SIGINT/SIGTERM, prints an
/// [`AgentReport`] and maps errors to exit codes.
pub fn main(role: Role) -> std::process::ExitCode {
    crate::init_logging();
    let (args, spec) = match role {
        Role::Uuv => {
            let c = crate::parse_args::<UuvCli>();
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
            let c = crate::parse_args::<UsvCli>();
            let files = c.policies.given();
            let planner = Some(c.planner);
            (c.common, Spec { planner, files })
        }
        // The UAV runs no policy.
        Role::Uav => {
            let files = PolicyFiles::geometric();
            (
                crate::parse_args::<UavCli>().common,
                Spec {
                    planner: None,
                    files,
                },
            )
        }
    };
    crate::exit_code(crate::block_on(run(role, args, spec)))
}
