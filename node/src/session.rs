//! Opening a node's Zenoh session from its command-line flags.
//!
//! Without `--zenoh-config`, a node gets a configuration fit for the rehearsal:
//! multicast scouting off (runs on one machine never find each other by accident),
//! explicit endpoints, and quick reconnection. With a file, the file is the
//! configuration (TLS, ACL, scouting…) and only `--connect`/`--listen` given on the
//! command line are applied on top.

use crate::usage;
use anyhow::{Context, Result};
use std::path::PathBuf;
use zenoh::config::WhatAmI;
use zenoh::Config;

/// Default endpoint of the sim's router.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// Zenoh flags every node accepts.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct ZenohArgs {
    /// Router (sim node or `zenohd`) to connect to, e.g. tcp/10.0.0.1:7447.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Option<String>,
    /// Full Zenoh configuration (JSON5): TLS, ACL, scouting, endpoints.
    #[arg(long, value_name = "FILE.json5")]
    pub zenoh_config: Option<PathBuf>,
}

/// The run an observer joins (`hhma record`, `hhma mavlink`): its name, the
/// session to it and its scenario file.
#[derive(Clone, Debug, clap::Args)]
pub struct RunArgs {
    /// Run name (the sim's `--run`).
    #[arg(long, default_value = "hhma")]
    pub run: String,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// The run's scenario (the sim's `--config`): its dt, vehicles, regions
    /// and `[geo]` origin.
    #[arg(long, default_value = "configs/paper.toml")]
    pub config: std::path::PathBuf,
}

impl RunArgs {
    /// The run's key prefix and its scenario, both checked (usage errors).
    pub fn resolve(&self) -> Result<(hhma_links::Run, hhma_sim::config::Scenario)> {
        let sc = hhma_sim::config::Scenario::from_file(&self.config).map_err(usage)?;
        let run = hhma_links::Run::new(self.run.clone()).map_err(usage)?;
        Ok((run, sc))
    }
}

fn insert(cfg: &mut Config, key: &str, value: &str) -> Result<()> {
    cfg.insert_json5(key, value)
        .map_err(|e| anyhow::anyhow!("zenoh config key '{key}' = {value}: {e}"))
}

fn endpoint_list(endpoint: &str) -> Result<String> {
    // Parsing catches a malformed endpoint here, with the flag's name, rather than
    // as an opaque error from inside the session.
    endpoint.parse::<zenoh::config::EndPoint>().map_err(|e| {
        usage(format!(
            "'{endpoint}' is not a Zenoh endpoint (like {DEFAULT_ENDPOINT}): {e}"
        ))
    })?;
    Ok(serde_json::to_string(&[endpoint])?)
}

/// Largest message a node accepts from a link (docs/architecture.md#trust-boundary):
/// the largest the rehearsal sends is a UAV's HCC summary, a few kB; Zenoh's
/// default (1 GiB) would let one peer make a node buffer anything.
pub const MAX_MESSAGE_BYTES: usize = 64 * 1024;

/// How long a lossless publication may wait for a congested link before
/// Zenoh closes that link (its `wait_before_close`; default 5 s): the bound
/// on how long a subscriber that stopped reading can hold lockstep
/// (docs/architecture.md#trust-boundary). A vehicle's queue never fills in
/// normal running (a tick's traffic is a few hundred bytes and every agent
/// reads all the time), so 1 s cuts only a reader that has stopped.
pub const WAIT_BEFORE_CLOSE: std::time::Duration = std::time::Duration::from_secs(1);

/// Caps the message sizes a node accepts and how long it blocks on a
/// congested link, on top of a `--zenoh-config` file too.
fn limits(cfg: &mut Config) -> Result<()> {
    insert(
        cfg,
        "transport/link/rx/max_message_size",
        &MAX_MESSAGE_BYTES.to_string(),
    )?;
    insert(
        cfg,
        "transport/link/tx/queue/congestion_control/block/wait_before_close",
        &WAIT_BEFORE_CLOSE.as_micros().to_string(),
    )
}

/// The session configuration of a node.
///
/// `mode` applies when no file is given. `listen` is set for a router; clients get
/// `args.connect` (or the default endpoint) and wait for their router forever.
pub fn config(args: &ZenohArgs, mode: WhatAmI, listen: Option<&str>) -> Result<Config> {
    let mut cfg = match &args.zenoh_config {
        Some(file) => Config::from_file(file).map_err(|e| {
            usage(format!(
                "{}: not a usable Zenoh configuration (JSON5 expected): {e}",
                file.display()
            ))
        })?,
        None => {
            let mut c = Config::default();
            insert(&mut c, "mode", &serde_json::to_string(&mode.to_str())?)?;
            insert(&mut c, "scouting/multicast/enabled", "false")?;
            // Clients retry their router forever, 100 ms at first: agents started
            // before the sim, or outliving a sim restart, join as soon as it is up.
            insert(&mut c, "connect/timeout_ms", "-1")?;
            insert(&mut c, "connect/exit_on_failure", "false")?;
            insert(
                &mut c,
                "connect/retry",
                "{period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2}",
            )?;
            if mode == WhatAmI::Client && args.connect.is_none() {
                insert(
                    &mut c,
                    "connect/endpoints",
                    &endpoint_list(DEFAULT_ENDPOINT)?,
                )?;
            }
            c
        }
    };
    limits(&mut cfg)?;
    if let Some(ep) = &args.connect {
        insert(&mut cfg, "connect/endpoints", &endpoint_list(ep)?)?;
    }
    if let Some(ep) = listen {
        insert(&mut cfg, "listen/endpoints", &endpoint_list(ep)?)?;
    }
    Ok(cfg)
}

/// A free TCP port on loopback (bound, read, released: a router binds it next).
pub fn free_port() -> Result<u16> {
    let l =
        std::net::TcpListener::bind("127.0.0.1:0").context("finding a free port on 127.0.0.1")?;
    Ok(l.local_addr()?.port())
}

/// Opens the session, naming the endpoints in the error.
///
/// `zenoh::open` resolves synchronously (its future is `ready(wait())`), and a
/// client waits for its router inside it, forever with this module's settings:
/// it runs on a blocking thread, so the caller's task stays responsive and a
/// signal can end the wait. A binary then leaves that thread behind with
/// [`crate::block_on`], which does not wait for it.
pub async fn open(cfg: Config, what: &str) -> Result<zenoh::Session> {
    use zenoh::Wait;
    tokio::task::spawn_blocking(move || zenoh::open(cfg).wait())
        .await
        .context("the task opening the Zenoh session")?
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("opening the Zenoh session of {what}"))
}

/// A lossless publisher of the control path: it blocks on a congested link
/// (lockstep must not lose a message; the sim waits for every reply anyway,
/// so a queue only fills towards a peer that stopped reading, which the
/// router cuts off after [`WAIT_BEFORE_CLOSE`]). `express` messages go out
/// at once, one per write; the others join Zenoh's batch for the session and
/// leave with the next express message on it (or when the batch fills).
pub async fn publisher(
    session: &zenoh::Session,
    key: String,
    express: bool,
) -> Result<zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key.clone())
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(express)
        .await
        .map_err(|e| anyhow::anyhow!("declaring a publisher on '{key}': {e}"))
}
