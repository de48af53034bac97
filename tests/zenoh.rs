//! The rehearsal over real Zenoh sessions on loopback (explicit tcp/127.0.0.1
//! endpoints on free ports, multicast scouting off): lockstep equals in-process bit
//! for bit, junk on every key is counted and ignored, and a killed UUV agent is
//! counted as missing until its restart rejoins. Nothing here depends on wall-clock
//! pacing: lockstep waits for every live vehicle, and every wait is generous.

mod common;

use common::nodes::*;
use common::{hhma, scratch};
use serde_json::Value;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// `hhma run` over Zenoh and in-process: the same episodes, summary and digest.
fn compare(planner: &str, seed: u64, episodes: u64, max_time: &str) {
    compare_with(planner, seed, episodes, max_time, &[]);
}

/// [`compare`] with `extra` flags for both runs; the Zenoh run's summary.
fn compare_with(planner: &str, seed: u64, episodes: u64, max_time: &str, extra: &[&str]) -> Value {
    let d = scratch(&format!("same-{planner}-{seed}-{}", extra.len()));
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
        &[&common[..], extra, &["--out", zo.to_str().unwrap()]].concat(),
    ));
    let i = last_json(&hhma(
        &[
            &common[..],
            extra,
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
    z
}

/// A moving policy whose actions often leave the contract (its bounds are ten
/// times the contract's): each `hhma-uuv` counts the actions it replaced and
/// reports them in its actuators, so the Zenoh summary's `policy_fallbacks`
/// is the in-process count — and not zero.
#[test]
fn policy_fallbacks_over_zenoh_equal_in_process() {
    use hhma_agents::policy::{export_onnx, MlpPolicy, Role};
    let d = scratch("wild-policy");
    let file = d.join("wild-moving.onnx");
    let mut p = MlpPolicy::random(Role::Moving, &[16], 7);
    p.action_low.iter_mut().for_each(|x| *x *= 10.0);
    p.action_high.iter_mut().for_each(|x| *x *= 10.0);
    export_onnx(&p, &file, &[]).unwrap();
    let z = compare_with(
        "parallel",
        40,
        3,
        "200",
        &["--moving-policy", file.to_str().unwrap()],
    );
    for e in z["episodes"].as_array().unwrap() {
        let n = e["result"]["policy_fallbacks"].as_u64().unwrap();
        assert!(n > 0, "no fallbacks: {}", e["result"]);
    }
}

#[test]
fn lockstep_over_zenoh_equals_in_process_parallel_20_seeds() {
    compare("parallel", 100, 20, "300");
}

#[test]
fn lockstep_over_zenoh_equals_in_process_oracle_20_seeds() {
    compare("oracle", 200, 20, "600");
}

/// The `rl` planner over Zenoh: π^M in every `hhma-uuv`, π^E + π^P in the
/// `hhma-usv`, all from the shipped files, and the policy fallbacks reported by
/// the agents in their actuators — the same summary and digest as in process.
#[test]
fn lockstep_over_zenoh_equals_in_process_rl_20_seeds() {
    compare("rl", 300, 20, "300");
}

/// The `bayes` planner over Zenoh: the belief in the `hhma-usv` learns from
/// the reports as delivered over Zenoh (every one, late ones included), the
/// same summary and digest as in process.
#[test]
fn lockstep_over_zenoh_equals_in_process_bayes_20_seeds() {
    compare("bayes", 700, 20, "300");
}

/// `bayes` with a drifting target (speeds drawn up to 1 m/s): the belief's
/// motion layers, folded at the walls, as in process.
#[test]
fn lockstep_over_zenoh_equals_in_process_bayes_with_a_drifting_target() {
    compare_with(
        "bayes",
        800,
        4,
        "200",
        &["--config", "configs/drift-range.toml"],
    );
}

/// A drifting target (speeds drawn up to 1 m/s): the USV's drift tracker runs
/// in the `hhma-usv` as in process, from the reports it heard.
#[test]
fn lockstep_over_zenoh_equals_in_process_with_a_drifting_target() {
    compare_with(
        "rl",
        500,
        4,
        "200",
        &["--config", "configs/drift-range.toml"],
    );
}

/// UUVs homing on their own contact: the `hhma-uuv` processes read the key
/// from the scenario the sim hands them, so they steer as in process.
#[test]
fn lockstep_over_zenoh_equals_in_process_with_uuvs_homing_on_contact() {
    compare_with(
        "rl",
        600,
        4,
        "200",
        &["--set", "mission.home_on_contact=true"],
    );
}

/// The shared acoustic medium with everything on (half-duplex, ALOHA,
/// collisions with capture, Rician fading, a weak source so fading loses
/// frames): the same fates, counters and digest over Zenoh as in process.
#[test]
fn lockstep_over_zenoh_equals_in_process_with_collisions_and_fading() {
    let d = scratch("shared-medium");
    let links = d.join("shared.toml");
    let nanomodem = std::fs::read_to_string("configs/links/nanomodem.toml").unwrap();
    let text = nanomodem
        .replace("mac = \"none\"", "mac = \"aloha\"\nbackoff = 1.5\ncapture_db = 10.0\nfading = \"rician\"\nrician_k = 1.0")
        .replace("source_level = 168.0", "source_level = 110.0");
    assert_ne!(text, nanomodem);
    std::fs::write(&links, text).unwrap();
    let z = compare_with("rl", 400, 4, "150", &["--links", links.to_str().unwrap()]);
    let sum = |key: &str| -> u64 {
        z["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["result"]["links"]["acoustic"][key].as_u64().unwrap())
            .sum()
    };
    for key in [
        "delivered",
        "dropped_loss",
        "dropped_collision",
        "dropped_half_duplex",
    ] {
        assert!(sum(key) > 0, "no {key}: {z}");
    }
}

/// `hhma bench` runs the lockstep over Zenoh, the in-process loop and Zenoh's
/// own floor in the same topology, and prints a positive rate in every row.
#[test]
fn the_bench_prints_the_lockstep_rate_beside_zenohs_floor() {
    let d = scratch("bench");
    let out = hhma(&[
        "bench",
        "--configs",
        "configs/paper.toml",
        "--episodes",
        "1",
        "--max-time",
        "50",
        "--realtime-episodes",
        "0",
        "--floor-ticks",
        "50",
        "--out",
        d.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let row = |prefix: &str| -> Vec<f64> {
        let line = text
            .lines()
            .find(|l| l.starts_with(prefix))
            .unwrap_or_else(|| panic!("no row {prefix:?} in\n{text}"));
        line.split('|')
            .filter_map(|c| c.trim().parse::<f64>().ok())
            .collect()
    };
    // vehicles, ticks, Zenoh, in process, ratio, µs per tick and vehicle.
    let lockstep = row("| configs/paper.toml |");
    assert_eq!(lockstep[0], 5.0, "{text}");
    assert!(lockstep[2..].iter().all(|&v| v > 0.0), "{text}");
    // vehicles, callback floor, task floor, share.
    let floor = row("| 5 |");
    assert_eq!(floor.len(), 4, "{text}");
    assert!(floor[1..].iter().all(|&v| v > 0.0), "{text}");
    assert!(d.join("scaling.png").is_file());
}

/// A policy file in the wrong slot or missing: the agent refuses to start with
/// one line and exit code 2, and so does `hhma run` before it starts anything.
#[test]
fn bad_policy_files_are_refused_at_startup() {
    let d = scratch("bad-policy");
    let cfg = scenario(&d, &[]);
    let missing = d.join("missing.onnx");
    let cases: [(&str, Vec<&str>); 3] = [
        (
            env!("CARGO_BIN_EXE_hhma-usv"),
            vec![
                "--id",
                "f0/usv",
                "--planner",
                "rl",
                "--estimating-policy",
                "models/planning.onnx",
            ],
        ),
        (
            env!("CARGO_BIN_EXE_hhma-uuv"),
            vec![
                "--id",
                "f0/uuv1",
                "--moving-policy",
                missing.to_str().unwrap(),
            ],
        ),
        (
            env!("CARGO_BIN_EXE_hhma"),
            vec![
                "run",
                "--planner",
                "rl",
                "--planning-policy",
                "models/moving.onnx",
            ],
        ),
    ];
    for (bin, args) in cases {
        let mut cmd = Command::new(bin);
        cmd.args(&args).current_dir(env!("CARGO_MANIFEST_DIR"));
        if !bin.ends_with("/hhma") {
            // Never reaches a router: the check comes before the session.
            cmd.args(["--config", &cfg, "--connect", &free_endpoint()]);
        }
        let out = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bin} {args:?}: {err}");
        let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
        assert_eq!(lines.len(), 1, "{err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(
            lines[0].contains(".onnx"),
            "the error names the file: {}",
            lines[0]
        );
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
    let agents = agents(&cfg, run, &ep);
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
    assert_eq!(e["result"], in_process_parallel_seed_7(&cfg, &d));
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
    let cfg = unfindable(&d, 3000.0);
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
    sim.wait_tick(100);
    let mut victim = agents[3].take().unwrap();
    victim.child.kill().unwrap();
    victim.child.wait().unwrap();
    while sim.next_status()["misses"].as_u64().unwrap() == 0 {}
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

/// The sim dies (SIGKILL) mid-episode: the agents do not exit, their sessions
/// reconnect to the sim started again on the same endpoint, they take its
/// episode (a new sim instance means fresh computers) and complete it — the very
/// episode the in-process loop runs, since the new sim waits for every
/// vehicle's liveliness token before its first tick.
#[test]
fn the_agents_wait_for_a_restarted_sim_and_complete_its_episode() {
    let d = scratch("restart");
    let cfg = scenario(&d, &[("mission.max_time", 1500.0)]);
    let (run, ep) = ("restart", free_endpoint());
    let mut first = sim(&cfg, run, &ep, &["--status-every", "0.05"]);
    let mut agents = agents(&cfg, run, &ep);
    first.wait_tick(50);
    first.child.kill().unwrap();
    first.child.wait().unwrap();
    for (a, (id, _)) in agents.iter_mut().zip(VEHICLES) {
        assert!(
            a.child.try_wait().unwrap().is_none(),
            "{id} exited with the sim"
        );
    }
    let second = sim(&cfg, run, &ep, &["--status-every", "0"]);
    let e = episode(&second, Duration::from_secs(600));
    assert_eq!(total_misses(&e), 0, "{}", e["misses"]);
    let (status, _) = second.stop();
    assert!(status.success(), "{status}");
    for (node, (id, _)) in agents.into_iter().zip(VEHICLES) {
        let (status, report) = node.stop();
        assert!(status.success(), "{id}: {status}");
        let ticks = report.unwrap()["ticks"].as_u64().unwrap();
        let second_episode = e["result"]["ticks"].as_u64().unwrap();
        assert!(
            ticks > second_episode + 40,
            "{id} stepped {ticks}: both sims' ticks"
        );
    }
    assert_eq!(e["result"], in_process_parallel_seed_7(&cfg, &d));
}

/// Runs `hhma hcc` against the run; its last stdout line (a summary) as JSON.
fn hcc(ep: &str, run: &str, args: &[&str]) -> Value {
    let base = [
        "hcc",
        "--connect",
        ep,
        "--run",
        run,
        "--json",
        "--timeout",
        "120",
    ];
    last_json(&hhma(&[&base[..], args].concat()))
}

/// `hhma hcc` prints the summaries the UAV relays, and its MTP override travels
/// HCC → UAV → (RF, through the emulator) → USV, which sends the operator's
/// point to the UUV instead of its sweep until `--clear`: in the episode trace
/// the UUV goes to the point, stays, and leaves after the clear. Real time at
/// 200× gives the test time to act between ticks it can name.
#[test]
fn an_hcc_override_changes_the_mtps_until_it_is_cleared() {
    let d = scratch("hcc");
    let cfg = scenario_with(
        &d,
        &[
            ("mission.max_time", 4000.0),
            ("mission.success_distance", 1e-9),
        ],
        |sc| sc.mission.motion = hhma_sim::config::Motion::Ideal,
    );
    let (run, ep) = ("hcc", free_endpoint());
    let sim = sim(
        &cfg,
        run,
        &ep,
        &[
            "--status-every",
            "0.05",
            "--trace",
            "--clock",
            "realtime",
            "--speed",
            "200",
        ],
    );
    let agents = agents(&cfg, run, &ep);
    sim.wait_tick(100);
    let shown = hcc(&ep, run, &["--count", "2", "--every", "0"]);
    let f0 = &shown["formations"][0];
    assert_eq!(f0["uuvs"].as_array().unwrap().len(), 3, "{shown}");
    assert_eq!(f0["estimate"].as_array().unwrap().len(), 4, "{shown}");
    assert_eq!(f0["overridden"], false, "{shown}");
    let point = [20.0, 20.0, -30.0];
    let set = hcc(&ep, run, &["--mtp", "f0/uuv1", "20,20,-30"]);
    assert_eq!(set["formations"][0]["overridden"], true, "{set}");
    let t1 = set["tick"].as_u64().unwrap();
    sim.wait_tick(t1 + 500);
    let cleared = hcc(&ep, run, &["--clear", "f0"]);
    assert_eq!(cleared["formations"][0]["overridden"], false, "{cleared}");
    let t2 = cleared["tick"].as_u64().unwrap();
    let e = episode(&sim, Duration::from_secs(600));
    let trace = e["trace"].as_array().unwrap();
    assert!(trace.len() as u64 > t2 + 600, "{} ticks", trace.len());
    let before = uuv_distance(&trace[t1 as usize], 0, point);
    assert!(
        before > 5.0,
        "uuv1 was at the point before the override: {before}"
    );
    for (t, snap) in trace
        .iter()
        .enumerate()
        .take(t2 as usize)
        .skip(t1 as usize + 400)
    {
        let dist = uuv_distance(snap, 0, point);
        assert!(
            dist < 0.5,
            "tick {t}: uuv1 {dist:.2} m from the operator's MTP"
        );
    }
    let left = (t2 as usize..t2 as usize + 600).any(|t| uuv_distance(&trace[t], 0, point) > 5.0);
    assert!(left, "uuv1 stayed at the point after the clear");
    for (node, (id, _)) in agents.into_iter().zip(VEHICLES) {
        let (status, _) = node.stop();
        assert!(status.success(), "{id}: {status}");
    }
    let (status, _) = sim.stop();
    assert!(status.success(), "{status}");
}

/// Bad operator input is a usage error (exit 2, one line), before any session.
#[test]
fn hcc_refuses_a_malformed_override() {
    let out = hhma(&["hcc", "--mtp", "f0/usv", "1,2,3"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("expected a UUV"));
}

/// How one side (the sim, or all five agents) is started: behind `prefix`
/// (e.g. `ip netns exec NS`), on `endpoint` (`--listen` / `--connect`), with
/// `extra` flags.
struct Side<'a> {
    prefix: &'a [&'a str],
    endpoint: &'a str,
    extra: &'a [&'a str],
}

/// One lockstep episode of `sim` and the five `agents`; the episode line, after
/// every process stopped cleanly.
fn episode_through(sim: Side, agents: Side, cfg: &str, run: &str) -> Value {
    let extra = [&["--status-every", "0"], sim.extra].concat();
    let node = sim_with(sim.prefix, cfg, run, sim.endpoint, &extra);
    let started: Vec<Node> = VEHICLES
        .iter()
        .map(|(id, bin)| {
            agent_with(
                agents.prefix,
                id,
                bin,
                cfg,
                run,
                agents.endpoint,
                agents.extra,
            )
        })
        .collect();
    let e = episode(&node, Duration::from_secs(600));
    for (a, (id, _)) in started.into_iter().zip(VEHICLES) {
        let (status, report) = a.stop();
        assert!(status.success(), "{id}: {status}");
        assert!(report.unwrap()["ticks"].as_u64().unwrap() > 0, "{id}");
    }
    let (status, _) = node.stop();
    assert!(status.success(), "{status}");
    e
}

/// The shipped TLS example (configs/zenoh/*-tls.json5, certificates from
/// scripts/tls-certs.sh) runs an episode with mutual TLS, and an agent without a
/// client certificate is not let in.
#[test]
fn the_tls_example_configs_run_an_episode() {
    let d = scratch("tls");
    let certs = d.join("certs");
    let gen = Command::new("bash")
        .args(["scripts/tls-certs.sh", "--out", certs.to_str().unwrap()])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        gen.status.success(),
        "{}",
        String::from_utf8_lossy(&gen.stderr)
    );
    // The example's paths point at configs/zenoh/certs; this test's certificates
    // live in its scratch directory.
    let localise = |name: &str| {
        let src = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("configs/zenoh")
            .join(name);
        let text = std::fs::read_to_string(src).unwrap();
        assert!(text.contains("configs/zenoh/certs/"), "{name}");
        let p = d.join(name);
        std::fs::write(
            &p,
            text.replace("configs/zenoh/certs", certs.to_str().unwrap()),
        )
        .unwrap();
        p.to_string_lossy().into_owned()
    };
    let (router, client) = (localise("router-tls.json5"), localise("agent-tls.json5"));
    let cfg = scenario(&d, &[("mission.max_time", 200.0)]);
    let port = free_endpoint().rsplit(':').next().unwrap().to_string();
    let listen = format!("tls/127.0.0.1:{port}");
    let connect = format!("tls/localhost:{port}");
    let e = episode_through(
        Side {
            prefix: &[],
            endpoint: &listen,
            extra: &["--zenoh-config", &router],
        },
        Side {
            prefix: &[],
            endpoint: &connect,
            extra: &["--zenoh-config", &client],
        },
        &cfg,
        "tls",
    );
    assert_eq!(e["result"]["ticks"], 200);
    assert_eq!(total_misses(&e), 0, "{}", e["misses"]);
    // Without its certificate, an HCC cannot reach the run: the override is
    // never acknowledged.
    let anonymous = d.join("anonymous.json5");
    let text = std::fs::read_to_string(&client).unwrap();
    let stripped: String = text
        .lines()
        .filter(|l| !l.contains("connect_certificate") && !l.contains("connect_private_key"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&anonymous, stripped).unwrap();
    let sim = sim_with(
        &[],
        &cfg,
        "tls",
        &listen,
        &["--zenoh-config", &router, "--status-every", "0"],
    );
    let out = hhma(&[
        "hcc",
        "--zenoh-config",
        anonymous.to_str().unwrap(),
        "--connect",
        &connect,
        "--run",
        "tls",
        "--clear",
        "f0",
        "--timeout",
        "3",
    ]);
    assert!(
        !out.status.success(),
        "an HCC without a certificate got through"
    );
    drop(sim);
}

/// Network namespaces (root only): deleted on drop, so a failing test leaves
/// none behind.
struct Namespaces(Vec<String>);

impl Drop for Namespaces {
    fn drop(&mut self) {
        for ns in &self.0 {
            let _ = Command::new("ip").args(["netns", "del", ns]).output();
        }
    }
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip {}: {e}", args.join(" ")))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// Two namespaces joined by a veth pair, 10.77.0.1 (sim) and 10.77.0.2 (agents).
fn two_hosts(tag: &str) -> Result<Namespaces, String> {
    let pid = std::process::id();
    let (a, b) = (
        format!("hhma-{tag}-sim-{pid}"),
        format!("hhma-{tag}-veh-{pid}"),
    );
    let mut made = Namespaces(Vec::new());
    for ns in [&a, &b] {
        ip(&["netns", "add", ns])?;
        made.0.push(ns.clone());
        ip(&["-n", ns, "link", "set", "lo", "up"])?;
    }
    // Interface names are at most 15 bytes and global until moved.
    let (va, vb) = (
        format!("hs{}", pid % 1_000_000),
        format!("hv{}", pid % 1_000_000),
    );
    ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb])?;
    let placed =
        ip(&["link", "set", &va, "netns", &a]).and_then(|_| ip(&["link", "set", &vb, "netns", &b]));
    if let Err(e) = placed {
        let _ = ip(&["link", "del", &va]);
        return Err(e);
    }
    for (ns, dev, addr) in [(&a, &va, "10.77.0.1/24"), (&b, &vb, "10.77.0.2/24")] {
        ip(&["-n", ns, "addr", "add", addr, "dev", dev])?;
        ip(&["-n", ns, "link", "set", dev, "up"])?;
    }
    Ok(made)
}

/// Several machines: the sim in one network namespace listening on its veth
/// address, the five agents in another connecting across the veth pair, no
/// loopback between them. The episode is the in-process one.
#[test]
fn an_episode_across_two_network_namespaces() {
    let hosts = match two_hosts("ns") {
        Ok(h) => h,
        Err(why) => {
            eprintln!("skipped: network namespaces cannot be created here ({why})");
            return;
        }
    };
    let (sim_ns, veh_ns) = (hosts.0[0].clone(), hosts.0[1].clone());
    let d = scratch("netns");
    let cfg = scenario(&d, &[("mission.max_time", 300.0)]);
    let endpoint = "tcp/10.77.0.1:7447";
    let e = episode_through(
        Side {
            prefix: &["ip", "netns", "exec", &sim_ns],
            endpoint,
            extra: &[],
        },
        Side {
            prefix: &["ip", "netns", "exec", &veh_ns],
            endpoint,
            extra: &[],
        },
        &cfg,
        "netns",
    );
    assert_eq!(total_misses(&e), 0, "{}", e["misses"]);
    assert_eq!(e["result"], in_process_parallel_seed_7(&cfg, &d));
    drop(hosts);
}
