//! `hhma record`: a recording made from outside, as a second machine would
//! make it — a Zenoh client that subscribes to `hhma/<run>/**` and writes
//! every message it hears to the MCAP file's `/wire` channel
//! (docs/architecture.md#recording). It sees only the wire, not the sim's
//! ocean, so the state, scene and frame channels are the sim's own
//! `--record`'s. Each message is stamped with its envelope's tick (× dt);
//! one without an envelope (hello, welcome, liveliness) with the last tick
//! heard. It stops when the sim's liveliness token goes away after it was
//! seen, or on SIGINT/SIGTERM. What the vehicles send the sim reaches it
//! through the sim's router, best effort: the last tick's may be missing.

use crate::inbox::{self, Incoming};
use crate::session::{self, RunArgs};
use crate::signal;
use crate::usage;
use anyhow::Result;
use hhma_links::{wire, Key};
use hhma_record::{Recorder, RunInfo};
use std::path::PathBuf;
use zenoh::config::WhatAmI;

#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    // The run; its scenario's dt stamps the messages, its `[geo]` goes in
    // the file's metadata.
    #[command(flatten)]
    pub target: RunArgs,
    /// The MCAP file to write (replaced).
    #[arg(long, value_name = "FILE.mcap")]
    pub out: PathBuf,
}

pub async fn run(args: RecordArgs) -> Result<()> {
    let (run, sc) = args.target.resolve()?;
    let recorder = Recorder::create(&args.out, &RunInfo::scenario(&sc)).map_err(usage)?;
    let mut stop = signal::stop_on_signals()?;
    let cfg = session::config(&args.target.zenoh, WhatAmI::Client, None)?;
    let session = tokio::select! {
        s = session::open(cfg, "hhma record") => s?,
        _ = signal::stopped(&mut stop) => return finish(recorder, &args, 0),
    };
    let (tx, mut rx) = inbox::Inbox::new();
    let sim_alive = Key::SimAlive.to_keyexpr(&run);
    let _subs = [
        inbox::subscribe(&session, &run.all(), tx.clone()).await?,
        inbox::liveliness(&session, &sim_alive, tx.clone()).await?,
    ];
    // Once subscribed: a script may start the run's processes now.
    println!("recording {} to {}", run.all(), args.out.display());
    let mut tap = recorder.tap(hhma_record::WhenFull::Drop);
    let (dt, mut time, mut seen) = (sc.mission.dt, 0.0, false);
    // Messages whose tick is older than one already heard: Zenoh delivers
    // each publisher's samples in order, not the run's as a whole.
    let (mut newest, mut late) = (0u64, 0u64);
    loop {
        let m = tokio::select! {
            m = rx.recv() => m,
            _ = signal::stopped(&mut stop) => None,
        };
        match m {
            Some(Incoming::Sample {
                key,
                payload,
                attachment,
            }) => {
                if let Ok(env) = wire::decode(&payload) {
                    time = env.tick as f64 * dt;
                    late += u64::from(env.tick < newest);
                    newest = newest.max(env.tick);
                }
                tap.wire(time, &key, &payload, attachment.as_deref().unwrap_or(&[]));
            }
            Some(Incoming::Liveliness { alive, .. }) => {
                if alive {
                    seen = true;
                } else if seen {
                    break;
                }
            }
            None => break,
        }
    }
    drop(tap);
    let shed = tx.take_shed();
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the Zenoh session: {e}"))?;
    if shed > 0 {
        tracing::warn!("{shed} messages shed: the recorder's inbox was full");
    }
    finish(recorder, &args, late)
}

/// Closes the file and says what it holds, what it lost, and how many
/// messages came `late` (stamped with a tick older than one already heard;
/// written all the same, at their own tick).
fn finish(recorder: Recorder, args: &RecordArgs, late: u64) -> Result<()> {
    // Made with a file, so it has its stats.
    let s = recorder.finish()?.file.unwrap_or_default();
    println!(
        "recorded {}: {} messages, {} bytes, {} dropped (writer queue full), {late} late (older than a tick already heard)",
        args.out.display(),
        s.messages,
        s.bytes,
        s.dropped
    );
    Ok(())
}
