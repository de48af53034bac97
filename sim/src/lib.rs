//! hhma-sim: the simulated ocean.
//!
//! World model (UUV, USV and UAV kinematics, forward-looking sonar, the target, the
//! mission rule) and the scenario configuration. Everything here is sans-IO and
//! deterministic: the same seed gives the same episode.

pub mod config;
pub mod geom;
pub mod sonar;
pub mod target;
pub mod uav;
pub mod usv;
pub mod uuv;
pub mod world;

pub use hhma_links::rng;
