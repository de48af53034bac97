//! The Python package against its ecosystems and against the Rust code: the
//! extension module this test build compiled (`lib_hhma.so`, beside this test
//! binary) is loaded with `python/hhma/` into the project's `.venv`.
//! - Moving: gymnasium's own conformance checker (`check_env`), and the
//!   observations compared bit for bit with the ones the trainer's rollout
//!   environments produce for the same seed and actions.
//! - Search: PettingZoo's own `api_test` and `parallel_api_test`, and the
//!   episode the shipped policies play through it (on Python's onnxruntime)
//!   compared digest for digest with `run_episode`'s.

use hhma_agents::mission::{run_episode, EpisodeSpec};
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::{PolicyFiles, Role};
use hhma_sim::config::Scenario;
use hhma_train::moving::{MovingTrainConfig, Preset};
use hhma_train::ppo::Env;
use std::path::{Path, PathBuf};
use std::process::Command;

const ENVS: usize = 4;
const STEPS: usize = 600;
const SEED: u64 = 21;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `python/hhma/` plus the freshly built extension module as `hhma/_hhma.abi3.so`
/// in a scratch directory (one per test): what `pip install ./python` would
/// put on the path.
fn package(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hhma-py-{}-{test}", std::process::id()));
    let pkg = dir.join("hhma");
    std::fs::create_dir_all(&pkg).unwrap();
    for entry in std::fs::read_dir(repo().join("python/hhma")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "py") {
            std::fs::copy(&path, pkg.join(path.file_name().unwrap())).unwrap();
        }
    }
    let so = std::env::current_exe()
        .unwrap()
        .parent()
        .unwrap()
        .join("lib_hhma.so");
    assert!(
        so.is_file(),
        "{} missing: cargo builds it with this test",
        so.display()
    );
    std::fs::copy(&so, pkg.join("_hhma.abi3.so")).unwrap();
    dir
}

/// The action every env takes at step `t`: inside the bounds, varied, with
/// one NaN and one far-out-of-bounds action that the guard must replace.
fn action(e: usize, t: usize) -> [f32; 5] {
    let (low, high) = (Role::Moving.action_low(), Role::Moving.action_high());
    std::array::from_fn(|k| {
        if t == 7 && e == 1 {
            return f32::NAN;
        }
        if t == 9 && e == 2 {
            return 1e6;
        }
        let phase = ((e * 31 + t * 7 + k * 13) % 97) as f32 / 96.0;
        low[k] + (high[k] - low[k]) * phase
    })
}

/// The trainer's rollout: `train_env(e)` of `SEED`, stepped with the same
/// guard the Python env applies, reset when an episode ends.
fn trainer_observations() -> Vec<Vec<f32>> {
    let mut cfg = MovingTrainConfig::preset(Preset::Default);
    cfg.seed = SEED;
    let mut envs: Vec<_> = (0..ENVS).map(|e| cfg.train_env(e)).collect();
    let mut rows = Vec::new();
    let mut obs = vec![0f32; Role::Moving.obs_dim()];
    for t in 0..STEPS {
        for (e, env) in envs.iter_mut().enumerate() {
            let (tr, _) = env.step_checked(&action(e, t));
            if tr.terminal || tr.truncated {
                env.reset();
            }
            env.observe(&mut obs);
            rows.push(obs.clone());
        }
    }
    rows
}

/// Runs `python/tests/SCRIPT` from the repository root on `reference` with
/// the package of [`package`] on the path; it must print "all checks passed".
fn check(script: &str, reference: serde_json::Value) {
    let python = repo().join(".venv/bin/python");
    assert!(
        python.is_file(),
        "{} missing: run scripts/setup-python.sh",
        python.display()
    );
    let dir = package(script);
    let file = dir.join("reference.json");
    std::fs::write(&file, reference.to_string()).unwrap();
    let out = Command::new(&python)
        .arg(repo().join("python/tests").join(script))
        .arg(&file)
        .current_dir(repo())
        .env("PYTHONPATH", &dir)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    assert!(text.contains("all checks passed"), "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_moving_envs_pass_gymnasium_and_match_the_trainer() {
    let actions: Vec<Vec<f32>> = (0..STEPS)
        .flat_map(|t| (0..ENVS).map(move |e| action(e, t).to_vec()))
        .collect();
    check(
        "check_moving.py",
        serde_json::json!({
            "seed": SEED,
            "envs": ENVS,
            "steps": STEPS,
            "actions": actions,
            "observations": trainer_observations(),
        }),
    );
}

#[test]
fn the_search_env_passes_pettingzoo_and_plays_run_episodes_episode() {
    const MAX_TIME: f64 = 300.0;
    let case = |config: &str, seeds: std::ops::Range<u64>| {
        let mut sc = Scenario::from_file(&repo().join(config)).unwrap();
        sc.mission.max_time = MAX_TIME;
        let digests: Vec<String> = seeds
            .clone()
            .map(|seed| {
                run_episode(&EpisodeSpec {
                    scenario: &sc,
                    planner: PlannerKind::Rl,
                    policies: &PolicyFiles::in_dir(repo().join("models")),
                    seed,
                    record: false,
                })
                .unwrap()
                .digest
            })
            .collect();
        serde_json::json!({
            "config": config,
            "formations": sc.formations.len(),
            "seeds": seeds.collect::<Vec<_>>(),
            "digests": digests,
        })
    };
    // The error names the directory a relative path was resolved against:
    // the Python check runs from the repository's root, this test from
    // python/, so the reference names the root as the check will.
    let here = std::env::current_dir().unwrap().display().to_string();
    let root = repo().canonicalize().unwrap().display().to_string();
    let missing = Scenario::from_file(Path::new("configs/nope.toml"))
        .unwrap_err()
        .to_string()
        .replace(&here, &root);
    check(
        "check_search.py",
        serde_json::json!({
            "max_time": MAX_TIME,
            "cases": [case("configs/paper.toml", 1..7), case("configs/two-formations.toml", 1..2)],
            "missing_config_error": missing,
        }),
    );
}
