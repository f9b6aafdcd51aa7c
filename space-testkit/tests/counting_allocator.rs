//! The counting allocator counts the calling thread's allocations, and only
//! those (own test binary: it installs the allocator).

use space_testkit::alloc::{allocations, allocations_during, CountingAllocator};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

#[test]
fn counts_allocations_and_reallocations_on_this_thread_only() {
    assert_eq!(allocations_during(|| ()), 0);
    let n = allocations_during(|| drop(std::hint::black_box(vec![1u8; 10])));
    assert_eq!(n, 1);
    let n = allocations_during(|| {
        let mut v: Vec<u64> = std::hint::black_box(Vec::with_capacity(1));
        v.extend(0..64); // one allocation, then reallocations
        drop(v);
    });
    assert!(n >= 2, "{n}");
    // Each thread counts its own: a thread's 1000 allocations do not reach
    // this thread's count (spawning and joining it allocate a few here).
    let before = allocations();
    let t = std::thread::spawn(|| {
        allocations_during(|| {
            for i in 0..1000u32 {
                drop(std::hint::black_box(Box::new(i)));
            }
        })
    });
    assert_eq!(t.join().unwrap(), 1000);
    let here = allocations() - before;
    assert!(here < 100, "{here}");
    let n = allocations_during(|| drop(std::hint::black_box(Vec::<u8>::new())));
    assert_eq!(n, 0);
}
