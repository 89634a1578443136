//! The counting allocator counts what the no-allocation tests rely on: this thread's
//! allocations and reallocations inside `allocations_in`, nothing outside it, nothing of other
//! threads.

use hilgate_testkit::alloc::{Counting, allocations_in, installed};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn counts_allocations_and_reallocations_of_this_thread_only() {
    assert!(installed());
    assert_eq!(allocations_in(|| {}), 0);
    assert_eq!(
        allocations_in(|| drop(std::hint::black_box(Box::new([0u8; 64])))),
        1
    );
    let mut v: Vec<u64> = Vec::with_capacity(1);
    let n = allocations_in(|| {
        v.push(1);
        v.push(2); // grows: one reallocation
    });
    assert_eq!(n, 1);
    // Frees are not counted: dropping set-up memory inside the window is allowed.
    assert_eq!(allocations_in(|| drop(v)), 0);
    // Another thread's allocations while this one counts are not this thread's.
    let other = std::thread::spawn(|| {
        for _ in 0..100 {
            drop(std::hint::black_box(vec![0u8; 128]));
        }
    });
    let n = allocations_in(|| {
        std::thread::sleep(std::time::Duration::from_millis(20));
    });
    other.join().unwrap();
    assert_eq!(n, 0);
}
