//! A counting global allocator for the "does not allocate" tests.
//!
//! A test binary installs it as its global allocator and measures a closure:
//!
//! ```
//! use space_testkit::alloc::{allocations_during, CountingAllocator};
//!
//! #[global_allocator]
//! static ALLOC: CountingAllocator = CountingAllocator;
//!
//! fn main() {
//!     let mut v = Vec::with_capacity(8);
//!     assert_eq!(allocations_during(|| v.extend_from_slice(&[1u8; 8])), 0);
//!     assert_eq!(allocations_during(|| v.push(9)), 1); // the growth
//! }
//! ```
//!
//! Allocations are counted per thread, so the test harness's other threads
//! (other tests, output capture) never count; the code measured is expected
//! to run on the calling thread.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    /// `alloc`, `alloc_zeroed` and `realloc` calls made on this thread.
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

fn note() {
    // `try_with`: the allocator runs while thread-locals are torn down too.
    let _ = COUNT.try_with(|c| c.set(c.get() + 1));
}

/// The system allocator, counting every allocation and reallocation on the
/// calling thread. Install it with `#[global_allocator]` in the test binary.
#[derive(Clone, Copy, Debug, Default)]
pub struct CountingAllocator;

// SAFETY: every call is forwarded unchanged to `System`, whose contract is the
// caller's; counting touches only a const-initialised thread-local `Cell`
// (no allocation, no destructor).
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: the caller upholds `GlobalAlloc::alloc`'s contract.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: `ptr` came from this allocator, i.e. from `System`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from this allocator, i.e. from `System`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations made on the calling thread so far.
pub fn allocations() -> usize {
    COUNT.with(Cell::get)
}

/// Allocations made on the calling thread while `f` runs.
///
/// # Panics
///
/// If [`CountingAllocator`] is not the binary's global allocator (every
/// measurement would read 0 and prove nothing).
pub fn allocations_during(f: impl FnOnce()) -> usize {
    assert_installed();
    let before = allocations();
    f();
    allocations() - before
}

/// Panics unless an allocation on this thread is counted.
fn assert_installed() {
    let before = allocations();
    drop(std::hint::black_box(Box::new(0u64)));
    assert!(
        allocations() > before,
        "space_testkit::alloc::CountingAllocator is not this binary's #[global_allocator]"
    );
}
