//! The access-controlled deployment with real processes on loopback (README
//! "TLS"): certificates from scripts/tls-certs.sh (one per vehicle, one for the
//! operator), the router configuration of `hhma-sim --print-acl`, the client
//! configurations the script writes. A lockstep episode equals the in-process one;
//! a client without a certificate is refused and one the ACL does not name gets
//! nothing; a session holding uuv2's certificate can neither command nor read
//! uuv1 nor the UAV (and the same session against the same router with the ACL
//! disabled can: the checks see an attack); the operator's override takes
//! effect and uuv2's does not. Explicit tls/127.0.0.1 endpoints on free ports,
//! multicast scouting off (every configuration here says so).

mod common;

use common::nodes::{
    episode, in_process_parallel_seed_7, last_json, spawn, uuv_distance, Node, VEHICLES,
};
use common::{hhma, scratch};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Duration;

const SIM: &str = env!("CARGO_BIN_EXE_hhma-sim");

/// Every drop counter of a node's report, summed.
fn drops(v: &Value) -> u64 {
    v.as_object()
        .unwrap()
        .values()
        .filter_map(Value::as_u64)
        .sum()
}

/// The certificates, configurations and endpoints of one access-controlled run.
struct Deployment {
    dir: PathBuf,
    certs: PathBuf,
    scenario: String,
    run: &'static str,
    /// The router configuration of `hhma-sim --print-acl`, paths into `certs`.
    router: String,
    listen: String,
    connect: String,
}

impl Deployment {
    fn new(
        name: &str,
        run: &'static str,
        edit: impl FnOnce(&mut hhma_sim::config::Scenario),
    ) -> Self {
        let dir = scratch(name);
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let mut sc =
            hhma_sim::config::Scenario::from_file(&root.join("configs/paper.toml")).unwrap();
        edit(&mut sc);
        let scenario = dir.join("scenario.toml");
        std::fs::write(&scenario, toml::to_string(&sc).unwrap()).unwrap();
        let scenario = scenario.to_string_lossy().into_owned();
        let certs = dir.join("certs");
        let gen = Command::new("bash")
            .args(["scripts/tls-certs.sh", "--out", certs.to_str().unwrap()])
            .args(["--sim", SIM, "--config", &scenario])
            .current_dir(root)
            .output()
            .unwrap();
        assert!(
            gen.status.success(),
            "{}",
            String::from_utf8_lossy(&gen.stderr)
        );
        let print = Command::new(SIM)
            .args(["--print-acl", "--config", &scenario, "--run", run])
            .current_dir(root)
            .output()
            .unwrap();
        assert!(
            print.status.success(),
            "{}",
            String::from_utf8_lossy(&print.stderr)
        );
        let text = String::from_utf8(print.stdout).unwrap();
        assert!(text.contains("default_permission"), "{text}");
        // The printed paths point at configs/zenoh/certs; this test's live in dir.
        let router = dir.join("router-acl.json5");
        std::fs::write(
            &router,
            text.replace("configs/zenoh/certs", certs.to_str().unwrap()),
        )
        .unwrap();
        let port = {
            let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
            l.local_addr().unwrap().port()
        };
        Deployment {
            router: router.to_string_lossy().into_owned(),
            certs,
            dir,
            scenario,
            run,
            listen: format!("tls/127.0.0.1:{port}"),
            connect: format!("tls/localhost:{port}"),
        }
    }

    /// The client configuration the script wrote for `id` (or `hcc`).
    fn client(&self, id: &str) -> String {
        let p = self.certs.join(format!("{}.json5", id.replace('/', "-")));
        assert!(p.exists(), "{}", p.display());
        p.to_string_lossy().into_owned()
    }

    /// The sim on the router configuration `router`, once it is ready.
    fn sim_on(&self, router: &str, extra: &[&str]) -> Node {
        let args = [
            "--config",
            &self.scenario,
            "--run",
            self.run,
            "--zenoh-config",
            router,
            "--listen",
            &self.listen,
            "--planner",
            "parallel",
            "--seed",
            "7",
        ];
        let node = spawn(SIM, &[&args[..], extra].concat());
        let ready = node.next_json(Duration::from_secs(60));
        assert!(ready.get("ready").is_some(), "{ready}");
        node
    }

