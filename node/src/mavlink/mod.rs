//! `hhma mavlink`: a ground station's view of a run (docs/mavlink.md).
//!
//! An operator client like `hhma hcc` (under the ACL it needs the `hcc`
//! certificate and nothing more): it reads the formation summaries the UAV
//! relays on `hcc/summary` and shows every vehicle to a MAVLink 2 ground
//! station over UDP as a system of its own; a "go to" on a UUV becomes an
//! operator MTP override on `hcc/override`, resent once a second until a
//! summary shows it. The translation is the sans-IO [`gateway::Gateway`];
//! this module is its tokio shell.

pub mod gateway;
pub mod systems;

use crate::hcc::{operator_keys, override_payload, summary};
use crate::inbox::{self, Incoming};
use crate::session::{self, RunArgs};
use crate::signal;
use crate::usage;
use anyhow::Result;
use gateway::Gateway;
use std::io::ErrorKind;
use std::net::SocketAddr;
use std::time::Duration;
use tokio::net::UdpSocket;
use zenoh::config::WhatAmI;

/// How often every vehicle's HEARTBEAT goes out, and an unacknowledged
/// override again.
const EVERY_SECOND: Duration = Duration::from_secs(1);

/// `hhma mavlink` flags.
#[derive(Debug, clap::Args)]
pub struct MavlinkArgs {
    #[command(flatten)]
    pub target: RunArgs,
    /// Where the ground station listens (QGroundControl's and MAVSDK's default
    /// is 127.0.0.1:14550).
    #[arg(long, value_name = "IP:PORT", default_value = "127.0.0.1:14550")]
    pub udp: String,
    /// Local address of the gateway's socket (default: loopback for a
    /// loopback ground station, any interface otherwise; any free port).
    #[arg(long, value_name = "IP:PORT")]
    pub bind: Option<String>,
    /// Send positions at most this often (seconds; 0: at every summary).
    #[arg(long, default_value_t = 0.1)]
    pub every: f64,
    /// MAVLink 2 signing with the 32-byte key in FILE (64 hex digits): every
    /// frame out is signed, and only frames signed with it are taken in.
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<std::path::PathBuf>,
}

/// What the gateway did, printed as one JSON line when it stops.
#[derive(Debug, Default, serde::Serialize)]
struct Report {
    summaries: u64,
    datagrams: u64,
    relayed: u64,
    dropped: crate::drops::Drops,
}

fn socket_addr(flag: &str, s: &str) -> Result<SocketAddr> {
    s.parse()
        .map_err(|e| usage(format!("{flag} {s}: {e} (expected IP:PORT)")))
}

/// Sends `frames` to the ground station. One that is not listening (yet) is
/// no error: its ICMP refusals surface here as `ConnectionRefused`.
async fn send(socket: &UdpSocket, frames: Vec<Vec<u8>>) -> Result<()> {
    for f in frames {
        match socket.send(&f).await {
            Err(e) if e.kind() != ErrorKind::ConnectionRefused => {
                return Err(anyhow::anyhow!("sending to the ground station: {e}"))
            }
            _ => {}
        }
    }
    Ok(())
}

/// Relays an operator override to the UAV.
async fn put(
    publisher: &zenoh::pubsub::Publisher<'_>,
    o: &hhma_links::msg::Override,
) -> Result<()> {
    publisher
        .put(override_payload(o))
        .await
        .map_err(|e| anyhow::anyhow!("publishing on '{}': {e}", publisher.key_expr()))
}

/// Runs the gateway until SIGINT/SIGTERM.
pub async fn run(args: MavlinkArgs) -> Result<()> {
    let (run, sc) = args.target.resolve()?;
    let gcs = socket_addr("--udp", &args.udp)?;
    let bind = match &args.bind {
        Some(b) => socket_addr("--bind", b)?,
        None if gcs.ip().is_loopback() => SocketAddr::new(gcs.ip(), 0),
        None if gcs.is_ipv4() => "0.0.0.0:0".parse()?,
        None => "[::]:0".parse()?,
    };
    let every = Duration::try_from_secs_f64(args.every)
        .map_err(|_| usage(format!("--every {}: expected seconds ≥ 0", args.every)))?;
    let key = args.signing_key.as_deref().map(gateway::signing_key);
    let mut gw = Gateway::new(sc, key.transpose().map_err(usage)?).map_err(usage)?;
    let socket = UdpSocket::bind(bind)
        .await
        .map_err(|e| anyhow::anyhow!("binding UDP {bind}: {e}"))?;
    // Connected: datagrams from anyone but the ground station are refused by
    // the kernel, and every send goes to it.
    socket
        .connect(gcs)
        .await
        .map_err(|e| anyhow::anyhow!("UDP {gcs}: {e}"))?;
    let mut stop = signal::stop_on_signals()?;
    let cfg = session::config(&args.target.zenoh, WhatAmI::Client, None)?;
    let session = tokio::select! {
        s = session::open(cfg, "hhma mavlink") => s?,
        _ = signal::stopped(&mut stop) => return Ok(()),
    };
    let (tx, mut rx) = inbox::Inbox::new();
    let (_sub, publisher) = operator_keys(&session, &run, tx.clone()).await?;
    println!(
        "{}",
        serde_json::json!({"mavlink": {"udp": socket.local_addr()?.to_string(), "gcs": gcs.to_string()}})
    );
    let mut report = Report::default();
    let mut heartbeat = tokio::time::interval(EVERY_SECOND);
    let mut positions = tokio::time::interval(every.max(Duration::from_millis(1)));
    let mut buf = vec![0u8; 65_536];
    let result: Result<()> = loop {
        tokio::select! {
            biased;
            _ = signal::stopped(&mut stop) => break Ok(()),
            _ = heartbeat.tick() => {
                send(&socket, gw.heartbeats()).await?;
                for o in gw.unacknowledged() {
                    put(&publisher, &o).await?;
                }
            }
            _ = positions.tick(), if !every.is_zero() => send(&socket, gw.telemetry()).await?,
            r = socket.recv(&mut buf) => {
                let n = match r {
                    Ok(n) => n,
                    Err(e) if e.kind() == ErrorKind::ConnectionRefused => continue,
                    Err(e) => break Err(anyhow::anyhow!("receiving from the ground station: {e}")),
                };
                report.datagrams += 1;
                let replies = gw.datagram(&buf[..n]);
                for o in gw.take_relay() {
                    put(&publisher, &o).await?;
                    report.relayed += 1;
                }
                send(&socket, replies).await?;
            }
            m = rx.recv() => {
                gw.log().shed(tx.take_shed());
                let Some(Incoming::Sample { key, payload, .. }) = m else { continue };
                let Some(sum) = summary(&run, gw.log(), &key, &payload) else { continue };
                report.summaries += 1;
                gw.summary(&sum);
                if every.is_zero() {
                    send(&socket, gw.telemetry()).await?;
                }
            }
        }
    };
    drop(publisher);
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the Zenoh session: {e}"))?;
    report.dropped = gw.log().counts().clone();
    println!("{}", serde_json::json!({ "report": report }));
    result
}
