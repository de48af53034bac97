//! The first thing every node does with a sample: read its key and envelope,
//! check it against the scenario, and count whatever fails
//! (docs/architecture.md#trust-boundary). Nothing here can panic on what
//! arrives from the network, and nothing that fails reaches a world, an
//! emulator or a computer.

use crate::drops::{Cause, DropLog};
use crate::sim::MAX_FRAMES_PER_TICK;
use crate::tags::{self, ActuatorsTag, TxTag};
use hhma_agents::check::{self, Violation, MAX_FRAME_BYTES, MAX_ONBOARD_BYTES};
use hhma_links::msg::{Actuators, LinkMsg};
use hhma_links::wire::{self, Body, Envelope};
use hhma_links::{Key, Run, VehicleId};
use hhma_sim::config::Scenario;

/// Largest hello or welcome message.
pub const MAX_HELLO_BYTES: usize = 512;

/// The cause a rule violation is counted under.
pub fn cause(v: &Violation) -> Cause {
    match v {
        Violation::NotInScenario(_) => Cause::NotInScenario,
        Violation::IllegalLink(_) => Cause::IllegalLink,
        Violation::BadValue(_) => Cause::BadValue,
        Violation::WrongKind(_) => Cause::Mismatch,
    }
}

/// The key and envelope of a sample, or `None` after counting why it cannot be
/// used: a key outside the scheme, a payload larger than `max` bytes, bytes
/// that are not an envelope.
pub fn open(
    run: &Run,
    drops: &mut DropLog,
    key: &str,
    payload: &[u8],
    max: usize,
) -> Option<(Key, Envelope)> {
    let parsed = Key::parse(run, key)
        .map_err(|e| drops.drop(Cause::UnknownKey, key, e))
        .ok()?;
    if payload.len() > max {
        let why = format!("{} bytes, at most {max} expected", payload.len());
        drops.drop(Cause::Oversize, key, why);
        return None;
    }
    let env = wire::decode(payload)
        .map_err(|e| drops.drop(Cause::Undecodable, key, e))
        .ok()?;
    Some((parsed, env))
}

/// The sample's attachment as the tag `what`, or `None` after counting a
/// [`Cause::BadTag`] drop.
pub fn tag<T: serde::de::DeserializeOwned>(
    drops: &mut DropLog,
    key: &str,
    attachment: Option<&[u8]>,
    what: &'static str,
) -> Option<T> {
    tags::decode(attachment, what)
        .map_err(|e| drops.drop(Cause::BadTag, key, e))
        .ok()
}

/// A link frame as it goes to the emulator: decoded once at intake, its
/// encoded envelope kept for the receiver.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub dst: VehicleId,
    pub msg: LinkMsg,
    /// The envelope as the sender encoded it (its length sets the frame time).
    pub payload: Vec<u8>,
}

/// A well-formed, scenario-checked message from a vehicle to the sim.
#[derive(Clone, Debug, PartialEq)]
pub enum FromVehicle {
    Actuators {
        vehicle: VehicleId,
        agent: u64,
        actuators: Actuators,
    },
    Frame {
        src: VehicleId,
        agent: u64,
        tick: u64,
        /// Its place among the frames the vehicle sent in that tick.
        index: u32,
        frame: Frame,
    },
}

impl FromVehicle {
    /// The sending vehicle, its agent process and the tick.
    pub fn origin(&self) -> (VehicleId, u64, u64) {
        match self {
            FromVehicle::Actuators {
                vehicle,
                agent,
                actuators,
            } => (*vehicle, *agent, actuators.tick),
            FromVehicle::Frame {
                src, agent, tick, ..
            } => (*src, *agent, *tick),
        }
    }
}

/// Reads a vehicle's actuators or transmitted frame, checked against `sc`:
/// the vehicle exists, the body is what the key carries and names the key's
/// vehicle, a command is one the vehicle executes and finite, a frame joins
/// two vehicles a link joins on the key's link and carries what that link
/// carries. `None` after counting the cause.
pub fn from_vehicle(
    run: &Run,
    sc: &Scenario,
    drops: &mut DropLog,
    key: &str,
    payload: Vec<u8>,
    attachment: Option<&[u8]>,
) -> Option<FromVehicle> {
    let max = match Key::parse(run, key) {
        Ok(Key::LinkTx { .. }) => MAX_FRAME_BYTES,
        _ => MAX_ONBOARD_BYTES,
    };
    let (parsed, env) = open(run, drops, key, &payload, max)?;
    let refuse = |drops: &mut DropLog, cause: Cause, why: String| {
        drops.drop(cause, key, why);
        None
    };
    match parsed {
        Key::Actuators(v) => {
            if !check::in_scenario(sc, v) {
                let why = format!("{v} is not a vehicle of the scenario");
                return refuse(drops, Cause::NotInScenario, why);
            }
            let Body::Actuators(a) = env.body else {
                return refuse(drops, Cause::Mismatch, "expected an Actuators body".into());
            };
            if env.sender != v || a.tick != env.tick {
                let why = format!(
                    "actuators of {v} for tick {} in an envelope of {} tick {}",
                    a.tick, env.sender, env.tick
                );
                return refuse(drops, Cause::Mismatch, why);
            }
            if a.frames_sent > MAX_FRAMES_PER_TICK {
                let why = format!(
                    "{} frames announced, at most {MAX_FRAMES_PER_TICK}",
                    a.frames_sent
                );
                return refuse(drops, Cause::Overflow, why);
            }
            if let Err(e) = check::command(v, &a.command) {
                return refuse(drops, cause(&e), e.to_string());
            }
            let t: ActuatorsTag = tag(drops, key, attachment, "ActuatorsTag")?;
            Some(FromVehicle::Actuators {
                vehicle: v,
                agent: t.agent,
                actuators: a,
            })
        }
        Key::LinkTx { link, src } => {
            let Body::Link(msg) = env.body else {
                return refuse(
                    drops,
                    Cause::Mismatch,
                    format!("expected a link message from {src}"),
                );
            };
            if env.sender != src {
                return refuse(
                    drops,
                    Cause::Mismatch,
                    format!("a frame of {} on {src}'s key", env.sender),
                );
            }
            let t: TxTag = tag(drops, key, attachment, "TxTag")?;
            match check::link_frame(sc, src, t.dst, env.tick, &msg) {
                Err(e) => refuse(drops, cause(&e), e.to_string()),
                Ok(l) if l != link => {
                    let why = format!("a {} frame on the {} key", l.as_str(), link.as_str());
                    refuse(drops, Cause::IllegalLink, why)
                }
                Ok(_) => Some(FromVehicle::Frame {
                    src,
                    agent: t.agent,
                    tick: env.tick,
                    index: t.index,
                    frame: Frame {
                        dst: t.dst,
                        msg,
                        payload,
                    },
                }),
            }
        }
        _ => refuse(
            drops,
            Cause::UnknownKey,
            "expected actuators or a link tx key".into(),
        ),
    }
}
