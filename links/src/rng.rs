//! Named random streams (docs/architecture.md#determinism).
//!
//! Every random draw in an episode comes from a ChaCha stream keyed by
//! (episode seed, stream name, entity). Streams never share state, so adding a
//! draw to one (say, more sonar noise) leaves every other stream — initial
//! positions, channel loss — unchanged, in-process or across processes.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The RNG type used for every stream.
pub type Stream = ChaCha8Rng;

/// The stream `name` of `entity` (e.g. a vehicle index) in the episode `seed`.
pub fn stream(seed: u64, name: &str, entity: u64) -> Stream {
    let mut h = blake3::Hasher::new();
    h.update(b"hhma-stream-v1\0");
    h.update(&seed.to_le_bytes());
    h.update(name.as_bytes());
    h.update(b"\0");
    h.update(&entity.to_le_bytes());
    ChaCha8Rng::from_seed(*h.finalize().as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = stream(7, "sonar", 1).random_iter().take(4).collect();
        let b: Vec<u64> = stream(7, "sonar", 1).random_iter().take(4).collect();
        assert_eq!(a, b);
        for other in [
            stream(8, "sonar", 1),
            stream(7, "sonaR", 1),
            stream(7, "sonar", 2),
        ] {
            let c: Vec<u64> = other.random_iter().take(4).collect();
            assert_ne!(a, c);
        }
    }
}
