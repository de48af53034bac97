//! `hhma_links::Key::parse` on arbitrary strings (see README.md). Input:
//! `<run>\n<key>`, or just `<key>` under run `r7`.
#![no_main]

use hhma_fuzz::{check_key, split_key_input};
use hhma_links::Run;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let (run, key) = split_key_input(&text);
    let Ok(run) = Run::new(run) else { return };
    check_key(&run, key);
    // The same text under the run's prefix, so every input gets past the prefix
    // check into the key scheme proper.
    check_key(&run, &format!("{}/{key}", run.prefix()));
});
