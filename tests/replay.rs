//! `hhma replay` end to end (docs/architecture.md#replay): `--check` runs a
//! recorded episode again to the same digest (20 seeds in process, and a
//! recording of the Zenoh sim); `--policy` re-drives a vehicle's computer on
//! its recorded inputs (its outputs equal the recorded ones) and measures
//! another policy against the recorded one; re-publishing hands an outside
//! recorder every `/wire` message, but never into a run that is live; and
//! files that are not, or no longer, replayable get one line naming the file
//! and what was expected.

mod common;

use common::nodes::{free_endpoint, spawn, wait};
use common::{hhma, scratch};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Output;
use std::time::Duration;

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Records `hhma episode --planner rl` of `seed` (lossy links, so frames are
/// lost and delayed) to `file`.
fn record(file: &Path, seed: u64, extra: &[&str]) {
    let out = file.with_extension("out");
    let seed = seed.to_string();
    let args = [
        &[
            "episode",
            "--planner",
            "rl",
            "--links",
            "lossy",
            "--seed",
            &seed,
        ][..],
        extra,
        &[
            "--record",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    ]
    .concat();
    let o = hhma(&args);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
}

/// The `N` of the `(N on /wire)` a replay's first line reports.
fn wire_count(line: &str) -> u64 {
    let (_, rest) = line.split_once(" messages (").expect(line);
    rest.split(' ').next().unwrap().parse().expect(line)
}

#[test]
fn check_runs_the_recorded_episode_again_to_its_digest_on_20_seeds() {
    let dir = scratch("check");
    for seed in 1..=20 {
        let file = dir.join(format!("{seed}.mcap"));
        record(&file, seed, &[]);
        let o = hhma(&["replay", file.to_str().unwrap(), "--check"]);
        let text = stdout(&o);
        assert!(o.status.success(), "seed {seed}: {text}{}", stderr(&o));
        assert!(text.contains("check: same episode"), "seed {seed}: {text}");
        let digest = |prefix: &str| -> String {
            let line = text.lines().find(|l| l.starts_with(prefix)).expect(&text);
            line.rsplit("digest ").next().unwrap().to_string()
        };
        assert_eq!(digest("recording "), digest("check: "), "{text}");
    }
}

/// The Zenoh sim's recording names no policy files (its agents load them):
/// the check runs the shipped ones, and lockstep's digest is in-process's.
#[test]
fn check_reruns_a_recording_of_the_zenoh_sim() {
    let dir = scratch("check-zenoh");
    let file = dir.join("zenoh.mcap");
    let out = dir.join("out");
    let o = hhma(&[
        "run",
        "--planner",
        "rl",
        "--seed",
        "3",
        "--links",
        "lossy",
        "--record",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = hhma(&["replay", file.to_str().unwrap(), "--check"]);
    let text = stdout(&o);
    assert!(o.status.success(), "{text}{}", stderr(&o));
    assert!(text.contains("check: same episode"), "{text}");
    assert!(text.contains("using the shipped ones"), "{text}");
}

#[test]
fn policy_compares_another_file_on_the_recorded_inputs() {
    let dir = scratch("policy");
    let file = dir.join("ep.mcap");
    record(&file, 1, &[]);
    let f = file.to_str().unwrap();
    let compare = |spec: &str, vehicle: &str| {
        let o = hhma(&["replay", f, "--policy", spec, "--vehicle", vehicle]);
        assert!(o.status.success(), "{spec}: {}", stderr(&o));
        stdout(&o)
    };
    let mean = |text: &str| -> f64 {
        let (_, rest) = text.split_once("half-range: mean ").expect(text);
        rest.split(',').next().unwrap().parse().expect(text)
    };
    for (role, vehicle) in [
        ("moving", "f0/uuv2"),
        ("estimating", "f0/usv"),
        ("planning", "f0/usv"),
    ] {
        // The recorded file itself: the same actions, on a faithful re-drive.
        let same = compare(&format!("{role}=models/{role}.onnx"), vehicle);
        assert_eq!(mean(&same), 0.0, "{same}");
        assert!(same.contains("first tick above 0.1: none"), "{same}");
        let (_, redrive) = same.split_once("re-drive: ").expect(&same);
        let counts: Vec<&str> = redrive
            .split_whitespace()
            .filter(|w| w.parse::<u64>().is_ok())
            .collect();
        assert!(
            counts.len() >= 2 && counts[0] == counts[1] && counts[0] != "0",
            "{same}"
        );
        // The paper-recipe file: other actions from the first ticks on.
        let other = compare(&format!("{role}=models/paper/{role}.onnx"), vehicle);
        assert!(mean(&other) > 0.01, "{other}");
        assert!(!other.contains("first tick above 0.1: none"), "{other}");
    }
    let csv = dir.join("d.csv");
    let o = hhma(&[
        "replay",
        f,
        "--policy",
        "moving=models/paper/moving.onnx",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // One row per tick with a decision: as many as the summary counts.
    let text = stdout(&o);
    let (counted, _) = text.split_once(" decisions;").expect(&text);
    let decisions: usize = counted.rsplit(' ').next().unwrap().parse().expect(&text);
    let rows = std::fs::read_to_string(&csv).unwrap();
    assert!(
        rows.starts_with("tick,time,decisions,max,mean\n")
            && decisions > 20
            && rows.lines().count() == decisions + 1,
        "{text}{rows}"
    );
    for (args, expect) in [
        (
            vec!["--policy", "steering=x.onnx"],
            "unknown role 'steering'",
        ),
        (vec!["--policy", "moving"], "expected ROLE=FILE"),
        (
            vec![
                "--policy",
                "moving=models/moving.onnx",
                "--vehicle",
                "f0/usv",
            ],
            "runs on the UUVs",
        ),
        (
            vec![
                "--policy",
                "moving=models/moving.onnx",
                "--vehicle",
                "f3/uuv1",
            ],
            "no vehicle f3/uuv1",
        ),
        (
            vec!["--policy", "estimating=models/moving.onnx"],
            "models/moving.onnx",
        ),
    ] {
        let o = hhma(&[&["replay", f][..], &args].concat());
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(expect), "{args:?}: {err}");
    }
}

/// A policy file that changed since the recording is named with both
/// fingerprints, not silently compared.
#[test]
fn a_policy_file_changed_since_the_recording_is_refused() {
    let dir = scratch("changed");
    let moving = dir.join("moving.onnx");
    std::fs::copy("models/moving.onnx", &moving).unwrap();
    let file = dir.join("ep.mcap");
    record(&file, 2, &["--moving-policy", moving.to_str().unwrap()]);
    let o = hhma(&["replay", file.to_str().unwrap(), "--check"]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::copy("models/paper/moving.onnx", &moving).unwrap();
    let o = hhma(&["replay", file.to_str().unwrap(), "--check"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!("ran the moving policy {}", moving.display()))
            && err.contains("the file there now has"),
        "{err}"
    );
}

/// Writes an MCAP file with one message and, when given, an `hhma`
/// metadata record.
fn foreign(file: &Path, metadata: Option<&[(&str, &str)]>) {
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(file).unwrap(),
    ))
    .unwrap();
    if let Some(m) = metadata {
        let metadata: BTreeMap<String, String> = m
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        w.write_metadata(&mcap::records::Metadata {
            name: "hhma".into(),
            metadata,
        })
        .unwrap();
    }
    let ch = w
        .add_channel(0, "/chatter", "json", &BTreeMap::new())
        .unwrap();
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 1,
            log_time: 0,
            publish_time: 0,
        },
        b"{}",
    )
    .unwrap();
    w.finish().unwrap();
}

#[test]
fn unreplayable_files_get_one_line_naming_the_file_and_what_was_expected() {
    let dir = scratch("bad");
    let good = dir.join("good.mcap");
    record(&good, 4, &[]);
    let bytes = std::fs::read(&good).unwrap();
    let text = dir.join("notes.mcap");
    std::fs::write(&text, "not a recording\n").unwrap();
    let (plain, future, old_wire) = (
        dir.join("plain.mcap"),
        dir.join("future.mcap"),
        dir.join("wire.mcap"),
    );
    foreign(&plain, None);
    foreign(&future, Some(&[("format", "9")]));
    foreign(&old_wire, Some(&[("format", "2"), ("wire", "1")]));
    let missing = dir.join("missing.mcap");
    for (file, expect) in [
        (&text, "is not an MCAP file".to_string()),
        (
            &plain,
            "is an MCAP file but not an hhma recording".to_string(),
        ),
        (
            &future,
            "is hhma recording format 9; this build reads format 2".to_string(),
        ),
        (
            &old_wire,
            "was recorded with wire version 1; this build speaks wire version".to_string(),
        ),
        (&missing, "cannot read the recording".to_string()),
    ] {
        let o = hhma(&["replay", file.to_str().unwrap(), "--check"]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{}: {err}", file.display());
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(
            err.contains(&file.display().to_string()) && err.contains(&expect),
            "{expect}: {err}"
        );
    }
    // Cut mid-chunk, as a killed sim leaves it: what is whole still reads,
    // and --check says there is no summary to check against.
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let o = hhma(&["replay", cut.to_str().unwrap(), "--check"]);
    let (out, err) = (stdout(&o), stderr(&o));
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(out.contains("cut short") && wire_count(&out) > 100, "{out}");
    assert!(err.contains("has no episode summary"), "{err}");
    // Another scenario than the one recorded: both fingerprints named.
    let o = hhma(&[
        "replay",
        good.to_str().unwrap(),
        "--check",
        "--config",
        "configs/two-formations.toml",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("was recorded with scenario")
            && err.contains("configs/two-formations.toml is scenario"),
        "{err}"
    );
}

/// Re-published as fast as Zenoh takes it, a recording reaches `hhma record`
/// whole, and the recorder stops when the replay ends.
#[test]
fn republishing_hands_an_outside_recorder_every_wire_message() {
    let dir = scratch("publish");
    let file = dir.join("ep.mcap");
    record(&file, 5, &[]);
    let ep = free_endpoint();
    let bin = env!("CARGO_BIN_EXE_hhma");
    let mut replay = spawn(
        bin,
        &[
            "replay",
            file.to_str().unwrap(),
            "--listen",
            &ep,
            "--speed",
            "0",
        ],
    );
    let first = replay.lines.recv_timeout(Duration::from_secs(60)).unwrap();
    let again = dir.join("again.mcap");
    let mut rec = spawn(
        bin,
        &[
            "record",
            "--connect",
            &ep,
            "--run",
            "in-process",
            "--out",
            again.to_str().unwrap(),
        ],
    );
    for node in [&mut replay, &mut rec] {
        let status = wait(&mut node.child, Duration::from_secs(60));
        assert!(status.success(), "{status}");
    }
    // Heard from outside it holds only the wire: nothing to check against.
    let o = hhma(&["replay", again.to_str().unwrap(), "--check"]);
    let heard = stdout(&o);
    assert_eq!(wire_count(&heard), wire_count(&first), "{first}\n{heard}");
    assert!(
        stderr(&o).contains("recorded from outside"),
        "{}",
        stderr(&o)
    );
}

/// A replay into a run whose sim is live (here: another replay holding its
/// token) is refused with one line naming the run, before it publishes.
#[test]
fn republishing_into_a_live_run_is_refused() {
    let dir = scratch("live-run");
    let file = dir.join("ep.mcap");
    record(&file, 6, &[]);
    let ep = free_endpoint();
    let bin = env!("CARGO_BIN_EXE_hhma");
    // Nobody subscribes: this one holds the run's token for its 30 s wait.
    let mut first = spawn(bin, &["replay", file.to_str().unwrap(), "--listen", &ep]);
    first.lines.recv_timeout(Duration::from_secs(60)).unwrap();
    let o = hhma(&[
        "replay",
        file.to_str().unwrap(),
        "--listen",
        &free_endpoint(),
        "--connect",
        &ep,
    ]);
    first.child.kill().unwrap();
    first.child.wait().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("run in-process is live") && err.contains("--run"),
        "{err}"
    );
    assert!(!stdout(&o).contains("published"), "{}", stdout(&o));
}

/// `hhma eval --record DIR` writes one replayable file per episode, each of
/// its planner's scenario under the protocol (the paper's here).
#[test]
fn eval_records_one_replayable_file_per_episode() {
    let dir = scratch("eval");
    let (rec, out) = (dir.join("rec"), dir.join("out"));
    let o = hhma(&[
        "eval",
        "--planner",
        "rl,parallel",
        "--episodes",
        "2",
        "--seed",
        "11",
        "--protocol",
        "paper",
        "--record",
        rec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut files: Vec<String> = std::fs::read_dir(&rec)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(
        files,
        [
            "parallel-11.mcap",
            "parallel-12.mcap",
            "rl-11.mcap",
            "rl-12.mcap"
        ]
    );
    for f in &files {
        let o = hhma(&["replay", rec.join(f).to_str().unwrap(), "--check"]);
        assert!(
            stdout(&o).contains("check: same episode"),
            "{f}: {}{}",
            stdout(&o),
            stderr(&o)
        );
    }
}
