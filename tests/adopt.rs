//! `hhma policy adopt` as a user runs it on a network exported the way
//! PyTorch does (tests/python/torch_like.py: names `input`/`output`, batch 1,
//! opset 18, IR 10, normalised actions, weights in `.onnx.data`): the adopted
//! file passes `hhma inspect` and drives `hhma eval` and `hhma run` over Zenoh;
//! what does not fit is refused with one line and exit code 2. That the
//! adopted actions are the raw network's, unscaled, is agents/tests/policy_adopt.rs.
//!
//! Skipped, with the reason printed, only where no Python exists; a Python
//! without the pinned packages is a failure pointing at scripts/setup-python.sh.

mod common;
#[path = "python/interpreter.rs"]
mod interpreter;

use common::nodes::last_json;
use common::{hhma, scratch};
use std::path::{Path, PathBuf};
use std::process::Output;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// `dir/NAME.onnx` made by torch_like.py for `OBS_DIM → ACT_DIM` with `flags`;
/// `None` (the test skips) without a Python.
fn torch_like(dir: &Path, name: &str, dims: (usize, usize), flags: &[&str]) -> Option<PathBuf> {
    let Some(python) = interpreter::python(root()) else {
        println!("SKIPPED: no Python interpreter (.venv/bin/python or python3) to run tests/python/torch_like.py");
        return None;
    };
    let path = dir.join(format!("{name}.onnx"));
    let (obs, act) = (dims.0.to_string(), dims.1.to_string());
    let args = [&["make", path.to_str().unwrap(), &obs, &act][..], flags].concat();
    interpreter::run_script(&python, root(), "torch_like.py", &args);
    Some(path)
}

fn stdout(out: &Output) -> String {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn a_pytorch_export_is_adopted_inspected_evaluated_and_run_over_zenoh() {
    let d = scratch("adopt");
    let Some(raw) = torch_like(&d, "actor", (9, 5), &["--final-tanh", "--external"]) else {
        return;
    };
    let adopted = d.join("moving.onnx");
    let text = stdout(&hhma(&[
        "policy",
        "adopt",
        raw.to_str().unwrap(),
        "--role",
        "moving",
        "--out",
        adopted.to_str().unwrap(),
    ]));
    println!("{text}");
    for needle in [
        "input       `input` float32 [1, 9] → `obs` float32 [N, 9]",
        "output      `output` float32 [1, 5] → `action` float32 [N, 5]",
        "actions     normalised: Clip(−1, 1), then low + (a + 1)·(high − low)/2 onto au [-0.4, 0.4]",
        "weights     moved into the file: 3 tensors",
        "role        moving (contract 3)",
        "format      ONNX IR 10, opset ai.onnx 18",
        "hhma.adopted_from = actor.onnx (from pytorch 2.5.0; normalised actions, clip)",
        "64 rows on onnxruntime: 0 outside the action bounds",
    ] {
        assert!(text.contains(needle), "missing {needle:?}");
    }
    // One self-contained file: it runs without the data file beside the original.
    std::fs::remove_file(d.join("actor.onnx.data")).unwrap();
    let policy = adopted.to_str().unwrap();
    stdout(&hhma(&["inspect", policy]));

    let eval = d.join("eval");
    let v = last_json(&hhma(&[
        "eval",
        "--planner",
        "rl",
        "--moving-policy",
        policy,
        "--episodes",
        "3",
        "--max-time",
        "60",
        "--json",
        "--out",
        eval.to_str().unwrap(),
    ]));
    assert_eq!(v["planners"][0]["planner"], "rl");
    assert_eq!(v["planners"][0]["episodes"], 3);

    let run = d.join("run");
    let v = last_json(&hhma(&[
        "run",
        "--planner",
        "rl",
        "--moving-policy",
        policy,
        "--episodes",
        "1",
        "--max-time",
        "60",
        "--json",
        "--out",
        run.to_str().unwrap(),
    ]));
    assert_eq!(v["transport"], "zenoh");
    assert_eq!(v["episodes"].as_array().unwrap().len(), 1);
}

#[test]
fn adopt_refuses_what_does_not_fit_with_one_line() {
    let d = scratch("adopt-refusals");
    let Some(wide) = torch_like(&d, "wide", (12, 5), &[]) else {
        return;
    };
    let two = torch_like(&d, "two", (9, 5), &["--outputs", "2"]).unwrap();
    let int = torch_like(&d, "int", (9, 5), &["--int-input"]).unwrap();
    let external = torch_like(&d, "external", (9, 5), &["--external"]).unwrap();
    let data = d.join("external.onnx.data");
    std::fs::remove_file(&data).unwrap();
    let out = d.join("out.onnx");
    let cases = [
        (
            &wide,
            "input has 12 features, a moving policy takes 9 (theta, u, v, w, q, r, ahead, left, up)".to_string(),
        ),
        (
            &two,
            "2 outputs (output, value_1); adopt needs exactly one (the action)".to_string(),
        ),
        (
            &int,
            "input `input` is INT64; a policy's observations are float32".to_string(),
        ),
        (
            &external,
            format!(
                "tensor `mlp_extractor.policy_net.0.weight` is stored in {}, which does not exist; copy that file beside",
                data.display()
            ),
        ),
    ];
    for (file, reason) in cases {
        let res = hhma(&[
            "policy",
            "adopt",
            file.to_str().unwrap(),
            "--role",
            "moving",
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&res.stderr);
        assert_eq!(res.status.code(), Some(2), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
        let expected = format!("error: {}: {reason}", file.display());
        assert!(
            err.starts_with(&expected),
            "expected {expected:?}, got {err}"
        );
        assert!(!out.exists(), "nothing written for {}", file.display());
    }
}

/// An SB3 PPO actor exported as it comes has no clip (SB3 clips in
/// `predict()`): adopted as physical, its raw means would be replaced by the
/// brake on almost every tick, so adopt refuses it, naming the fix; with that
/// fix (`--squash clip`) every probe action is inside the bounds.
#[test]
fn physical_actions_mostly_outside_the_bounds_are_refused_until_clipped() {
    let d = scratch("adopt-physical");
    let Some(raw) = torch_like(&d, "unclipped", (9, 5), &[]) else {
        return;
    };
    let out = d.join("moving.onnx");
    let adopt = |extra: &[&str]| {
        let args = [
            &["policy", "adopt", raw.to_str().unwrap(), "--role", "moving"][..],
            &["--action-scale", "physical", "--out", out.to_str().unwrap()],
            extra,
        ]
        .concat();
        hhma(&args)
    };
    let res = adopt(&[]);
    let err = String::from_utf8_lossy(&res.stderr);
    assert_eq!(res.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    for needle in [
        "probe actions fall outside the moving policy's bounds (first: moving action component",
        "replaced by the brake",
        "not kept",
        "adopt with --squash clip",
        "--action-scale normalised",
    ] {
        assert!(err.contains(needle), "missing {needle:?} in {err}");
    }
    assert!(!out.exists(), "the refused file is not left behind");

    let text = stdout(&adopt(&["--squash", "clip"]));
    for needle in [
        "actions     physical, clipped onto au [-0.4, 0.4]",
        "hhma.adopted_from = unclipped.onnx (from pytorch 2.5.0; physical actions, clip)",
        "64 rows on onnxruntime: 0 outside the action bounds",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in {text}");
    }
}
