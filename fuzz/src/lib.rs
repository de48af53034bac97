//! Generators and checks shared by the fuzz targets (see README.md).
//!
//! Kept free of `libfuzzer-sys` so `examples/seed_corpus.rs` builds as an ordinary
//! binary. Every check panics on a violated property: that is what the fuzzer
//! reports as a crash.

pub mod protocol;

use arbitrary::{Result, Unstructured};
use hhma_links::msg::*;
use hhma_links::wire::{DecodeError, HEADER_LEN, MAGIC, VERSION};
use hhma_links::{decode, encode, Body, Envelope, Key, Run, VehicleId};

/// Equality that treats a NaN as equal to itself: the wire carries floats bit for
/// bit, so a decoded NaN is legitimate but `PartialEq` would call it unequal.
/// `Debug` prints every distinct non-NaN float distinctly (shortest round-trip
/// form, `-0.0` apart from `0.0`); the byte comparison callers make alongside
/// catches NaN payloads.
pub fn same(a: &Envelope, b: &Envelope) -> bool {
    a == b || format!("{a:?}") == format!("{b:?}")
}

/// `decode` on arbitrary bytes: never panics, and anything it accepts is a fixed
/// point of `encode ∘ decode`. Re-encoding is canonical (shortest varints), so it is
/// never longer than the input; the input itself may spell a varint longer.
pub fn check_decode(bytes: &[u8]) {
    match decode(bytes) {
        Ok(env) => {
            let again = encode(&env);
            assert!(again.len() <= bytes.len(), "re-encoding grew the input");
            let back = decode(&again).expect("a re-encoded envelope decodes");
            assert!(same(&back, &env), "{back:?} != {env:?}");
            assert_eq!(encode(&back), again, "encoding is not stable");
        }
        Err(err) => {
            // Every error renders (nodes log them), and a valid header never
            // yields a header error.
            let _ = err.to_string();
            let header_ok = bytes.len() >= HEADER_LEN && bytes[..2] == MAGIC && bytes[2] == VERSION;
            if header_ok {
                assert!(
                    matches!(
                        err,
                        DecodeError::Malformed(_) | DecodeError::TrailingBytes(_)
                    ),
                    "valid header, yet {err:?}"
                );
            }
        }
    }
}

/// An encoded envelope must decode to itself.
pub fn check_round_trip(env: &Envelope) -> Vec<u8> {
    let bytes = encode(env);
    assert_eq!(bytes[..2], MAGIC);
    assert_eq!(bytes[2], VERSION);
    let back = decode(&bytes).unwrap_or_else(|e| panic!("{env:?} does not decode: {e}"));
    assert!(same(&back, env), "{back:?} != {env:?}");
    assert_eq!(encode(&back), bytes);
    bytes
}

/// Applies up to 8 byte edits drawn from `u` to the payload of `bytes` (the header
/// stays valid so the edits land in the body decoder): overwrite, flip a bit,
/// insert, delete, truncate.
pub fn mutate(bytes: &mut Vec<u8>, u: &mut Unstructured) -> Result<()> {
    let edits = u.int_in_range(0..=8u8)?;
    for _ in 0..edits {
        let payload = bytes.len() - HEADER_LEN;
        let at = HEADER_LEN + u.int_in_range(0..=payload)?;
        match u.int_in_range(0..=4u8)? {
            0 if at < bytes.len() => bytes[at] = u.arbitrary()?,
            1 if at < bytes.len() => bytes[at] ^= 1 << u.int_in_range(0..=7u8)?,
            2 => bytes.insert(at, u.arbitrary()?),
            3 if at < bytes.len() => {
                bytes.remove(at);
            }
            4 => bytes.truncate(at),
            _ => {}
        }
    }
    Ok(())
}

/// Any vehicle id, including ones the string parser refuses (`uuv0`): the wire
/// carries whatever a sender put in it.
pub fn vehicle(u: &mut Unstructured) -> Result<VehicleId> {
    Ok(match u.int_in_range(0..=2u8)? {
        0 => VehicleId::Uav,
        1 => VehicleId::Usv { f: u.arbitrary()? },
        _ => VehicleId::Uuv {
            f: u.arbitrary()?,
            i: u.arbitrary()?,
        },
    })
}

fn list<T>(
    u: &mut Unstructured,
    max: usize,
    mut item: impl FnMut(&mut Unstructured) -> Result<T>,
) -> Result<Vec<T>> {
    let n = u.int_in_range(0..=max)?;
    (0..n).map(|_| item(u)).collect()
}

fn summary(u: &mut Unstructured) -> Result<FormationSummary> {
    Ok(FormationSummary {
        formation: u.arbitrary()?,
        tick: u.arbitrary()?,
        usv: u.arbitrary()?,
        estimate: u.arbitrary()?,
        uuvs: list(u, 6, |u| u.arbitrary())?,
        detections: list(u, 6, |u| u.arbitrary())?,
        overridden: u.arbitrary()?,
    })
}

