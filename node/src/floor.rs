//! Zenoh's own lockstep floor, for `hhma bench`: the lockstep's topology (one
//! router process, one client process per vehicle, a message to every client
//! and an answer from each per tick) with nothing computed and 64-byte
//! payloads. No rehearsal can tick faster on the same machine, so the
//! lockstep row is read against it.

use crate::session::{self, ZenohArgs};
use anyhow::{Context, Result};
use std::io::Read;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use zenoh::config::WhatAmI;
use zenoh::pubsub::Publisher;
use zenoh::Wait;

/// The hidden `hhma bench-echo` process: answers every ping on its key.
#[derive(clap::Args)]
pub struct EchoArgs {
    /// The bench's router.
    #[arg(long)]
    connect: String,
    #[arg(long)]
    index: usize,
    /// Answer from a task fed by the subscription (as the agents do), not
    /// from Zenoh's callback.
    #[arg(long)]
    via_task: bool,
}

fn ping_key(i: usize) -> String {
    format!("hhma-floor/{i}/ping")
}

fn pong_key(i: usize) -> String {
    format!("hhma-floor/{i}/pong")
}

/// Runs an echo until its stdin closes (the bench ending or dying).
pub fn echo(a: EchoArgs) -> Result<()> {
    crate::block_on(async move {
        let args = ZenohArgs {
            connect: Some(a.connect),
            zenoh_config: None,
        };
        let cfg = session::config(&args, WhatAmI::Client, None)?;
        let s = session::open(cfg, "bench-echo").await?;
        let publisher = Arc::new(session::publisher(&s, pong_key(a.index), true).await?);
        let (tx, mut rx) = mpsc::unbounded_channel();
        let (via_task, in_callback) = (a.via_task, publisher.clone());
        let _sub = s
            .declare_subscriber(ping_key(a.index))
            .callback(move |sample| {
                let payload = sample.payload().to_bytes().into_owned();
                if via_task {
                    let _ = tx.send(payload);
                } else if let Err(e) = in_callback.put(payload).wait() {
                    tracing::warn!("bench-echo: {e}");
                }
            })
            .await
            .map_err(|e| anyhow::anyhow!("subscribing: {e}"))?;
        let answer = async {
            while let Some(payload) = rx.recv().await {
                publisher
                    .put(payload)
                    .await
                    .map_err(|e| anyhow::anyhow!("{e}"))?;
            }
            anyhow::Ok(())
        };
        let stdin_closed = tokio::task::spawn_blocking(|| {
            let mut byte = [0u8; 1];
            while std::io::stdin().read(&mut byte).is_ok_and(|n| n > 0) {}
        });
        tokio::select! {
            r = answer => r,
            _ = stdin_closed => Ok(()),
        }
    })
}

/// One tick: a ping to every echo, then every answer; false on `timeout`.
async fn tick(
    pings: &[Publisher<'_>],
    pongs: &mut mpsc::UnboundedReceiver<()>,
    timeout: Duration,
) -> Result<bool> {
    for p in pings {
        p.put(vec![0u8; 64])
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    let all = async {
        for _ in pings {
            pongs.recv().await;
        }
    };
    Ok(tokio::time::timeout(timeout, all).await.is_ok())
}

/// Echo processes, ended by closing their stdin when dropped.
struct Echoes(Vec<Child>);

impl Drop for Echoes {
    fn drop(&mut self) {
        for c in &mut self.0 {
            drop(c.stdin.take());
            let _ = c.wait();
        }
    }
}

/// `ticks` lockstep ticks with `clients` echo processes, in ticks/s.
pub fn rate(clients: usize, ticks: u64, via_task: bool) -> Result<f64> {
    crate::block_on(floor(clients, ticks, via_task))
}

async fn floor(clients: usize, ticks: u64, via_task: bool) -> Result<f64> {
    let endpoint = format!("tcp/127.0.0.1:{}", session::free_port()?);
    let cfg = session::config(&ZenohArgs::default(), WhatAmI::Router, Some(&endpoint))?;
    let s = session::open(cfg, "the bench's floor router").await?;
    let (tx, mut pongs) = mpsc::unbounded_channel();
    let _sub = s
        .declare_subscriber("hhma-floor/*/pong")
        .callback(move |_| {
            let _ = tx.send(());
        })
        .await
        .map_err(|e| anyhow::anyhow!("subscribing: {e}"))?;
    let mut pings = Vec::new();
    for i in 0..clients {
        pings.push(session::publisher(&s, ping_key(i), true).await?);
    }
    let exe = std::env::current_exe().context("the hhma executable")?;
    let mut echoes = Echoes(Vec::new());
    for i in 0..clients {
        let mut cmd = Command::new(&exe);
        cmd.args([
            "bench-echo",
            "--connect",
            &endpoint,
            "--index",
            &i.to_string(),
        ]);
        if via_task {
            cmd.arg("--via-task");
        }
        let child = cmd
            .stdin(Stdio::piped())
            .spawn()
            .with_context(|| format!("starting {} bench-echo", exe.display()))?;
        echoes.0.push(child);
    }
    // Every echo is up once one tick comes back whole.
    let up = Instant::now() + Duration::from_secs(30);
    while !tick(&pings, &mut pongs, Duration::from_millis(200)).await? {
        anyhow::ensure!(
            Instant::now() < up,
            "the bench's echo processes did not answer in 30 s"
        );
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    while pongs.try_recv().is_ok() {}
    let start = Instant::now();
    for _ in 0..ticks {
        anyhow::ensure!(
            tick(&pings, &mut pongs, Duration::from_secs(5)).await?,
            "an echo stopped answering"
        );
    }
    Ok(ticks as f64 / start.elapsed().as_secs_f64())
}
