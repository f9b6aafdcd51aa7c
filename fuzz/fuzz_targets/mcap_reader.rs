//! Fuzz target `mcap_reader`: see `fuzz/src/mcap_reader.rs` (shared with the stable
//! regression test) for what it feeds and checks.
#![no_main]

#[path = "../src/mcap_reader.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    harness::run(data);
});
