//! Lockstep determinism: the same seed and the same input sequence give bit-identical
//! states; a different seed gives a different state; how the time is chunked into
//! `advance_to` calls does not matter.

mod plant_support;

use hil_sim::plant::{Chain, DriveInput, Plant, PlantState};
use plant_support::{CYCLE_US, Circle, config, track};
use proptest::prelude::*;

/// Runs the paper's circle for `cycles` gateway cycles with the default configuration
/// (disturbance, perturbations, friction all on) and `seed`.
fn run(seed: u64, cycles: u64) -> PlantState {
    let mut c = config();
    c.simulation.seed = seed;
    let mut plant = Plant::new(&c).expect("plant");
    let circle = Circle::PAPER;
    for k in 0..cycles {
        let t = (k * CYCLE_US) as f64 * 1e-6;
        track(&mut plant, &c, &circle, t, Some(20.0));
        plant.advance_to((k + 1) * CYCLE_US).expect("plant runs");
    }
    plant.state()
}

#[test]
fn same_seed_same_inputs_give_bit_identical_states() {
    let cycles = 500; // 1 s, 10 000 sub-steps
    let (a, b) = (run(7, cycles), run(7, cycles));
    assert_eq!(a.t_us, 1_000_000);
    assert_eq!(a.bits(), b.bits());
    assert_eq!(a.rng_words, b.rng_words);
    assert!(
        a.rng_words.iter().all(|&w| w > 0),
        "the disturbance streams were drawn from"
    );

    let other = run(8, cycles);
    let differing = a
        .bits()
        .iter()
        .zip(other.bits())
        .filter(|(x, y)| *x != y)
        .count();
    println!("seed 7 vs seed 8 after 1 s: {differing} of 33 state words differ");
    assert!(differing > 20, "{differing}");
    assert_ne!(a.disturbance, other.disturbance);
}

fn constant_input_plant() -> Plant {
    let mut plant = Plant::new(&config()).expect("plant");
    for (c, w) in Chain::ALL.into_iter().zip([3.0, -2.0, 1.0, 0.5]) {
        plant
            .set_drive_input(c, DriveInput::Velocity { rad_s: w })
            .unwrap();
    }
    plant
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]

    /// Chunking the same 50 ms into arbitrary `advance_to` / `advance_by` / `step` calls
    /// reaches the bit-identical state.
    #[test]
    fn chunking_does_not_matter(chunks in prop::collection::vec(1u64..3000, 1..40)) {
        let end = 50_000;
        let mut whole = constant_input_plant();
        whole.advance_to(end).unwrap();
        let mut chunked = constant_input_plant();
        for (i, dt) in chunks.iter().enumerate() {
            if chunked.clock_us() + dt > end {
                break;
            }
            if i % 3 == 2 && chunked.clock_us() + 100 <= end {
                chunked.step().unwrap();
            } else {
                chunked.advance_by(*dt).unwrap();
            }
        }
        chunked.advance_to(end).unwrap();
        prop_assert_eq!(chunked.now_us(), end);
        prop_assert_eq!(whole.state().bits(), chunked.state().bits());
    }
}
