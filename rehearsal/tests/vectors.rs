//! The wire protocol's test vectors (docs/protocol.md#test-vectors): one
//! message of every body, command, link message, override action, attachment
//! and handshake kind, with its exact bytes, in `docs/protocol-vectors.json`.
//!
//! Two checks keep the specification honest: the Rust encoder must produce
//! exactly the committed bytes (so the file cannot go stale), and
//! `tests/python/protocol.py`, a decoder written from docs/protocol.md alone,
//! must decode every vector to its value and refuse every truncation of it
//! (so the page describes the real layout). `HHMA_BLESS=1` rewrites the file
//! after a deliberate format change (bump `wire::VERSION` with it).

#[path = "../../tests/python/interpreter.rs"]
mod interpreter;

use hhma_links::msg::{
    Actuators, Command, FormationSummary, HccSummary, LinkMsg, MtpCommand, Override,
    OverrideAction, UavSensors, UsvSensors, UuvReport, UuvSensors,
};
use hhma_links::wire::{self, Body, Envelope, VERSION};
use hhma_links::VehicleId;
use hhma_rehearsal::tags::{
    self, ActuatorsTag, EpisodeTag, Hello, RxTag, SensorsTag, TxTag, Verdict, Welcome,
};
use serde::Serialize;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

const UAV: VehicleId = VehicleId::Uav;
const USV: VehicleId = VehicleId::Usv { f: 0 };
const UUV1: VehicleId = VehicleId::Uuv { f: 0, i: 1 };
/// A formation index above 127 and a UUV index: u8 is one raw byte, not a varint.
const UUV_F200: VehicleId = VehicleId::Uuv { f: 200, i: 3 };

/// Where the vectors live, relative to the workspace root.
const FILE: &str = "docs/protocol-vectors.json";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// One vector: a message of type `ty` (the schema's name in docs/protocol.md),
/// its value as JSON and its encoding as lowercase hex.
fn vector<T: Serialize>(name: &str, ty: &str, value: &T, bytes: &[u8]) -> Value {
    let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
    json!({ "name": name, "type": ty, "value": value, "hex": hex })
}

fn envelope(name: &str, tick: u64, sender: VehicleId, body: Body) -> Value {
    let env = Envelope { tick, sender, body };
    vector(name, "Envelope", &env, &wire::encode(&env))
}

fn tag<T: Serialize>(name: &str, ty: &str, value: &T) -> Value {
    vector(name, ty, value, &tags::encode(value))
}

fn summary(formation: u8, overridden: bool) -> FormationSummary {
    FormationSummary {
        formation,
        tick: 300,
        usv: [12.5, -40.25],
        estimate: [100.5, 90.0, -80.75, 15.0],
        uuvs: vec![
            [10.0, 20.0, -30.5],
            [11.0, 21.0, -31.5],
            [12.0, 22.0, -32.5],
        ],
        detections: vec![[101.0, 89.5, -80.0]],
        overridden,
    }
}

fn actuators(name: &str, sender: VehicleId, command: Command) -> Value {
    let a = Actuators {
        tick: 129,
        frames_sent: 2,
        command,
        policy_fallbacks: 0,
    };
    envelope(name, a.tick, sender, Body::Actuators(a))
}

fn link(name: &str, tick: u64, sender: VehicleId, msg: LinkMsg) -> Value {
    envelope(name, tick, sender, Body::Link(msg))
}

