//! hhma's own message types on a recording, next to Foxglove's schemas. The
//! derived protobuf schemas are named after the type (`wiremessage.WireMessage`,
//! `linkframe.LinkFrame`, `sonardetection.SonarDetection`); their field
//! numbers follow the field order, so reorder nothing without bumping
//! [`FORMAT`].

use foxglove::bytes::Bytes;
use foxglove::Encode;

/// `hhma.format` in every recording's header metadata: bumped when a
/// channel's meaning or a message's fields change.
pub const FORMAT: &str = "2";

/// One message as it crossed the wire between processes: the record of
/// truth, enough to re-drive an agent.
#[derive(Clone, Debug, Encode)]
pub struct WireMessage {
    /// Full Zenoh key (`hhma/<run>/...`).
    pub key: String,
    /// The envelope (`b"HM"`, version, postcard), as sent. `Bytes`, not
    /// `Vec<u8>`: the derive writes a `Vec<u8>` as a repeated integer, a tag
    /// and a varint per byte; `Bytes` is one protobuf `bytes` field.
    pub payload: Bytes,
    /// The Zenoh attachment (postcard tag); empty in process.
    pub attachment: Bytes,
}

/// One link frame whose fate the emulator decided.
#[derive(Clone, Debug, Encode)]
pub struct LinkFrame {
    /// `acoustic` or `rf`.
    pub link: String,
    pub src: String,
    pub dst: String,
    /// `report`, `mtp`, `summary`, `hcc` or `override`.
    pub kind: String,
    /// When the sender handed it to its modem (s).
    pub sent: f64,
    pub bytes: u64,
    /// `delivered`, `dropped_range`, `dropped_loss`, `dropped_collision`,
    /// `dropped_half_duplex`, or `in_flight` (still on its way at the end).
    pub fate: String,
    /// Arrival minus send time (s); 0 for a dropped frame.
    pub delay: f64,
}

/// A sonar detection of one UUV at one tick (paper Eq. 4–5: κ with β = 1).
#[derive(Clone, Debug, Encode)]
pub struct SonarDetection {
    pub uuv: String,
    /// The noisy earth-frame target position the sonar reported (m).
    pub x: f64,
    pub y: f64,
    pub z: f64,
    /// Its distance to the true target (m).
    pub error: f64,
}
