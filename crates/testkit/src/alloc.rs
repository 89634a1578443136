//! A global allocator that forwards to [`System`] and counts the allocations (and
//! reallocations) the current thread makes inside [`allocations_in`].
//!
//! A test binary installs it with
//!
//! ```text
//! #[global_allocator]
//! static GLOBAL: hilgate_testkit::alloc::Counting = hilgate_testkit::alloc::Counting;
//! ```
//!
//! Counting is per thread: tests running at once on other threads, and the test harness
//! itself, do not disturb the figure. Frees are not counted (releasing set-up memory is
//! allowed); without the allocator installed [`allocations_in`] returns 0 for everything, so
//! [`installed`] lets a test check it is there.

// A `GlobalAlloc` implementation needs `unsafe impl`; it only forwards to `System`.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The counting allocator (see the module doc).
#[derive(Debug, Clone, Copy, Default)]
pub struct Counting;

thread_local! {
    /// This thread is inside `allocations_in`.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    /// This thread's allocations while counting.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn note() {
    // `try_with`: an allocation while this thread's locals are being torn down is not counted
    // (and must not panic inside the allocator).
    let counting = COUNTING.try_with(Cell::get).unwrap_or(false);
    if counting {
        let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
    }
}

// SAFETY: every call is forwarded unchanged to the system allocator; the bookkeeping touches
// only const-initialised thread-locals, which never allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Runs `f` and returns how many allocations this thread made during it.
pub fn allocations_in(f: impl FnOnce()) -> usize {
    ALLOCATIONS.with(|a| a.set(0));
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.with(Cell::get)
}

/// Whether [`Counting`] is this binary's global allocator: a boxed value inside
/// [`allocations_in`] is seen.
pub fn installed() -> bool {
    allocations_in(|| drop(std::hint::black_box(Box::new(0u64)))) > 0
}
