//! The trust boundary with real processes (docs/architecture.md#trust-boundary):
//! an outside Zenoh session on loopback — no certificate, as anyone on the lab
//! network could open — publishes every attack class on the rehearsal's own
//! keys while a lockstep episode runs. Every run must end with no process dead,
//! each attack counted under its cause, and the digest of the clean run. (The
//! same attacks without Zenoh, tick by tick, are rehearsal/tests/protocol.rs.)
//! Then: a second process claiming a vehicle id is refused, a stalled
//! subscriber holds lockstep no longer than Zenoh takes to cut it off, and a
//! sim open beyond loopback without the ACL warns that anyone can claim a
//! vehicle (what the open mode cannot stop).

mod common;

use common::nodes::*;
use common::scratch;
use hhma_links::msg::{
    Actuators, Command as Cmd, LinkMsg, MtpCommand, Override, OverrideAction, UuvReport, UuvSensors,
};
use hhma_links::wire::{self, Body, Envelope};
use hhma_links::{Key, Link, Run, VehicleId};
use hhma_node::tags::{
    self, ActuatorsTag, EpisodeTag, Hello, RxTag, SensorsTag, TxTag, Verdict, Welcome,
};
use serde_json::Value;
use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const UUV1: VehicleId = VehicleId::Uuv { f: 0, i: 1 };
const USV: VehicleId = VehicleId::Usv { f: 0 };

fn client(ep: &str) -> zenoh::Config {
    let mut cfg = zenoh::Config::default();
    cfg.insert_json5("mode", "\"client\"").unwrap();
    cfg.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    cfg.insert_json5("connect/endpoints", &format!("[\"{ep}\"]"))
        .unwrap();
    cfg
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap()
}

fn env(tick: u64, sender: VehicleId, body: Body) -> Vec<u8> {
    wire::encode(&Envelope { tick, sender, body })
}

/// One round of every forged message, with the sim instance `sim` sniffed
/// from a real sensors message and uuv1's process instance `uuv1` from its
/// actuators: (key, payload, attachment).
fn forgeries(run: &Run, sim: u64, uuv1: u64) -> Vec<(String, Vec<u8>, Option<Vec<u8>>)> {
    let report = LinkMsg::Report(UuvReport {
        tick: 1,
        pose: [0.0; 5],
        vel: [0.0; 5],
        kappa: [0.0; 4],
    });
    let tx = Key::LinkTx {
        link: Link::Acoustic,
        src: UUV1,
    }
    .to_keyexpr(run);
    let episode = |episode| EpisodeTag { sim, episode };
    let sensors = Body::UuvSensors(UuvSensors {
        pose: [0.0; 5],
        vel: [0.0; 5],
        kappa: [0.0; 4],
    });
    let nan = Override {
        formation: 0,
        action: OverrideAction::Estimate([f32::NAN, 1.0, 1.0, 5.0]),
    };
    let lockout = LinkMsg::Mtp(MtpCommand {
        seq: u32::MAX,
        waypoints: vec![[10.0, 10.0, -10.0]],
    });
    // uuv1's own instance with another scenario: once made the sim tell the
    // real uuv1 to exit.
    let hello = Hello {
        agent: uuv1,
        scenario: "0123456789abcdef".into(),
        planner: None,
    };
    let welcome = |sim, verdict| {
        let w = Welcome {
            agent: uuv1,
            sim,
            episode: 0,
            tick: 0,
            verdict,
        };
        (Key::Welcome(UUV1).to_keyexpr(run), tags::encode(&w), None)
    };
    vec![
        (Key::Hello(UUV1).to_keyexpr(run), tags::encode(&hello), None),
        // Welcomes uuv1 never asked for: the sim's refusal, another sim's.
        welcome(sim, Verdict::Mismatch("forged".into())),
        welcome(sim ^ 1, Verdict::Accepted),
        // A frame to a vehicle the scenario does not have: once crashed the sim.
        (
            tx.clone(),
            env(1, UUV1, Body::Link(report)),
            Some(tags::encode(&TxTag {
                agent: 1,
                dst: VehicleId::Uuv { f: 0, i: 4 },
                index: 0,
            })),
        ),
        // Actuators of uuv1 from a process the sim never bound.
        (
            Key::Actuators(UUV1).to_keyexpr(run),
            env(
                1,
                UUV1,
                Body::Actuators(Actuators {
                    tick: 1,
                    frames_sent: 0,
                    command: Cmd::UuvAccel([1.0; 5]),
                    policy_fallbacks: 0,
                }),
            ),
            Some(tags::encode(&ActuatorsTag { agent: 1 })),
        ),
        // Waypoints straight onto uuv1's rx key, seq u32::MAX.
        (
            Key::LinkRx {
                link: Link::Acoustic,
                dst: UUV1,
            }
            .to_keyexpr(run),
            env(3, USV, Body::Link(lockout)),
            Some(tags::encode(&RxTag {
                episode: episode(0),
                tick: 4,
                index: 0,
            })),
        ),
        // A NaN operator override.
        (
            Key::HccOverride.to_keyexpr(run),
            env(0, VehicleId::Uav, Body::Link(LinkMsg::Override(nan))),
            None,
        ),
        // Sensors claiming episode u32::MAX, and tick u64::MAX.
        (
            Key::Sensors(UUV1).to_keyexpr(run),
            env(5, UUV1, sensors.clone()),
            Some(tags::encode(&SensorsTag {
                episode: episode(u32::MAX),
                rx_frames: Some(0),
            })),
        ),
        (
            Key::Sensors(UUV1).to_keyexpr(run),
            env(u64::MAX, UUV1, sensors),
            Some(tags::encode(&SensorsTag {
                episode: episode(0),
                rx_frames: Some(0),
            })),
        ),
        // Larger than any frame (10 kB).
        (tx, vec![0x48; 10_000], None),
    ]
}

