//! hhma-links: what crosses between the simulated ocean and the vehicle computers.
//!
//! Vehicle identifiers, the message bodies carried over the emulated acoustic and RF
//! links (and the sim↔vehicle sensor/actuator messages), the link configuration, the
//! acoustic and RF channel models and the frame emulator that applies them.

pub mod acoustic;
pub mod channel;
pub mod config;
pub mod emulator;
pub mod id;
pub mod keys;
pub mod msg;
pub mod rf;
pub mod rng;
pub mod wire;

pub use config::{
    AcousticConfig, AcousticModel, ConfigError, LinkConfig, LinkConfigError, RfConfig,
};
pub use emulator::{
    Delivery, DropReason, EmulatorStats, Fate, Frame, FrameEmulator, Link, LinkStats,
};
pub use id::{IdParseError, VehicleId};
