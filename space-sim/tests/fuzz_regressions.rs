//! Replays the `urdf_loader` fuzzer's seeds and kept inputs
//! (`fuzz/seeds/urdf_loader/`, `fuzz/regressions/urdf_loader/`) through the
//! fuzz target's own harness and invariants, on stable.
//!
//! The harness lives in the fuzz crate (`fuzz/src/urdf_loader.rs`, see
//! `fuzz/README.md`) and is included here by path, so the fuzz target and
//! this test check exactly the same things.

use std::path::PathBuf;

#[path = "../../fuzz/src/urdf_loader.rs"]
mod urdf_loader;

/// Every file under `fuzz/<kind>/urdf_loader/`, sorted, with its bytes.
fn inputs(kind: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../fuzz")
        .join(kind)
        .join("urdf_loader");
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = entries
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap();
            (p, bytes)
        })
        .collect()
}

#[test]
fn urdf_seeds_load() {
    let seeds = inputs("seeds");
    assert!(seeds.len() >= 3, "seed corpus missing");
    for (path, bytes) in &seeds {
        assert!(urdf_loader::run(bytes), "{}: does not load", path.display());
    }
}

#[test]
fn urdf_loader_regressions() {
    for (path, bytes) in inputs("regressions") {
        println!("{}", path.display());
        urdf_loader::run(&bytes);
    }
}
