//! `hhma replay FILE.mcap` without a mode flag: the recording's `/wire`
//! messages published again on Zenoh, keys, envelopes and attachments as
//! recorded, paced by sim time. The replay is a router like the sim node and
//! holds the sim's liveliness token while it plays, so `hhma record`,
//! `hhma hcc` or a viewer connect to it as to a live run, and a recorder
//! stops when it ends.

use crate::session::{self, ZenohArgs};
use crate::{signal, usage};
use anyhow::Result;
use hhma_links::{Key, Run};
use hhma_record::Recording;
use std::time::{Duration, Instant};
use zenoh::config::WhatAmI;
use zenoh::qos::CongestionControl;

/// How the replay publishes.
pub struct Options {
    /// Sim seconds per wall second; 0: no pacing.
    pub speed: f64,
    /// The run to publish under (default: the recording's).
    pub run: Option<String>,
    pub listen: Option<String>,
    pub zenoh: ZenohArgs,
}

/// How long the published messages get to reach the subscribers before the
/// replay says it is over.
const DRAIN: Duration = Duration::from_secs(1);

/// How long the replay waits for a first subscriber before it plays anyway.
const WAIT_SUBSCRIBER: Duration = Duration::from_secs(30);

/// How long the replay asks the network whether its run already has a sim.
const PROBE_RUN: Duration = Duration::from_millis(500);

/// Publishes `rec`'s wire traffic, then leaves.
///
/// # Errors
/// A bad run name or speed, a Zenoh session that cannot open, a failed put.
pub async fn run(rec: &Recording, o: Options) -> Result<()> {
    if !(o.speed >= 0.0 && o.speed.is_finite()) {
        return Err(usage(format!(
            "--speed {}: expected a finite number ≥ 0",
            o.speed
        )));
    }
    let from = rec.run().map_err(usage)?;
    let to = Run::new(o.run.unwrap_or_else(|| from.as_str().to_string())).map_err(usage)?;
    let listen = o.listen.unwrap_or_else(|| "tcp/127.0.0.1:7447".to_string());
    let cfg = session::config(&o.zenoh, WhatAmI::Router, Some(&listen))?;
    let mut stop = signal::stop_on_signals()?;
    let session = session::open(cfg, "hhma replay").await?;
    let alive = Key::SimAlive.to_keyexpr(&to);
    refuse_a_live_run(&session, &to, &alive).await?;
    let token = session
        .liveliness()
        .declare_token(alive.clone())
        .await
        .map_err(|e| anyhow::anyhow!("declaring the liveliness token '{alive}': {e}"))?;
    let probe = session::publisher(&session, alive, false).await?;
    println!(
        "replay: listening on {listen}, run {to}: waiting up to {} s for a subscriber",
        WAIT_SUBSCRIBER.as_secs()
    );
    let waited = Instant::now();
    while waited.elapsed() < WAIT_SUBSCRIBER {
        let matching = probe
            .matching_status()
            .await
            .map_err(|e| anyhow::anyhow!("asking Zenoh for subscribers: {e}"))?;
        if matching.matching() {
            break;
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(50)) => {}
            _ = signal::stopped(&mut stop) => return Ok(()),
        }
    }
    let (old, new) = (from.prefix(), to.prefix());
    let start = Instant::now();
    let mut published = 0u64;
    for w in &rec.wire {
        if o.speed > 0.0 {
            let due = start + Duration::from_secs_f64(w.time as f64 / 1e9 / o.speed);
            tokio::select! {
                _ = tokio::time::sleep_until(due.into()) => {}
                _ = signal::stopped(&mut stop) => break,
            }
        }
        let key = match w.key.strip_prefix(old.as_str()) {
            Some(rest) => format!("{new}{rest}"),
            None => w.key.clone(),
        };
        session
            .put(key.clone(), w.payload.clone())
            .attachment(w.attachment.clone())
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(|e| anyhow::anyhow!("publishing on '{key}': {e}"))?;
        published += 1;
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "replay: published {published} of {} messages in {secs:.2} s",
        rec.wire.len()
    );
    drop(probe);
    // Zenoh sends declarations ahead of queued data: a token undeclared at
    // once would overtake the last messages, and a recorder stopping on it
    // would miss them. Let the data drain first.
    tokio::time::sleep(DRAIN).await;
    token
        .undeclare()
        .await
        .map_err(|e| anyhow::anyhow!("undeclaring the liveliness token: {e}"))?;
    // Give the undeclaration a moment to reach the subscribers before the
    // router goes away with it.
    tokio::time::sleep(Duration::from_millis(300)).await;
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the Zenoh session: {e}"))
}

/// Refuses to publish into run `to` when a sim (or another replay) already
/// holds its liveliness token `alive`: the agents, recorders and viewers of
/// that run would hear two episodes at once.
async fn refuse_a_live_run(session: &zenoh::Session, to: &Run, alive: &str) -> Result<()> {
    let replies = session
        .liveliness()
        .get(alive)
        .timeout(PROBE_RUN)
        .await
        .map_err(|e| anyhow::anyhow!("asking Zenoh for the token '{alive}': {e}"))?;
    while let Ok(reply) = replies.recv_async().await {
        if reply.result().is_ok() {
            return Err(usage(format!(
                "run {to} is live: a sim already holds '{alive}', and a replay into it \
                 would mix two episodes; name another run with --run"
            )));
        }
    }
    Ok(())
}
