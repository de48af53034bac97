//! `hhma hcc`: the human command centre — the paper's human-intervention
//! interface.
//!
//! It reads the formation summaries the UAV relays on `hcc/summary` and prints
//! them, and it can send one operator override on `hcc/override`. The HCC has no
//! link to the USVs: the UAV agent takes the override and sends it on to the USV
//! as an RF frame through the sim's emulator, like every other frame, and the
//! USV computer obeys it until it is cleared. The HCC ↔ UAV hop itself is plain
//! Zenoh: the HCC is not a vehicle of the simulated ocean, so the sim has no
//! position to range-gate it by.
//!
//! An override is resent once a second until a summary shows it in force (or,
//! for `--clear`, lifted): RF frames can be lost, and the summary is the only
//! acknowledgement an operator gets from a vehicle.

use crate::drops::{Cause, DropLog};
use crate::inbox::{self, Incoming};
use crate::session::{self, ZenohArgs};
use crate::signal;
use crate::usage;
use anyhow::Result;
use hhma_links::msg::{FormationSummary, HccSummary, LinkMsg, Override, OverrideAction};
use hhma_links::wire::{self, Body, Envelope};
use hhma_links::{Key, Run, VehicleId};
use std::time::{Duration, Instant};
use zenoh::config::WhatAmI;
use zenoh::qos::CongestionControl;

/// How often an unacknowledged override is sent again.
const RESEND: Duration = Duration::from_secs(1);

/// `hhma hcc` flags.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("action").args(["override_formation", "mtp", "clear"])))]
pub struct HccArgs {
    /// Run name (the sim's `--run`).
    #[arg(long, default_value = "hhma")]
    pub run: String,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Override formation FORMATION's target estimate (with --estimate).
    #[arg(long = "override", value_name = "FORMATION", requires = "estimate")]
    pub override_formation: Option<String>,
    /// The estimate to impose: centre and radius of the target globe (m).
    #[arg(
        long,
        value_name = "X,Y,Z,R",
        allow_hyphen_values = true,
        requires = "override_formation"
    )]
    pub estimate: Option<String>,
    /// Send this MTP to one UUV instead of its planner's: `--mtp f0/uuv1 X,Y,Z`.
    #[arg(long, num_args = 2, value_names = ["UUV", "X,Y,Z"], allow_hyphen_values = true)]
    pub mtp: Option<Vec<String>>,
    /// Return formation FORMATION to its planner.
    #[arg(long, value_name = "FORMATION")]
    pub clear: Option<String>,
    /// Without an override: exit after this many summaries (0: until SIGINT).
    #[arg(long, default_value_t = 0)]
    pub count: u64,
    /// Seconds to wait for the router and for the override to show in a summary
    /// before giving up.
    #[arg(long, default_value_t = 60.0)]
    pub timeout: f64,
    /// Print at most one summary per this many seconds (the UAV sends one per tick).
    #[arg(long, default_value_t = 1.0)]
    pub every: f64,
    /// Print summaries as JSON lines.
    #[arg(long)]
    pub json: bool,
}

/// `f<k>` as a formation index.
fn formation(s: &str) -> Result<u8> {
    s.strip_prefix('f')
        .and_then(|n| n.parse().ok())
        .ok_or_else(|| usage(format!("'{s}' is not a formation (expected f0, f1, …)")))
}

/// `N` comma-separated finite numbers.
fn numbers<const N: usize>(flag: &str, s: &str) -> Result<[f32; N]> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|e| usage(format!("{flag} {s}: {e}")))?;
    let arr: [f32; N] = v
        .try_into()
        .map_err(|_| usage(format!("{flag} {s}: expected {N} comma-separated numbers")))?;
    if arr.iter().any(|x| !x.is_finite()) {
        return Err(usage(format!("{flag} {s}: numbers must be finite")));
    }
    Ok(arr)
}

impl HccArgs {
    /// The override the flags ask for, if any.
    pub fn action(&self) -> Result<Option<Override>> {
        if let (Some(f), Some(e)) = (&self.override_formation, &self.estimate) {
            let e = numbers::<4>("--estimate", e)?;
            if e[3] <= 0.0 {
                return Err(usage(format!("--estimate: radius {} must be > 0", e[3])));
            }
            return Ok(Some(Override {
                formation: formation(f)?,
                action: OverrideAction::Estimate(e),
            }));
        }
        if let Some(m) = &self.mtp {
            let uuv: VehicleId = m[0].parse().map_err(usage)?;
            let VehicleId::Uuv { f, .. } = uuv else {
                return Err(usage(format!(
                    "--mtp {}: expected a UUV like f0/uuv1",
                    m[0]
                )));
            };
            let point = numbers::<3>("--mtp", &m[1])?;
            return Ok(Some(Override {
                formation: f,
                action: OverrideAction::Mtp { uuv, point },
            }));
        }
        if let Some(f) = &self.clear {
            return Ok(Some(Override {
                formation: formation(f)?,
                action: OverrideAction::Clear,
            }));
        }
        Ok(None)
    }
}

