//! Fuzz target `urdf_loader`: see `fuzz/src/urdf_loader.rs` (shared with the stable
//! regression test) for what it feeds and checks.
#![no_main]

#[path = "../src/urdf_loader.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    harness::run(data);
});
