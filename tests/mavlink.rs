//! `hhma mavlink` end to end (docs/mavlink.md): a real rehearsal over Zenoh
//! (the sim and the five agents, real time), the gateway between it and a
//! ground station over real UDP on loopback, and pymavlink as the ground
//! station (tests/python/mavlink_gcs.py). Every vehicle shows as its own
//! system with its MAVLink type and position; junk, an unknown system, a NaN
//! and a point outside the region are counted and refused; a "go to" sends
//! `f0/uuv1` to the point, and "continue" hands it back to its planner.
//! MAVSDK-Python (tests/python/mavsdk_gcs.py) does the same go-to its own way.

mod common;
#[path = "python/interpreter.rs"]
mod interpreter;

use common::nodes::{agents, free_endpoint, scenario_with, sim, spawn, Node};
use common::scratch;
use hhma_sim::config::Scenario;
use serde_json::{json, Value};
use std::path::Path;
use std::time::Duration;

fn free_udp_port() -> u16 {
    let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    s.local_addr().unwrap().port()
}

/// A real-time rehearsal (×50, a target nobody finds, ideal motion) with a
/// gateway sending to a free UDP port on loopback.
struct Rehearsal {
    sim: Node,
    agents: Vec<Node>,
    gateway: Node,
    port: String,
    /// The go-to point of the tests, local and as [lat, lon].
    point: [f64; 3],
    lat_lon: [f64; 2],
}

impl Rehearsal {
    /// The rehearsal of run `name`, the gateway with `extra` flags.
    fn start(name: &str, extra: &[&str]) -> Self {
        let d = scratch(name);
        let cfg = scenario_with(
            &d,
            &[
                ("mission.max_time", 4000.0),
                ("mission.success_distance", 1e-9),
            ],
            |sc| sc.mission.motion = hhma_sim::config::Motion::Ideal,
        );
        let ep = free_endpoint();
        let sim = sim(
            &cfg,
            name,
            &ep,
            &[
                "--clock",
                "realtime",
                "--speed",
                "50",
                "--status-every",
                "1",
            ],
        );
        let agents = agents(&cfg, name, &ep);
        let port = free_udp_port().to_string();
        let gcs = format!("127.0.0.1:{port}");
        let gateway = spawn(
            env!("CARGO_BIN_EXE_hhma"),
            &[
                &[
                    "mavlink",
                    "--connect",
                    &ep,
                    "--run",
                    name,
                    "--config",
                    &cfg,
                    "--udp",
                    &gcs,
                ][..],
                extra,
            ]
            .concat(),
        );
        let ready = gateway.next_json(Duration::from_secs(60));
        assert_eq!(ready["mavlink"]["gcs"], gcs.as_str(), "{ready}");
        let sc = Scenario::from_file(Path::new(&cfg)).unwrap();
        let point = [20.0, 20.0, -30.0];
        let lat_lon = sc.geo.lat_lon([point[0], point[1]]);
        Rehearsal {
            sim,
            agents,
            gateway,
            port,
            point,
            lat_lon,
        }
    }

    /// What `script` printed, run as a ground station of `f0/uuv1` (system 3)
    /// and the go-to point.
    fn ground_station(&self, python: &Path, script: &str, extra: &[&str]) -> Value {
        let mut args = vec![
            self.port.clone(),
            "3".into(),
            self.lat_lon[0].to_string(),
            self.lat_lon[1].to_string(),
            self.point[2].to_string(),
        ];
        args.extend(extra.iter().map(|a| a.to_string()));
        let out = interpreter::run_script(python, root(), script, &args);
        let seen: Value = serde_json::from_str(out.lines().last().expect("one line")).unwrap();
        println!("{script} saw {seen}");
        seen
    }

