//! One gateway cycle of model work for one pose: IK, Jacobian, Jdot, M, C, G, and the
//! force distribution with chain 4 in force mode (target: at most 1 us).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use mechanism::nalgebra::Vector3;
use mechanism::{Dynamics, Geometry, MassProperties, Pose, chain4_force_mode, condition, min_norm};

fn bench(c: &mut Criterion) {
    let dynamics = Dynamics::new(Geometry::default_prototype(), MassProperties::default())
        .expect("valid model");
    let pose = Pose::from_mm_deg(35.0, -20.0, 4.0);
    let qd = Vector3::new(0.12, -0.08, 0.2);
    let qdd = Vector3::new(1.5, 2.0, -3.0);

    c.bench_function("cycle: IK+J+Jdot+MCG+tau+force split", |b| {
        b.iter(|| {
            let terms = dynamics
                .evaluate(black_box(&pose), black_box(&qd))
                .expect("in workspace");
            let tau = terms.inverse_dynamics(black_box(&qdd)).expect("finite");
            chain4_force_mode(&terms.jacobian, &tau, black_box(50.0)).expect("regular")
        });
    });

    c.bench_function("cycle + min_norm", |b| {
        b.iter(|| {
            let terms = dynamics
                .evaluate(black_box(&pose), black_box(&qd))
                .expect("in workspace");
            let tau = terms.inverse_dynamics(black_box(&qdd)).expect("finite");
            min_norm(&terms.jacobian, &tau).expect("regular")
        });
    });

    let g = dynamics.geometry();
    c.bench_function("IK + J only", |b| {
        b.iter(|| g.configure(black_box(&pose)).expect("in workspace"));
    });

    let sliders = g.inverse_kinematics(&pose).expect("in workspace");
    let z = Vector3::new(sliders[0], sliders[1], sliders[2]);
    c.bench_function("FK", |b| {
        b.iter(|| g.forward_kinematics(black_box(&z)).expect("reachable"));
    });

    let j = g.jacobian(&pose).expect("in workspace");
    c.bench_function("condition (closed form)", |b| {
        b.iter(|| condition(black_box(&j), g.characteristic_length()));
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
