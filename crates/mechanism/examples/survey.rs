//! Prints the figures `docs/model.md` quotes for the default prototype: workspace margins,
//! leg angles and conditioning over the working range and the paper's paths, the singular
//! `beta`, the static slider forces and the motor figures.
//!
//! Run with `cargo run --release -p hilgate-mechanism --example survey`.

use std::f64::consts::PI;

use mechanism::nalgebra::{Matrix3, Vector3};
use mechanism::{
    Dynamics, Geometry, MassProperties, MotorParams, Pose, Screw, chain4_force_mode, min_norm,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let g = Geometry::default_prototype();
    let dynamics = Dynamics::new(g, MassProperties::default())?;

    let mut cond = (f64::INFINITY, 0.0f64);
    let mut margin = f64::INFINITY;
    let mut angle = 0.0f64;
    let mut hadamard = f64::INFINITY;
    for iy in -60..=60 {
        for iz in -60..=60 {
            for ib in -10..=10 {
                let c = g.configure(&Pose::from_mm_deg(
                    f64::from(iy),
                    f64::from(iz),
                    f64::from(ib),
                ))?;
                let k = g.condition(&c.jacobian());
                cond = (cond.0.min(k), cond.1.max(k));
                margin = margin.min(c.workspace_margin());
                angle = angle.max(c.leg_angles().abs().max());
                let j123: Matrix3<f64> = c.jacobian().fixed_rows::<3>(0).into_owned();
                let cols = j123.column(0).norm() * j123.column(1).norm() * j123.column(2).norm();
                hadamard = hadamard.min(j123.determinant().abs() / cols);
            }
        }
    }
    println!("box y,z in [-60,60] mm, beta in [-10,10] deg:");
    println!("  condition {:.3} .. {:.3}", cond.0, cond.1);
    println!("  min workspace margin {:.1} mm", margin * 1e3);
    println!("  max leg angle {:.2} deg", angle.to_degrees());
    println!("  min Hadamard ratio of J_123 {hadamard:.3}");

    let mut worst = 0.0f64;
    for k in 0..=400 {
        let t = f64::from(k) / 200.0;
        let pose = Pose::from_mm_deg(50.0 * (PI * t).cos(), 50.0 * (PI * t).sin(), 0.0);
        worst = worst.max(g.condition(&g.jacobian(&pose)?));
    }
    println!("circle r = 50 mm: max condition {worst:.3}");

    // Singular beta: J[2,2] = c3 changes sign.
    let c3 = |b: f64| g.jacobian(&Pose::new(0.0, 0.0, b)).map(|j| j[(2, 2)]);
    let (mut lo, mut hi) = (0.0, 80f64.to_radians());
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if c3(mid)? > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    println!("chain-3 singularity at beta = {:.2} deg", lo.to_degrees());
    for b in [10.0, 20.0, 30.0, 45.0] {
        let k = g.condition(&g.jacobian(&Pose::from_mm_deg(0.0, 0.0, b))?);
        println!("  condition at beta = {b} deg: {k:.2}");
    }
    // Largest |y| before legs 1/2 are horizontal.
    println!(
        "y limit at z = 0: +-{:.1} mm",
        (g.l1 - (g.big_r - g.r)) * 1e3
    );

    let t = dynamics.evaluate(&Pose::ZERO, &Vector3::zeros())?;
    println!("M(0) = {:?}", t.m.as_slice());
    println!("G(0) = {:?}", t.g.as_slice());
    println!(
        "static F, f4 = 0: {:?}",
        chain4_force_mode(&t.jacobian, &t.g, 0.0)?.as_slice()
    );
    println!(
        "static F, min norm: {:?}",
        min_norm(&t.jacobian, &t.g)?.as_slice()
    );

    let m = MotorParams::paper();
    println!(
        "motor: a1 {:.3} a2 {:.2} b {:.3} poles {:?} dc gain {:.4}",
        m.a1()?,
        m.a2()?,
        m.b()?,
        m.poles()?.map(|p| p.re),
        m.dc_speed_gain()?
    );
    let s = Screw::default();
    println!(
        "screw 4 mm, eta 0.9: Kc {:.3e} A/N, reflected rotor mass {:.3e} kg",
        s.kc(m.torque_constant()?)?,
        s.reflected_mass(m.j)?
    );
    Ok(())
}