/// An operator's two keys: the UAV's summaries (`hcc/summary`) into `inbox`,
/// and the publisher of overrides (`hcc/override`, lossless: an override must
/// not be dropped on the way to the UAV).
pub async fn operator_keys(
    session: &zenoh::Session,
    run: &Run,
    inbox: inbox::Inbox,
) -> Result<(inbox::Subscription, zenoh::pubsub::Publisher<'static>)> {
    let sub = inbox::subscribe(session, &Key::HccSummary.to_keyexpr(run), inbox).await?;
    let key = Key::HccOverride.to_keyexpr(run);
    let publisher = session
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(|e| anyhow::anyhow!("declaring a publisher on '{key}': {e}"))?;
    Ok((sub, publisher))
}

/// The payload an operator puts on `hcc/override` for `o`.
pub fn override_payload(o: &Override) -> Vec<u8> {
    wire::encode(&Envelope {
        tick: 0,
        // The operator is no vehicle: its messages name the UAV, its RF partner.
        sender: VehicleId::Uav,
        body: Body::Link(LinkMsg::Override(*o)),
    })
}

/// The UAV's summary in a sample on `hcc/summary`; anything else is counted
/// in `drops` and `None`.
pub fn summary(run: &Run, drops: &mut DropLog, key: &str, payload: &[u8]) -> Option<HccSummary> {
    let max = hhma_agents::check::MAX_FRAME_BYTES * 16;
    let (_, env) = hhma_rehearsal::intake::open(run, drops, key, payload, max)?;
    match env.body {
        Body::Link(LinkMsg::Hcc(sum)) => Some(sum),
        _ => {
            drops.drop(Cause::Mismatch, key, "expected an HccSummary");
            None
        }
    }
}

/// Whether `sum` shows override `o` in force (or, for a clear, lifted).
pub fn acknowledges(sum: &HccSummary, o: &Override) -> bool {
    sum.formations
        .iter()
        .filter(|f| f.formation == o.formation)
        .any(|f| match o.action {
            OverrideAction::Clear => !f.overridden,
            OverrideAction::Estimate(e) => f.overridden && f.estimate == e,
            OverrideAction::Mtp { .. } => f.overridden,
        })
}

fn xyz(p: &[f32]) -> String {
    let v: Vec<String> = p.iter().map(|x| format!("{x:.1}")).collect();
    format!("({})", v.join(", "))
}

/// One summary as a text line.
fn text(sum: &HccSummary) -> String {
    let parts: Vec<String> = sum
        .formations
        .iter()
        .map(|f: &FormationSummary| {
            let uuvs: Vec<String> = f.uuvs.iter().map(|u| xyz(u)).collect();
            format!(
                "f{}: estimate {} r {:.1} · USV {} · UUVs {} · {} detection(s){}",
                f.formation,
                xyz(&f.estimate[..3]),
                f.estimate[3],
                xyz(&f.usv),
                uuvs.join(" "),
                f.detections.len(),
                if f.overridden { " · OVERRIDDEN" } else { "" }
            )
        })
        .collect();
    format!("tick {} · {}", sum.tick, parts.join(" | "))
}

fn print(sum: &HccSummary, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string(sum)?);
    } else {
        println!("{}", text(sum));
    }
    Ok(())
}