    /// Every agent, each with its own certificate.
    fn agents(&self) -> Vec<Node> {
        VEHICLES
            .iter()
            .map(|(id, bin)| {
                let cfg = self.client(id);
                let mut args = vec![
                    "--id",
                    id,
                    "--config",
                    &self.scenario,
                    "--run",
                    self.run,
                    "--zenoh-config",
                    &cfg,
                    "--connect",
                    &self.connect,
                ];
                if *id == "f0/usv" {
                    args.extend(["--planner", "parallel"]);
                }
                spawn(bin, &args)
            })
            .collect()
    }

    /// `hhma hcc` with the client configuration `cfg`.
    fn hcc(&self, cfg: &str, timeout: &str, args: &[&str]) -> Output {
        let base = [
            "hcc",
            "--zenoh-config",
            cfg,
            "--connect",
            &self.connect,
            "--run",
            self.run,
            "--json",
            "--timeout",
            timeout,
        ];
        hhma(&[&base[..], args].concat())
    }

    /// The in-process result of the sim's episode (planner parallel, seed 7).
    fn in_process(&self) -> Value {
        in_process_parallel_seed_7(&self.scenario, &self.dir)
    }
}

fn stop_all(agents: Vec<Node>, sim: Node) {
    for (a, (id, _)) in agents.into_iter().zip(VEHICLES) {
        assert!(a.stop().0.success(), "{id}");
    }
    let _ = sim.stop().0;
}

