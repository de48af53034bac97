//! `--record FILE.mcap` end to end (docs/architecture.md#recording): the
//! recordings of `hhma run --in-process` and of `hhma run` over Zenoh are read
//! back by the reference MCAP reader (Python's `mcap`, tests/python/check_mcap.py)
//! and must hold exactly the ticks and frames the episode summary reports; a
//! recording changes no digest; a sim SIGKILLed mid-episode leaves a file that
//! reads up to its last closed chunk; an unwritable path is refused first.

mod common;
#[path = "python/interpreter.rs"]
mod interpreter;

use common::nodes::{agents, episode, free_endpoint, last_json, sim, spawn, unfindable};
use common::{hhma, scratch};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Duration;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// check_mcap.py's JSON for `file`; `None` (the test skips) without a Python.
fn read(file: &Path, mode: &str) -> Option<Value> {
    let Some(python) = interpreter::python(root()) else {
        println!("SKIPPED: no Python interpreter (.venv/bin/python or python3) to run tests/python/check_mcap.py");
        return None;
    };
    let out = interpreter::run_script(
        &python,
        root(),
        "check_mcap.py",
        &[file.to_str().unwrap(), mode],
    );
    Some(serde_json::from_str(out.lines().last().expect("one line")).expect("JSON"))
}

const VEHICLES: [&str; 5] = ["uav", "f0/usv", "f0/uuv1", "f0/uuv2", "f0/uuv3"];

/// `hhma run` of a lossy parallel-sweep episode (so frames are dropped for
/// both reasons the lossy preset has), recorded to `file` when given.
fn run(dir: &Path, in_process: bool, file: Option<&Path>) -> Value {
    let out = dir.join(if in_process { "in-process" } else { "zenoh" });
    let mut args = vec![
        "run",
        "--planner",
        "parallel",
        "--seed",
        "7",
        "--links",
        "lossy",
        "--set",
        "mission.max_time=300",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ];
    if in_process {
        args.push("--in-process");
    }
    if let Some(f) = file {
        args.extend(["--record", f.to_str().unwrap()]);
    }
    last_json(&hhma(&args))
}

fn u(v: &Value) -> u64 {
    v.as_u64().unwrap_or(0)
}

/// The recording of `summary`'s episode, as `check_mcap.py complete` read it,
/// holds every channel with its schema, one state per tick, every sensors
/// message and every frame with the fate the summary counted.
fn check(rec: &Value, summary: &Value) {
    let result = &summary["episodes"][0]["result"];
    let ticks = u(&result["ticks"]);
    let ch = &rec["channels"];
    for (topic, schema, encoding) in [
        ("/wire", Some("wiremessage.WireMessage"), "protobuf"),
        ("/links/frames", Some("linkframe.LinkFrame"), "protobuf"),
        ("/scene", Some("foxglove.SceneUpdate"), "protobuf"),
        ("/f0/uuv1/pose", Some("foxglove.PoseInFrame"), "protobuf"),
        (
            "/f0/uuv1/pose/reported",
            Some("foxglove.PoseInFrame"),
            "protobuf",
        ),
        ("/uav/fix", Some("foxglove.LocationFix"), "protobuf"),
        ("/hcc/summary", None, "json"),
        ("/episode", None, "json"),
    ] {
        let c = &ch[topic];
        assert_eq!(c["schema"].as_str(), schema, "{topic}: {c}");
        assert_eq!(c["encoding"], encoding, "{topic}: {c}");
        if schema.is_some() {
            assert_eq!(c["schema_encoding"], "protobuf", "{topic}: {c}");
        }
    }
    let counts = &rec["counts"];
    for v in VEHICLES {
        assert_eq!(u(&counts[format!("/{v}/pose")]), ticks + 1, "{v}: {counts}");
        assert_eq!(u(&counts[format!("/{v}/fix")]), ticks + 1, "{v}: {counts}");
    }
    assert_eq!(u(&counts["/scene"]), ticks + 1, "{counts}");
    assert_eq!(u(&counts["/episode"]), 1);
    assert_eq!(u(&rec["wire"]["sensors"]), ticks * VEHICLES.len() as u64);
    let mut sent_total = 0;
    let mut due = 0;
    for (link, r) in result["links"].as_object().unwrap() {
        let f = |fate: &str| u(&rec["frames"][format!("{link}/{fate}")]);
        for drop in [
            "dropped_range",
            "dropped_loss",
            "dropped_collision",
            "dropped_half_duplex",
        ] {
            assert_eq!(f(drop), u(&r[drop]), "{link} {drop}: {}", rec["frames"]);
        }
        // Without a shared medium the emulator counts a frame delivered when
        // it schedules it; the recording says which were still on their way.
        assert_eq!(
            f("delivered") + f("in_flight"),
            u(&r["delivered"]) + u(&r["in_flight"]),
            "{link}: {}",
            rec["frames"]
        );
        sent_total += u(&r["sent"]);
        due += f("delivered");
    }
    assert!(
        u(&rec["frames"]["acoustic/dropped_loss"]) > 0,
        "the lossy preset drops frames: {}",
        rec["frames"]
    );
    assert_eq!(u(&rec["wire"]["tx"]), sent_total, "{}", rec["wire"]);
    assert_eq!(u(&rec["wire"]["rx"]), due, "{}", rec["wire"]);
    assert_eq!(u(&rec["first"]), 0);
    assert_eq!(u(&rec["last"]), ticks * 1_000_000_000, "dt = 1 s");
    assert_eq!(rec["episode"]["digest"], result["digest"]);
    let total: u64 = counts.as_object().unwrap().values().map(u).sum();
    assert_eq!(u(&rec["statistics"]), total);
}

