//! ONNX Runtime and tract give the same actions, and both match the Rust
//! reference `MlpPolicy::forward` (docs/architecture.md#inference-backends).
//!
//! `ort` fixes its backend once per process, so the test runs itself twice
//! as a worker process per backend and compares what the workers wrote.
//! Built with the `tract` feature only (the README's test command has it).
#![cfg(feature = "tract")]

mod policy_support;

use std::path::Path;

use hhma_agents::policy::{Backend, Policy, Role};
use policy_support::{exported, max_rel_diff, read_f32, run_worker, write_f32};

const ROWS: usize = 1000;
const WORKER_BACKEND: &str = "HHMA_POLICY_TEST_BACKEND";
const WORKER_DIR: &str = "HHMA_POLICY_TEST_DIR";

#[test]
fn backends_agree_with_each_other_and_the_reference_on_1000_observations() {
    let dir = tempfile::tempdir().unwrap();
    let policies: Vec<_> = Role::ALL
        .into_iter()
        .map(|role| {
            let (policy, _) = exported(dir.path(), role, 2024);
            let obs = policy.sample_observations(ROWS, 99);
            write_f32(&dir.path().join(format!("{role}.obs")), &obs);
            (policy, obs)
        })
        .collect();
    for backend in [Backend::OnnxRuntime, Backend::Tract] {
        run_worker(
            "backend_worker",
            backend,
            WORKER_BACKEND,
            WORKER_DIR,
            dir.path(),
        );
    }
    for (policy, obs) in &policies {
        let role = policy.role;
        let reference = policy.forward(obs);
        let actions =
            |backend: Backend| read_f32(&dir.path().join(format!("{role}.{backend}.act")));
        let (ort, tract) = (actions(Backend::OnnxRuntime), actions(Backend::Tract));
        let (ort_tract, ort_ref, tract_ref) = (
            max_rel_diff(role, &ort, &tract),
            max_rel_diff(role, &ort, &reference),
            max_rel_diff(role, &tract, &reference),
        );
        println!("{role}: max |ort - tract| = {ort_tract:e}, |ort - ref| = {ort_ref:e}, |tract - ref| = {tract_ref:e}");
        assert!(
            ort_tract <= 1e-5,
            "{role}: onnxruntime vs tract differ by {ort_tract}"
        );
        assert!(
            ort_ref <= 1e-5,
            "{role}: onnxruntime vs forward differ by {ort_ref}"
        );
        assert!(
            tract_ref <= 1e-5,
            "{role}: tract vs forward differ by {tract_ref}"
        );
    }
}

/// Runs in a child process started by the test above: loads every role on
/// the backend named by the environment and writes its actions.
#[test]
#[ignore = "worker process of backends_agree_with_each_other_and_the_reference_on_1000_observations"]
fn backend_worker() {
    let backend: Backend = std::env::var(WORKER_BACKEND)
        .unwrap_or_else(|_| panic!("{WORKER_BACKEND} unset: run this through the test above"))
        .parse()
        .unwrap();
    let dir = std::env::var_os(WORKER_DIR).expect("worker directory");
    let dir = Path::new(&dir);
    for role in Role::ALL {
        let mut policy = Policy::load(dir.join(format!("{role}.onnx")), role, backend).unwrap();
        assert_eq!(policy.backend(), backend);
        let obs = read_f32(&dir.join(format!("{role}.obs")));
        let actions = policy.run(&obs, obs.len() / role.obs_dim()).unwrap();
        write_f32(&dir.join(format!("{role}.{backend}.act")), &actions);
    }
}
