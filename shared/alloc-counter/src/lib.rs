//! A global allocator wrapper that counts allocations made by the current thread while counting is
//! switched on. Tests and services install it with
//!
//! ```ignore
//! #[global_allocator]
//! static ALLOC: delta_alloc_counter::CountingAllocator = delta_alloc_counter::CountingAllocator;
//! ```
//!
//! and wrap the code under test in [`count_allocations`]. Counting is per thread so that a test
//! harness running other tests in parallel does not pollute the count.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

pub struct CountingAllocator;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

fn note() {
    // `try_with` because the allocator can run during thread teardown, after the locals are gone.
    let _ = COUNTING.try_with(|on| {
        if on.get() {
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        }
    });
}

// SAFETY: every call is forwarded unchanged to the system allocator, which upholds the
// `GlobalAlloc` contract; the counting touches only const-initialised thread-locals, which never
// allocate.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: same contract as ours, forwarded.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: same contract as ours, forwarded.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: same contract as ours, forwarded.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as ours, forwarded.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations (alloc, alloc_zeroed and realloc) made by this thread so far while counting.
pub fn allocations() -> u64 {
    COUNT.with(|c| c.get())
}

/// Switches counting on or off for this thread; returns the previous setting.
pub fn set_counting(on: bool) -> bool {
    COUNTING.with(|c| c.replace(on))
}

/// Runs `f` with counting on and returns its result with the number of allocations it made on
/// this thread. Only meaningful where [`CountingAllocator`] is the global allocator.
pub fn count_allocations<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let before = allocations();
    let was = set_counting(true);
    let r = f();
    set_counting(was);
    (r, allocations() - before)
}
