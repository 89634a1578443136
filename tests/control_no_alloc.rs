//! The per-cycle path allocates nothing: a counting global allocator around 2000 cycles of
//! `CycleController::step_trajectory` (trajectory sampling, IK, observers, laws, dynamics,
//! force distribution, chain-4 torque), for every law.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use hilgate::control::{ControllerKind, CycleController, CycleInput, CycleSettings};
use hilgate::trajectory::{self, CircleSpec, MotionLimits, Trajectory};
use mechanism::{Dynamics, MassProperties, MotorParams, Screw};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator; only counts.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn cycle_controller_never_allocates() {
    let config = hilgate_config::load_default().unwrap();
    let geometry = config.geometry_si();
    let plan = trajectory::circle(&geometry, &MotionLimits::default(), &CircleSpec::paper())
        .expect("plan");
    for kind in ControllerKind::ALL {
        let settings = CycleSettings {
            kind,
            ..CycleSettings::from_config(&config)
        };
        let dynamics = Dynamics::new(geometry, MassProperties::default()).unwrap();
        let mut ctl =
            CycleController::new(dynamics, MotorParams::paper(), Screw::default(), settings)
                .unwrap();
        let dt = settings.cycle_s;
        let pitch = geometry.pitch;
        let mut faults = 0u32;
        ALLOCATIONS.store(0, Ordering::SeqCst);
        COUNTING.store(true, Ordering::SeqCst);
        for k in 0..2000u32 {
            let t = f64::from(k) * dt;
            // "Measured" angles: the reference with a small offset.
            let th = trajectory::slider_jets(&geometry, &plan.sample(t))
                .map(|s| s.motor_angles(pitch))
                .unwrap_or_default();
            let input = CycleInput {
                theta: [th.z[0] + 1e-3, th.z[1] - 1e-3, th.z[2]],
                omega: (k % 2 == 0).then_some([th.zd[0], th.zd[1], th.zd[2]]),
            };
            if ctl.step_trajectory(&input, &plan, t + dt).is_err() {
                faults += 1; // errors are Copy values: no allocation either
            }
        }
        COUNTING.store(false, Ordering::SeqCst);
        let n = ALLOCATIONS.load(Ordering::SeqCst);
        assert_eq!(n, 0, "{} allocated {n} times in 2000 cycles", kind.name());
        // The printed law cannot follow (its output is bounded to ~15); the others do.
        if kind != ControllerKind::Paper {
            assert_eq!(faults, 0, "{}", kind.name());
        }
    }
}
