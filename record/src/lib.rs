//! Episode recordings as MCAP files (docs/architecture.md#recording).
//!
//! [`convert`] turns what an [`Ocean`](hhma_agents::mission::Ocean) saw —
//! every tick's state, each frame's fate, the wire traffic — into Foxglove
//! messages, with no IO; [`writer`] runs it on its own thread behind a bounded
//! queue. The Zenoh sim's tap never blocks its lockstep path (what does not
//! fit is counted); the in-process loop's waits, so its recording is whole. The in-process loop and the Zenoh sim hand it the
//! same [`Tap`](hhma_agents::tap::Tap) calls, so both record the same channels.

pub mod convert;
pub mod messages;
pub mod read;
pub mod run_info;
pub mod writer;

pub use read::{ReadError, Recording, WireRecord};
pub use run_info::{PolicyRef, RunInfo};
pub use writer::{RecordError, RecordStats, Recorder, WhenFull};
