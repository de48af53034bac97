//! hhma-links: what crosses between the simulated ocean and the vehicle computers.
//!
//! Vehicle identifiers, the message bodies carried over the emulated acoustic and RF
//! links (and the sim↔vehicle sensor/actuator messages), and — in later modules — the
//! versioned wire envelope, the Zenoh key scheme and the channel models.

pub mod id;
pub mod msg;
pub mod rng;

pub use id::{IdParseError, VehicleId};
