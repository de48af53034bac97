//! Counted, rate-limited drops (design principle 5): a message a node cannot use
//! is counted by cause and logged at most once a second, never fatal.

use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// Why a received message was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cause {
    /// Not an envelope: bad magic, version, body or trailing bytes.
    Undecodable,
    /// A valid envelope but a missing or malformed attachment.
    BadTag,
    /// Decoded, but not what the key carries (wrong body, sender or link).
    Mismatch,
    /// For a tick that is already over.
    Late,
    /// A key this node subscribed to that is not part of the scheme.
    UnknownKey,
}

/// Drop counters of one node, reported in its summary.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Drops {
    pub undecodable: u64,
    pub bad_tag: u64,
    pub mismatch: u64,
    pub late: u64,
    pub unknown_key: u64,
}

impl Drops {
    /// Every dropped message.
    pub fn total(&self) -> u64 {
        self.undecodable + self.bad_tag + self.mismatch + self.late + self.unknown_key
    }
}

/// Counts drops and logs them, at most one warning per second per node: a
/// stream of junk cannot flood the log nor slow the node down.
#[derive(Debug)]
pub struct DropLog {
    node: String,
    counts: Drops,
    last_log: Option<Instant>,
    unlogged: u64,
}

impl DropLog {
    pub fn new(node: impl Into<String>) -> Self {
        DropLog {
            node: node.into(),
            counts: Drops::default(),
            last_log: None,
            unlogged: 0,
        }
    }

    /// Counts one drop of a message on `key`; `why` says what was expected.
    pub fn drop(&mut self, cause: Cause, key: &str, why: impl std::fmt::Display) {
        let c = &mut self.counts;
        match cause {
            Cause::Undecodable => c.undecodable += 1,
            Cause::BadTag => c.bad_tag += 1,
            Cause::Mismatch => c.mismatch += 1,
            Cause::Late => c.late += 1,
            Cause::UnknownKey => c.unknown_key += 1,
        }
        self.unlogged += 1;
        let now = Instant::now();
        if self
            .last_log
            .is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1))
        {
            tracing::warn!(
                "{}: dropped {} message(s) since the last report ({} in all); latest on '{key}': {why}",
                self.node,
                self.unlogged,
                self.counts.total()
            );
            self.last_log = Some(now);
            self.unlogged = 0;
        }
    }

    pub fn counts(&self) -> &Drops {
        &self.counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drops_are_counted_by_cause() {
        let mut log = DropLog::new("test");
        for _ in 0..1000 {
            log.drop(Cause::Undecodable, "k", "junk");
        }
        log.drop(Cause::Late, "k", "tick 3 is over");
        assert_eq!(log.counts().undecodable, 1000);
        assert_eq!(log.counts().late, 1);
        assert_eq!(log.counts().total(), 1001);
    }
}
