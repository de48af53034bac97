//! A real third-party client: Python's `onnxruntime` runs our exported files
//! and `onnx.checker` accepts them (tests/python/ort_check.py).
//!
//! Skipped, with the reason printed, only where no Python exists; a Python
//! without the pinned packages is a failure pointing at scripts/setup-python.sh.

mod policy_support;

use std::path::PathBuf;
use std::process::Command;

use hhma_agents::policy::{Backend, Policy, Role};
use policy_support::{exported, max_rel_diff, read_f32, write_f32};

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// `.venv/bin/python` when set up, else `python3`; `None` if neither runs.
fn python() -> Option<PathBuf> {
    let venv = repo_root().join(".venv/bin/python");
    let candidate = if venv.is_file() {
        venv
    } else {
        PathBuf::from("python3")
    };
    let runs = Command::new(&candidate)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    runs.then_some(candidate)
}

#[test]
fn python_onnxruntime_and_checker_agree_with_our_export_and_runtime() {
    let Some(python) = python() else {
        println!("SKIPPED: no Python interpreter (.venv/bin/python or python3) to run tests/python/ort_check.py");
        return;
    };
    let script = repo_root().join("tests/python/ort_check.py");
    let dir = tempfile::tempdir().unwrap();
    for role in Role::ALL {
        let (reference, path) = exported(dir.path(), role, 5);
        let rows = 256;
        let obs = reference.sample_observations(rows, 8);
        let (obs_path, act_path) = (
            dir.path().join(format!("{role}.obs")),
            dir.path().join(format!("{role}.act")),
        );
        write_f32(&obs_path, &obs);
        let out = Command::new(&python)
            .arg(&script)
            .args([&path, &obs_path, &act_path])
            .arg(role.obs_dim().to_string())
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            out.status.code() != Some(3),
            "{} lacks the pinned packages: run scripts/setup-python.sh\n{stderr}",
            python.display()
        );
        assert!(
            out.status.success(),
            "ort_check.py failed on {role}:\n{stdout}\n{stderr}"
        );
        print!("{role}: {stdout}");
        let python_actions = read_f32(&act_path);
        let ours = Policy::load(&path, role, Backend::Auto)
            .unwrap()
            .run(&obs, rows)
            .unwrap();
        let (vs_ours, vs_ref) = (
            max_rel_diff(role, &python_actions, &ours),
            max_rel_diff(role, &python_actions, &reference.forward(&obs)),
        );
        assert!(
            vs_ours <= 1e-5,
            "{role}: Python onnxruntime vs ours differ by {vs_ours}"
        );
        assert!(
            vs_ref <= 1e-5,
            "{role}: Python onnxruntime vs forward differ by {vs_ref}"
        );
    }
}
