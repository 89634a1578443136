//! One gateway cycle for four chains: IK and its derivatives at two instants, three observers,
//! three control laws, the dynamics feed-forward, the force distribution and the chain-4
//! torque (`CycleController::step`). Target: at most 5 us median.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use hilgate::control::{CycleController, CycleInput, ReferenceWindow};
use hilgate::trajectory::{self, CircleSpec, MotionLimits, Trajectory};

fn cycle(c: &mut Criterion) {
    let config = hilgate_config::load_default().expect("default config");
    let geometry = config.geometry_si();
    let plan = trajectory::circle(&geometry, &MotionLimits::default(), &CircleSpec::paper())
        .expect("circle");
    let mut ctl = CycleController::from_config(&config).expect("controller");
    let dt = ctl.settings().cycle_s;
    let pitch = geometry.pitch;
    // References on the full-speed circle; the "measured" angles are the references.
    let windows: Vec<(ReferenceWindow, CycleInput)> = (0..500)
        .map(|k| {
            let t = 2.0 + dt * f64::from(k);
            let th = trajectory::slider_jets(&geometry, &plan.sample(t))
                .expect("ik")
                .motor_angles(pitch);
            (
                ReferenceWindow::sample(&plan, t + dt, dt),
                CycleInput {
                    theta: [th.z[0], th.z[1], th.z[2]],
                    omega: None,
                    torque_nm: None,
                    missing: [false; 3],
                },
            )
        })
        .collect();
    let mut k = 0;
    c.bench_function(
        "cycle: 4 chains (IK x2, 3 observers, 3 laws, dynamics, forces)",
        |b| {
            b.iter(|| {
                let (w, input) = &windows[k % windows.len()];
                k += 1;
                black_box(ctl.step(black_box(input), black_box(w))).ok()
            });
        },
    );
    let mut k = 0;
    c.bench_function("cycle incl. trajectory sampling", |b| {
        b.iter(|| {
            let (_, input) = &windows[k % windows.len()];
            let t = 2.0 + dt * f64::from(u32::try_from(k % 500).unwrap_or(0));
            k += 1;
            black_box(ctl.step_trajectory(black_box(input), &plan, t + dt)).ok()
        });
    });
}

criterion_group!(benches, cycle);
criterion_main!(benches);