/// Rounds of [`forgeries`] the attacker first sends back to back (20 k messages).
const FLOOD: u64 = 3_000;

/// The attachment of the first sample on `key`, as the tag `what`; `None`
/// once `stop` is set.
async fn sniff<T: serde::de::DeserializeOwned>(
    s: &zenoh::Session,
    key: String,
    what: &'static str,
    stop: &AtomicBool,
) -> Option<T> {
    let sub = s.declare_subscriber(key).await.unwrap();
    let sample = loop {
        if stop.load(Ordering::Relaxed) {
            return None;
        }
        let next = tokio::time::timeout(Duration::from_millis(100), sub.recv_async());
        if let Ok(Ok(sample)) = next.await {
            break sample;
        }
    };
    // Undeclared at once: an undrained subscriber's queue fills and then
    // blocks this session's receive thread, and with it `close`.
    sub.undeclare().await.unwrap();
    Some(tags::decode(sample.attachment().map(|a| a.to_bytes()).as_deref(), what).unwrap())
}

/// Publishes [`forgeries`] in a flood of [`FLOOD`] rounds, then every 10 ms
/// until `stop`; how many rounds it sent.
fn attack(ep: &str, run: &Run, stop: &AtomicBool) -> u64 {
    runtime().block_on(async {
        let s = zenoh::open(client(ep)).await.unwrap();
        let sensors = Key::Sensors(UUV1).to_keyexpr(run);
        let Some(tag) = sniff::<SensorsTag>(&s, sensors, "SensorsTag", stop).await else {
            return 0;
        };
        let actuators = Key::Actuators(UUV1).to_keyexpr(run);
        let Some(uuv1) = sniff::<ActuatorsTag>(&s, actuators, "ActuatorsTag", stop).await else {
            return 0;
        };
        let mut round = 0u64;
        while !stop.load(Ordering::Relaxed) {
            for (key, payload, attachment) in forgeries(run, tag.episode.sim, uuv1.agent) {
                let put = s.put(&key, payload);
                match attachment {
                    Some(a) => put.attachment(a).await.unwrap(),
                    None => put.await.unwrap(),
                }
            }
            round += 1;
            // The first FLOOD rounds back to back, then one every 10 ms.
            if round >= FLOOD {
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        }
        s.close().await.unwrap();
        round
    })
}

fn counted(v: &Value, cause: &str) -> u64 {
    v[cause]
        .as_u64()
        .unwrap_or_else(|| panic!("no {cause} in {v}"))
}

#[test]
fn every_attack_class_is_counted_and_leaves_the_episode_unchanged() {
    let d = scratch("attack");
    // Unfindable (success within 1 nm), so the episode runs its full time.
    let cfg = unfindable(&d, 4000.0);
    let (run, ep) = ("attack", free_endpoint());
    let sim = sim(&cfg, run, &ep, &["--status-every", "0"]);
    let agents = agents(&cfg, run, &ep);
    let stop = Arc::new(AtomicBool::new(false));
    let attacker = {
        let (ep, stop) = (ep.clone(), stop.clone());
        std::thread::spawn(move || attack(&ep, &Run::new(run).unwrap(), &stop))
    };
    let e = episode(&sim, Duration::from_secs(600));
    stop.store(true, Ordering::Relaxed);
    let rounds = attacker.join().unwrap();
    assert!(
        rounds > 0,
        "the attacker never saw uuv1's sensors and actuators"
    );
    let dropped = &e["dropped"];
    assert!(counted(dropped, "mismatch") > 0, "forged hello: {dropped}");
    assert!(counted(dropped, "not_in_scenario") > 0, "{dropped}");
    assert!(counted(dropped, "unbound") > 0, "{dropped}");
    assert!(counted(dropped, "oversize") > 0, "{dropped}");
    let mut reports = std::collections::BTreeMap::new();
    for (node, (id, _)) in agents.into_iter().zip(VEHICLES) {
        let (status, report) = node.stop();
        assert!(status.success(), "{id} died: {status}");
        reports.insert(id, report.expect("agent report")["dropped"].clone());
    }
    let (status, _) = sim.stop();
    assert!(status.success(), "the sim died: {status}");
    eprintln!("{rounds} rounds; sim drops: {dropped}; agent drops: {reports:?}");
    let uuv1 = &reports["f0/uuv1"];
    assert!(counted(uuv1, "bad_value") > 0, "lockout waypoints: {uuv1}");
    assert!(counted(uuv1, "unbound") > 0, "unasked welcomes: {uuv1}");
    assert!(
        counted(uuv1, "out_of_window") > 0,
        "far episodes and ticks: {uuv1}"
    );
    assert!(
        counted(&reports["uav"], "bad_value") > 0,
        "NaN override: {}",
        reports["uav"]
    );
    assert_eq!(e["held"]["f0/uuv1"], 0);
    assert_eq!(total_misses(&e), 0, "{e}");
    let clean = in_process_parallel_seed_7(&cfg, &d);
    assert_eq!(
        e["result"]["digest"], clean["digest"],
        "an attack changed the episode"
    );
}

#[test]
fn a_second_process_claiming_a_vehicle_id_is_refused_and_reported() {
    let d = scratch("dup");
    let cfg = unfindable(&d, 300.0);
    let (run, ep) = ("dup", free_endpoint());
    // More episodes than the impostor's 10 s of retries can outlast; the sim
    // is stopped once it has given up.
    let sim = sim(
        &cfg,
        run,
        &ep,
        &["--status-every", "0", "--episodes", "100000"],
    );
    let agents = agents(&cfg, run, &ep);
    let first = episode(&sim, Duration::from_secs(600));
    let started = Instant::now();
    let mut impostor = agent("f0/uuv1", env!("CARGO_BIN_EXE_hhma-uuv"), &cfg, run, &ep);
    let status = loop {
        let e = episode(&sim, Duration::from_secs(600));
        assert_eq!(total_misses(&e), 0, "the real uuv1 kept its id: {e}");
        if let Some(status) = impostor.child.try_wait().unwrap() {
            break status;
        }
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "the impostor never gave up"
        );
    };
    assert_eq!(
        status.code(),
        Some(2),
        "the impostor is refused with a usage error"
    );
    assert!(
        started.elapsed() >= Duration::from_secs(9),
        "it retried for the grace period first"
    );
    let last = episode(&sim, Duration::from_secs(600));
    assert!(
        counted(&last["dropped"], "unbound") > 0,
        "{}",
        last["dropped"]
    );
    for node in agents {
        assert!(node.stop().0.success());
    }
    let clean = in_process_parallel_seed_7(&cfg, &d);
    assert_eq!(first["result"]["digest"], clean["digest"]);
}