    /// Stops the gateway and the agents (each must exit cleanly) and kills the
    /// sim mid-episode (it would report itself interrupted); the gateway's report.
    fn stop(self) -> Value {
        let (status, report) = self.gateway.stop();
        assert!(status.success(), "{status}");
        for node in self.agents {
            let (status, _) = node.stop();
            assert!(status.success(), "{status}");
        }
        drop(self.sim);
        report.expect("the gateway's report")["report"].clone()
    }
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn python() -> Option<std::path::PathBuf> {
    let p = interpreter::python(root());
    if p.is_none() {
        println!("SKIPPED: no Python interpreter (.venv/bin/python or python3) for tests/python/");
    }
    p
}

/// `{"start": m, "end": m}` of a go-to: from afar to within 1 m of the point.
fn arrived(distance: &Value) {
    let (start, end) = (distance["start"].as_f64(), distance["end"].as_f64());
    let (Some(start), Some(end)) = (start, end) else {
        panic!("{distance}");
    };
    assert!(
        start > 5.0 && end < 1.0,
        "uuv1 went from {start} m to {end} m of the point"
    );
}

#[test]
fn a_pymavlink_ground_station_sees_every_vehicle_and_sends_a_uuv_somewhere() {
    let Some(python) = python() else { return };
    let run = Rehearsal::start("mavlink", &[]);
    let seen = run.ground_station(&python, "mavlink_gcs.py", &[]);
    // uav: quadrotor (2), f0/usv: surface boat (11), f0/uuv1..3: submarine (12).
    assert_eq!(
        seen["heartbeats"],
        json!({"1": 2, "2": 11, "3": 12, "4": 12, "5": 12}),
        "{seen}"
    );
    // The summaries carry the USV's and the UUVs' positions, not the UAV's.
    assert_eq!(seen["positions"], json!([2, 3, 4, 5]), "{seen}");
    assert_eq!(seen["attitudes"], json!([2, 3, 4, 5]), "{seen}");
    // MAV_RESULT_DENIED (2) for a NaN and for a point outside the region,
    // MAV_RESULT_ACCEPTED (0) for the go-to and the resume.
    assert_eq!(seen["refused"], json!({"nan": 2, "outside": 2}), "{seen}");
    assert_eq!(seen["go_to"], 0, "{seen}");
    assert_eq!(seen["resume"], 0, "{seen}");
    arrived(&seen["distance"]);
    let report = run.stop();
    let dropped = &report["dropped"];
    assert!(dropped["undecodable"].as_u64().unwrap() >= 1, "{report}");
    assert!(
        dropped["not_in_scenario"].as_u64().unwrap() >= 1,
        "{report}"
    );
    assert!(dropped["bad_value"].as_u64().unwrap() >= 2, "{report}");
    assert!(report["relayed"].as_u64().unwrap() >= 2, "{report}");
}

/// MAVSDK (libmavsdk, as QGroundControl-like tools embed it) discovers the
/// five systems, reads `f0/uuv1`'s telemetry and moves it with its own
/// `goto_location`.
#[test]
fn a_mavsdk_ground_station_reads_a_uuv_and_sends_it_somewhere() {
    let Some(python) = python() else { return };
    let run = Rehearsal::start("mavsdk", &[]);
    let seen = run.ground_station(&python, "mavsdk_gcs.py", &[]);
    // MAVSDK has no surface-boat vehicle kind: it calls MAV_TYPE_SURFACE_BOAT generic.
    assert_eq!(
        seen["systems"],
        json!({"1": "MULTICOPTER", "2": "GENERIC", "3": "SUBMARINE", "4": "SUBMARINE", "5": "SUBMARINE"}),
        "{seen}"
    );
    assert_eq!(seen["goto"], "SUCCESS", "{seen}");
    arrived(&seen);
    let report = run.stop();
    assert!(report["relayed"].as_u64().unwrap() >= 1, "{report}");
    assert_eq!(report["dropped"]["undecodable"], 0, "{report}");
}

/// With `--signing-key`, pymavlink's unsigned go-to goes unanswered and is
/// counted; signed with the key (pymavlink's `setup_signing`), everything
/// works as without.
#[test]
fn with_signing_only_signed_commands_are_obeyed() {
    let Some(python) = python() else { return };
    let key = "5a".repeat(32);
    let file = scratch("signing-key").join("mavlink.key");
    std::fs::write(&file, &key).unwrap();
    let run = Rehearsal::start("signing", &["--signing-key", file.to_str().unwrap()]);
    let seen = run.ground_station(&python, "mavlink_gcs.py", &[&key]);
    assert_eq!(seen["unsigned_acks"], json!([]), "{seen}");
    assert_eq!(seen["go_to"], 0, "{seen}");
    arrived(&seen["distance"]);
    let report = run.stop();
    assert!(
        report["dropped"]["unbound"].as_u64().unwrap() >= 1,
        "{report}"
    );
}

/// Bad flags are a usage error (exit 2, one line naming the flag), before
/// any session or socket.
#[test]
fn bad_gateway_flags_are_refused_naming_the_flag() {
    for (args, flag) in [
        (&["mavlink", "--udp", "localhost"][..], "--udp localhost"),
        (&["mavlink", "--bind", "1.2.3"], "--bind 1.2.3"),
        (&["mavlink", "--every=-1"], "--every -1"),
        (&["mavlink", "--config", "no/such.toml"], "no/such.toml"),
        (&["mavlink", "--signing-key", "no/such.key"], "no/such.key"),
    ] {
        let out = common::hhma(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(flag), "{args:?}: {err}");
    }
}
