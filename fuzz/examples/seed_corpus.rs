//! Writes the seed inputs of every target into `fuzz/seeds/<target>/seed-*`:
//! one valid encoded envelope per message kind, one key of every kind, a few
//! vehicle ids. Run from the repository root:
//!
//!     cargo run --manifest-path fuzz/Cargo.toml --example seed_corpus
//!
//! Rerunning rewrites the same files (the inputs are fixed).

use hhma_links::emulator::Link;
use hhma_links::msg::*;
use hhma_links::{encode, Body, Envelope, Key, Run, VehicleId};
use std::fs;
use std::path::{Path, PathBuf};

fn write(dir: &Path, name: &str, bytes: &[u8]) {
    fs::create_dir_all(dir).unwrap();
    fs::write(dir.join(format!("seed-{name}")), bytes).unwrap();
}

fn main() {
    // Seeds live apart from corpus/, which the fuzzer owns (it adds to it and
    // `cargo fuzz cmin` renames and prunes it); scripts/fuzz.sh reads both.
    let corpus = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("seeds");
    let uuv = VehicleId::Uuv { f: 0, i: 1 };
    let usv = VehicleId::Usv { f: 0 };
    let summary = FormationSummary {
        formation: 0,
        tick: 120,
        usv: [10.0, -4.5],
        estimate: [30.0, 20.0, -15.0, 8.0],
        uuvs: vec![[1.0, 2.0, -3.0], [4.0, 5.0, -6.0], [7.0, 8.0, -9.0]],
        detections: vec![[29.0, 21.0, -14.0]],
        overridden: false,
    };
    let bodies = [
        (
            "uuv-sensors",
            uuv,
            Body::UuvSensors(UuvSensors {
                pose: [1.0, 2.0, -3.0, 0.0, 0.5],
                vel: [1.0, 0.0, 0.0, 0.0, 0.1],
                kappa: [1.0, 30.0, 20.0, -15.0],
            }),
        ),
        (
            "usv-sensors",
            usv,
            Body::UsvSensors(UsvSensors {
                pose: [10.0, -4.5, 1.5],
                vel: [2.0, 0.0, 0.0],
                oracle_target: Some([30.0, 20.0, -15.0]),
            }),
        ),
        (
            "uav-sensors",
            VehicleId::Uav,
            Body::UavSensors(UavSensors {
                pos: [0.0, 0.0, 100.0],
                heading: 0.25,
            }),
        ),
        (
            "actuators-accel",
            uuv,
            Body::Actuators(Actuators {
                tick: 120,
                frames_sent: 1,
                command: Command::UuvAccel([0.1, 0.0, -0.05, 0.0, 0.01]),
                policy_fallbacks: 0,
            }),
        ),
        (
            "actuators-velocity",
            uuv,
            Body::Actuators(Actuators {
                tick: 120,
                frames_sent: 0,
                command: Command::UuvVelocity {
                    vel: [1.0, 0.5, 0.0],
                    heading: 0.3,
                },
                policy_fallbacks: 2,
            }),
        ),
        (
            "actuators-hold",
            VehicleId::Uav,
            Body::Actuators(Actuators {
                tick: 3,
                frames_sent: 0,
                command: Command::Hold,
                policy_fallbacks: 0,
            }),
        ),
        (
            "link-report",
            uuv,
            Body::Link(LinkMsg::Report(UuvReport {
                tick: 119,
                pose: [1.0, 2.0, -3.0, 0.0, 0.5],
                vel: [1.0, 0.0, 0.0, 0.0, 0.1],
                kappa: [0.0; 4],
            })),
        ),
        (
            "link-mtp",
            usv,
            Body::Link(LinkMsg::Mtp(MtpCommand {
                seq: 9,
                waypoints: vec![[5.0, 5.0, -5.0], [6.0, 6.0, -5.0]],
            })),
        ),
        (
            "link-summary",
            usv,
            Body::Link(LinkMsg::Summary(summary.clone())),
        ),
        (
            "link-hcc",
            VehicleId::Uav,
            Body::Link(LinkMsg::Hcc(HccSummary {
                tick: 120,
                formations: vec![
                    summary.clone(),
                    FormationSummary {
                        formation: 1,
                        ..summary
                    },
                ],
            })),
        ),
        (
            "link-override-mtp",
            VehicleId::Uav,
            Body::Link(LinkMsg::Override(Override {
                formation: 0,
                action: OverrideAction::Mtp {
                    uuv,
                    point: [1.0, 1.0, -2.0],
                },
            })),
        ),
        (
            "link-override-estimate",
            VehicleId::Uav,
            Body::Link(LinkMsg::Override(Override {
                formation: 1,
                action: OverrideAction::Estimate([30.0, 20.0, -15.0, 8.0]),
            })),
        ),
    ];
    for (name, sender, body) in bodies {
        let env = Envelope {
            tick: 120,
            sender,
            body,
        };
        write(&corpus.join("envelope"), name, &encode(&env));
    }

    let run = Run::new("r7").unwrap();
    let keys = [
        ("sim-alive", Key::SimAlive),
        ("hcc-summary", Key::HccSummary),
        ("hcc-override", Key::HccOverride),
        ("sensors", Key::Sensors(uuv)),
        ("actuators", Key::Actuators(VehicleId::Uav)),
        ("alive", Key::Alive(usv)),
        (
            "link-tx",
            Key::LinkTx {
                link: Link::Acoustic,
                src: uuv,
            },
        ),
        (
            "link-rx",
            Key::LinkRx {
                link: Link::Rf,
                dst: VehicleId::Usv { f: 12 },
            },
        ),
    ];
    for (name, key) in keys {
        let text = format!("{run}\n{}", key.to_keyexpr(&run));
        write(&corpus.join("key"), name, text.as_bytes());
    }
    // The handshake keys, spelled out (not built from `Key` variants, so this
    // builds whether or not the links crate in the tree has them yet).
    write(&corpus.join("key"), "hello", b"r7\nhhma/r7/f0/uuv1/hello");
    write(&corpus.join("key"), "welcome", b"r7\nhhma/r7/uav/welcome");
    // One under another run, to exercise the run-name side.
    write(
        &corpus.join("key"),
        "other-run",
        b"demo-3\nhhma/demo-3/f1/uuv3/alive",
    );

    for (name, id) in [
        ("uav", VehicleId::Uav),
        ("usv", VehicleId::Usv { f: 0 }),
        ("uuv", VehicleId::Uuv { f: 2, i: 3 }),
        ("uuv-max", VehicleId::Uuv { f: 255, i: 255 }),
    ] {
        write(&corpus.join("vehicle_id"), name, id.to_string().as_bytes());
    }
}