/// Every vector, in the order of docs/protocol.md's schemas.
fn vectors() -> Vec<Value> {
    vec![
        envelope(
            "uuv_sensors",
            0,
            UUV1,
            Body::UuvSensors(UuvSensors {
                pose: [10.1, -20.2, -30.3, 0.05, std::f64::consts::FRAC_PI_2],
                vel: [1.0, 0.0, -0.1, 0.0, 0.02],
                kappa: [1.0, 101.25, 89.5, -80.0],
            }),
        ),
        envelope(
            "usv_sensors",
            127,
            USV,
            Body::UsvSensors(UsvSensors {
                pose: [0.0, -5.5, std::f64::consts::PI],
                vel: [2.0, 0.0, 0.0],
                oracle_target: None,
            }),
        ),
        envelope(
            "usv_sensors_oracle",
            128,
            USV,
            Body::UsvSensors(UsvSensors {
                pose: [1.0, 2.0, 3.0],
                vel: [0.0, 0.0, 0.0],
                oracle_target: Some([100.0, 90.0, -80.0]),
            }),
        ),
        envelope(
            "uav_sensors",
            u64::MAX,
            UAV,
            Body::UavSensors(UavSensors {
                pos: [0.0, 0.0, 30.0],
                heading: -0.75,
            }),
        ),
        actuators(
            "actuators_uuv_accel",
            UUV1,
            Command::UuvAccel([0.1, -0.2, 0.0, 0.0, 0.01]),
        ),
        actuators(
            "actuators_uuv_velocity",
            UUV1,
            Command::UuvVelocity {
                vel: [1.0, 0.5, -0.25],
                heading: 2.0,
            },
        ),
        actuators(
            "actuators_usv_velocity",
            USV,
            Command::UsvVelocity([1.5, -1.5]),
        ),
        actuators(
            "actuators_uav_velocity",
            UAV,
            Command::UavVelocity([3.0, 4.0]),
        ),
        actuators("actuators_hold", UUV_F200, Command::Hold),
        envelope(
            "actuators_fallbacks",
            300,
            USV,
            Body::Actuators(Actuators {
                tick: 300,
                frames_sent: 16_384,
                command: Command::Hold,
                policy_fallbacks: 1 << 35,
            }),
        ),
        link(
            "report",
            1000,
            UUV1,
            LinkMsg::Report(UuvReport {
                tick: 1000,
                pose: [10.5, -20.25, -30.0, 0.125, 1.5],
                vel: [1.0, 0.0, -0.5, 0.0, 0.25],
                kappa: [0.0, 0.0, 0.0, 0.0],
            }),
        ),
        link(
            "mtp_one",
            5,
            USV,
            LinkMsg::Mtp(MtpCommand {
                seq: 1,
                waypoints: vec![[50.0, 60.0, -70.0]],
            }),
        ),
        link(
            "mtp_four",
            6,
            USV,
            LinkMsg::Mtp(MtpCommand {
                seq: 300,
                waypoints: vec![
                    [50.0, 60.0, -70.0],
                    [55.0, 60.0, -70.0],
                    [60.0, 65.0, -72.5],
                    [65.0, 70.0, -75.0],
                ],
            }),
        ),
        link("summary", 300, USV, LinkMsg::Summary(summary(0, false))),
        link(
            "hcc_empty",
            1,
            UAV,
            LinkMsg::Hcc(HccSummary {
                tick: 1,
                formations: Vec::new(),
            }),
        ),
        link(
            "hcc_two",
            301,
            UAV,
            LinkMsg::Hcc(HccSummary {
                tick: 301,
                formations: vec![summary(0, true), summary(1, false)],
            }),
        ),
        link(
            "override_estimate",
            0,
            UAV,
            LinkMsg::Override(Override {
                formation: 0,
                action: OverrideAction::Estimate([100.0, 90.0, -80.0, 15.0]),
            }),
        ),
        link(
            "override_mtp",
            0,
            UAV,
            LinkMsg::Override(Override {
                formation: 1,
                action: OverrideAction::Mtp {
                    uuv: VehicleId::Uuv { f: 1, i: 2 },
                    point: [-5.0, 20.0, -30.0],
                },
            }),
        ),
        link(
            "override_clear",
            0,
            UAV,
            LinkMsg::Override(Override {
                formation: 0,
                action: OverrideAction::Clear,
            }),
        ),
        tag(
            "tx_tag",
            "TxTag",
            &TxTag {
                agent: 0xfedc_ba98_7654_3210,
                dst: USV,
                index: 0,
            },
        ),
        tag(
            "rx_tag",
            "RxTag",
            &RxTag {
                episode: EpisodeTag {
                    sim: 0x0123_4567_89ab_cdef,
                    episode: 2,
                },
                tick: 1001,
                index: 1,
            },
        ),
        tag(
            "sensors_tag_lockstep",
            "SensorsTag",
            &SensorsTag {
                episode: EpisodeTag {
                    sim: 0x0123_4567_89ab_cdef,
                    episode: 0,
                },
                rx_frames: Some(3),
            },
        ),
        tag(
            "sensors_tag_realtime",
            "SensorsTag",
            &SensorsTag {
                episode: EpisodeTag { sim: 1, episode: 0 },
                rx_frames: None,
            },
        ),
        tag("actuators_tag", "ActuatorsTag", &ActuatorsTag { agent: 42 }),
        tag(
            "hello_usv",
            "Hello",
            &Hello {
                agent: 0xfedc_ba98_7654_3210,
                scenario: "3f2a9c0b1d4e5f60".into(),
                planner: Some("rl".into()),
            },
        ),
        tag(
            "hello_uuv",
            "Hello",
            &Hello {
                agent: 7,
                scenario: "3f2a9c0b1d4e5f60".into(),
                planner: None,
            },
        ),
        tag(
            "welcome_accepted",
            "Welcome",
            &Welcome {
                agent: 7,
                sim: 0x0123_4567_89ab_cdef,
                episode: 0,
                tick: 0,
                verdict: Verdict::Accepted,
            },
        ),
        tag(
            "welcome_mismatch",
            "Welcome",
            &Welcome {
                agent: 7,
                sim: 9,
                episode: 1,
                tick: 200,
                verdict: Verdict::Mismatch("f0/usv runs planner 'rl', the sim 'homing'".into()),
            },
        ),
        tag(
            "welcome_taken",
            "Welcome",
            &Welcome {
                agent: 7,
                sim: 9,
                episode: 0,
                tick: 3,
                verdict: Verdict::Taken("f0/uuv1 is already run · by another process".into()),
            },
        ),
    ]
}

