//! The `hhma` binary as a user runs it: bad input gives exit code 2 and one line
//! naming the file/key/value; evaluation is deterministic across runs and threads.

mod common;

use common::nodes::last_json;
use common::{hhma, scratch};
use std::path::Path;
use std::process::Output;

fn assert_ok(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn assert_usage_error(out: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "one line expected: {err}"
    );
    for n in needles {
        assert!(err.contains(n), "'{n}' missing from: {err}");
    }
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

#[test]
fn unknown_config_key_is_a_usage_error() {
    let d = scratch("unknown-key");
    let cfg = write(&d, "bad.toml", "[mission]\nmax_tme = 10.0\n");
    let out = hhma(&["eval", "--config", &cfg, "--episodes", "1"]);
    assert_usage_error(&out, &["bad.toml:2", "max_tme"]);
}

#[test]
fn out_of_range_value_is_a_usage_error() {
    let d = scratch("range");
    let cfg = write(&d, "range.toml", "[sonar]\nhalf_azimuth = 9.0\n");
    let out = hhma(&["episode", "--config", &cfg]);
    assert_usage_error(&out, &["range.toml", "sonar.half_azimuth", "9", "(0, 3.14"]);
}

#[test]
fn unknown_planner_is_a_usage_error() {
    let out = hhma(&["eval", "--planner", "parallel,zigzag", "--episodes", "1"]);
    assert_usage_error(&out, &["'zigzag'", "dense-extended-square"]);
}

#[test]
fn missing_config_file_is_a_usage_error() {
    let out = hhma(&["eval", "--config", "configs/nope.toml", "--episodes", "1"]);
    assert_usage_error(&out, &["configs/nope.toml", "cannot read"]);
}

#[test]
fn shipped_configs_load() {
    for cfg in ["configs/paper.toml", "configs/two-formations.toml"] {
        let d = scratch(&cfg.replace('/', "_"));
        let out = hhma(&[
            "episode",
            "--config",
            cfg,
            "--planner",
            "oracle",
            "--seed",
            "3",
            "--out",
            d.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{cfg}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(d.join("trajectory.png").metadata().unwrap().len() > 10_000);
    }
}

#[test]
fn eval_json_is_identical_across_runs_and_thread_counts() {
    let mut docs = Vec::new();
    for (run, threads) in [("a", "2"), ("b", "2"), ("c", "1")] {
        let d = scratch(&format!("det-{run}"));
        let out = hhma(&[
            "eval",
            "--planner",
            "parallel,oracle",
            "--episodes",
            "12",
            "--seed",
            "40",
            "--max-time",
            "600",
            "--threads",
            threads,
            "--json",
            "--out",
            d.to_str().unwrap(),
        ]);
        assert_ok(&out);
        let json = std::fs::read(d.join("eval.json")).unwrap();
        let last = String::from_utf8_lossy(&out.stdout)
            .lines()
            .last()
            .unwrap()
            .to_string();
        assert_eq!(
            last.as_bytes(),
            json.trim_ascii_end(),
            "--json prints eval.json as the last line"
        );
        docs.push((json, std::fs::read(d.join("eval.csv")).unwrap()));
    }
    assert_eq!(docs[0], docs[1], "two runs");
    assert_eq!(docs[0], docs[2], "1 vs 2 threads");
    let v: serde_json::Value = serde_json::from_slice(&docs[0].0).unwrap();
    let oracle = &v["planners"][1];
    assert_eq!(oracle["planner"], "oracle");
    assert_eq!(oracle["success_rate"], 1.0);
}

#[test]
fn sweep_rejects_unknown_keys_and_values_of_the_wrong_type() {
    let out = hhma(&[
        "sweep",
        "--param",
        "links.acoustic.los",
        "--values",
        "0.1",
        "--episodes",
        "1",
    ]);
    assert_usage_error(&out, &["links.acoustic.los", "no such key"]);
    let out = hhma(&[
        "sweep",
        "--param",
        "mission.motion",
        "--values",
        "1",
        "--episodes",
        "1",
    ]);
    assert_usage_error(&out, &["mission.motion", "takes a string such as", "not 1"]);
    let out = hhma(&[
        "sweep",
        "--param",
        "mission.max_time",
        "--values",
        "100,fast",
        "--episodes",
        "1",
    ]);
    assert_usage_error(&out, &["mission.max_time", "takes a number, not \"fast\""]);
}

#[test]
fn sweep_pairs_each_param_with_its_own_values() {
    let out = hhma(&[
        "sweep",
        "--param",
        "links.acoustic.loss",
        "--values",
        "0,0.5",
        "--param",
        "mission.motion",
        "--episodes",
        "1",
    ]);
    assert_usage_error(&out, &["got 2 --param and 1 --values"]);
    let three: Vec<&str> = ["links.acoustic.loss", "usv.d_max", "sonar.range"]
        .into_iter()
        .flat_map(|k| ["--param", k, "--values", "1"])
        .collect();
    let out = hhma(&[&["sweep"][..], &three[..]].concat());
    assert_usage_error(&out, &["one or two --param", "got 3"]);
}

/// `hhma sweep` of `params` (key, comma-separated values) into `d`.
fn sweep(
    d: &Path,
    params: &[(&str, &str)],
    planner: &str,
    episodes: &str,
    max_time: &str,
) -> Output {
    let mut args = vec!["sweep"];
    for (key, values) in params {
        args.extend(["--param", key, "--values", values]);
    }
    args.extend([
        "--planner",
        planner,
        "--episodes",
        episodes,
        "--max-time",
        max_time,
        "--out",
        d.to_str().unwrap(),
    ]);
    hhma(&args)
}

#[test]
fn sweep_writes_csv_and_png() {
    let d = scratch("sweep");
    let out = sweep(
        &d,
        &[("links.acoustic.loss", "0,0.5")],
        "oracle",
        "4",
        "400",
    );
    assert_ok(&out);
    let csv = std::fs::read_to_string(d.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(d.join("sweep.png").metadata().unwrap().len() > 10_000);
}

fn assert_png(file: &Path) {
    let bytes = std::fs::read(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
        "{}",
        file.display()
    );
    assert!(
        bytes.len() > 10_000,
        "{}: {} bytes",
        file.display(),
        bytes.len()
    );
}

/// A string-valued key sweeps as well as a number; one key plots its values
/// as categories.
#[test]
fn sweep_over_a_string_key_plots_its_values_as_categories() {
    let d = scratch("sweep-motion");
    let out = sweep(
        &d,
        &[("mission.motion", "ideal,kinematic")],
        "oracle",
        "2",
        "200",
    );
    assert_ok(&out);
    let csv = std::fs::read_to_string(d.join("sweep.csv")).unwrap();
    let keys: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(keys, ["ideal", "kinematic"], "{csv}");
    assert_png(&d.join("sweep.png"));
}

/// Two keys: a CSV row per (A, B, planner), A outermost, and one heatmap per planner.
#[test]
fn two_key_sweep_writes_every_cell_and_a_heatmap_per_planner() {
    let d = scratch("sweep-2d");
    let out = sweep(
        &d,
        &[
            ("links.acoustic.loss", "0,0.5"),
            ("mission.motion", "ideal,kinematic"),
        ],
        "oracle,parallel",
        "2",
        "200",
    );
    assert_ok(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("links.acoustic.loss = 0.5, mission.motion = ideal (3/4)"),
        "{err}"
    );
    let csv = std::fs::read_to_string(d.join("sweep.csv")).unwrap();
    let mut lines = csv.lines();
    assert!(
        lines
            .next()
            .unwrap()
            .starts_with("links.acoustic.loss,mission.motion,planner,episodes,success_rate,"),
        "{csv}"
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    for planner in ["oracle", "parallel"] {
        let cells: Vec<(&str, &str)> = rows
            .iter()
            .filter(|r| r[2] == planner)
            .map(|r| (r[0], r[1]))
            .collect();
        assert_eq!(
            cells,
            [
                ("0", "ideal"),
                ("0", "kinematic"),
                ("0.5", "ideal"),
                ("0.5", "kinematic")
            ],
            "{planner}: {csv}"
        );
        assert!(rows.iter().filter(|r| r[2] == planner).all(|r| r[3] == "2"));
        assert_png(&d.join(format!("sweep-{planner}.png")));
    }
    assert_eq!(rows.len(), 8, "{csv}");
    assert!(!d.join("sweep.png").exists(), "two keys plot heatmaps only");
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(
        table.starts_with("| links.acoustic.loss | mission.motion | planner |"),
        "{table}"
    );
}

#[test]
fn inspect_refuses_a_file_that_is_not_a_policy() {
    let d = scratch("inspect");
    let f = write(&d, "junk.onnx", "not a model");
    let out = hhma(&["inspect", &f]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("junk.onnx"));
}

/// Random-weight policies for the three slots: test fixtures, never shipped.
fn fixture_policies(d: &Path) -> [String; 3] {
    use hhma_agents::policy::{export_onnx, MlpPolicy, Role};
    Role::ALL.map(|role| {
        let p = d.join(format!("{role}.onnx"));
        export_onnx(&MlpPolicy::random(role, &[16], 7), &p, &[]).unwrap();
        p.to_string_lossy().into_owned()
    })
}

#[test]
fn eval_runs_the_rl_planner_end_to_end_on_fixture_policies() {
    let d = scratch("rl");
    let [moving, estimating, planning] = fixture_policies(&d);
    let out = hhma(&[
        "eval",
        "--planner",
        "rl",
        "--motion",
        "kinematic",
        "--moving-policy",
        &moving,
        "--estimating-policy",
        &estimating,
        "--planning-policy",
        &planning,
        "--episodes",
        "3",
        "--max-time",
        "60",
        "--json",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert_ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let rl = &v["planners"][0];
    assert_eq!(rl["planner"], "rl");
    assert_eq!(rl["episodes"], 3);
    assert!(rl["frames_sent"].as_u64().unwrap() > 0, "{rl}");
    assert!(stdout.contains("Our Method (`rl`)"), "{stdout}");
}

/// Two formations side by side: formation 0's part of the target region
/// reaches its box's east edge, and seed 33's target lies 10 m from it. In a
/// frame from the box's corner the shipped pair hovered 20 m short of it for
/// 1000 s; with the prior centred in the frame (contract 3) it is found in
/// 96 s.
#[test]
fn the_shipped_pair_finds_a_target_at_a_formations_box_edge() {
    let d = scratch("edge");
    let out = hhma(&[
        "episode",
        "--config",
        "configs/two-formations.toml",
        "--planner",
        "rl",
        "--seed",
        "33",
        "--max-time",
        "300",
        "--json",
        "--out",
        d.to_str().unwrap(),
    ]);
    let v = last_json(&out);
    assert_eq!(v["success"], true, "{v}");
}

/// A search training run of two short iterations (one cloning, one MPRL
/// each way), two environments and a two-episode evaluation.
const SHORT_SEARCH: [&str; 10] = [
    "train",
    "search",
    "--steps",
    "2048",
    "--envs",
    "2",
    "--eval-episodes",
    "2",
    "--clone-steps",
    "1024",
];

#[test]
fn a_policy_in_the_wrong_slot_is_a_usage_error() {
    let d = scratch("slot");
    let [moving, estimating, planning] = fixture_policies(&d);
    let out = hhma(&[
        "eval",
        "--planner",
        "rl",
        "--moving-policy",
        &moving,
        "--estimating-policy",
        &planning,
        "--planning-policy",
        &estimating,
        "--episodes",
        "1",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert_usage_error(&out, &["planning.onnx", "estimating"]);
}

#[test]
fn short_training_runs_write_policies_that_inspect_accepts_and_repeat_bit_for_bit() {
    let d = scratch("train");
    let dir = |name: &str| d.join(name).to_string_lossy().into_owned();
    let moving = [
        "train",
        "moving",
        "--steps",
        "2048",
        "--envs",
        "2",
        "--eval-episodes",
        "5",
    ];
    assert_ok(&hhma(&[&moving[..], &["--out", &dir("m")]].concat()));
    let moving_onnx = d.join("m/moving.onnx");
    for f in ["card.json", "card.md", "curves.csv", "curves.png"] {
        assert!(d.join("m").join(f).is_file(), "{f}");
    }
    assert_ok(&hhma(&["inspect", moving_onnx.to_str().unwrap()]));
    let search = |out: &str| {
        let args = [
            "--links",
            "lossy",
            "--moving-policy",
            moving_onnx.to_str().unwrap(),
            "--out",
            &dir(out),
        ];
        hhma(&[&SHORT_SEARCH[..], &args].concat())
    };
    for out in ["s1", "s2"] {
        assert_ok(&search(out));
    }
    for f in ["estimating.onnx", "planning.onnx"] {
        let a = std::fs::read(d.join("s1").join(f)).unwrap();
        assert_eq!(a, std::fs::read(d.join("s2").join(f)).unwrap(), "{f}");
        assert_ok(&hhma(&["inspect", d.join("s1").join(f).to_str().unwrap()]));
    }
    let card: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("s1/card.json")).unwrap()).unwrap();
    assert_eq!(card["eval"]["episodes"], 2);
    let curves = std::fs::read_to_string(d.join("s1/curves.csv")).unwrap();
    let phases: Vec<&str> = curves
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap())
        .collect();
    assert_eq!(phases, ["clone", "clone", "mprl", "mprl"], "{curves}");
}

/// Cloning the `homing` rules for 64 k ticks (16 iterations) must fit them:
/// the estimating loss falls to a quarter, the planning loss ends below 0.8 of
/// its peak and the cloned pair finds 80 % of 20 targets (measured: ÷ 8.6,
/// 0.68 of the peak, 100 %). The planning loss is on what the learners
/// visit: once they narrow estimates (iteration 3 on) the rules' labels
/// include pursuits far past the estimate, larger than the first iterations'
/// sweep labels, so its first value is not the one to beat.
#[test]
fn cloning_the_homing_rules_fits_them() {
    let d = scratch("clone");
    let out = d.join("run");
    assert_ok(&hhma(&[
        "train",
        "search",
        "--steps",
        "65536",
        "--eval-episodes",
        "20",
        "--out",
        out.to_str().unwrap(),
    ]));
    let curves = std::fs::read_to_string(out.join("curves.csv")).unwrap();
    let header: Vec<&str> = curves.lines().next().unwrap().split(',').collect();
    let column = |name: &str| -> Vec<f64> {
        let k = header.iter().position(|h| *h == name).unwrap();
        curves
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(k).unwrap().parse().unwrap())
            .collect()
    };
    let loss = column("policy_loss_estimating");
    let (first, last) = (loss[0], loss[loss.len() - 1]);
    assert!(
        last < 0.25 * first,
        "estimating cloning loss {first} → {last}"
    );
    let loss = column("policy_loss_planning");
    let (peak, last) = (
        loss.iter().cloned().fold(0.0, f64::max),
        loss[loss.len() - 1],
    );
    assert!(
        last < 0.8 * peak,
        "planning cloning loss peaked at {peak}, ended at {last}"
    );
    let card: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("card.json")).unwrap()).unwrap();
    let rate = card["eval"]["success_rate"].as_f64().unwrap();
    assert!(rate >= 0.8, "success {rate} after cloning");
}

/// `--train-config` overlays the preset key by key (what it leaves out keeps
/// the preset's value, the card records what was in force) and refuses an
/// unknown key with the file's name.
#[test]
fn a_training_config_file_sets_single_keys_and_refuses_unknown_ones() {
    let d = scratch("train-config");
    let file = d.join("moving.toml");
    std::fs::write(&file, "seed = 4\n[env]\nepisode_cap = 50\n").unwrap();
    let out = d.join("run");
    assert_ok(&hhma(&[
        "train",
        "moving",
        "--train-config",
        file.to_str().unwrap(),
        "--steps",
        "1024",
        "--envs",
        "2",
        "--eval-episodes",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]));
    let card: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("card.json")).unwrap()).unwrap();
    assert_eq!(card["config"]["seed"], 4);
    assert_eq!(card["config"]["env"]["episode_cap"], 50);
    assert_eq!(
        card["config"]["env"]["terminal_distance"], 1.0,
        "kept from the preset"
    );
    let bad = d.join("bad.toml");
    std::fs::write(&bad, "[rewards]\nfound_bonus = 1.0\nsurprise = 2.0\n").unwrap();
    let out = hhma(&[
        "train",
        "search",
        "--train-config",
        bad.to_str().unwrap(),
        "--out",
        d.join("never").to_str().unwrap(),
    ]);
    assert_usage_error(&out, &["bad.toml", "surprise"]);
}

#[test]
fn training_with_an_unknown_link_preset_is_a_usage_error() {
    let d = scratch("links");
    let out = hhma(&[
        "train",
        "search",
        "--links",
        "nowhere",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert_usage_error(&out, &["nowhere.toml"]);
}

/// `hhma run` keeps its processes' logs off the terminal: one file each under
/// OUT/logs/, named in one line; the summary stays on stdout.
#[test]
fn run_writes_each_process_log_to_its_own_file() {
    let d = scratch("run-logs");
    let out = hhma(&[
        "run",
        "--planner",
        "parallel",
        "--max-time",
        "20",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert_ok(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    let logs = d.join("logs");
    assert_eq!(err.matches(logs.to_str().unwrap()).count(), 1, "{err}");
    assert!(
        !err.contains("INFO"),
        "a process logged to the terminal: {err}"
    );
    for name in ["sim", "uav", "f0-usv", "f0-uuv1", "f0-uuv2", "f0-uuv3"] {
        assert!(logs.join(format!("{name}.log")).is_file(), "{name}.log");
    }
    assert!(String::from_utf8_lossy(&out.stdout).contains("digest:"));
}

/// Two short search runs on `config` into two directories: the same pair,
/// byte for byte. Returns the first run's directory.
fn short_search_twice(tag: &str, config: &str) -> std::path::PathBuf {
    let d = scratch(tag);
    let run = |out: &str| {
        let out = d.join(out);
        let args = ["--config", config, "--out", out.to_str().unwrap()];
        assert_ok(&hhma(&[&SHORT_SEARCH[..], &args].concat()));
        out
    };
    let (a, b) = (run("a"), run("b"));
    for f in ["estimating.onnx", "planning.onnx"] {
        let bytes = std::fs::read(a.join(f)).unwrap();
        assert_eq!(bytes, std::fs::read(b.join(f)).unwrap(), "{f}");
    }
    a
}

/// MPRL trains on a scenario of several formations (each USV a sample of the
/// same two policies, each formation cloning its own homing rules),
/// deterministically like one.
#[test]
fn search_training_takes_every_formation_of_a_scenario() {
    let a = short_search_twice("train-two", "configs/two-formations.toml");
    let card: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("card.json")).unwrap()).unwrap();
    assert_eq!(card["eval"]["episodes"], 2);
}

/// The search trains on targets drifting at speeds drawn up to 1 m/s, with
/// the USV's drift tracker in the loop, deterministically.
#[test]
fn search_training_takes_a_drift_range() {
    short_search_twice("train-drift", "configs/drift-range.toml");
}

/// The `bayes` planner's smoke: 200 kinematic episodes of the paper's
/// scenario (seeds 1–200, a 1000 s limit), at least 99 % found.
#[test]
fn bayes_finds_the_target_in_99_percent_of_200_episodes() {
    let d = scratch("bayes-smoke");
    let out = hhma(&[
        "eval",
        "--planner",
        "bayes",
        "--episodes",
        "200",
        "--max-time",
        "1000",
        "--motion",
        "kinematic",
        "--json",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert_ok(&out);
    let v = last_json(&out);
    let bayes = &v["planners"][0];
    assert_eq!(bayes["planner"], "bayes");
    let rate = bayes["success_rate"].as_f64().unwrap();
    assert!(rate >= 0.99, "bayes found {:.1} %", 100.0 * rate);
}

/// `hhma ARGS` run from `dir` (not the checkout) with no ONNX Runtime to find.
fn hhma_outside_the_checkout(dir: &Path, args: &[&str]) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_hhma"))
        .args(args)
        .current_dir(dir)
        .env_remove("ORT_DYLIB_PATH")
        .env_remove("HHMA_HOME")
        .output()
        .expect("hhma runs")
}

/// `hhma eval --planner rl --episodes 1 EXTRA` from `dir`, outside the checkout.
fn rl_eval_outside_the_checkout(dir: &Path, extra: &[&str]) -> Output {
    let args = [&["eval", "--planner", "rl", "--episodes", "1"][..], extra].concat();
    hhma_outside_the_checkout(dir, &args)
}

#[test]
fn without_onnx_runtime_a_policy_load_names_the_library_search_and_the_fix() {
    let d = scratch("no-ort");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let file = |rel: &str| root.join(rel).to_string_lossy().into_owned();
    let (cfg, moving) = (file("configs/paper.toml"), file("models/moving.onnx"));
    let (estimating, planning) = (file("models/estimating.onnx"), file("models/planning.onnx"));
    let out = d.join("eval");
    let eval = |backend: &str| {
        let pairs = [
            ("--max-time", "5"),
            ("--config", cfg.as_str()),
            ("--moving-policy", moving.as_str()),
            ("--estimating-policy", estimating.as_str()),
            ("--planning-policy", planning.as_str()),
            ("--backend", backend),
            ("--out", out.to_str().unwrap()),
        ];
        let flags: Vec<&str> = pairs.iter().flat_map(|(k, v)| [*k, *v]).collect();
        rl_eval_outside_the_checkout(&d, &flags)
    };
    let search_and_fix = [
        "ORT_DYLIB_PATH is unset",
        "no .venv with the onnxruntime package was found",
        d.to_str().unwrap(),
        "bash scripts/setup-python.sh",
        "--features hhma-agents/tract",
    ];
    assert_usage_error(&eval("onnxruntime"), &search_and_fix);
    // `auto` falls back to tract where it is built (silently: the CLI sets up
    // no log output); where it is not, the cause to fix is ONNX Runtime's,
    // not the missing fallback.
    let auto = eval("auto");
    let err = String::from_utf8_lossy(&auto.stderr).into_owned();
    if err.contains("this build has no tract engine") {
        assert_usage_error(&auto, &search_and_fix);
    } else {
        assert!(
            auto.status.success(),
            "auto did not fall back to tract: {err}"
        );
    }
}

#[test]
fn a_relative_default_path_outside_the_checkout_says_where_it_was_looked_for() {
    let d = scratch("outside");
    let out = hhma_outside_the_checkout(&d, &["eval", "--planner", "parallel", "--episodes", "1"]);
    let cwd = format!("relative to the current directory {}", d.display());
    assert_usage_error(&out, &["configs/paper.toml", &cwd, "checkout's root"]);
    let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/paper.toml");
    let out = rl_eval_outside_the_checkout(&d, &["--config", cfg.to_str().unwrap()]);
    assert_usage_error(&out, &["models/moving.onnx: no such policy file", &cwd]);
}
