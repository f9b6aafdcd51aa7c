//! Replays the fuzzers' seeds and kept inputs (`fuzz/seeds/<target>/`,
//! `fuzz/regressions/<target>/`) for the MCAP reader and the action adapter
//! through the fuzz targets' own harnesses and invariants, on stable.
//!
//! The harnesses live in the fuzz crate (`fuzz/src/`, see `fuzz/README.md`)
//! and are included here by path, so the fuzz targets and these tests check
//! exactly the same things.

use std::alloc::{GlobalAlloc, Layout, System};

use space_testkit::fuzz::{regressions, seeds};

/// The largest single allocation allowed here, as `-malloc_limit_mb` in the
/// fuzz runs: the MCAP reader's record length limit is 256 MiB.
const MAX_ALLOCATION: usize = 512 << 20;

/// The system allocator, refusing any allocation above [`MAX_ALLOCATION`]
/// (the process then aborts, naming the size), so an absurd allocation
/// fails these tests as it fails the fuzz runs.
struct Capped;

// SAFETY: forwards to `System`; refusing an allocation (null) is allowed.
unsafe impl GlobalAlloc for Capped {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > MAX_ALLOCATION {
            return std::ptr::null_mut();
        }
        // SAFETY: the caller's contract is `System`'s.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() > MAX_ALLOCATION {
            return std::ptr::null_mut();
        }
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Capped = Capped;

#[cfg(feature = "mcap")]
#[path = "../../fuzz/src/mcap_reader.rs"]
mod mcap_reader;

#[path = "../../fuzz/src/adapter_update.rs"]
mod adapter_update;

#[cfg(feature = "mcap")]
#[test]
fn mcap_reader_seeds_read_cleanly() {
    let seeds = seeds("mcap_reader");
    assert!(seeds.len() >= 3, "seed corpus missing");
    for (path, bytes) in &seeds {
        let (episodes, failed) = mcap_reader::run(bytes);
        assert!(
            !failed && episodes >= 2,
            "{}: {episodes} episodes, failed {failed}",
            path.display()
        );
    }
}

#[cfg(feature = "mcap")]
#[test]
fn mcap_reader_regressions() {
    for (path, bytes) in regressions("mcap_reader") {
        println!("{}", path.display());
        mcap_reader::run(&bytes);
    }
}

#[test]
fn adapter_seeds_are_accepted() {
    let seeds = seeds("adapter_update");
    assert!(seeds.len() >= 4, "seed corpus missing");
    for (path, bytes) in &seeds {
        assert!(
            adapter_update::run(bytes),
            "{}: parameters refused",
            path.display()
        );
    }
}

#[test]
fn adapter_update_regressions() {
    for (path, bytes) in regressions("adapter_update") {
        println!("{}", path.display());
        adapter_update::run(&bytes);
    }
}