/// Any link message (waypoint lists may exceed [`MAX_WAYPOINTS`]: the wire does
/// not enforce it, the receiver does).
pub fn link_msg(u: &mut Unstructured) -> Result<LinkMsg> {
    Ok(match u.int_in_range(0..=4u8)? {
        0 => LinkMsg::Report(UuvReport {
            tick: u.arbitrary()?,
            pose: u.arbitrary()?,
            vel: u.arbitrary()?,
            kappa: u.arbitrary()?,
        }),
        1 => LinkMsg::Mtp(MtpCommand {
            seq: u.arbitrary()?,
            waypoints: list(u, MAX_WAYPOINTS + 2, |u| u.arbitrary())?,
        }),
        2 => LinkMsg::Summary(summary(u)?),
        3 => LinkMsg::Hcc(HccSummary {
            tick: u.arbitrary()?,
            formations: list(u, 4, summary)?,
        }),
        _ => LinkMsg::Override(Override {
            formation: u.arbitrary()?,
            action: match u.int_in_range(0..=2u8)? {
                0 => OverrideAction::Estimate(u.arbitrary()?),
                1 => OverrideAction::Mtp {
                    uuv: vehicle(u)?,
                    point: u.arbitrary()?,
                },
                _ => OverrideAction::Clear,
            },
        }),
    })
}

fn command(u: &mut Unstructured) -> Result<Command> {
    Ok(match u.int_in_range(0..=4u8)? {
        0 => Command::UuvAccel(u.arbitrary()?),
        1 => Command::UuvVelocity {
            vel: u.arbitrary()?,
            heading: u.arbitrary()?,
        },
        2 => Command::UsvVelocity(u.arbitrary()?),
        3 => Command::UavVelocity(u.arbitrary()?),
        _ => Command::Hold,
    })
}

/// Any message body.
pub fn body(u: &mut Unstructured) -> Result<Body> {
    Ok(match u.int_in_range(0..=4u8)? {
        0 => Body::UuvSensors(UuvSensors {
            pose: u.arbitrary()?,
            vel: u.arbitrary()?,
            kappa: u.arbitrary()?,
        }),
        1 => Body::UsvSensors(UsvSensors {
            pose: u.arbitrary()?,
            vel: u.arbitrary()?,
            oracle_target: u.arbitrary()?,
        }),
        2 => Body::UavSensors(UavSensors {
            pos: u.arbitrary()?,
            heading: u.arbitrary()?,
        }),
        3 => Body::Actuators(Actuators {
            tick: u.arbitrary()?,
            frames_sent: u.arbitrary()?,
            command: command(u)?,
            policy_fallbacks: u.arbitrary()?,
        }),
        _ => Body::Link(link_msg(u)?),
    })
}

/// Any envelope.
pub fn envelope(u: &mut Unstructured) -> Result<Envelope> {
    Ok(Envelope {
        tick: u.arbitrary()?,
        sender: vehicle(u)?,
        body: body(u)?,
    })
}

/// The `key` target's input: `<run>\n<key>`, or just `<key>` under run `r7`.
pub fn split_key_input(text: &str) -> (&str, &str) {
    text.split_once('\n').unwrap_or(("r7", text))
}

/// `Key::parse` never panics, and a parsed key re-renders to a key expression of
/// the same run that parses to the same key (and renders identically again).
pub fn check_key(run: &Run, text: &str) {
    match Key::parse(run, text) {
        Ok(key) => {
            let expr = key.to_keyexpr(run);
            assert!(expr.starts_with(&format!("{}/", run.prefix())), "{expr}");
            assert_eq!(Key::parse(run, &expr), Ok(key), "{text:?} -> {expr:?}");
            assert_eq!(
                Key::parse(run, &expr).map(|k| k.to_keyexpr(run)),
                Ok(expr.clone())
            );
        }
        Err(err) => {
            let _ = err.to_string();
        }
    }
}

/// `VehicleId::from_str` never panics; a parsed id renders to a string that parses
/// to the same id, and that rendering is a fixed point.
pub fn check_vehicle_id(text: &str) {
    match text.parse::<VehicleId>() {
        Ok(id) => check_vehicle_display(id),
        Err(err) => {
            let _ = err.to_string();
        }
    }
}

/// A vehicle id's rendering parses back to it (for every id the parser can
/// produce: UUV indices start at 1).
pub fn check_vehicle_display(id: VehicleId) {
    let text = id.to_string();
    let back: VehicleId = text
        .parse()
        .unwrap_or_else(|e| panic!("{id:?} renders as {text:?}, which does not parse: {e}"));
    assert_eq!(back, id, "{text:?}");
    assert_eq!(back.to_string(), text);
}