#[test]
fn a_stalled_subscriber_cannot_hold_lockstep() {
    let d = scratch("stall");
    let cfg = unfindable(&d, 2000.0);
    let (run, ep) = ("stall", free_endpoint());
    let sim = sim(&cfg, run, &ep, &["--status-every", "0"]);
    let agents = agents(&cfg, run, &ep);
    // A read-only client on everything of the run that stops reading at its
    // first sample (its callback blocks for a minute).
    let stalled = {
        let ep = ep.clone();
        std::thread::spawn(move || {
            runtime().block_on(async {
                let s = zenoh::open(client(&ep)).await.unwrap();
                let _sub = s
                    .declare_subscriber(format!("hhma/{run}/**"))
                    .callback(|_| std::thread::sleep(Duration::from_secs(60)))
                    .await
                    .unwrap();
                tokio::time::sleep(Duration::from_secs(70)).await;
            })
        })
    };
    let started = Instant::now();
    let e = episode(&sim, Duration::from_secs(300));
    let wall = started.elapsed();
    // 2000 ticks at ~1000+ ticks/s; a stall held to Zenoh's default would
    // cost at least 5 s per blocked publication.
    assert!(
        wall < Duration::from_secs(45),
        "lockstep was held for {wall:?}"
    );
    assert_eq!(total_misses(&e), 0, "{e}");
    for node in agents {
        assert!(node.stop().0.success());
    }
    assert!(sim.stop().0.success());
    drop(stalled);
    let clean = in_process_parallel_seed_7(&cfg, &d);
    assert_eq!(e["result"]["digest"], clean["digest"]);
}

