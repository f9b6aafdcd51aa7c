//! Fuzz target `adapter_update`: see `fuzz/src/adapter_update.rs` (shared with the stable
//! regression test) for what it feeds and checks.
#![no_main]

#[path = "../src/adapter_update.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    harness::run(data);
});
