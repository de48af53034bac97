//! The rehearsal over real Zenoh sessions on loopback (explicit tcp/127.0.0.1
//! endpoints on free ports, multicast scouting off): lockstep equals in-process bit
//! for bit, junk on every key is counted and ignored, and a killed UUV agent is
//! counted as missing until its restart rejoins. Nothing here depends on wall-clock
//! pacing: lockstep waits for every live vehicle, and every wait is generous.

mod common;

use common::{hhma, scratch};
use hhma_sim::config::Scenario;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, ChildStdout, Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The JSON on the last stdout line of a successful command.
fn last_json(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().expect("some output")).expect("last line is JSON")
}

/// `hhma run` over Zenoh and in-process: the same episodes, summary and digest.
fn compare(planner: &str, seed: u64, episodes: u64, max_time: &str) {
    let d = scratch(&format!("same-{planner}"));
    let common = [
        "run",
        "--planner",
        planner,
        "--seed",
        &seed.to_string(),
        "--episodes",
        &episodes.to_string(),
        "--max-time",
        max_time,
        "--json",
    ];
    let zo = d.join("zenoh");
    let io = d.join("in-process");
    let z = last_json(&hhma(
        &[&common[..], &["--out", zo.to_str().unwrap()]].concat(),
    ));
    let i = last_json(&hhma(
        &[
            &common[..],
            &["--in-process", "--out", io.to_str().unwrap()],
        ]
        .concat(),
    ));
    assert_eq!(z["transport"], "zenoh");
    assert_eq!(i["transport"], "in-process");
    let (ze, ie) = (
        z["episodes"].as_array().unwrap(),
        i["episodes"].as_array().unwrap(),
    );
    assert_eq!(ze.len() as u64, episodes);
    assert_eq!(ie.len() as u64, episodes);
    for (a, b) in ze.iter().zip(ie) {
        assert_eq!(a["result"], b["result"], "seed {}", b["result"]["seed"]);
        assert_eq!(a["result"]["digest"].as_str().unwrap().len(), 64);
        let misses: u64 = a["misses"]
            .as_object()
            .unwrap()
            .values()
            .map(|v| v.as_u64().unwrap())
            .sum();
        assert_eq!(misses, 0, "{a}");
    }
    assert!(zo.join("trajectory.png").is_file());
    assert!(io.join("trajectory.png").is_file());
}

#[test]
fn lockstep_over_zenoh_equals_in_process_parallel_20_seeds() {
    compare("parallel", 100, 20, "300");
}

#[test]
fn lockstep_over_zenoh_equals_in_process_oracle_20_seeds() {
    compare("oracle", 200, 20, "600");
}

/// A scenario file of paper.toml with overrides.
fn scenario(dir: &Path, overrides: &[(&str, f64)]) -> String {
    let mut sc =
        Scenario::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/paper.toml"))
            .unwrap();
    for (k, v) in overrides {
        sc = sc.with_number(k, *v, Path::new("test")).unwrap();
    }
    let p = dir.join("scenario.toml");
    std::fs::write(&p, toml::to_string(&sc).unwrap()).unwrap();
    p.to_string_lossy().into_owned()
}

fn free_endpoint() -> String {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    format!("tcp/127.0.0.1:{}", l.local_addr().unwrap().port())
}

/// A node process whose stdout lines arrive on a channel.
struct Node {
    child: Child,
    lines: mpsc::Receiver<String>,
}

fn lines_of(stdout: ChildStdout) -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

fn spawn(bin: &str, args: &[&str]) -> Node {
    let mut child = Command::new(bin)
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .expect("node starts");
    let lines = lines_of(child.stdout.take().unwrap());
    Node { child, lines }
}

impl Node {
    /// The next stdout line as JSON, within `timeout`.
    fn next_json(&self, timeout: Duration) -> Value {
        let line = self
            .lines
            .recv_timeout(timeout)
            .expect("a line before the timeout");
        serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"))
    }

    /// SIGTERM, then the exit status and the last stdout line.
    fn stop(mut self) -> (std::process::ExitStatus, Option<Value>) {
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM);
        }
        let status = wait(&mut self.child, Duration::from_secs(30));
        let last = self.lines.try_iter().last();
        (status, last.map(|l| serde_json::from_str(&l).unwrap()))
    }
}

