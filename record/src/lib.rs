//! Episode recordings as MCAP files, and the same channels live over the
//! Foxglove WebSocket protocol (docs/architecture.md#recording).
//!
//! [`convert`] turns what an [`Ocean`](hhma_agents::mission::Ocean) saw —
//! every tick's state, each frame's fate, the wire traffic — into Foxglove
//! messages, with no IO; [`writer`] runs it on its own thread behind a bounded
//! queue and hands the messages to the file and to the [`live`] view. The
//! Zenoh sim's tap never blocks its lockstep path (what does not fit is
//! counted); the in-process loop's waits, so its recording is whole. The
//! in-process loop and the Zenoh sim hand it the same
//! [`Tap`](hhma_agents::tap::Tap) calls, so both record the same channels.

pub mod convert;
pub mod live;
pub mod messages;
pub mod read;
pub mod run_info;
pub mod writer;

pub use live::{LiveError, LiveView};
pub use read::{ReadError, Recording, WireRecord};
pub use run_info::{PolicyRef, RunInfo};
pub use writer::{Finished, RecordError, RecordStats, Recorder, WhenFull};
