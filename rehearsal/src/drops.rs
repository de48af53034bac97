//! Counted, rate-limited drops (docs/architecture.md#conventions): a message a
//! node cannot use is counted by cause and logged at most once a second, never
//! fatal. The causes are the trust boundary's vocabulary: every attack or
//! misconfiguration shows up under one of them.

use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// Why a received message was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cause {
    /// Not an envelope: bad magic, version, body or trailing bytes.
    Undecodable,
    /// A valid envelope but a missing or malformed attachment.
    BadTag,
    /// Decoded, but not what the key carries (wrong body or sender).
    Mismatch,
    /// For a tick that is already over.
    Late,
    /// A key this node subscribed to that is not part of the scheme.
    UnknownKey,
    /// Names a vehicle (or formation) the scenario does not have.
    NotInScenario,
    /// A frame between two vehicles no link joins, or a message kind the link
    /// does not carry in that direction.
    IllegalLink,
    /// A value that is not finite or outside what the scenario allows.
    BadValue,
    /// A tick or episode far from the node's clock, or a replayed input.
    OutOfWindow,
    /// Larger than any message of its kind can be.
    Oversize,
    /// From a process that is not the one bound to the vehicle, or from a sim
    /// this agent is not bound to.
    Unbound,
    /// A bounded queue was full (frames beyond what the vehicle announced,
    /// inputs for ticks too far ahead).
    Overflow,
}

/// Drop counters of one node, reported in its summary.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct Drops {
    pub undecodable: u64,
    pub bad_tag: u64,
    pub mismatch: u64,
    pub late: u64,
    pub unknown_key: u64,
    pub not_in_scenario: u64,
    pub illegal_link: u64,
    pub bad_value: u64,
    pub out_of_window: u64,
    pub oversize: u64,
    pub unbound: u64,
    pub overflow: u64,
}

impl Drops {
    fn counter(&mut self, cause: Cause) -> &mut u64 {
        match cause {
            Cause::Undecodable => &mut self.undecodable,
            Cause::BadTag => &mut self.bad_tag,
            Cause::Mismatch => &mut self.mismatch,
            Cause::Late => &mut self.late,
            Cause::UnknownKey => &mut self.unknown_key,
            Cause::NotInScenario => &mut self.not_in_scenario,
            Cause::IllegalLink => &mut self.illegal_link,
            Cause::BadValue => &mut self.bad_value,
            Cause::OutOfWindow => &mut self.out_of_window,
            Cause::Oversize => &mut self.oversize,
            Cause::Unbound => &mut self.unbound,
            Cause::Overflow => &mut self.overflow,
        }
    }

    /// Every dropped message.
    pub fn total(&self) -> u64 {
        [
            self.undecodable,
            self.bad_tag,
            self.mismatch,
            self.late,
            self.unknown_key,
            self.not_in_scenario,
            self.illegal_link,
            self.bad_value,
            self.out_of_window,
            self.oversize,
            self.unbound,
            self.overflow,
        ]
        .iter()
        .sum()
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
        self.count(cause, 1, key, why);
    }

    /// Counts `n` drops of one cause and logs them as one, rate-limited.
    fn count(&mut self, cause: Cause, n: u64, key: &str, why: impl std::fmt::Display) {
        *self.counts.counter(cause) += n;
        self.unlogged += n;
        let now = Instant::now();
        if self
            .last_log
            .is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1))
        {
            tracing::warn!(
                "{}: dropped {} message(s) since the last report ({} in all); latest on '{key}' ({cause:?}): {why}",
                self.node,
                self.unlogged,
                self.counts.total()
            );
            self.last_log = Some(now);
            self.unlogged = 0;
        }
    }

    /// Counts `n` messages a node's shell shed unread because its inbox was
    /// full (under [`Cause::Overflow`]; their keys were never read).
    pub fn shed(&mut self, n: u64) {
        if n > 0 {
            self.count(Cause::Overflow, n, "inbox", "the node's inbox was full");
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
    fn messages_shed_by_a_full_inbox_count_as_overflow() {
        let mut log = DropLog::new("test");
        log.shed(0);
        assert_eq!(log.counts().total(), 0);
        log.shed(3);
        assert_eq!(log.counts().overflow, 3);
        assert_eq!(log.counts().total(), 3);
    }

    #[test]
    fn drops_are_counted_by_cause() {
        let mut log = DropLog::new("test");
        for _ in 0..1000 {
            log.drop(Cause::Undecodable, "k", "junk");
        }
        log.drop(Cause::Late, "k", "tick 3 is over");
        log.drop(Cause::NotInScenario, "k", "f0/uuv4");
        assert_eq!(log.counts().undecodable, 1000);
        assert_eq!(log.counts().late, 1);
        assert_eq!(log.counts().not_in_scenario, 1);
        assert_eq!(log.counts().total(), 1002);
    }
}