fn wait(child: &mut Child, timeout: Duration) -> std::process::ExitStatus {
    let until = Instant::now() + timeout;
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if Instant::now() > until {
            let _ = child.kill();
            panic!("process {} did not exit within {timeout:?}", child.id());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

const VEHICLES: [(&str, &str); 5] = [
    ("uav", env!("CARGO_BIN_EXE_hhma-uav")),
    ("f0/usv", env!("CARGO_BIN_EXE_hhma-usv")),
    ("f0/uuv1", env!("CARGO_BIN_EXE_hhma-uuv")),
    ("f0/uuv2", env!("CARGO_BIN_EXE_hhma-uuv")),
    ("f0/uuv3", env!("CARGO_BIN_EXE_hhma-uuv")),
];

fn agent(id: &str, bin: &str, cfg: &str, run: &str, ep: &str) -> Node {
    spawn(
        bin,
        &[
            "--id",
            id,
            "--config",
            cfg,
            "--run",
            run,
            "--connect",
            ep,
            "--planner",
            "parallel",
        ][..if id == "f0/usv" { 10 } else { 8 }],
    )
}

fn sim(cfg: &str, run: &str, ep: &str, extra: &[&str]) -> Node {
    let node = spawn(
        env!("CARGO_BIN_EXE_hhma-sim"),
        &[
            &[
                "--config",
                cfg,
                "--run",
                run,
                "--listen",
                ep,
                "--planner",
                "parallel",
                "--seed",
                "7",
            ][..],
            extra,
        ]
        .concat(),
    );
    let ready = node.next_json(Duration::from_secs(60));
    assert!(ready.get("ready").is_some(), "{ready}");
    node
}

/// The episode line, skipping status lines.
fn episode(sim: &Node, timeout: Duration) -> Value {
    let until = Instant::now() + timeout;
    loop {
        let v = sim.next_json(until.saturating_duration_since(Instant::now()));
        if let Some(e) = v.get("episode") {
            return e.clone();
        }
    }
}

#[test]
fn junk_on_every_key_is_counted_and_changes_nothing() {
    let d = scratch("junk");
    let cfg = scenario(&d, &[("mission.max_time", 300.0)]);
    let (run, ep) = ("junk", free_endpoint());
    let sim = sim(&cfg, run, &ep, &["--status-every", "0"]);
    // The junk publisher connects before the agents, so it is running before tick 0.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let junk = {
        let (ep, stop) = (ep.clone(), stop.clone());
        std::thread::spawn(move || publish_junk(&ep, run, &stop))
    };
    std::thread::sleep(Duration::from_millis(500));
    let agents: Vec<Node> = VEHICLES
        .iter()
        .map(|(id, bin)| agent(id, bin, &cfg, run, &ep))
        .collect();
    let e = episode(&sim, Duration::from_secs(600));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let sent = junk.join().unwrap();
    assert!(sent > 0);
    let dropped = &e["dropped"];
    assert!(dropped["undecodable"].as_u64().unwrap() > 0, "{dropped}");
    assert!(dropped["bad_tag"].as_u64().unwrap() > 0, "{dropped}");
    for (node, (id, _)) in agents.into_iter().zip(VEHICLES) {
        let (status, report) = node.stop();
        assert!(status.success(), "{id}: {status}");
        let report = report.expect("agent report");
        assert_eq!(report["id"], id);
        assert!(
            report["dropped"]["undecodable"].as_u64().unwrap() > 0,
            "{id}: {report}"
        );
    }
    let (status, _) = sim.stop();
    assert!(status.success(), "{status}");
    // And the episode is the in-process one: junk never reached the computers.
    let i = last_json(&hhma(&[
        "run",
        "--in-process",
        "--config",
        &cfg,
        "--planner",
        "parallel",
        "--seed",
        "7",
        "--json",
        "--out",
        d.join("in-process").to_str().unwrap(),
    ]));
    assert_eq!(e["result"], i["episodes"][0]["result"]);
}

/// Publishes junk on every key the nodes subscribe to until `stop`: random bytes,
/// a wrong wire version, and well-formed link envelopes without their attachment.
fn publish_junk(ep: &str, run: &str, stop: &std::sync::atomic::AtomicBool) -> u64 {
    use hhma_links::msg::{LinkMsg, UuvReport};
    use hhma_links::wire::encode_link;
    use hhma_links::VehicleId;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut cfg = zenoh::Config::default();
        cfg.insert_json5("mode", "\"client\"").unwrap();
        cfg.insert_json5("scouting/multicast/enabled", "false")
            .unwrap();
        cfg.insert_json5("connect/endpoints", &format!("[\"{ep}\"]"))
            .unwrap();
        let s = zenoh::open(cfg).await.unwrap();
        let mut keys: Vec<(String, VehicleId)> = Vec::new();
        for (id, _) in VEHICLES {
            let v: VehicleId = id.parse().unwrap();
            for leaf in ["sensors", "actuators"] {
                keys.push((format!("{id}/{leaf}"), v));
            }
            for link in ["acoustic", "rf"] {
                keys.push((format!("link/{link}/tx/{id}"), v));
                keys.push((format!("link/{link}/rx/{id}"), v));
            }
        }
        let report = LinkMsg::Report(UuvReport {
            tick: 1,
            pose: [0.0; 5],
            vel: [0.0; 5],
            kappa: [0.0; 4],
        });
        let mut sent = 0u64;
        let mut n = 0u8;
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            for (k, v) in &keys {
                let key = format!("hhma/{run}/{k}");
                n = n.wrapping_add(37);
                let untagged = encode_link(1, *v, &report);
                let mut version = untagged.clone();
                version[2] = 99;
                for payload in [vec![n; (n % 40) as usize], version, untagged] {
                    s.put(&key, payload).await.unwrap();
                    sent += 1;
                }
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        s.close().await.unwrap();
        sent
    })
}

