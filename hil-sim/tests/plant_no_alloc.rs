//! Advancing the plant does not allocate: the counting global allocator of `testkit` (this test
//! binary only) sees no allocation on the test thread while the plant runs, drives switch modes and the
//! disturbance streams refill.

mod plant_support;

use hil_sim::plant::{Chain, DriveInput, Plant};
use mechanism::nalgebra::Vector3;
use plant_support::{CYCLE_US, Circle, config, track};
use testkit::alloc::{Counting, allocations_in, installed};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn advancing_the_plant_does_not_allocate() {
    let c = config();
    let mut plant = Plant::new(&c).expect("plant");
    let circle = Circle::PAPER;
    assert!(installed(), "the counting allocator counts");
    let n = allocations_in(|| {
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
    });
    assert_eq!(n, 0, "allocations while the plant ran");
}