/// Runs the HCC until its override is acknowledged, `--count` summaries are
/// printed, or SIGINT/SIGTERM.
pub async fn run(args: HccArgs) -> Result<()> {
    let action = args.action()?;
    let run = Run::new(args.run.clone()).map_err(usage)?;
    let timeout = Duration::try_from_secs_f64(args.timeout)
        .map_err(|_| usage(format!("--timeout {}: expected seconds ≥ 0", args.timeout)))?;
    let every = Duration::try_from_secs_f64(args.every)
        .map_err(|_| usage(format!("--every {}: expected seconds ≥ 0", args.every)))?;
    let mut stop = signal::stop_on_signals()?;
    let cfg = session::config(&args.zenoh, WhatAmI::Client, None)?;
    let started = Instant::now();
    // With an override to deliver, --timeout covers reaching the router too.
    let give_up = async {
        match action {
            Some(_) => tokio::time::sleep(timeout).await,
            None => std::future::pending().await,
        }
    };
    let session = tokio::select! {
        s = session::open(cfg, "hhma hcc") => s?,
        _ = signal::stopped(&mut stop) => return Ok(()),
        _ = give_up => anyhow::bail!(
            "no Zenoh router reached within {:.0} s (check --connect and the TLS settings)",
            timeout.as_secs_f64()
        ),
    };
    let (tx, mut rx) = inbox::Inbox::new();
    let (_sub, publisher) = operator_keys(&session, &run, tx.clone()).await?;
    let summary_key = Key::HccSummary.to_keyexpr(&run);
    let override_key = Key::HccOverride.to_keyexpr(&run);
    // The UAV agent's subscription, seen through the router: an override sent
    // before it exists would be lost.
    let matching = publisher
        .matching_listener()
        .await
        .map_err(|e| anyhow::anyhow!("watching the subscribers of '{override_key}': {e}"))?;
    let mut matched = publisher
        .matching_status()
        .await
        .map_err(|e| anyhow::anyhow!("matching status of '{override_key}': {e}"))?
        .matching();
    let mut drops = DropLog::new("hhma hcc");
    let mut next_send = started;
    let mut sent = false;
    let mut printed = 0u64;
    let mut last_print: Option<Instant> = None;
    let result = loop {
        if let Some(o) = &action {
            if matched && Instant::now() >= next_send {
                publisher
                    .put(override_payload(o))
                    .await
                    .map_err(|e| anyhow::anyhow!("publishing on '{override_key}': {e}"))?;
                sent = true;
                next_send = Instant::now() + RESEND;
            }
        }
        let deadline = started + timeout;
        let wake = if action.is_some() && matched {
            next_send.min(deadline)
        } else {
            deadline
        };
        tokio::select! {
            biased;
            _ = signal::stopped(&mut stop) => break Ok(()),
            _ = tokio::time::sleep_until(wake.into()), if action.is_some() => {
                if Instant::now() >= deadline {
                    break Err(anyhow::anyhow!(
                        "no summary on '{summary_key}' showed the override within {:.0} s \
                         (is the UAV agent of run '{run}' up{}?)",
                        timeout.as_secs_f64(),
                        if matched { "" } else { ": nobody subscribes to the override key" }
                    ));
                }
            }
            m = matching.recv_async() => {
                if let Ok(m) = m {
                    matched = m.matching();
                }
            }
            m = rx.recv() => {
                drops.shed(tx.take_shed());
                let Some(Incoming::Sample { key, payload, .. }) = m else { continue };
                let Some(sum) = summary(&run, &mut drops, &key, &payload) else { continue };
                if let Some(o) = &action {
                    if sent && acknowledges(&sum, o) {
                        print(&sum, args.json)?;
                        break Ok(());
                    }
                }
                if last_print.is_none_or(|t| t.elapsed() >= every) {
                    print(&sum, args.json)?;
                    last_print = Some(Instant::now());
                    printed += 1;
                    if action.is_none() && args.count > 0 && printed >= args.count {
                        break Ok(());
                    }
                }
            }
        }
    };
    drop(matching);
    drop(publisher);
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the Zenoh session: {e}"))?;
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        a: HccArgs,
    }

    fn action(args: &[&str]) -> Result<Option<Override>> {
        Cli::try_parse_from(std::iter::once("hcc").chain(args.iter().copied()))
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .a
            .action()
    }

    #[test]
    fn overrides_parse_and_bad_ones_are_refused() {
        assert_eq!(
            action(&["--override", "f1", "--estimate", "100,90,-80,15"]).unwrap(),
            Some(Override {
                formation: 1,
                action: OverrideAction::Estimate([100.0, 90.0, -80.0, 15.0])
            })
        );
        assert_eq!(
            action(&["--mtp", "f0/uuv2", "-5,20,-30"]).unwrap(),
            Some(Override {
                formation: 0,
                action: OverrideAction::Mtp {
                    uuv: VehicleId::Uuv { f: 0, i: 2 },
                    point: [-5.0, 20.0, -30.0]
                }
            })
        );
        assert_eq!(
            action(&["--clear", "f0"]).unwrap().unwrap().action,
            OverrideAction::Clear
        );
        assert_eq!(action(&[]).unwrap(), None);
        for bad in [
            &["--override", "f0"][..],
            &["--override", "f0", "--estimate", "1,2,3"],
            &["--override", "f0", "--estimate", "1,2,3,-1"],
            &["--override", "x", "--estimate", "1,2,3,4"],
            &["--mtp", "f0/usv", "1,2,3"],
            &["--mtp", "f0/uuv1", "1,nan,3"],
            &["--clear", "f0", "--mtp", "f0/uuv1", "1,2,3"],
        ] {
            assert!(action(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn a_summary_acknowledges_what_it_shows() {
        let f = |overridden, estimate| FormationSummary {
            formation: 0,
            tick: 3,
            usv: [0.0; 2],
            estimate,
            uuvs: Vec::new(),
            detections: Vec::new(),
            overridden,
        };
        let sum = |fs| HccSummary {
            tick: 3,
            formations: vec![fs],
        };
        let est = Override {
            formation: 0,
            action: OverrideAction::Estimate([1.0, 2.0, 3.0, 4.0]),
        };
        assert!(acknowledges(&sum(f(true, [1.0, 2.0, 3.0, 4.0])), &est));
        assert!(!acknowledges(&sum(f(true, [9.0, 2.0, 3.0, 4.0])), &est));
        assert!(!acknowledges(&sum(f(false, [1.0, 2.0, 3.0, 4.0])), &est));
        let clear = Override {
            formation: 0,
            action: OverrideAction::Clear,
        };
        assert!(acknowledges(&sum(f(false, [0.0; 4])), &clear));
        assert!(!acknowledges(&sum(f(true, [0.0; 4])), &clear));
        let other = Override {
            formation: 1,
            ..clear
        };
        assert!(!acknowledges(&sum(f(false, [0.0; 4])), &other));
    }
}
