//! `hhma_links::wire::decode` on arbitrary bytes, and on mutations of structured
//! envelopes built from the same bytes (see README.md).
#![no_main]

use arbitrary::Unstructured;
use hhma_fuzz::{check_decode, check_round_trip, envelope, mutate};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // 1. The raw bytes as a frame: never panics; anything accepted round-trips.
    check_decode(data);

    // 2. The same bytes as the choices of a structured envelope: it round-trips,
    //    and edits to its body (drawn from what is left of the bytes) reach deep
    //    into the body decoder behind a valid header.
    let mut u = Unstructured::new(data);
    let Ok(env) = envelope(&mut u) else { return };
    let mut bytes = check_round_trip(&env);
    if mutate(&mut bytes, &mut u).is_ok() {
        check_decode(&bytes);
    }
});
