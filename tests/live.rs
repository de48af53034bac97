//! `--foxglove IP:PORT` end to end (docs/architecture.md#recording): a real
//! Foxglove WebSocket client connects to a real `hhma run`, over Zenoh and in
//! process, negotiates the protocol, is advertised the recording's channels
//! with their schemas, subscribes, and decodes what it receives; the live view
//! changes no digest; a bad or busy address is refused before any episode.

mod common;
#[path = "python/interpreter.rs"]
mod interpreter;

use common::nodes::last_json;
use common::{hhma, scratch};
use foxglove::schemas::PoseInFrame;
use foxglove::Decode;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

/// The subprotocol foxglove 0.30's server speaks (the older
/// `foxglove.websocket.v1` is refused with a 400).
const SUBPROTOCOL: &str = "foxglove.sdk.v1";

fn free_addr() -> String {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    format!("127.0.0.1:{}", l.local_addr().unwrap().port())
}

/// An episode whose target cannot be found (it runs all its ticks), `ticks`
/// long at dt = 1 s, on the lossless links.
fn episode_args(ticks: u64, out: &Path) -> Vec<String> {
    [
        "run",
        "--planner",
        "parallel",
        "--seed",
        "3",
        "--set",
        &format!("mission.max_time={ticks}"),
        "--set",
        "mission.success_distance=0.000000001",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]
    .map(String::from)
    .to_vec()
}

fn spawn_hhma(args: &[String]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_hhma"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("hhma runs")
}

/// What a client heard from a live view, connection to close.
#[derive(Default)]
struct Heard {
    server_info: Value,
    /// topic → the channel as advertised.
    channels: BTreeMap<String, Value>,
    /// topic → (log time, payload) of each message received.
    data: BTreeMap<String, Vec<(u64, Vec<u8>)>>,
    /// Every `time` message's sim time (ns).
    times: Vec<u64>,
}