/// What the sim prints on stderr until it is ready, listening on `listen`.
fn stderr_until_ready(cfg: &str, listen: &str) -> String {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_hhma-sim"))
        .args(["--config", cfg, "--run", "open", "--listen", listen])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the sim starts");
    let lines = lines_of(child.stdout.take().unwrap());
    let ready = lines
        .recv_timeout(Duration::from_secs(60))
        .expect("a ready line");
    assert!(ready.contains("ready"), "{ready}");
    child.kill().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    child.wait().unwrap();
    err
}

#[test]
fn a_sim_open_beyond_loopback_without_the_acl_warns_that_anyone_can_claim_a_vehicle() {
    let d = scratch("open");
    let cfg = unfindable(&d, 300.0);
    let warning = "anyone who reaches this port can claim a vehicle or send operator overrides";
    let open = free_endpoint().replace("127.0.0.1", "0.0.0.0");
    let said = stderr_until_ready(&cfg, &open);
    assert!(said.contains(warning), "{said}");
    let quiet = stderr_until_ready(&cfg, &free_endpoint());
    assert!(!quiet.contains(warning), "on loopback: {quiet}");
}

/// Resident set size of a process in kB (Linux `/proc`).
fn rss_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

/// A seeded stream for the soak's choices (splitmix64: no dependency).
struct Draws(u64);

impl Draws {
    fn next(&mut self, n: u64) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        (z ^ (z >> 31)) % n
    }
}

/// The soak (`cargo test --workspace --locked -- --ignored soak --nocapture`,
/// a few minutes): 200 lockstep episodes while the attacker's junk runs on
/// every key and, every 10th episode, a randomly drawn agent is SIGKILLed and
/// restarted. Every episode must end with a line (none lost), no process but
/// the killed ones may die, and the sim's and the survivors' RSS must stay
/// flat between episode 20 and the end (printed).
#[test]
#[ignore = "a soak of a few minutes; run with --ignored"]
fn soak_200_episodes_with_kills_and_junk_stays_flat() {
    const EPISODES: u64 = 200;
    let d = scratch("soak");
    let cfg = unfindable(&d, 150.0);
    let (run, ep) = ("soak", free_endpoint());
    let episodes = EPISODES.to_string();
    let sim = sim(
        &cfg,
        run,
        &ep,
        &[
            "--status-every",
            "0",
            "--episodes",
            &episodes,
            "--tick-timeout",
            "0.5",
        ],
    );
    let mut agents = agents(&cfg, run, &ep);
    let stop = Arc::new(AtomicBool::new(false));
    let attacker = {
        let (ep, stop) = (ep.clone(), stop.clone());
        std::thread::spawn(move || attack(&ep, &Run::new(run).unwrap(), &stop))
    };
    let mut draws = Draws(7);
    let mut killed = BTreeSet::new();
    let rss = |agents: &[Node]| -> Vec<u64> {
        std::iter::once(sim.child.id())
            .chain(agents.iter().map(|a| a.child.id()))
            .map(rss_kb)
            .collect()
    };
    let mut before = Vec::new();
    let mut held = 0;
    for n in 1..=EPISODES {
        let e = episode(&sim, Duration::from_secs(600));
        // Episode i runs seed 7 + i.
        assert_eq!(
            e["result"]["seed"].as_u64(),
            Some(6 + n),
            "an episode line was lost"
        );
        held += e["held"]
            .as_object()
            .unwrap()
            .values()
            .map(|v| v.as_u64().unwrap())
            .sum::<u64>();
        if n == 20 {
            before = rss(&agents);
        }
        if n % 10 == 5 && n < EPISODES - 10 {
            let k = draws.next(VEHICLES.len() as u64) as usize;
            let (id, bin) = VEHICLES[k];
            agents[k].child.kill().unwrap();
            agents[k].child.wait().unwrap();
            killed.insert(k);
            agents[k] = agent(id, bin, &cfg, run, &ep);
        }
    }
    let after = rss(&agents);
    stop.store(true, Ordering::Relaxed);
    let rounds = attacker.join().unwrap();
    eprintln!(
        "{EPISODES} episodes, {rounds} junk rounds, restarted {:?}, {held} held ticks; \
         RSS kB at episode 20 {before:?}, at the end {after:?} (sim, then {:?})",
        killed.iter().map(|&k| VEHICLES[k].0).collect::<Vec<_>>(),
        VEHICLES.iter().map(|v| v.0).collect::<Vec<_>>()
    );
    assert!(held > 0, "the kills never made a vehicle hold");
    // The sim and every agent never restarted after episode 20: within 25 %.
    for (j, (b, a)) in before.iter().zip(&after).enumerate() {
        let restarted = j > 0 && killed.contains(&(j - 1));
        if !restarted {
            assert!(
                (*a as f64) < *b as f64 * 1.25 + 2048.0,
                "process {j} grew from {b} kB to {a} kB"
            );
        }
    }
    for node in agents {
        assert!(node.stop().0.success());
    }
    assert!(sim.stop().0.success(), "the sim died");
}
