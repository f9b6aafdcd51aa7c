//! Replays the `urdf_loader` fuzzer's seeds and kept inputs
//! (`fuzz/seeds/urdf_loader/`, `fuzz/regressions/urdf_loader/`) through the
//! fuzz target's own harness and invariants, on stable.
//!
//! The harness lives in the fuzz crate (`fuzz/src/urdf_loader.rs`, see
//! `fuzz/README.md`) and is included here by path, so the fuzz target and
//! this test check exactly the same things.

use space_testkit::fuzz::{regressions, seeds};

#[path = "../../fuzz/src/urdf_loader.rs"]
mod urdf_loader;

#[test]
fn urdf_seeds_load() {
    let seeds = seeds("urdf_loader");
    assert!(seeds.len() >= 3, "seed corpus missing");
    for (path, bytes) in &seeds {
        assert!(urdf_loader::run(bytes), "{}: does not load", path.display());
    }
}

#[test]
fn urdf_loader_regressions() {
    for (path, bytes) in regressions("urdf_loader") {
        println!("{}", path.display());
        urdf_loader::run(&bytes);
    }
}
