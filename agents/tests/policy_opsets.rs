//! The contract's opsets ([`OPSETS`], 17–21: the exporter's and PyTorch's) run
//! on every engine this build has: the same small policy, written at each
//! opset with the IR version that opset came with, gives the reference's
//! actions on ONNX Runtime and, built with the `tract` feature, on tract.
//!
//! `ort` fixes its backend once per process, so each engine runs in a worker
//! process of this test binary, as in policy_backends.rs.

mod policy_support;

use std::path::Path;

use hhma_agents::policy::contract::OPSETS;
use hhma_agents::policy::{inspect, Backend, Policy, Role};
use policy_support::{edit_model, exported, max_rel_diff, read_f32, run_worker, write_f32};

const ROWS: usize = 100;
const WORKER_BACKEND: &str = "HHMA_OPSET_TEST_BACKEND";
const WORKER_DIR: &str = "HHMA_OPSET_TEST_DIR";

/// The ONNX IR version released with each opset (onnx/docs/Versioning.md).
fn ir_version(opset: i64) -> i64 {
    match opset {
        17 | 18 => 8,
        19 | 20 => 9,
        _ => 10,
    }
}

fn file(dir: &Path, opset: i64) -> std::path::PathBuf {
    dir.join(format!("opset{opset}.onnx"))
}

#[test]
fn every_contract_opset_runs_on_every_built_backend() {
    let dir = tempfile::tempdir().unwrap();
    let role = Role::Moving;
    let (policy, exported_path) = exported(dir.path(), role, 17);
    for opset in OPSETS {
        let path = file(dir.path(), opset);
        std::fs::copy(&exported_path, &path).unwrap();
        edit_model(&path, |m| {
            m.opset_import[0].version = opset;
            m.ir_version = ir_version(opset);
        });
    }
    let obs = policy.sample_observations(ROWS, 3);
    write_f32(&dir.path().join("obs"), &obs);
    let reference = policy.forward(&obs);
    for &backend in Backend::BUILT {
        run_worker(
            "opset_worker",
            backend,
            WORKER_BACKEND,
            WORKER_DIR,
            dir.path(),
        );
        for opset in OPSETS {
            let actions = read_f32(&dir.path().join(format!("opset{opset}.{backend}.act")));
            let diff = max_rel_diff(role, &actions, &reference);
            println!("opset {opset} (IR {}) on {backend}: max |actions - reference| = {diff:e} of the range", ir_version(opset));
            assert!(diff <= 1e-5, "opset {opset} on {backend} differs by {diff}");
        }
    }
}

/// Runs in a child process started by the test above: every opset's file on
/// the backend the environment names, through [`Policy`] and [`inspect`].
#[test]
#[ignore = "worker process of every_contract_opset_runs_on_every_built_backend"]
fn opset_worker() {
    let backend: Backend = std::env::var(WORKER_BACKEND)
        .unwrap_or_else(|_| panic!("{WORKER_BACKEND} unset: run this through the test above"))
        .parse()
        .unwrap();
    let dir = std::env::var_os(WORKER_DIR).expect("worker directory");
    let dir = Path::new(&dir);
    let obs = read_f32(&dir.join("obs"));
    for opset in OPSETS {
        let path = file(dir, opset);
        let mut policy = Policy::load(&path, Role::Moving, backend).unwrap();
        assert_eq!(policy.backend(), backend);
        let actions = policy
            .run(&obs, obs.len() / Role::Moving.obs_dim())
            .unwrap();
        write_f32(&dir.join(format!("opset{opset}.{backend}.act")), &actions);
        let report = inspect(&path).unwrap();
        assert_eq!(report.rows_out_of_bounds, 0, "{report}");
    }
}
