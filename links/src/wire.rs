//! The one versioned envelope every message travels in, over Zenoh and through the
//! in-process emulator alike (docs/architecture.md#messages-and-the-envelope).
//!
//! Layout: `b"HM"`, one version byte, then postcard of `(tick, sender, body)`.
//! The magic lets a receiver tell a stray publisher from a garbled frame; the version
//! byte lets two builds refuse each other with a clear error instead of misreading.
//! Decoding never panics: every failure is a [`DecodeError`] the node counts and logs.

use crate::msg::{Actuators, LinkMsg, UavSensors, UsvSensors, UuvSensors};
use crate::VehicleId;
use serde::{Deserialize, Serialize};

/// First two bytes of every encoded envelope.
pub const MAGIC: [u8; 2] = *b"HM";
/// Wire format version; bump on any change to the envelope or a message body.
pub const VERSION: u8 = 3;
/// Bytes before the postcard payload.
pub const HEADER_LEN: usize = MAGIC.len() + 1;

/// One message with its routing facts: the tick it belongs to and who sent it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    pub tick: u64,
    pub sender: VehicleId,
    pub body: Body,
}

/// Every message kind; see [`crate::msg`] for each body's meaning.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Body {
    UuvSensors(UuvSensors),
    UsvSensors(UsvSensors),
    UavSensors(UavSensors),
    Actuators(Actuators),
    /// A vehicle-to-vehicle message; only these cross the emulated channels.
    Link(LinkMsg),
}

/// Why bytes are not an envelope. Each cause is its own variant so nodes can count
/// them apart (a version mismatch means a stale build, not a noisy channel).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("message too short: {0} bytes, the header alone is {HEADER_LEN}")]
    TooShort(usize),
    #[error("bad magic {0:02x?}, expected {MAGIC:02x?} (\"HM\")")]
    BadMagic([u8; 2]),
    #[error("wire version mismatch: got {got}, expected {expected}")]
    VersionMismatch { got: u8, expected: u8 },
    #[error("malformed message body: {0}")]
    Malformed(String),
    #[error("{0} trailing bytes after the message")]
    TrailingBytes(usize),
}

/// Encodes an envelope. Cannot fail: every body serialises with postcard.
pub fn encode(env: &Envelope) -> Vec<u8> {
    let mut out = Vec::with_capacity(64);
    out.extend_from_slice(&MAGIC);
    out.push(VERSION);
    // Serialise a borrowed tuple so the envelope's struct layout is not part of the
    // format: (tick, sender, body) is.
    postcard::to_io(&(env.tick, env.sender, &env.body), &mut out)
        .expect("postcard serialisation into a Vec cannot fail");
    out
}

/// Encodes a link message from `sender` at `tick`: the frame payload a vehicle
/// publishes on its tx key. Clones the message (link messages are small).
pub fn encode_link(tick: u64, sender: VehicleId, msg: &LinkMsg) -> Vec<u8> {
    encode(&Envelope {
        tick,
        sender,
        body: Body::Link(msg.clone()),
    })
}

/// Encodes `sender`'s actuators for the tick they carry: what an agent
/// publishes on its actuators key.
pub fn encode_actuators(sender: VehicleId, a: Actuators) -> Vec<u8> {
    encode(&Envelope {
        tick: a.tick,
        sender,
        body: Body::Actuators(a),
    })
}

