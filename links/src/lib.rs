//! hhma-links: what crosses between the simulated ocean and the vehicle computers.
//!
//! Vehicle identifiers, the message bodies carried over the emulated acoustic and RF
//! links (and the sim↔vehicle sensor/actuator messages), the versioned wire envelope
//! they travel in, the Zenoh key scheme, the link configuration, the acoustic and RF
//! channel models and the frame emulator that applies them. Nothing here does IO:
//! the same code serves the in-process mission loop and the Zenoh nodes.

pub mod acoustic;
pub mod channel;
pub mod config;
pub mod emulator;
pub mod fading;
pub mod id;
pub mod interval;
pub mod keys;
pub mod mac;
pub mod msg;
pub mod rf;
pub mod rng;
pub mod stats;
#[cfg(test)]
mod testing;
pub mod wire;

pub use config::{
    AcousticConfig, AcousticModel, ConfigError, Fading, LinkConfig, LinkConfigError, Mac, RfConfig,
};
pub use emulator::{
    Delivery, DropReason, EmulatorStats, Fate, Frame, FrameEmulator, Link, LinkStats,
};
pub use id::{IdParseError, VehicleId};
pub use keys::{Key, KeyError, Run};
pub use wire::{decode, encode, encode_link, Body, DecodeError, Envelope};
