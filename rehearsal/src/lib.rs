//! hhma-rehearsal: the rehearsal's protocol without IO
//! (docs/architecture.md#the-rehearsal-over-zenoh).
//!
//! The sim node ([`sim::SimCore`]) and each vehicle agent
//! ([`agent::AgentCore`]) are state machines that take received samples with
//! the time they arrived and yield the messages to publish and the instant
//! they next want to be woken; the `hhma-node` crate is the tokio/Zenoh shell
//! around them. With no session and no clock inside, a test or a fuzzer drives
//! them tick by tick, and every input is checked against the scenario here
//! ([`intake`], the trust boundary) before it reaches a world or a computer.

pub mod agent;
pub mod drops;
pub mod intake;
pub mod lines;
pub mod loopback;
pub mod sim;
pub mod tags;

/// One received message, as the shell hands it to a core.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Input {
    /// A publication: its key, payload and attachment bytes.
    Sample {
        key: String,
        payload: Vec<u8>,
        attachment: Option<Vec<u8>>,
    },
    /// A liveliness token appeared (`alive`) or vanished.
    Liveliness { key: String, alive: bool },
}
