//! Attachments and handshake messages: the few routing facts that ride beside a
//! message's envelope, and the hello / welcome exchange that binds a vehicle id
//! to one agent process.
//!
//! The envelope bytes of a link frame are exactly what the in-process loop hands
//! the emulator (their length sets the frame time), so what only the Zenoh transport
//! needs travels in the Zenoh attachment, postcard-encoded: the frame's receiver and
//! its place in the sender's tick on `tx`; the delivery tick and order on `rx`; and
//! on `sensors`, how many `rx` frames the vehicle must hold before it steps —
//! Zenoh orders messages per key, not across keys
//! (docs/architecture.md#the-rehearsal-over-zenoh). Sensors and deliveries name
//! their episode with an [`EpisodeTag`]; actuators and transmitted frames name
//! the agent process that sent them with its instance.

use hhma_links::VehicleId;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Attachment of a frame a vehicle publishes on `link/<link>/tx/<src>`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TxTag {
    /// The sending agent process (its [`Hello::agent`]).
    pub agent: u64,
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

/// Attachment of an actuators message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActuatorsTag {
    /// The sending agent process (its [`Hello::agent`]).
    pub agent: u64,
}

/// Agent → sim on `<vehicle>/hello`: "this process runs that vehicle, with
/// this scenario". Sent at start, whenever the sim's token appears, and about
/// once a second until a [`Welcome`] answers it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Hello {
    /// Random per agent process start: binds the vehicle id to this process.
    pub agent: u64,
    /// [`scenario_hash`] of the agent's scenario file.
    pub scenario: String,
    /// The USV's planner (the other vehicles have none).
    pub planner: Option<String>,
}

/// Sim → agent on `<vehicle>/welcome`: the answer to a [`Hello`].
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Welcome {
    /// The hello's process.
    pub agent: u64,
    /// The sim's instance: the agent takes sensors and frames from it only.
    pub sim: u64,
    /// The sim's episode and tick when it answered (an agent that joins
    /// mid-episode accepts inputs from there on).
    pub episode: u32,
    pub tick: u64,
    pub verdict: Verdict,
}

/// Whether the sim binds the vehicle to the process that said hello.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Verdict {
    Accepted,
    /// Refused for good, and why in one line (the scenario or the planner
    /// differs): the agent prints it and exits.
    Mismatch(String),
    /// Another live process holds the id: the agent retries for a while (that
    /// process may be dying), then gives up like on a mismatch.
    Taken(String),
}

/// A short fingerprint of a scenario (BLAKE3 over its canonical JSON, 16 hex
/// digits): the sim and every agent must run the same one.
pub fn scenario_hash(sc: &hhma_sim::config::Scenario) -> String {
    let json = serde_json::to_vec(sc).expect("a scenario serialises to JSON");
    blake3::hash(&json).to_hex()[..16].to_string()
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
            agent: 5,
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
