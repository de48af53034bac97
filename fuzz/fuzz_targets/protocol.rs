//! The sim's and the agents' intake and protocol on injected traffic, through
//! the in-memory rehearsal (see `src/protocol.rs` and README.md).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

fuzz_target!(|data: &[u8]| {
    static SCENARIO: OnceLock<hhma_sim::config::Scenario> = OnceLock::new();
    hhma_fuzz::protocol::drive(SCENARIO.get_or_init(hhma_fuzz::protocol::scenario), data);
});