#[test]
fn both_transports_record_the_ticks_and_frames_their_summary_reports() {
    let dir = scratch("transports");
    let plain = run(&dir, true, None);
    let digest = &plain["episodes"][0]["result"]["digest"];
    for in_process in [true, false] {
        let file = dir.join(format!("{in_process}.mcap"));
        let summary = run(&dir, in_process, Some(&file));
        assert_eq!(
            &summary["episodes"][0]["result"]["digest"], digest,
            "recording changes no episode (in process: {in_process})"
        );
        let Some(rec) = read(&file, "complete") else {
            return;
        };
        check(&rec, &summary);
        if in_process {
            let stats = &summary["recording"];
            assert_eq!(u(&stats["dropped"]), 0, "{stats}");
            assert_eq!(u(&stats["messages"]), u(&rec["statistics"]), "{stats}");
            assert_eq!(u(&stats["bytes"]), std::fs::metadata(&file).unwrap().len());
        } else {
            // Over Zenoh the wire holds what the sim heard and said besides.
            for k in ["actuators", "hello", "welcome"] {
                assert!(u(&rec["wire"][k]) > 0, "{k}: {}", rec["wire"]);
            }
        }
    }
}

#[test]
fn a_sigkilled_sim_leaves_its_recording_readable_to_its_last_chunk() {
    let dir = scratch("sigkill");
    let cfg = unfindable(&dir, 100_000.0);
    let file: PathBuf = dir.join("killed.mcap");
    let (ep, run) = (free_endpoint(), "record-kill");
    let mut s = sim(&cfg, run, &ep, &["--record", file.to_str().unwrap()]);
    let _agents = agents(&cfg, run, &ep);
    s.wait_tick(200);
    s.child.kill().unwrap(); // SIGKILL: no chance to close the file
    s.child.wait().unwrap();
    let Some(rec) = read(&file, "truncated") else {
        return;
    };
    // Chunks close every 10 ticks; the writer thread may lag the status line.
    assert!(rec["error"].is_string(), "the file was never closed: {rec}");
    let last = u(&rec["last"]);
    assert!(last >= 100 * 1_000_000_000, "{rec}");
    assert!(u(&rec["messages"]) > 100 * 40, "{rec}");
}