#[test]
fn the_generated_acl_runs_a_lockstep_episode_equal_to_in_process_and_refuses_strangers() {
    let d = Deployment::new("episode", "acl", |sc| sc.mission.max_time = 200.0);
    // The generated configuration lists exactly the scenario's vehicles.
    let listed = Command::new(SIM)
        .args(["--print-vehicles", "--config", &d.scenario])
        .output()
        .unwrap();
    let ids: Vec<String> = String::from_utf8(listed.stdout)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(ids, VEHICLES.map(|(id, _)| id));
    let sim = d.sim_on(&d.router, &["--status-every", "0"]);
    // Before the agents: without a client certificate the TLS handshake fails,
    // so `hhma hcc` never reaches the router.
    let anonymous = d.dir.join("anonymous.json5");
    let text = std::fs::read_to_string(d.client("hcc")).unwrap();
    let stripped: String = text
        .lines()
        .filter(|l| !l.contains("connect_certificate") && !l.contains("connect_private_key"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_ne!(stripped, text);
    std::fs::write(&anonymous, stripped).unwrap();
    let out = d.hcc(anonymous.to_str().unwrap(), "3", &["--clear", "f0"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("no Zenoh router reached"),
        "{err}"
    );
    let agents = d.agents();
    let e = episode(&sim, Duration::from_secs(600));
    assert_eq!(e["result"]["ticks"], 200, "{e}");
    assert_eq!(drops(&e["dropped"]), 0, "{}", e["dropped"]);
    let misses: u64 = e["misses"]
        .as_object()
        .unwrap()
        .values()
        .map(|m| m.as_u64().unwrap())
        .sum();
    assert_eq!(misses, 0, "{}", e["misses"]);
    stop_all(agents, sim);
    assert_eq!(e["result"], d.in_process());
}

/// What a session holding uuv2's certificate saw and sent.
struct Attack {
    sent: u64,
    /// Samples of uuv1's sensors and link deliveries it received.
    stolen: u64,
    /// Samples of its own sensors (the session was up and let in).
    own: u64,
}

/// A session holding uuv2's certificate (`cfg`): subscribes to uuv1's sensors
/// and acoustic deliveries and its own sensors, and until `stop` publishes junk
/// on uuv1's actuators and link `tx` keys and an MTP override on `hcc/override`.
/// `up` is sent once it is subscribed.
fn attack(cfg: &str, ep: &str, run: &str, stop: &AtomicBool, up: mpsc::Sender<()>) -> Attack {
    use hhma_links::msg::{LinkMsg, Override, OverrideAction, UuvReport};
    use hhma_links::wire::{encode, encode_link, Body, Envelope};
    use hhma_links::VehicleId;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut c = zenoh::Config::from_file(cfg).unwrap();
        c.insert_json5("connect/endpoints", &format!("[\"{ep}\"]"))
            .unwrap();
        let s = zenoh::open(c).await.unwrap();
        let p = format!("hhma/{run}");
        let stolen = Arc::new(AtomicU64::new(0));
        let own = Arc::new(AtomicU64::new(0));
        let mut subs = Vec::new();
        for (key, n) in [
            (format!("{p}/f0/uuv1/sensors"), &stolen),
            (format!("{p}/link/acoustic/rx/f0/uuv1"), &stolen),
            (format!("{p}/f0/uuv2/sensors"), &own),
        ] {
            let n = n.clone();
            subs.push(
                s.declare_subscriber(key)
                    .callback(move |_| {
                        n.fetch_add(1, Ordering::Relaxed);
                    })
                    .await
                    .unwrap(),
            );
        }
        up.send(()).unwrap();
        let uuv1 = VehicleId::Uuv { f: 0, i: 1 };
        let report = LinkMsg::Report(UuvReport {
            tick: 1,
            pose: [0.0; 5],
            vel: [0.0; 5],
            kappa: [0.0; 4],
        });
        let order = encode(&Envelope {
            tick: 0,
            sender: VehicleId::Uav,
            body: Body::Link(LinkMsg::Override(Override {
                formation: 0,
                action: OverrideAction::Mtp {
                    uuv: uuv1,
                    point: [20.0, 20.0, -30.0],
                },
            })),
        });
        let mut sent = 0u64;
        let mut n = 0u8;
        while !stop.load(Ordering::Relaxed) {
            n = n.wrapping_add(37);
            for (key, payload) in [
                (format!("{p}/f0/uuv1/actuators"), vec![n; (n % 40) as usize]),
                (
                    format!("{p}/link/acoustic/tx/f0/uuv1"),
                    encode_link(1, uuv1, &report),
                ),
                (format!("{p}/link/rf/tx/f0/uuv1"), vec![n; 8]),
                (format!("{p}/hcc/override"), order.clone()),
            ] {
                s.put(key, payload).await.unwrap();
                sent += 1;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        drop(subs);
        s.close().await.unwrap();
        Attack {
            sent,
            stolen: stolen.load(Ordering::Relaxed),
            own: own.load(Ordering::Relaxed),
        }
    })
}

/// One lockstep episode on `router` with the attacker connected from before
/// tick 0 to the end: the episode line and what the attacker saw.
fn attacked_episode(d: &Deployment, router: &str) -> (Value, Attack) {
    let sim = d.sim_on(router, &["--status-every", "0"]);
    let stop = Arc::new(AtomicBool::new(false));
    let (up_tx, up) = mpsc::channel();
    let attacker = {
        let (cfg, ep, run, stop) = (d.client("f0/uuv2"), d.connect.clone(), d.run, stop.clone());
        std::thread::spawn(move || attack(&cfg, &ep, run, &stop, up_tx))
    };
    up.recv_timeout(Duration::from_secs(60))
        .expect("the attacker's session opens");
    let agents = d.agents();
    let e = episode(&sim, Duration::from_secs(600));
    stop.store(true, Ordering::Relaxed);
    let a = attacker.join().unwrap();
    assert!(a.sent > 0);
    stop_all(agents, sim);
    (e, a)
}

#[test]
fn a_uuv_certificate_can_neither_command_nor_read_another_vehicle() {
    let d = Deployment::new("attack", "attack", |sc| {
        sc.mission.max_time = 300.0;
        // Unfindable target: the episode runs its full time under attack.
        sc.mission.success_distance = 1e-9;
    });
    let (e, a) = attacked_episode(&d, &d.router);
    assert!(
        a.own > 0,
        "uuv2's own sensors never arrived: the session was not let in"
    );
    assert_eq!(a.stolen, 0, "uuv2's certificate read uuv1's sensors");
    // Nothing it published reached the sim (no drop) nor the UAV (no override:
    // the episode is the in-process one).
    assert_eq!(drops(&e["dropped"]), 0, "{}", e["dropped"]);
    assert_eq!(e["result"], d.in_process());
    // The same session against the same router with the ACL disabled: the
    // attack is visible, so the checks above would have seen it.
    let open = d.dir.join("router-open.json5");
    let text = std::fs::read_to_string(&d.router).unwrap();
    let disabled = text.replacen("\"enabled\": true", "\"enabled\": false", 1);
    assert_ne!(disabled, text);
    std::fs::write(&open, disabled).unwrap();
    let (e, a) = attacked_episode(&d, open.to_str().unwrap());
    assert!(a.stolen > 0, "without the ACL uuv1's sensors should leak");
    assert!(
        drops(&e["dropped"]) > 0,
        "without the ACL the junk should arrive"
    );
    assert_ne!(
        e["result"],
        d.in_process(),
        "without the ACL the override should bite"
    );
}

/// Real time at 200×: neither uuv2's certificate nor one the ACL does not name
/// can override (no summary shows it), the operator's can, and uuv1 then goes
/// to the operator's point. Sustained two-way TLS traffic: before the vendored
/// zenoh-link-tls fix (vendor/README.md) the sim aborted in about half of
/// these runs.
#[test]
fn only_the_operator_certificate_overrides() {
    let d = Deployment::new("override", "override", |sc| {
        sc.mission.max_time = 3000.0;
        sc.mission.success_distance = 1e-9;
        sc.mission.motion = hhma_sim::config::Motion::Ideal;
    });
    let sim = d.sim_on(
        &d.router,
        &[
            "--status-every",
            "0.05",
            "--trace",
            "--clock",
            "realtime",
            // 10 ms a tick: at 200× (5 ms) a cold-built, loaded machine once
            // ran every actuator one tick late, and the point mass overshot
            // the operator's point on every tick.
            "--speed",
            "100",
        ],
    );
    let agents = d.agents();
    sim.wait_tick(100);
    let mtp = ["--mtp", "f0/uuv1", "20,20,-30"];
    // uuv2's certificate is told of the UAV's subscriber, so it sends, but the
    // router drops what it sends (and it sees no summary either).
    let intruder = d.hcc(&d.client("f0/uuv2"), "3", &mtp);
    let err = String::from_utf8_lossy(&intruder.stderr);
    assert!(
        !intruder.status.success(),
        "uuv2's certificate got an override through"
    );
    assert!(!err.contains("nobody subscribes"), "{err}");
    // A certificate of the CA whose name the ACL does not list (the shared one
    // of the TLS-only example) connects but is told of no subscriber.
    let shared = d.dir.join("shared.json5");
    let text = std::fs::read_to_string(d.client("hcc")).unwrap();
    std::fs::write(
        &shared,
        text.replace("hcc-cert.pem", "agent-cert.pem")
            .replace("hcc-key.pem", "agent-key.pem"),
    )
    .unwrap();
    let out = d.hcc(shared.to_str().unwrap(), "3", &["--clear", "f0"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("nobody subscribes"),
        "{err}"
    );
    let operator = d.client("hcc");
    let shown = last_json(&d.hcc(&operator, "120", &["--count", "1", "--every", "0"]));
    assert_eq!(shown["formations"][0]["overridden"], false, "{shown}");
    let set = last_json(&d.hcc(&operator, "120", &mtp));
    assert_eq!(set["formations"][0]["overridden"], true, "{set}");
    let t1 = set["tick"].as_u64().unwrap();
    let e = episode(&sim, Duration::from_secs(600));
    let trace = e["trace"].as_array().unwrap();
    assert!(
        trace.len() as u64 > t1 + 600,
        "{} ticks after {t1}",
        trace.len()
    );
    // Real time on a loaded machine: an actuator that misses its 10 ms tick
    // leaves the last command on for one more tick, so a 2 m/s point mass may
    // overshoot by up to one tick's travel before it settles again. The UUV
    // must hold the operator's point on most ticks and never stray further.
    let point = [20.0, 20.0, -30.0];
    let settled: Vec<f64> = trace
        .iter()
        .skip(t1 as usize + 400)
        .map(|snap| uuv_distance(snap, 0, point))
        .collect();
    let one_tick = 2.0; // m: 2 m/s for one dt of 1 s
    for (t, dist) in settled.iter().enumerate() {
        assert!(
            *dist < 0.5 + one_tick,
            "tick {}: uuv1 {dist:.2} m from the operator's MTP",
            t1 as usize + 400 + t
        );
    }
    let held = settled.iter().filter(|d| **d < 0.5).count();
    assert!(
        held * 10 >= settled.len() * 9,
        "uuv1 within 0.5 m of the operator's MTP on {held} of {} ticks",
        settled.len()
    );
    stop_all(agents, sim);
}
