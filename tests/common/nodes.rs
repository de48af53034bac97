//! The rehearsal's processes for the integration tests: scenario files, free
//! loopback endpoints, the sim and agent binaries with their stdout lines as
//! JSON, and the in-process reference run. Each test crate uses a part of it.
#![allow(dead_code)]

use super::hhma;
use hhma_sim::config::Scenario;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, ChildStdout, Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The JSON on the last stdout line of a successful command.
pub fn last_json(out: &Output) -> Value {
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

/// A scenario file of paper.toml with overrides.
pub fn scenario(dir: &Path, overrides: &[(&str, f64)]) -> String {
    scenario_with(dir, overrides, |_| {})
}

/// A scenario file of paper.toml with numeric overrides and any other `edit`.
pub fn scenario_with(
    dir: &Path,
    overrides: &[(&str, f64)],
    edit: impl FnOnce(&mut Scenario),
) -> String {
    let mut sc =
        Scenario::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/paper.toml"))
            .unwrap();
    for (k, v) in overrides {
        sc = sc.with_number(k, *v, Path::new("test")).unwrap();
    }
    edit(&mut sc);
    let p = dir.join("scenario.toml");
    std::fs::write(&p, toml::to_string(&sc).unwrap()).unwrap();
    p.to_string_lossy().into_owned()
}

/// A paper.toml scenario whose target cannot be found (success within 1 nm),
/// so every episode runs its full `max_time`.
pub fn unfindable(dir: &Path, max_time: f64) -> String {
    scenario(
        dir,
        &[
            ("mission.max_time", max_time),
            ("mission.success_distance", 1e-9),
        ],
    )
}

pub fn free_endpoint() -> String {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    format!("tcp/127.0.0.1:{}", l.local_addr().unwrap().port())
}

/// A node process whose stdout lines arrive on a channel.
pub struct Node {
    pub child: Child,
    pub lines: mpsc::Receiver<String>,
}

pub fn lines_of(stdout: ChildStdout) -> mpsc::Receiver<String> {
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

pub fn spawn(bin: &str, args: &[&str]) -> Node {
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

/// A node never outlives its test, even one that fails half-way.
impl Drop for Node {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

impl Node {
    /// The next stdout line as JSON, within `timeout`.
    pub fn next_json(&self, timeout: Duration) -> Value {
        let line = self
            .lines
            .recv_timeout(timeout)
            .expect("a line before the timeout");
        serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"))
    }

    /// The sim's next status line (it must not end its episode first).
    pub fn next_status(&self) -> Value {
        let v = self.next_json(Duration::from_secs(120));
        match v.get("status") {
            Some(s) => s.clone(),
            None => panic!("episode ended before the test acted: {v}"),
        }
    }

    /// Reads the sim's status lines until one is at tick `t` or later.
    pub fn wait_tick(&self, t: u64) {
        while self.next_status()["tick"].as_u64().unwrap() < t {}
    }

    /// SIGTERM, then the exit status and the last stdout line.
    pub fn stop(mut self) -> (std::process::ExitStatus, Option<Value>) {
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM);
        }
        let status = wait(&mut self.child, Duration::from_secs(30));
        let last = self.lines.try_iter().last();
        (status, last.map(|l| serde_json::from_str(&l).unwrap()))
    }
}

pub fn wait(child: &mut Child, timeout: Duration) -> std::process::ExitStatus {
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

pub const VEHICLES: [(&str, &str); 5] = [
    ("uav", env!("CARGO_BIN_EXE_hhma-uav")),
    ("f0/usv", env!("CARGO_BIN_EXE_hhma-usv")),
    ("f0/uuv1", env!("CARGO_BIN_EXE_hhma-uuv")),
    ("f0/uuv2", env!("CARGO_BIN_EXE_hhma-uuv")),
    ("f0/uuv3", env!("CARGO_BIN_EXE_hhma-uuv")),
];

/// The agent of every vehicle of [`VEHICLES`].
pub fn agents(cfg: &str, run: &str, ep: &str) -> Vec<Node> {
    VEHICLES
        .iter()
        .map(|(id, bin)| agent(id, bin, cfg, run, ep))
        .collect()
}

pub fn agent(id: &str, bin: &str, cfg: &str, run: &str, ep: &str) -> Node {
    agent_with(&[], id, bin, cfg, run, ep, &[])
}

/// An agent started behind `prefix` (e.g. `ip netns exec NS`), with `extra` flags.
pub fn agent_with(
    prefix: &[&str],
    id: &str,
    bin: &str,
    cfg: &str,
    run: &str,
    ep: &str,
    extra: &[&str],
) -> Node {
    let args = [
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
    ];
    let args = &args[..if id == "f0/usv" { 10 } else { 8 }];
    let all: Vec<&str> = prefix
        .iter()
        .chain(std::iter::once(&bin))
        .chain(args)
        .chain(extra)
        .copied()
        .collect();
    spawn(all[0], &all[1..])
}

pub fn sim(cfg: &str, run: &str, ep: &str, extra: &[&str]) -> Node {
    sim_with(&[], cfg, run, ep, extra)
}

/// The sim started behind `prefix` (e.g. `ip netns exec NS`), once it is ready.
pub fn sim_with(prefix: &[&str], cfg: &str, run: &str, ep: &str, extra: &[&str]) -> Node {
    let bin = env!("CARGO_BIN_EXE_hhma-sim");
    let args = [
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
    ];
    let all: Vec<&str> = prefix
        .iter()
        .chain(std::iter::once(&bin))
        .chain(&args)
        .chain(extra)
        .copied()
        .collect();
    let node = spawn(all[0], &all[1..]);
    let ready = node.next_json(Duration::from_secs(60));
    assert!(ready.get("ready").is_some(), "{ready}");
    node
}

/// The episode line, skipping status lines.
pub fn episode(sim: &Node, timeout: Duration) -> Value {
    let until = Instant::now() + timeout;
    loop {
        let v = sim.next_json(until.saturating_duration_since(Instant::now()));
        if let Some(e) = v.get("episode") {
            return e.clone();
        }
    }
}

/// The in-process result of the episode the helpers' sim runs on `cfg`
/// (planner parallel, seed 7): what a lockstep episode over Zenoh must equal.
pub fn in_process_parallel_seed_7(cfg: &str, dir: &Path) -> Value {
    let out = dir.join("in-process");
    let i = last_json(&hhma(&[
        "run",
        "--in-process",
        "--config",
        cfg,
        "--planner",
        "parallel",
        "--seed",
        "7",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]));
    i["episodes"][0]["result"].clone()
}

/// The sum of an episode line's per-vehicle misses.
pub fn total_misses(e: &Value) -> u64 {
    e["misses"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum()
}

/// Distance (m) of UUV `k` in a trace snapshot from the point `p`.
pub fn uuv_distance(snap: &Value, k: usize, p: [f64; 3]) -> f64 {
    let pose = &snap["uuvs"][k]["pose"];
    (0..3)
        .map(|j| (pose[j].as_f64().unwrap() - p[j]).powi(2))
        .sum::<f64>()
        .sqrt()
}
