//! A counting global allocator for the tests that check a hot path allocates nothing.
//!
//! A test binary installs it and reads this thread's count around the code under test:
//!
//! ```ignore
//! #[global_allocator]
//! static A: placed_testkit::alloc::Counting = placed_testkit::alloc::Counting;
//!
//! let before = placed_testkit::alloc::allocations();
//! // ... the code that must not allocate ...
//! assert_eq!(placed_testkit::alloc::allocations() - before, 0);
//! ```
//!
//! Only allocations (and reallocations) made by the calling thread are counted, so other
//! tests running in parallel threads do not disturb the count.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

/// The system allocator, counting this thread's allocations and reallocations.
#[derive(Clone, Copy, Debug, Default)]
pub struct Counting;

// SAFETY: forwards every call to the system allocator unchanged; the counter is a
// thread-local `Cell` (`try_with`: no panic during thread teardown).
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(p, l, n) }
    }
}

/// Allocations and reallocations made by this thread so far (with [`Counting`] installed as
/// the global allocator; 0 otherwise).
pub fn allocations() -> u64 {
    COUNT.with(|c| c.get())
}
