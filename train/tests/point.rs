//! PPO must solve a trivial task: a 1-D point steering to the origin.

use hhma_links::rng::stream;
use hhma_train::ppo::{evaluate, Env, PpoConfig, Trainer, Transition};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// x ∈ [−10, 10] at the start, velocity action in ±1 per step, goal |x| < 0.5,
/// reward = progress towards 0 + 1 at the goal, at most 40 steps.
#[derive(Clone, Serialize, Deserialize)]
struct Point {
    x: f64,
    t: u32,
    rng: ChaCha8Rng,
}

impl Env for Point {
    const OBS_DIM: usize = 1;
    const ACT_DIM: usize = 1;
    const ACTION_LOW: &'static [f32] = &[-1.0];
    const ACTION_HIGH: &'static [f32] = &[1.0];

    fn observe(&self, out: &mut [f32]) {
        out[0] = self.x as f32;
    }

    fn step(&mut self, action: &[f32]) -> Transition {
        let before = self.x.abs();
        self.x += action[0] as f64;
        self.t += 1;
        let reached = self.x.abs() < 0.5;
        Transition {
            reward: before - self.x.abs() + if reached { 1.0 } else { 0.0 },
            terminal: reached,
            truncated: !reached && self.t >= 40,
            success: reached,
        }
    }

    fn reset(&mut self) {
        self.t = 0;
        self.x = loop {
            let x = self.rng.random_range(-10.0..10.0);
            if f64::abs(x) >= 0.5 {
                break x;
            }
        };
    }
}

fn point(seed: u64, i: u64) -> Point {
    let mut p = Point {
        x: 0.0,
        t: 0,
        rng: stream(seed, "test.point", i),
    };
    p.reset();
    p
}

#[test]
fn ppo_steers_a_point_to_the_origin() {
    let cfg = PpoConfig {
        n_envs: 8,
        rollout_len: 64,
        minibatch: 128,
        epochs: 5,
        lr: 3e-3,
        lr_anneal: false,
        gamma: 0.95,
        gae_lambda: 0.95,
        clip: 0.2,
        vf_coef: 0.5,
        ent_coef: 0.0,
        max_grad_norm: 0.5,
        hidden: vec![16, 16],
        init_log_std: 0.0,
    };
    let budget = 30 * cfg.buffer() as u64; // 15 360 steps
    let mut t = Trainer::new(cfg, (0..8).map(|i| point(7, i)).collect(), 7).unwrap();
    while t.steps() < budget {
        t.iterate(budget).unwrap();
    }
    let eval = evaluate(
        |obs| t.deterministic_action(obs).unwrap(),
        (0..200).map(|i| point(99, i)).collect(),
    );
    assert!(
        eval.success_rate >= 0.98,
        "success {:.3} after {budget} steps",
        eval.success_rate
    );
    // Optimal: ⌈(|x| − 0.5)/1⌉ steps, ≈ 5 on average for |x| ~ U(0.5, 10).
    let mean = eval.mean_steps_to_success.unwrap();
    assert!(mean < 7.0, "mean steps to the goal {mean:.2}");
}