#[test]
fn a_killed_uuv_is_counted_missing_and_a_restarted_one_rejoins() {
    let d = scratch("kill");
    // Unfindable target (success within 1 nm), so the episode runs its full time.
    let cfg = scenario(
        &d,
        &[
            ("mission.max_time", 3000.0),
            ("mission.success_distance", 1e-9),
        ],
    );
    let (run, ep) = ("kill", free_endpoint());
    let sim = sim(
        &cfg,
        run,
        &ep,
        &["--status-every", "0.05", "--tick-timeout", "5"],
    );
    let mut agents: Vec<Option<Node>> = VEHICLES
        .iter()
        .map(|(id, bin)| Some(agent(id, bin, &cfg, run, &ep)))
        .collect();
    let status = |sim: &Node| {
        let v = sim.next_json(Duration::from_secs(120));
        match v.get("status") {
            Some(s) => s.clone(),
            None => panic!("episode ended before the test acted: {v}"),
        }
    };
    while status(&sim)["tick"].as_u64().unwrap() < 100 {}
    let mut victim = agents[3].take().unwrap();
    victim.child.kill().unwrap();
    victim.child.wait().unwrap();
    while status(&sim)["misses"].as_u64().unwrap() == 0 {}
    agents[3] = Some(agent(VEHICLES[3].0, VEHICLES[3].1, &cfg, run, &ep));
    let e = episode(&sim, Duration::from_secs(600));
    assert_eq!(e["result"]["ticks"], 3000);
    let misses = e["misses"].as_object().unwrap();
    let lost = misses["f0/uuv2"].as_u64().unwrap();
    assert!(lost > 0 && lost < 2900, "{misses:?}");
    for (id, _) in VEHICLES.iter().filter(|(id, _)| *id != "f0/uuv2") {
        assert_eq!(misses[*id], 0, "{id}: {misses:?}");
    }
    for (node, (id, _)) in agents.into_iter().zip(VEHICLES) {
        let (status, report) = node.unwrap().stop();
        assert!(status.success(), "{id}: {status}");
        assert!(report.unwrap()["ticks"].as_u64().unwrap() > 0, "{id}");
    }
    let (status, _) = sim.stop();
    assert!(status.success());
}

#[test]
fn realtime_clock_runs_an_episode_and_reports_its_pacing() {
    let d = scratch("realtime");
    // 60 ticks at 20× speed: 3 s of wall time. Pacing figures are reported, not
    // asserted: a loaded 2-core machine may miss ticks, which is what they measure.
    let out = hhma(&[
        "run",
        "--clock",
        "realtime",
        "--speed",
        "20",
        "--max-time",
        "60",
        "--planner",
        "parallel",
        "--json",
        "--out",
        d.to_str().unwrap(),
    ]);
    let v = last_json(&out);
    assert_eq!(v["clock"], "realtime");
    let ep = &v["episodes"][0];
    let ticks = ep["result"]["ticks"].as_u64().unwrap();
    assert!(ticks > 0 && ticks <= 60, "{ep}");
    let rt = &ep["realtime"];
    for k in [
        "tick_jitter_ms_p50",
        "tick_jitter_ms_p99",
        "frame_delay_error_ms_p99",
    ] {
        assert!(rt[k].as_f64().is_some_and(|x| x >= 0.0), "{k}: {rt}");
    }
    assert!(rt["frames"].as_u64().unwrap() > 0, "{rt}");
}

#[test]
fn realtime_in_process_is_a_usage_error() {
    let out = hhma(&["run", "--in-process", "--clock", "realtime"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--in-process"));
}
