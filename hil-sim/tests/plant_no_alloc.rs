//! Advancing the plant does not allocate: a counting global allocator (this test binary only)
//! sees no allocation on the test thread while the plant runs, drives switch modes and the
//! disturbance streams refill.

// A `GlobalAlloc` implementation needs `unsafe impl`; it only forwards to `System`.
#![allow(unsafe_code)]

mod plant_support;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use hil_sim::plant::{Chain, DriveInput, Plant};
use mechanism::nalgebra::Vector3;
use plant_support::{CYCLE_US, Circle, config, track};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn note() {
    if COUNTING.with(Cell::get) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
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

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn advancing_the_plant_does_not_allocate() {
    let c = config();
    let mut plant = Plant::new(&c).expect("plant");
    let circle = Circle::PAPER;
    COUNTING.with(|f| f.set(true));
    for k in 0..300u64 {
        let t = (k * CYCLE_US) as f64 * 1e-6;
        match k {
            0..100 => track(&mut plant, &c, &circle, t, None),
            100..200 => track(&mut plant, &c, &circle, t, Some(20.0)),
            200 => {
                plant
                    .set_drive_input(Chain::Two, DriveInput::QuickStop)
                    .unwrap();
                plant
                    .set_drive_input(Chain::Three, DriveInput::Disabled)
                    .unwrap();
                plant
                    .set_external_wrench(Vector3::new(1.0, 2.0, 0.1))
                    .unwrap();
            }
            _ => {}
        }
        plant.advance_to((k + 1) * CYCLE_US).expect("plant runs");
        let _ = plant.drive(Chain::One);
        let _ = plant.chain_forces();
        let _ = plant.state();
        let _ = plant.internal_force();
    }
    COUNTING.with(|f| f.set(false));
    assert_eq!(ALLOCATIONS.load(Ordering::Relaxed), 0);
}
