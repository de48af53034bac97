//! hhma-sim: the simulated ocean.
//!
//! World model (UUV, USV and UAV kinematics, forward-looking sonar, the target, the
//! mission rule) and the scenario configuration. Everything here is sans-IO and
//! deterministic: the same seed gives the same episode.

pub mod geom;
pub mod uuv;

pub use hhma_links::rng;
