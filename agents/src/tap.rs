//! What the ocean sees during an episode, handed as it happens to whoever
//! records it (docs/architecture.md#recording). [`Ocean`](crate::mission::Ocean)
//! calls a [`Tap`] from the very code both transports run, so a recording of
//! the in-process loop and one of the Zenoh sim hold the same channels.
//!
//! A tap only observes: it gets shared references and returns nothing, so it
//! cannot change an episode (its digest is the same with and without one).

use crate::mission::EpisodeResult;
use hhma_links::emulator::DropReason;
use hhma_links::msg::LinkMsg;
use hhma_links::{Link, VehicleId};
use hhma_sim::world::{Sensing, Snapshot};

/// What became of one link frame, once the emulator knows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outcome {
    /// Reached its receiver at `at` (s).
    Delivered { at: f64 },
    /// Lost, and why.
    Dropped(DropReason),
    /// Still on its way when the episode ended.
    InFlight,
}

/// One link frame whose fate is decided.
#[derive(Clone, Copy, Debug)]
pub struct FrameFate<'a> {
    pub link: Link,
    pub src: VehicleId,
    pub dst: VehicleId,
    /// When the sender handed it to its modem (s).
    pub sent: f64,
    /// Its envelope's length (bytes).
    pub bytes: usize,
    pub msg: &'a LinkMsg,
    pub outcome: Outcome,
}

/// A recorder's view of an episode. Calls come in sim-time order per kind;
/// implementations must not block (the lockstep path waits for them).
pub trait Tap: Send {
    /// Every tick's true state and what each vehicle sensed, the episode's
    /// last state included.
    fn sensed(&mut self, snapshot: &Snapshot, sensing: &Sensing);
    /// A frame dropped at submission, delivered, spoilt when it fell due, or
    /// (at the end, in submit order) still in flight.
    fn frame(&mut self, frame: &FrameFate<'_>);
    /// A message as it crossed the wire at sim time `time` (s): its key under
    /// `hhma/<run>/`, envelope and attachment (empty in process).
    fn wire(&mut self, time: f64, key: &str, payload: &[u8], attachment: &[u8]);
    /// The episode is over.
    fn finished(&mut self, result: &EpisodeResult);
}