/// Decodes an envelope, checking magic, version and that nothing trails the body.
pub fn decode(bytes: &[u8]) -> Result<Envelope, DecodeError> {
    let (header, payload) = bytes
        .split_at_checked(HEADER_LEN)
        .ok_or(DecodeError::TooShort(bytes.len()))?;
    let magic = [header[0], header[1]];
    if magic != MAGIC {
        return Err(DecodeError::BadMagic(magic));
    }
    if header[2] != VERSION {
        return Err(DecodeError::VersionMismatch {
            got: header[2],
            expected: VERSION,
        });
    }
    let ((tick, sender, body), rest): ((u64, VehicleId, Body), &[u8]) =
        postcard::take_from_bytes(payload).map_err(|e| DecodeError::Malformed(e.to_string()))?;
    if !rest.is_empty() {
        return Err(DecodeError::TrailingBytes(rest.len()));
    }
    Ok(Envelope { tick, sender, body })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::*;
    use crate::testing::vehicle;
    use proptest::array::{uniform2, uniform3, uniform4, uniform5};
    use proptest::collection::vec;
    use proptest::option;
    use proptest::prelude::*;
    use rand::{Rng, RngCore};

    fn f64s() -> impl Strategy<Value = f64> {
        -1e9..1e9f64
    }

    fn f32s() -> impl Strategy<Value = f32> {
        -1e6..1e6f32
    }

    fn command() -> impl Strategy<Value = Command> {
        prop_oneof![
            uniform5(f64s()).prop_map(Command::UuvAccel),
            (uniform3(f64s()), f64s())
                .prop_map(|(vel, heading)| Command::UuvVelocity { vel, heading }),
            uniform2(f64s()).prop_map(Command::UsvVelocity),
            uniform2(f64s()).prop_map(Command::UavVelocity),
            Just(Command::Hold),
        ]
    }

    fn summary() -> impl Strategy<Value = FormationSummary> {
        (
            any::<u8>(),
            any::<u64>(),
            uniform2(f32s()),
            uniform4(f32s()),
            vec(uniform3(f32s()), 0..4),
            vec(uniform3(f32s()), 0..4),
            any::<bool>(),
        )
            .prop_map(
                |(formation, tick, usv, estimate, uuvs, detections, overridden)| FormationSummary {
                    formation,
                    tick,
                    usv,
                    estimate,
                    uuvs,
                    detections,
                    overridden,
                },
            )
    }

    fn link_msg() -> impl Strategy<Value = LinkMsg> {
        let action = prop_oneof![
            uniform4(f32s()).prop_map(OverrideAction::Estimate),
            (vehicle(), uniform3(f32s()))
                .prop_map(|(uuv, point)| OverrideAction::Mtp { uuv, point }),
            Just(OverrideAction::Clear),
        ];
        prop_oneof![
            (
                any::<u64>(),
                uniform5(f32s()),
                uniform5(f32s()),
                uniform4(f32s())
            )
                .prop_map(|(tick, pose, vel, kappa)| LinkMsg::Report(UuvReport {
                    tick,
                    pose,
                    vel,
                    kappa
                })),
            (any::<u32>(), vec(uniform3(f32s()), 1..=MAX_WAYPOINTS))
                .prop_map(|(seq, waypoints)| LinkMsg::Mtp(MtpCommand { seq, waypoints })),
            summary().prop_map(LinkMsg::Summary),
            (any::<u64>(), vec(summary(), 0..4))
                .prop_map(|(tick, formations)| LinkMsg::Hcc(HccSummary { tick, formations })),
            (any::<u8>(), action)
                .prop_map(|(formation, action)| LinkMsg::Override(Override { formation, action })),
        ]
    }

    fn body() -> impl Strategy<Value = Body> {
        prop_oneof![
            (uniform5(f64s()), uniform5(f64s()), uniform4(f64s()))
                .prop_map(|(pose, vel, kappa)| Body::UuvSensors(UuvSensors { pose, vel, kappa })),
            (
                uniform3(f64s()),
                uniform3(f64s()),
                option::of(uniform3(f64s()))
            )
                .prop_map(|(pose, vel, oracle_target)| Body::UsvSensors(UsvSensors {
                    pose,
                    vel,
                    oracle_target
                })),
            (uniform3(f64s()), f64s())
                .prop_map(|(pos, heading)| Body::UavSensors(UavSensors { pos, heading })),
            (any::<u64>(), any::<u32>(), command(), any::<u64>()).prop_map(
                |(tick, frames_sent, command, policy_fallbacks)| {
                    Body::Actuators(Actuators {
                        tick,
                        frames_sent,
                        command,
                        policy_fallbacks,
                    })
                }
            ),
            link_msg().prop_map(Body::Link),
        ]
    }

    fn envelope() -> impl Strategy<Value = Envelope> {
        (any::<u64>(), vehicle(), body()).prop_map(|(tick, sender, body)| Envelope {
            tick,
            sender,
            body,
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn round_trip_every_message(env in envelope()) {
            let bytes = encode(&env);
            prop_assert_eq!(&bytes[..3], b"HM\x03");
            prop_assert_eq!(decode(&bytes), Ok(env));
        }

        #[test]
        fn encode_link_matches_the_envelope(tick in any::<u64>(), sender in vehicle(), msg in link_msg()) {
            let env = Envelope { tick, sender, body: Body::Link(msg.clone()) };
            prop_assert_eq!(encode_link(tick, sender, &msg), encode(&env));
        }

        #[test]
        fn every_truncation_is_an_error(env in envelope()) {
            let bytes = encode(&env);
            for n in 0..bytes.len() {
                prop_assert!(decode(&bytes[..n]).is_err(), "prefix {} of {} decoded", n, bytes.len());
            }
            let mut longer = bytes.clone();
            longer.push(0);
            prop_assert_eq!(decode(&longer), Err(DecodeError::TrailingBytes(1)));
        }
    }

    /// The real header, `MAGIC` then `VERSION`: what every test that wants to
    /// reach the body decoder must put in front of its payload.
    fn header() -> Vec<u8> {
        let mut bytes = MAGIC.to_vec();
        bytes.push(VERSION);
        bytes
    }

    fn is_header_error(err: &DecodeError) -> bool {
        matches!(
            err,
            DecodeError::TooShort(_)
                | DecodeError::BadMagic(_)
                | DecodeError::VersionMismatch { .. }
        )
    }

    /// What `decode` accepted is a fixed point of `encode ∘ decode`. Compared as
    /// bytes: a random body may hold a NaN, which `PartialEq` calls unequal to itself.
    fn reencodes(env: &Envelope) -> Result<(), TestCaseError> {
        let bytes = encode(env);
        let back = decode(&bytes);
        prop_assert!(
            back.is_ok(),
            "{:?} re-encodes to undecodable {:02x?}",
            env,
            bytes
        );
        prop_assert_eq!(encode(&back.unwrap()), bytes);
        Ok(())
    }

    /// A payload for behind the header: random bytes (which mostly stop at the first
    /// enum tag), or an encoded envelope's payload with a few bytes overwritten and
    /// perhaps cut short (which gets deep into every body).
    fn payload() -> impl Strategy<Value = Vec<u8>> {
        use proptest::sample::Index;
        let edited = (
            envelope(),
            vec((any::<Index>(), any::<u8>()), 1..4),
            option::of(any::<Index>()),
        )
            .prop_map(|(env, edits, cut)| {
                let mut payload = encode(&env)[HEADER_LEN..].to_vec();
                for (at, byte) in edits {
                    let at = at.index(payload.len());
                    payload[at] = byte;
                }
                if let Some(cut) = cut {
                    payload.truncate(cut.index(payload.len()));
                }
                payload
            });
        prop_oneof![vec(any::<u8>(), 0..128), edited]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(10_000))]

        /// Bodies of random or damaged bytes behind the real header: whatever they
        /// are, no panic, never a header error (so every case reached the body
        /// decoder), and anything accepted re-encodes stably.
        #[test]
        fn random_bodies_never_panic(tail in payload()) {
            let mut bytes = header();
            bytes.extend_from_slice(&tail);
            match decode(&bytes) {
                Ok(env) => reencodes(&env)?,
                Err(err) => prop_assert!(!is_header_error(&err), "{:?} behind a valid header", err),
            }
        }
    }

    /// Damaged envelopes behind the real header, tallied: a good share still decode
    /// (a byte inside a float is just another float) and re-encode stably, and the
    /// rest fail in the body (tags, varints, lengths, trailing bytes), never in the
    /// header. Shows the decoder is reached and exercised, not just its header check.
    #[test]
    fn damaged_envelopes_reach_the_body_decoder() {
        use proptest::strategy::ValueTree;
        use proptest::test_runner::TestRunner;
        let mut runner = TestRunner::deterministic();
        let mut rng = crate::rng::stream(0, "test/wire/damaged", 0);
        let n = 5_000;
        let (mut ok, mut malformed, mut trailing) = (0, 0, 0);
        for _ in 0..n {
            let env = envelope().new_tree(&mut runner).unwrap().current();
            let mut bytes = encode(&env);
            let at = rng.random_range(HEADER_LEN..bytes.len());
            bytes[at] = rng.random();
            match decode(&bytes) {
                Ok(env) => {
                    reencodes(&env).unwrap();
                    ok += 1;
                }
                Err(DecodeError::Malformed(_)) => malformed += 1,
                Err(DecodeError::TrailingBytes(_)) => trailing += 1,
                Err(err) => panic!("{err:?} behind a valid header: {bytes:02x?}"),
            }
        }
        assert_eq!(ok + malformed + trailing, n);
        assert!(ok >= n / 2, "{ok} of {n} decoded");
        assert!(malformed >= n / 50, "{malformed} of {n} malformed");
        assert!(trailing >= n / 200, "{trailing} of {n} with trailing bytes");
    }

    /// Random byte strings are errors, each failing where it should: too short,
    /// bad magic, or (behind the real magic and a wrong version) a version
    /// mismatch. Behind the real header the same bytes reach the body decoder and
    /// fail there (or, rarely, decode and re-encode stably).
    #[test]
    fn random_byte_strings_are_errors() {
        let mut rng = crate::rng::stream(0, "test/wire", 0);
        let n = 10_000;
        let (mut checked, mut short, mut magic, mut version, mut body) = (0, 0, 0, 0, 0);
        for _ in 0..n {
            let mut bytes = vec![0u8; rng.random_range(0..96)];
            rng.fill_bytes(&mut bytes);
            // A random string starts with the real header with probability 2⁻²⁴;
            // skip those.
            if bytes.starts_with(&header()) {
                continue;
            }
            checked += 1;
            match decode(&bytes) {
                Err(DecodeError::TooShort(_)) => short += 1,
                Err(DecodeError::BadMagic(_)) => magic += 1,
                // The right magic by chance (2⁻¹⁶), a wrong version byte.
                Err(DecodeError::VersionMismatch { got, .. })
                    if bytes[..2] == MAGIC && got == bytes[2] => {}
                other => panic!("{other:?} from {bytes:02x?}"),
            }

            let got = rng.random_range(0..=u8::MAX - 1);
            let got = if got >= VERSION { got + 1 } else { got };
            let mut stale = MAGIC.to_vec();
            stale.push(got);
            stale.extend_from_slice(&bytes);
            assert_eq!(
                decode(&stale),
                Err(DecodeError::VersionMismatch {
                    got,
                    expected: VERSION
                })
            );
            version += 1;

            let mut framed = header();
            framed.extend_from_slice(&bytes);
            match decode(&framed) {
                Ok(env) => reencodes(&env).unwrap(),
                Err(DecodeError::Malformed(_) | DecodeError::TrailingBytes(_)) => body += 1,
                Err(err) => panic!("{err:?} behind a valid header: {framed:02x?}"),
            }
        }
        assert!(
            short > 0 && magic > 0,
            "{short} too short, {magic} bad magic"
        );
        assert_eq!(version, checked);
        assert!(
            body >= checked * 99 / 100,
            "{body} of {checked} failed in the body"
        );
    }

    fn sample() -> Vec<u8> {
        encode(&Envelope {
            tick: 7,
            sender: VehicleId::Uav,
            body: Body::UavSensors(UavSensors {
                pos: [1.0, 2.0, 30.0],
                heading: 0.5,
            }),
        })
    }

    #[test]
    fn header_errors_are_distinct() {
        assert_eq!(decode(b"HM"), Err(DecodeError::TooShort(2)));
        let mut bytes = sample();
        bytes[2] = 9;
        assert_eq!(
            decode(&bytes),
            Err(DecodeError::VersionMismatch {
                got: 9,
                expected: VERSION
            })
        );
        bytes[0] = b'X';
        assert_eq!(decode(&bytes), Err(DecodeError::BadMagic(*b"XM")));
        let mut bytes = sample();
        bytes.truncate(5);
        assert!(matches!(decode(&bytes), Err(DecodeError::Malformed(_))));
    }

    #[test]
    fn uuv_report_fits_a_small_acoustic_frame() {
        let report = LinkMsg::Report(UuvReport {
            tick: 1000,
            pose: [1.0; 5],
            vel: [1.0; 5],
            kappa: [1.0; 4],
        });
        let n = encode_link(1000, VehicleId::Uuv { f: 0, i: 1 }, &report).len();
        // 3 header + 2 tick + 3 sender + 2 variants + 2 tick + 14·4 floats = 68 bytes:
        // ≈ 0.54 s at 1 kbit/s.
        assert_eq!(n, 68);
    }
}
