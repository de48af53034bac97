//! `adopt` keeps the network: the adopted file's actions are the raw network's
//! outputs, squashed and unscaled onto the role's bounds, for networks built
//! as PyTorch exports them (tests/python/torch_like.py) and run as they are on
//! Python's onnxruntime. The CLI's side, and the refusals, are tests/adopt.rs.
//!
//! Skipped, with the reason printed, only where no Python exists; a Python
//! without the pinned packages is a failure pointing at scripts/setup-python.sh.

#[path = "../../tests/python/interpreter.rs"]
mod interpreter;
mod policy_support;

use hhma_agents::policy::{adopt, ActionScale, Backend, Policy, Role, Squash};
use policy_support::{max_rel_diff, read_f32, repo_root, write_f32};

const ROWS: usize = 200;

#[test]
fn adopted_actions_are_the_raw_outputs_unscaled_onto_the_bounds() {
    let Some(python) = interpreter::python(&repo_root()) else {
        println!("SKIPPED: no Python interpreter (.venv/bin/python or python3) to run tests/python/torch_like.py");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // A final tanh then clip (a no-op); a raw head whose outputs leave [-1, 1],
    // clipped; the same squashed by tanh. With external data and without.
    let cases = [
        (
            Role::Moving,
            &["--final-tanh", "--external"][..],
            Squash::Clip,
        ),
        (Role::Estimating, &[][..], Squash::Clip),
        (Role::Planning, &["--external"][..], Squash::Tanh),
    ];
    for (seed, (role, flags, squash)) in cases.into_iter().enumerate() {
        let raw = dir.path().join(format!("{role}-torch.onnx"));
        let (obs_dim, act_dim) = (role.obs_dim().to_string(), role.act_dim().to_string());
        let seed = seed.to_string();
        let make = [
            &[
                "make",
                raw.to_str().unwrap(),
                &obs_dim,
                &act_dim,
                "--seed",
                &seed,
            ][..],
            flags,
        ]
        .concat();
        interpreter::run_script(&python, &repo_root(), "torch_like.py", &make);

        let obs: Vec<f32> = (0..ROWS * role.obs_dim())
            .map(|i| 50.0 * (i as f32 * 0.37).sin())
            .collect();
        let (obs_path, raw_path) = (
            dir.path().join(format!("{role}.obs")),
            dir.path().join(format!("{role}.raw")),
        );
        write_f32(&obs_path, &obs);
        interpreter::run_script(
            &python,
            &repo_root(),
            "torch_like.py",
            &[
                "run".as_ref(),
                raw.as_os_str(),
                obs_path.as_os_str(),
                raw_path.as_os_str(),
            ],
        );
        let raw_actions = read_f32(&raw_path);

        let out = dir.path().join(format!("{role}.onnx"));
        let adoption = adopt(&raw, role, ActionScale::Normalised(squash), &out).unwrap();
        assert_eq!(
            adoption.inlined.len(),
            flags.contains(&"--external") as usize,
            "{adoption}"
        );
        let actions = Policy::load(&out, role, Backend::Auto)
            .unwrap()
            .run(&obs, ROWS)
            .unwrap();

        let (low, high) = (role.action_low(), role.action_high());
        let expected: Vec<f32> = raw_actions
            .iter()
            .enumerate()
            .map(|(i, &a)| {
                let k = i % role.act_dim();
                let a = match squash {
                    Squash::Tanh => a.tanh(),
                    Squash::Clip => a.clamp(-1.0, 1.0),
                };
                low[k] + (high[k] - low[k]) * (a + 1.0) / 2.0
            })
            .collect();
        let outside = raw_actions.iter().filter(|a| a.abs() > 1.0).count();
        let diff = max_rel_diff(role, &actions, &expected);
        println!("{role} ({squash:?}): max |adopted - unscaled raw| = {diff:e} of the range, {outside} raw outputs outside [-1, 1]");
        assert!(
            diff <= 1e-5,
            "{role}: adopted vs unscaled raw differ by {diff}"
        );
        for row in actions.chunks_exact(role.act_dim()) {
            role.check_action(row).unwrap();
        }
        if flags.is_empty() {
            assert!(
                outside > 0,
                "the raw head should leave [-1, 1] for the clip to matter"
            );
        }
    }
}