#[test]
fn an_unwritable_recording_is_refused_before_the_episode_naming_the_file() {
    let dir = scratch("unwritable");
    let file = dir.join("no/such/dir/x.mcap");
    let file = file.to_str().unwrap();
    let out_dir = dir.join("out");
    let out = out_dir.to_str().unwrap();
    for args in [
        vec!["episode", "--record", file, "--out", out],
        vec!["run", "--in-process", "--record", file, "--out", out],
        vec!["run", "--record", file, "--out", out],
    ] {
        let o = hhma(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(
            err.contains(&format!("cannot create the recording {file}")),
            "{args:?}: {err}"
        );
        assert!(
            !out_dir.join("trajectory.png").exists(),
            "{args:?}: no episode ran"
        );
    }
}

/// `hhma record` taps a run from outside, as a second machine would: its
/// `/wire` holds the sensors, actuators and frame messages the sim's own
/// recording does, and it stops by itself when the sim goes away.
#[test]
fn the_standalone_recorder_hears_what_the_sim_recorded() {
    let dir = scratch("standalone");
    let cfg = unfindable(&dir, 60.0);
    let (inside, outside) = (dir.join("sim.mcap"), dir.join("outside.mcap"));
    let (ep, run) = (free_endpoint(), "record-outside");
    let s = sim(&cfg, run, &ep, &["--record", inside.to_str().unwrap()]);
    let hhma_bin = env!("CARGO_BIN_EXE_hhma");
    let args = ["record", "--connect", &ep, "--run", run, "--config", &cfg];
    let rec = spawn(
        hhma_bin,
        &[&args[..], &["--out", outside.to_str().unwrap()]].concat(),
    );
    let ready = rec.lines.recv_timeout(Duration::from_secs(60)).unwrap();
    assert!(
        ready.starts_with("recording hhma/record-outside/**"),
        "{ready}"
    );
    let _agents = agents(&cfg, run, &ep);
    let e = episode(&s, Duration::from_secs(120));
    let mut rec = rec;
    let status = common::nodes::wait(&mut rec.child, Duration::from_secs(30));
    assert!(status.success(), "{status}");
    // Its last line says what it wrote, lost and heard late.
    let said = rec.lines.iter().last().unwrap_or_default();
    let count = |what: &str| -> u64 {
        let (before, _) = said.split_once(what).expect(&said);
        before.rsplit(' ').next().unwrap().parse().expect(&said)
    };
    let written = count(" messages,");
    assert_eq!(count(" dropped (writer queue full)"), 0, "{said}");
    assert!(
        count(" late (older than a tick already heard)") <= written,
        "{said}"
    );
    let (Some(a), Some(b)) = (read(&inside, "complete"), read(&outside, "complete")) else {
        return;
    };
    let ticks = u(&e["result"]["ticks"]);
    assert_eq!(ticks, 60);
    assert_eq!(
        u(&b["wire"]["sensors"]),
        ticks * VEHICLES.len() as u64,
        "{}",
        b["wire"]
    );
    // What the sim published reaches the outsider whole; what the vehicles
    // sent the sim reaches it through the sim's router, which forwards it to
    // observers on a best-effort basis and goes away with the sim: the last
    // tick's may be missing (docs/architecture.md#trust-boundary).
    for k in ["sensors", "rx"] {
        assert_eq!(
            a["wire"][k], b["wire"][k],
            "{k}: {} / {}",
            a["wire"], b["wire"]
        );
    }
    // Usually the last tick's at most; under load more: a cold CI run, this
    // binary's five tests sharing 2 cores, heard 88.7 % of the actuators.
    // Ask for 80 %.
    for k in ["actuators", "tx"] {
        let (sim, out) = (u(&a["wire"][k]), u(&b["wire"][k]));
        assert!(
            out <= sim && 10 * out >= 8 * sim,
            "{k}: {} / {}",
            a["wire"],
            b["wire"]
        );
    }
    assert_eq!(
        b["channels"].as_object().unwrap().len(),
        1,
        "{}",
        b["channels"]
    );
    assert_eq!(u(&b["first"]), 0);
    // The last tick's state goes on no wire: the episode ends there.
    assert_eq!(u(&b["last"]), (ticks - 1) * 1_000_000_000);
}

/// scripts/time-split.py reads the files of `hhma eval --record`: it counts
/// the episodes the eval found, and splits their mean search time at the
/// first detection.
#[test]
fn time_split_reads_the_recordings_of_an_eval() {
    let Some(python) = interpreter::python(root()) else {
        println!("SKIPPED: no Python interpreter (.venv/bin/python or python3) to run scripts/time-split.py");
        return;
    };
    let dir = scratch("time-split");
    let (rec, out) = (dir.join("rec"), dir.join("out"));
    let o = hhma(&[
        "eval",
        "--planner",
        "rl",
        "--episodes",
        "3",
        "--seed",
        "21",
        "--max-time",
        "1000",
        "--record",
        rec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let eval: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("eval.json")).unwrap()).unwrap();
    let rl = &eval["planners"][0];
    let found = (rl["success_rate"].as_f64().unwrap() * 3.0).round() as u64;
    assert!(found > 0, "{rl}");
    let o = std::process::Command::new(&python)
        .arg(root().join("scripts/time-split.py"))
        .arg(&rec)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(said.contains(&format!(": {found} of 3 found")), "{said}");
    let number = |after: &str| -> f64 {
        let (_, rest) = said.split_once(after).expect(&said);
        rest.split(' ').next().unwrap().parse().expect(&said)
    };
    let (search, first, rest) = (
        number("; search "),
        number("; first detection "),
        number("; detection to find "),
    );
    let mean = rl["mean_success_time_s"].as_f64().unwrap();
    assert!((search - mean).abs() < 0.05, "{said} vs {mean}");
    assert!(
        (first + rest - search).abs() < 0.15 && first > 0.0,
        "{said}"
    );
}
