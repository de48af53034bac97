//! hhma-agents: the vehicle computers (UUV, USV, UAV) as sans-IO state machines,
//! their planners and motion controllers, and the in-process mission loop that runs
//! them against the simulated world.

pub mod actor;
pub mod check;
pub mod computer;
pub mod control;
pub mod mission;
pub mod outbox;
pub mod planner;
pub mod policy;
pub mod tap;
pub mod uav;
pub mod usv;
pub mod uuv;
