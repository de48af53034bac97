//! hhma-agents: vehicle computers, planners and the in-process mission loop.
pub mod policy;
