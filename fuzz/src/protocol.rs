//! The rehearsal's whole protocol under injected traffic: a sim core and its
//! five agent cores wired in memory ([`Loopback`]) run a short lockstep
//! episode of the paper's scenario while the fuzzer's messages are slipped in
//! between the real ones, to the sim or to any agent, on the scenario's real
//! keys or on any string, as well-formed envelopes and tags with chosen
//! fields or as raw bytes, plus liveliness changes. A decoder-only fuzzer
//! stops at the envelope; the crashes worth finding happen after it (a frame
//! to a vehicle the scenario does not have once panicked the sim).
//!
//! Properties: nothing panics (debug assertions on: no overflow either), and
//! the sim still ends its episode with a line.

use crate::{envelope, mutate, vehicle};
use arbitrary::{Result, Unstructured};
use hhma_agents::planner::PlannerKind;
use hhma_links::{encode, Key, Link, Run, VehicleId};
use hhma_rehearsal::lines::SimLine;
use hhma_rehearsal::loopback::{self, Loopback};
use hhma_rehearsal::tags::{self, ActuatorsTag, EpisodeTag, Hello, RxTag, SensorsTag, TxTag, Welcome};
use hhma_rehearsal::Input;
use hhma_sim::config::Scenario;

/// The paper's scenario, cut to a few ticks so an execution stays short.
pub fn scenario() -> Scenario {
    let file = std::path::Path::new("configs/paper.toml");
    Scenario::from_toml(include_str!("../../configs/paper.toml"), file)
        .and_then(|sc| sc.with_number("mission.max_time", 12.0, file))
        .expect("configs/paper.toml is a valid scenario")
}

/// A number the protocol might accept (small, near the loopback's agent ids
/// and sim instance) or any value.
fn plausible(u: &mut Unstructured, near: &[u64]) -> Result<u64> {
    Ok(match u.int_in_range(0..=3u8)? {
        0 => u.arbitrary()?,
        1 => u.int_in_range(0..=16)?,
        _ => *u.choose(near)?,
    })
}

fn key(u: &mut Unstructured, run: &Run, ids: &[VehicleId]) -> Result<String> {
    if u.ratio(1, 8)? {
        return u.arbitrary();
    }
    let v = if u.ratio(7, 8)? {
        *u.choose(ids)?
    } else {
        vehicle(u)?
    };
    let link = if u.arbitrary()? { Link::Acoustic } else { Link::Rf };
    let k = match u.int_in_range(0..=10u8)? {
        0 => Key::Sensors(v),
        1 => Key::Actuators(v),
        2 => Key::Hello(v),
        3 => Key::Welcome(v),
        4 => Key::Alive(v),
        5 => Key::LinkTx { link, src: v },
        6 => Key::LinkRx { link, dst: v },
        7 => Key::HccOverride,
        8 => Key::HccSummary,
        9 => Key::SimAlive,
        _ => return Ok(format!("hhma/{run}/{}", u.arbitrary::<&str>()?)),
    };
    Ok(k.to_keyexpr(run))
}

fn attachment(u: &mut Unstructured, ids: &[VehicleId], near: &[u64]) -> Result<Option<Vec<u8>>> {
    let episode = |u: &mut Unstructured| -> Result<EpisodeTag> {
        Ok(EpisodeTag {
            sim: plausible(u, near)?,
            episode: plausible(u, &[0, 1])? as u32,
        })
    };
    let dst = |u: &mut Unstructured| -> Result<VehicleId> {
        if u.ratio(3, 4)? {
            Ok(*u.choose(ids)?)
        } else {
            vehicle(u)
        }
    };
    Ok(Some(match u.int_in_range(0..=7u8)? {
        0 => return Ok(None),
        1 => u.arbitrary()?,
        2 => tags::encode(&TxTag {
            agent: plausible(u, near)?,
            dst: dst(u)?,
            index: plausible(u, &[0, 1, 2])? as u32,
        }),
        3 => tags::encode(&RxTag {
            episode: episode(u)?,
            tick: plausible(u, &[0, 1, 2, 3, 4, 5])?,
            index: plausible(u, &[0, 1, 2])? as u32,
        }),
        4 => tags::encode(&SensorsTag {
            episode: episode(u)?,
            rx_frames: u.arbitrary()?,
        }),
        5 => tags::encode(&ActuatorsTag {
            agent: plausible(u, near)?,
        }),
        6 => tags::encode(&Hello {
            agent: plausible(u, near)?,
            scenario: u.arbitrary()?,
            planner: u.arbitrary()?,
        }),
        _ => tags::encode(&Welcome {
            agent: plausible(u, near)?,
            sim: plausible(u, near)?,
            episode: plausible(u, &[0, 1])? as u32,
            tick: plausible(u, &[0, 1, 2, 3])?,
            verdict: tags::Verdict::Accepted,
        }),
    }))
}

fn payload(u: &mut Unstructured) -> Result<Vec<u8>> {
    if u.ratio(1, 4)? {
        return u.arbitrary();
    }
    let mut env = envelope(u)?;
    env.tick = plausible(u, &[0, 1, 2, 3, 4, 5, u64::MAX])?;
    let mut bytes = encode(&env);
    if u.ratio(1, 4)? {
        mutate(&mut bytes, u)?;
    }
    Ok(bytes)
}

/// Runs one episode with the injections `data` describes; panics if a
/// property fails.
pub fn drive(sc: &Scenario, data: &[u8]) {
    let mut u = Unstructured::new(data);
    let cfg = loopback::lockstep(sc, PlannerKind::Parallel, 1, 1);
    let mut lb = Loopback::new(cfg);
    let run = lb.run_name().clone();
    let ids: Vec<VehicleId> = lb.sim.vehicles().to_vec();
    let near: Vec<u64> = (0..ids.len() as u64)
        .map(|n| 1000 + n)
        .chain([0x5157, 0, u64::MAX])
        .collect();
    while !u.is_empty() {
        let Ok(gap) = u.int_in_range(0..=40u8) else { break };
        for _ in 0..gap {
            lb.step();
        }
        let to = match u.int_in_range(0..=ids.len()) {
            Ok(0) | Err(_) => None,
            Ok(n) => Some(ids[n - 1]),
        };
        let input = (|| -> Result<Input> {
            let key = key(&mut u, &run, &ids)?;
            if u.ratio(1, 10)? {
                return Ok(Input::Liveliness {
                    key,
                    alive: u.arbitrary()?,
                });
            }
            Ok(Input::Sample {
                key,
                payload: payload(&mut u)?,
                attachment: attachment(&mut u, &ids, &near)?,
            })
        })();
        match input {
            Ok(input) => lb.inject(to, input),
            Err(_) => break,
        }
    }
    lb.run_to_end();
    assert!(
        lb.lines.iter().any(|l| matches!(l, SimLine::Episode(_)))
            || lb.sim.outcome().is_some_and(|o| o.is_err()),
        "the sim neither ended its episode nor failed with a message: {:?}",
        lb.sim.outcome()
    );
}
