//! The default integration (rigid-body terms re-evaluated every `dynamics_update_us`, the
//! kinematics expanded to second order in between) against the reference that evaluates
//! everything exactly at every sub-step, on the paper's circle with everything switched on.

mod plant_support;

use hil_sim::plant::Plant;
use plant_support::{CYCLE_US, Circle, config, track};

/// Pose (m, m, rad) and chain forces (N) every cycle over 2 s.
fn run(dynamics_update_us: u32) -> Vec<([f64; 3], [f64; 4])> {
    let mut c = config();
    c.simulation.dynamics_update_us = dynamics_update_us;
    let mut plant = Plant::new(&c).expect("plant");
    let circle = Circle::PAPER;
    let mut out = Vec::new();
    for k in 0..1000u64 {
        track(&mut plant, &c, &circle, (k * CYCLE_US) as f64 * 1e-6, None);
        plant.advance_to((k + 1) * CYCLE_US).expect("plant runs");
        let q = plant.pose().to_vector();
        let f = plant.chain_forces();
        out.push(([q[0], q[1], q[2]], [f[0], f[1], f[2], f[3]]));
    }
    out
}

#[test]
fn held_rigid_body_terms_stay_close_to_the_exact_integration() {
    let exact = run(100);
    let mut f_scale = 0.0f64;
    for &(_, f) in &exact {
        f_scale = f.iter().fold(f_scale, |m, v| m.max(v.abs()));
    }
    let default = config().simulation.dynamics_update_us;
    for update in [500, 1000, 2000, 5000] {
        let held = run(update);
        let (mut dq, mut dbeta, mut df) = (0.0f64, 0.0f64, 0.0f64);
        for ((qa, fa), (qb, fb)) in exact.iter().zip(&held) {
            dq = dq.max((qa[0] - qb[0]).abs()).max((qa[1] - qb[1]).abs());
            dbeta = dbeta.max((qa[2] - qb[2]).abs());
            for i in 0..4 {
                df = df.max((fa[i] - fb[i]).abs());
            }
        }
        println!(
            "dynamics_update_us = {update} vs exact every sub-step, paper's circle 2 s: \
             max |dy|, |dz| {:.3} nm, |dbeta| {:.2e} deg, |dF| {df:.4} N (of {f_scale:.0} N)",
            dq * 1e9,
            dbeta.to_degrees()
        );
        if update == default {
            assert!(dq < 10e-9, "{dq}");
            assert!(df < 0.1, "{df}");
        }
    }
}
