//! Attachments: the few routing facts that ride beside a message's envelope.
//!
//! The envelope bytes of a link frame are exactly what the in-process loop hands
//! the emulator (their length sets the frame time), so what only the Zenoh transport
//! needs travels in the Zenoh attachment, postcard-encoded: the frame's receiver and
//! its place in the sender's tick on `tx`; the delivery tick and order on `rx`; and
//! on `sensors`, how many `rx` frames the vehicle must hold before it steps —
//! Zenoh orders messages per key, not across keys (design.md "Zenoh"). Sensors,
//! deliveries and the clock name their episode with an [`EpisodeTag`].

use hhma_links::VehicleId;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Attachment of a frame a vehicle publishes on `link/<link>/tx/<src>`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TxTag {
    pub dst: VehicleId,
    /// Position among the frames the vehicle sent this tick (0-based): the sim
    /// submits them in this order, as the in-process loop does.
    pub index: u32,
}

/// Which episode of which sim a message belongs to.
///
/// A restarted sim numbers its episodes from 0 again, so the episode number alone
/// would make an agent that outlived the old sim take the new episode 0 for the
/// one it was in (and drop its first ticks as late): the sim's instance tells them
/// apart, and a new instance always means a fresh computer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeTag {
    /// Random per sim process start.
    pub sim: u64,
    /// Episode number within that sim's run.
    pub episode: u32,
}

/// Attachment of a frame the sim publishes on `link/<link>/rx/<dst>`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RxTag {
    pub episode: EpisodeTag,
    /// The tick whose step receives the frame.
    pub tick: u64,
    /// Position among the frames delivered to this vehicle in that tick.
    pub index: u32,
}

/// Attachment of a sensors message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SensorsTag {
    /// A new episode (or a new sim) resets the computer.
    pub episode: EpisodeTag,
    /// Lockstep: frames delivered to this vehicle for this tick; the computer steps
    /// once it holds all of them. Real time: `None`, step with what has arrived.
    pub rx_frames: Option<u32>,
}

/// An attachment that is missing or does not decode as the expected tag.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum TagError {
    #[error("no attachment (expected a {0})")]
    Missing(&'static str),
    #[error("attachment is not a {what}: {error}")]
    Malformed { what: &'static str, error: String },
}

/// Encodes a tag.
pub fn encode<T: Serialize>(tag: &T) -> Vec<u8> {
    postcard::to_allocvec(tag).expect("postcard serialisation into a Vec cannot fail")
}

/// Decodes a tag named `what`; trailing bytes are an error like any other.
pub fn decode<T: DeserializeOwned>(
    bytes: Option<&[u8]>,
    what: &'static str,
) -> Result<T, TagError> {
    let bytes = bytes.ok_or(TagError::Missing(what))?;
    match postcard::take_from_bytes::<T>(bytes) {
        Ok((tag, [])) => Ok(tag),
        Ok((_, rest)) => Err(TagError::Malformed {
            what,
            error: format!("{} trailing bytes", rest.len()),
        }),
        Err(e) => Err(TagError::Malformed {
            what,
            error: e.to_string(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tags_round_trip_and_junk_is_an_error() {
        let tx = TxTag {
            dst: VehicleId::Uuv { f: 1, i: 3 },
            index: 7,
        };
        assert_eq!(decode::<TxTag>(Some(&encode(&tx)), "TxTag"), Ok(tx));
        let s = SensorsTag {
            episode: EpisodeTag { sim: 9, episode: 2 },
            rx_frames: Some(4),
        };
        assert_eq!(decode::<SensorsTag>(Some(&encode(&s)), "SensorsTag"), Ok(s));
        assert_eq!(
            decode::<RxTag>(None, "RxTag"),
            Err(TagError::Missing("RxTag"))
        );
        assert!(decode::<TxTag>(Some(&[0xff; 9]), "TxTag").is_err());
        let mut long = encode(&tx);
        long.push(0);
        assert!(decode::<TxTag>(Some(&long), "TxTag").is_err());
    }
}
