//! A real third-party client: Python's `onnxruntime` runs our exported files
//! and `onnx.checker` accepts them (tests/python/ort_check.py).
//!
//! Skipped, with the reason printed, only where no Python exists; a Python
//! without the pinned packages is a failure pointing at scripts/setup-python.sh.

#[path = "../../tests/python/interpreter.rs"]
mod interpreter;
mod policy_support;

use hhma_agents::policy::{Backend, Policy, Role};
use policy_support::{exported, max_rel_diff, read_f32, repo_root, write_f32};

#[test]
fn python_onnxruntime_and_checker_agree_with_our_export_and_runtime() {
    let Some(python) = interpreter::python(&repo_root()) else {
        println!("SKIPPED: no Python interpreter (.venv/bin/python or python3) to run tests/python/ort_check.py");
        return;
    };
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
        let stdout = interpreter::run_script(
            &python,
            &repo_root(),
            "ort_check.py",
            &[
                path.as_os_str(),
                obs_path.as_os_str(),
                act_path.as_os_str(),
                role.obs_dim().to_string().as_ref(),
            ],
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
