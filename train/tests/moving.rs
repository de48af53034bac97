//! Short moving-policy runs: artifacts, determinism, resume, export fidelity.

use hhma_agents::policy::{Backend, Policy, Role};
use hhma_train::moving::{train, MovingTrainConfig, Preset, ONNX_FILE};
use hhma_train::ppo::{Env, Trainer};
use hhma_train::RunOptions;
use rand::Rng;
use std::path::Path;

/// A run of a few seconds: 4 envs × 32 steps, 2 epochs.
fn tiny(total_steps: u64) -> MovingTrainConfig {
    let mut c = MovingTrainConfig::preset(Preset::Default);
    c.total_steps = total_steps;
    c.ppo.n_envs = 4;
    c.ppo.rollout_len = 32;
    c.ppo.minibatch = 64;
    c.ppo.epochs = 2;
    c.eval_episodes = 5;
    c.env.episode_cap = 50;
    c.checkpoint_every = 1;
    c
}

fn run(
    cfg: &MovingTrainConfig,
    out: &Path,
    resume: Option<&Path>,
) -> hhma_train::moving::TrainReport {
    let opts = RunOptions {
        out_dir: out.into(),
        resume: resume.map(Into::into),
        command: "test".into(),
    };
    let mut seen = 0;
    let rep = train(cfg, &opts, &mut |_| seen += 1).unwrap();
    assert!(seen > 0);
    rep
}

#[test]
fn a_short_run_writes_every_artifact_and_repeats_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let rep = run(&tiny(512), &a, None);
    for f in [
        ONNX_FILE,
        "card.json",
        "card.md",
        "curves.csv",
        "curves.png",
        "checkpoint.json",
    ] {
        assert!(a.join(f).is_file(), "{f} missing");
    }
    assert_eq!(rep.run.steps, 512);
    assert_eq!(rep.eval.episodes, 5);
    assert_eq!(
        std::fs::read_to_string(a.join("curves.csv"))
            .unwrap()
            .lines()
            .count(),
        1 + 4
    );
    run(&tiny(512), &b, None);
    let onnx = |d: &Path| std::fs::read(d.join(ONNX_FILE)).unwrap();
    assert!(onnx(&a) == onnx(&b), "same seed, different ONNX bytes");
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("card.json")).unwrap()).unwrap();
    assert_eq!(card["onnx_sha256"].as_str().unwrap().len(), 64);
}

#[test]
fn a_resumed_run_continues_exactly() {
    // A constant learning rate: with decay, the schedule itself depends on
    // total_steps, so a run extended by --resume legitimately differs.
    let steady = |steps| MovingTrainConfig {
        ppo: hhma_train::ppo::PpoConfig {
            lr_anneal: false,
            ..tiny(steps).ppo
        },
        ..tiny(steps)
    };
    let dir = tempfile::tempdir().unwrap();
    let (full, half, rest) = (
        dir.path().join("full"),
        dir.path().join("half"),
        dir.path().join("rest"),
    );
    run(&steady(512), &full, None);
    run(&steady(256), &half, None);
    let rep = run(&steady(512), &rest, Some(&half));
    assert_eq!(rep.run.iterations, 4, "history carries over");
    let onnx = |d: &Path| std::fs::read(d.join(ONNX_FILE)).unwrap();
    assert!(
        onnx(&full) == onnx(&rest),
        "resumed run differs from the uninterrupted one"
    );
    let mut other = steady(512);
    other.ppo.lr = 1e-3;
    let opts = RunOptions {
        out_dir: dir.path().join("x"),
        resume: Some(half),
        command: "test".into(),
    };
    assert!(
        train(&other, &opts, &mut |_| ()).is_err(),
        "a changed config is refused on resume"
    );
}

#[test]
fn the_exported_policy_computes_the_trainers_action() {
    let cfg = tiny(256);
    let mut t = Trainer::new(cfg.ppo.clone(), cfg.train_envs(), 5).unwrap();
    for _ in 0..2 {
        t.iterate(cfg.total_steps).unwrap();
    }
    let policy = t.policy(Role::Moving).unwrap();
    let mut rng = hhma_links::rng::stream(11, "test.obs", 0);
    let width = Role::Moving.obs_dim();
    let mut obs = vec![0.0f32; 64 * width];
    for (i, o) in obs.iter_mut().enumerate() {
        // theta, u, v, w, q, r, then the MTP vector (ahead, left, up).
        let scale = [0.8, 2.0, 2.0, 2.0, 0.5, 0.5, 300.0, 300.0, 300.0][i % width];
        *o = rng.random_range(-scale..scale);
    }
    let ours = t.deterministic_action(&obs).unwrap();
    let deployed = policy.forward(&obs);
    assert_eq!(ours.len(), 64 * hhma_train::moving::MovingEnv::ACT_DIM);
    let worst = |b: &[f32]| {
        ours.iter()
            .zip(b)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max)
    };
    assert!(
        worst(&deployed) <= 1e-5,
        "reference forward: max |Δaction| = {}",
        worst(&deployed)
    );

    // The file itself, run by the process's ONNX engine.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.onnx");
    hhma_agents::policy::export_onnx(&policy, &path, &[]).unwrap();
    let mut engine = Policy::load(&path, Role::Moving, Backend::Auto).unwrap();
    let onnx = engine.run(&obs, 64).unwrap();
    assert!(
        worst(&onnx) <= 1e-5,
        "ONNX file on {}: max |Δaction| = {}",
        engine.backend(),
        worst(&onnx)
    );
}
