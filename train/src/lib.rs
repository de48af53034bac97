//! hhma-train: offline training of the policies the vehicles deploy as ONNX
//! files (docs/architecture.md#policy-contract).
//!
//! PPO ([`ppo`]), the moving policy π^M ([`moving`], paper Sec. IV-A) and
//! MPRL (IPPO with centralised critics) for estimating + planning ([`search`]).
//!
//! # Entry point for the CLI
//! ```no_run
//! use hhma_train::moving::{train, MovingTrainConfig, Preset};
//! use hhma_train::{report::progress_bar, RunOptions};
//! let mut cfg = MovingTrainConfig::preset(Preset::Default);
//! cfg.total_steps = 200_000;
//! let opts = RunOptions { out_dir: "runs/moving".into(), resume: None, command: "hhma train moving".into() };
//! let report = train(&cfg, &opts, &mut progress_bar(cfg.total_steps)).unwrap();
//! println!("reach {:.1} %", 100.0 * report.eval.success_rate);
//! ```
//! The run directory then holds `moving.onnx`, `card.json`, `card.md`,
//! `curves.csv`, `curves.png` and `checkpoint.json` (pass the directory as
//! `resume` to continue, e.g. with a larger `total_steps`).
//!
//! # Tensor backend: candle, measured
//! The networks and their gradients are candle tensors (candle-core/nn 0.11)
//! with autograd. The alternative, a hand-written MLP with its own backprop,
//! was measured by `cargo run --release -p hhma-train --example backend_bench`
//! (13→64→64→5 tanh MLP; medians of 2000 iterations, 2-core machine shared with
//! three other builds, load average ≈ 7):
//!
//! | workload | candle | hand-written | hand speed-up |
//! | --- | --- | --- | --- |
//! | fwd + bwd + Adam, batch 64 | 441 µs | 684 µs | 0.64× |
//! | forward, batch 16 (one rollout step) | 75 µs | 65 µs | 1.16× |
//!
//! Far from the 3× that would justify maintaining hand-derived gradients, so
//! candle it is.
//!
//! # The moving policy of record (`train/runs/moving/`)
//! `hhma train moving --steps 3000000 --seed 1 --out train/runs/moving` (first run through
//! the since-removed `train_moving` example, the same library call)
//! (default preset; run with `nice -n 10` beside three other engineers' builds,
//! load average 7–9 on 2 cores): 3 002 368 steps in 733 iterations, 662 s wall;
//! rollout 33 k steps/s, update 53 k samples/s. Deterministic policy on the
//! 1000 evaluation episodes: reach 100.0 % (1000/1000), mean time to reach
//! 69.2 s. The training reach rate is at 100 % from ≈ 1 M steps, so half the
//! budget would likely do; the paper preset (lr 1e-5) was not run to the end.
//!
//! # Determinism
//! Every draw comes from a named [`hhma_links::rng`] stream; reductions are
//! sequential in a fixed order; the same config and seed give the same ONNX
//! bytes (tested), and a resumed run continues bit-identically (tested).

pub mod config_file;
pub mod moving;
pub mod net;
pub mod norm;
pub mod ppo;
pub mod report;
pub mod search;

use std::path::PathBuf;

/// Where and how a run is recorded.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output directory (created if missing).
    pub out_dir: PathBuf,
    /// A previous run directory whose `checkpoint.json` to continue from.
    pub resume: Option<PathBuf>,
    /// The command line that started the run, verbatim, for the model card.
    pub command: String,
}

/// Why a training run failed.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A bad or inconsistent configuration (message names the key).
    #[error("invalid training config: {0}")]
    Config(String),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A JSON file (checkpoint, card) could not be encoded or decoded.
    #[error("{path}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: serde_json::Error,
    },
    /// A tensor operation failed (a bug or an out-of-memory condition).
    #[error("tensor backend: {0}")]
    Tensor(#[from] candle_core::Error),
    /// A training environment broke an invariant of the trainer (a bug).
    #[error("training rollout: {0}")]
    Rollout(String),
    /// The ONNX export refused the policy.
    #[error("ONNX export: {0}")]
    Export(#[from] hhma_agents::policy::PolicyError),
    /// The curves could not be drawn.
    #[error("{path}: plotting failed: {message}")]
    Plot {
        /// The PNG file.
        path: PathBuf,
        /// The plotting backend's message.
        message: String,
    },
}
