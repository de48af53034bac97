//! Fixtures shared by the policy integration tests: exported random-weight
//! models (never shipped) and float32 files for other processes.
#![allow(dead_code)] // each test binary uses its own subset

use std::path::{Path, PathBuf};
use std::process::Command;

use hhma_agents::policy::pb::ModelProto;
use hhma_agents::policy::{export_onnx, Backend, MlpPolicy, Role};
use prost::Message;

/// The repository root, where tests/python and .venv are.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("agents/ sits in the repository")
        .to_path_buf()
}

/// Hidden widths of the fixture policies: the trainer's default size.
pub const HIDDEN: [usize; 2] = [64, 64];

/// A random fixture policy for `role`, written to `dir/<role>.onnx`.
pub fn exported(dir: &Path, role: Role, seed: u64) -> (MlpPolicy, PathBuf) {
    let policy = MlpPolicy::random(role, &HIDDEN, seed);
    let path = dir.join(format!("{role}.onnx"));
    export_onnx(
        &policy,
        &path,
        &[("hhma.fixture".into(), "random weights, tests only".into())],
    )
    .unwrap();
    (policy, path)
}

/// Rewrites the model proto of `path` in place, to make a broken fixture.
pub fn edit_model(path: &Path, edit: impl FnOnce(&mut ModelProto)) {
    let mut model = ModelProto::decode(std::fs::read(path).unwrap().as_slice()).unwrap();
    edit(&mut model);
    std::fs::write(path, model.encode_to_vec()).unwrap();
}

/// Sets (or with `None` removes) one `metadata_props` entry.
pub fn set_metadata(model: &mut ModelProto, key: &str, value: Option<&str>) {
    model.metadata_props.retain(|e| e.key != key);
    if let Some(value) = value {
        model
            .metadata_props
            .push(hhma_agents::policy::pb::StringStringEntryProto {
                key: key.into(),
                value: value.into(),
            });
    }
}

/// Runs the ignored test `worker` of this test binary in a child process
/// with `backend` and `dir` in the environment variables `backend_var` and
/// `dir_var` (`ort` fixes its backend once per process, so each engine gets
/// a process); panics with its output if it fails.
pub fn run_worker(worker: &str, backend: Backend, backend_var: &str, dir_var: &str, dir: &Path) {
    let out = Command::new(std::env::current_exe().unwrap())
        .args([worker, "--exact", "--ignored", "--nocapture"])
        .env(backend_var, backend.to_string())
        .env(dir_var, dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{backend} worker failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

pub fn write_f32(path: &Path, values: &[f32]) {
    std::fs::write(
        path,
        values
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect::<Vec<u8>>(),
    )
    .unwrap();
}

pub fn read_f32(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// Largest difference between two action batches as a fraction of each
/// component's action range: the squashed output is `low + (tanh + 1)·range/2`,
/// so a float32 tanh difference is scaled by up to 100 m, and "within 1e-5"
/// means within 1e-5 of full scale.
pub fn max_rel_diff(role: Role, a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "batches of different sizes");
    let ranges: Vec<f32> = role
        .action_low()
        .iter()
        .zip(role.action_high())
        .map(|(l, h)| h - l)
        .collect();
    a.iter()
        .zip(b)
        .zip(ranges.iter().cycle())
        .map(|((x, y), range)| (x - y).abs() / range)
        .fold(0.0, f32::max)
}