/// Connects to `addr` as soon as it accepts a WebSocket handshake (within
/// 60 s; a connection taken before the server is ready may be reset),
/// subscribes to each of `topics` when it is advertised, and reads until the
/// server closes the connection.
fn listen(addr: &str, topics: &[&str]) -> Heard {
    let deadline = Instant::now() + Duration::from_secs(60);
    let (mut ws, resp) = loop {
        let attempt = TcpStream::connect(addr)
            .map_err(|e| e.to_string())
            .and_then(|stream| {
                stream
                    .set_read_timeout(Some(Duration::from_secs(60)))
                    .unwrap();
                let mut req = format!("ws://{addr}").into_client_request().unwrap();
                req.headers_mut()
                    .insert("sec-websocket-protocol", SUBPROTOCOL.parse().unwrap());
                tungstenite::client(req, stream).map_err(|e| e.to_string())
            });
        match attempt {
            Ok(ws) => break ws,
            Err(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => panic!("no live view on {addr}: {e}"),
        }
    };
    assert_eq!(resp.headers()["sec-websocket-protocol"], SUBPROTOCOL);
    let mut heard = Heard::default();
    let mut subs: BTreeMap<u32, String> = BTreeMap::new();
    loop {
        let msg = match ws.read() {
            Ok(m) => m,
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => break,
            Err(tungstenite::Error::Protocol(_) | tungstenite::Error::Io(_)) => break,
            Err(e) => panic!("{e}"),
        };
        match msg {
            Message::Text(t) => {
                let v: Value = serde_json::from_str(t.as_str()).unwrap();
                match v["op"].as_str() {
                    Some("serverInfo") => heard.server_info = v,
                    Some("advertise") => {
                        for c in v["channels"].as_array().unwrap() {
                            let topic = c["topic"].as_str().unwrap().to_string();
                            if topics.contains(&topic.as_str()) {
                                let id = subs.len() as u32 + 1;
                                subs.insert(id, topic.clone());
                                let sub = json!({"op": "subscribe",
                                    "subscriptions": [{"id": id, "channelId": c["id"]}]});
                                ws.send(Message::text(sub.to_string())).unwrap();
                            }
                            heard.channels.insert(topic, c.clone());
                        }
                    }
                    _ => {}
                }
            }
            Message::Binary(b) => match b[0] {
                1 => {
                    let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                    let time = u64::from_le_bytes(b[5..13].try_into().unwrap());
                    heard
                        .data
                        .entry(subs[&sub].clone())
                        .or_default()
                        .push((time, b[13..].to_vec()));
                }
                2 => heard
                    .times
                    .push(u64::from_le_bytes(b[1..9].try_into().unwrap())),
                op => panic!("unexpected binary opcode {op}"),
            },
            Message::Close(_) => break,
            _ => {}
        }
    }
    heard
}

/// The child's summary JSON (its last stdout line), once it exited.
fn summary(child: Child) -> (Value, String) {
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    (last_json(&out), err)
}

/// What every live view must have served: the recording's channels with
/// their schemas, and for each subscribed pose topic one decodable
/// `PoseInFrame` per tick it heard, stamped with its sim time, in order.
fn check(heard: &Heard, ticks: u64, at_least: usize) {
    let caps = &heard.server_info["capabilities"];
    assert!(
        caps.as_array().unwrap().contains(&json!("time")),
        "{}",
        heard.server_info
    );
    for (topic, schema, encoding) in [
        ("/scene", "foxglove.SceneUpdate", "protobuf"),
        ("/f0/uuv1/pose", "foxglove.PoseInFrame", "protobuf"),
        ("/f0/uuv1/pose/reported", "foxglove.PoseInFrame", "protobuf"),
        ("/uav/fix", "foxglove.LocationFix", "protobuf"),
        ("/wire", "wiremessage.WireMessage", "protobuf"),
        ("/links/frames", "linkframe.LinkFrame", "protobuf"),
        ("/episode", "", "json"),
    ] {
        let c = heard
            .channels
            .get(topic)
            .unwrap_or_else(|| panic!("{topic} not advertised: {:?}", heard.channels.keys()));
        assert_eq!(c["schemaName"], schema, "{topic}: {c}");
        assert_eq!(c["encoding"], encoding, "{topic}: {c}");
    }
    let received = |topic: &str| {
        heard
            .data
            .get(topic)
            .unwrap_or_else(|| panic!("no {topic} message received"))
    };
    let poses = received("/f0/uuv1/pose");
    assert!(poses.len() >= at_least, "{} poses", poses.len());
    let mut last = None;
    for (time, payload) in poses {
        let pose = PoseInFrame::decode(payload.as_slice()).expect("a PoseInFrame");
        let stamp = pose.timestamp.expect("stamped");
        let ns = u64::from(stamp.sec()) * 1_000_000_000 + u64::from(stamp.nsec());
        assert_eq!(ns, *time, "a pose is logged at its sim time");
        assert!(pose.pose.is_some_and(|p| p.position.is_some()));
        assert!(last.is_none_or(|l| l < ns), "sim time goes forward");
        assert!(ns <= ticks * 1_000_000_000);
        last = Some(ns);
    }
    let scenes = received("/scene");
    assert!(scenes.len() >= at_least && scenes.iter().all(|(_, p)| !p.is_empty()));
    assert!(!heard.times.is_empty(), "the clock follows sim time");
    assert!(
        heard.times.windows(2).all(|w| w[0] <= w[1]),
        "{:?}",
        heard.times
    );
}

/// Over Zenoh the sim serves the view (with `--record` alongside): in real
/// time at 20× a client that connects while the agents start hears every
/// tick.
#[test]
fn a_client_watches_a_zenoh_run_live_and_the_recording_is_whole() {
    let dir = scratch("zenoh");
    let (addr, ticks) = (free_addr(), 80);
    let file = dir.join("live.mcap");
    let mut args = episode_args(ticks, &dir.join("out"));
    args.extend(
        [
            "--clock",
            "realtime",
            "--speed",
            "20",
            "--foxglove",
            &addr,
            "--foxglove-linger",
            "1",
            "--record",
            file.to_str().unwrap(),
        ]
        .map(String::from),
    );
    let child = spawn_hhma(&args);
    let heard = listen(&addr, &["/f0/uuv1/pose", "/scene"]);
    let (s, err) = summary(child);
    assert!(
        err.contains(&format!("foxglove: serving ws://{addr}")),
        "{err}"
    );
    check(&heard, ticks, ticks as usize / 2);
    let last = heard.times.last().copied().unwrap_or(0);
    assert_eq!(
        last,
        ticks * 1_000_000_000,
        "the clock ends at the episode's end"
    );
    // The recording made alongside is whole (Python's mcap reads it).
    let Some(python) = interpreter::python(Path::new(env!("CARGO_MANIFEST_DIR"))) else {
        println!("SKIPPED the MCAP check: no Python interpreter");
        return;
    };
    let out = interpreter::run_script(
        &python,
        Path::new(env!("CARGO_MANIFEST_DIR")),
        "check_mcap.py",
        &[file.to_str().unwrap(), "complete"],
    );
    let rec: Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    let result = &s["episodes"][0]["result"];
    assert_eq!(
        rec["counts"]["/f0/uuv1/pose"],
        ticks + 1,
        "{}",
        rec["counts"]
    );
    assert_eq!(rec["episode"]["digest"], result["digest"]);
}

/// In process the loop is paced to `--speed` for the viewer, and neither the
/// pacing nor the view changes the episode: its digest is that of a run
/// without `--foxglove`, in process and over Zenoh in lockstep.
#[test]
fn in_process_the_live_view_paces_the_loop_and_changes_no_digest() {
    let dir = scratch("in-process");
    let (addr, ticks) = (free_addr(), 60);
    let base = episode_args(ticks, &dir.join("out"));
    let plain = last_json(&hhma(
        &[&base[..], &["--in-process".into()]]
            .concat()
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    ));
    let digest = &plain["episodes"][0]["result"]["digest"];
    let started = Instant::now();
    let live = [
        "--in-process",
        "--speed",
        "40",
        "--foxglove",
        &addr,
        "--foxglove-linger",
        "1",
    ]
    .map(String::from);
    let child = spawn_hhma(&[&base[..], &live[..]].concat());
    let heard = listen(&addr, &["/f0/uuv1/pose", "/scene"]);
    let (s, err) = summary(child);
    let took = started.elapsed();
    assert!(
        err.contains(&format!("foxglove: serving ws://{addr}")),
        "{err}"
    );
    assert_eq!(&s["episodes"][0]["result"]["digest"], digest);
    // 60 ticks at 40 ticks/s, and the linger.
    assert!(took >= Duration::from_millis(2400), "{took:?}");
    check(&heard, ticks, ticks as usize / 2);
    // Over Zenoh in lockstep: served, unwatched, the same episode.
    let zenoh = [&base[..], &["--foxglove".into(), free_addr()]].concat();
    let z = last_json(&hhma(&zenoh.iter().map(String::as_str).collect::<Vec<_>>()));
    assert_eq!(&z["episodes"][0]["result"]["digest"], digest);
}

/// A busy or malformed address gets one line naming it and exit code 2,
/// before any episode runs, from `hhma run` either way and from `hhma-sim`.
#[test]
fn a_busy_or_bad_address_is_refused_before_the_episode() {
    let dir = scratch("refused");
    let busy = TcpListener::bind("127.0.0.1:0").unwrap();
    let busy = busy.local_addr().unwrap().to_string();
    let out = dir.join("out");
    let out = out.to_str().unwrap();
    for addr in [busy.as_str(), "localhost-8765"] {
        for args in [
            vec!["run", "--foxglove", addr, "--out", out],
            vec!["run", "--in-process", "--foxglove", addr, "--out", out],
        ] {
            let o = hhma(&args);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
            assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
            assert!(err.contains(addr), "{args:?}: {err}");
            assert!(
                !dir.join("out/trajectory.png").exists(),
                "{args:?}: no episode ran"
            );
        }
        let o = Command::new(env!("CARGO_BIN_EXE_hhma-sim"))
            .args(["--foxglove", addr, "--listen", "tcp/127.0.0.1:0"])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "hhma-sim: {err}");
        assert!(err.contains(addr), "hhma-sim: {err}");
        assert!(
            o.stdout.is_empty(),
            "not ready: {}",
            String::from_utf8_lossy(&o.stdout)
        );
    }
}