/// The vectors file as committed: one vector per line, so a format change
/// shows in a diff as the messages it changed.
fn file_text() -> String {
    let lines: Vec<String> = vectors().iter().map(|v| format!("  {v}")).collect();
    format!(
        "{{\"wire_version\": {VERSION}, \"vectors\": [\n{}\n]}}\n",
        lines.join(",\n")
    )
}

#[test]
fn the_vectors_are_what_the_rust_encoder_writes() {
    let path = root().join(FILE);
    let want = file_text();
    if std::env::var_os("HHMA_BLESS").is_some() {
        std::fs::write(&path, &want).unwrap();
    }
    let have = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        have == want,
        "{FILE} is stale: after a deliberate wire change (and a wire::VERSION bump) \
         regenerate it with HHMA_BLESS=1 cargo test -p hhma-rehearsal --test vectors"
    );
}

#[test]
fn every_vector_decodes_back_in_rust() {
    for v in vectors() {
        let hex = v["hex"].as_str().unwrap();
        let bytes: Vec<u8> = (0..hex.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
            .collect();
        let back = match v["type"].as_str().unwrap() {
            "Envelope" => serde_json::to_value(wire::decode(&bytes).unwrap()),
            "TxTag" => serde_json::to_value(tags::decode::<TxTag>(Some(&bytes), "TxTag").unwrap()),
            "RxTag" => serde_json::to_value(tags::decode::<RxTag>(Some(&bytes), "RxTag").unwrap()),
            "SensorsTag" => serde_json::to_value(
                tags::decode::<SensorsTag>(Some(&bytes), "SensorsTag").unwrap(),
            ),
            "ActuatorsTag" => serde_json::to_value(
                tags::decode::<ActuatorsTag>(Some(&bytes), "ActuatorsTag").unwrap(),
            ),
            "Hello" => serde_json::to_value(tags::decode::<Hello>(Some(&bytes), "Hello").unwrap()),
            "Welcome" => {
                serde_json::to_value(tags::decode::<Welcome>(Some(&bytes), "Welcome").unwrap())
            }
            other => panic!("vector type {other} has no decoder here"),
        }
        .unwrap();
        assert_eq!(back, v["value"], "{}", v["name"]);
    }
}

/// The decoder written from docs/protocol.md decodes every committed vector
/// to its value and refuses each of its truncations and a trailing byte.
#[test]
fn a_decoder_written_from_the_spec_reads_every_vector() {
    let root = root();
    let Some(python) = interpreter::python(&root) else {
        println!("SKIPPED: no Python interpreter (.venv/bin/python or python3) to run tests/python/protocol.py");
        return;
    };
    let out = interpreter::run_script(&python, &root, "protocol.py", &[root.join(FILE)]);
    let report: Value = serde_json::from_str(out.lines().last().expect("one line")).unwrap();
    assert_eq!(report["decoded"], vectors().len(), "{out}");
    assert_eq!(report["refused"], report["damaged"], "{out}");
}
