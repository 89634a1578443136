//! Helpers shared by the plant tests: configurations and a simple position loop standing in
//! for the gateway's controller.

#![allow(dead_code)]

use core::f64::consts::PI;

use hil_sim::plant::{Chain, DriveInput, Plant};
use hilgate_config::Config;
use mechanism::Pose;
use mechanism::nalgebra::Vector3;

/// The default configuration.
pub(crate) fn config() -> Config {
    hilgate_config::load_default().expect("default config")
}

/// The default configuration with no disturbance, no friction and no perturbation.
pub(crate) fn quiet_config() -> Config {
    let mut c = config();
    let s = &mut c.simulation;
    s.disturbance_amplitude = 0.0;
    s.friction.coulomb_n = [0.0; 4];
    s.friction.viscous_n_s_per_m = [0.0; 4];
    let p = &mut s.perturbation;
    p.r_p_pct = 0.0;
    p.l_p_pct = 0.0;
    p.j_pct = 0.0;
    p.k_tp_pct = 0.0;
    p.mass_pct = 0.0;
    p.geometry_error_mm = [0.0; 4];
    c
}

/// Motor angles (rad) the gateway would command for `pose`: the nominal inverse kinematics,
/// relative to the nominal home (eq. 9).
pub(crate) fn nominal_angles(config: &Config, pose: &Pose) -> [f64; 4] {
    let g = config.geometry_si();
    let z = g.inverse_kinematics(pose).expect("pose in the workspace");
    let home = g.home_sliders().expect("valid geometry");
    [0, 1, 2, 3].map(|i| (z[i] - home[i]) * 2.0 * PI / g.pitch)
}

/// A proportional position loop on the motor angle: `w_ref = kp (theta_ref - theta)`, set on
/// every chain in `chains`.
pub(crate) fn position_loop(plant: &mut Plant, chains: &[Chain], targets: &[f64; 4], kp: f64) {
    for &c in chains {
        let theta = plant.drive(c).position_rad;
        let rad_s = kp * (targets[c.index()] - theta);
        plant
            .set_drive_input(c, DriveInput::Velocity { rad_s })
            .expect("finite target");
    }
}

/// Gain of the test position loops (1/s).
pub(crate) const KP: f64 = 20.0;
/// The gateway's cycle (us).
pub(crate) const CYCLE_US: u64 = 2000;

/// A circle through the zero pose in the Y-Z plane, `y = r sin(phi)`, `z = r (1 - cos(phi))`,
/// `beta = 0`, whose angular rate `phi'` ramps smoothly (`(1 - cos)/2`) from 0 to `omega` over
/// `ramp_s`, so that it starts at rest (the paper's circle: `r = 50 mm`, `omega = pi rad/s`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Circle {
    pub(crate) radius_m: f64,
    pub(crate) omega: f64,
    pub(crate) ramp_s: f64,
}

impl Circle {
    pub(crate) const PAPER: Self = Self {
        radius_m: 0.05,
        omega: PI,
        ramp_s: 1.0,
    };

    /// `(phi, phi', phi'')`.
    fn phase(&self, t: f64) -> (f64, f64, f64) {
        let (w, tr) = (self.omega, self.ramp_s);
        if t < tr {
            let x = PI * t / tr;
            (
                0.5 * w * (t - tr / PI * x.sin()),
                0.5 * w * (1.0 - x.cos()),
                0.5 * w * PI / tr * x.sin(),
            )
        } else {
            (0.5 * w * tr + w * (t - tr), w, 0.0)
        }
    }

    pub(crate) fn pose(&self, t: f64) -> Pose {
        let (s, c) = self.phase(t).0.sin_cos();
        Pose::new(self.radius_m * s, self.radius_m * (1.0 - c), 0.0)
    }

    pub(crate) fn rate(&self, t: f64) -> Vector3<f64> {
        let (phi, dphi, _) = self.phase(t);
        let (s, c) = phi.sin_cos();
        Vector3::new(c, s, 0.0) * (self.radius_m * dphi)
    }

    pub(crate) fn accel(&self, t: f64) -> Vector3<f64> {
        let (phi, dphi, ddphi) = self.phase(t);
        let (s, c) = phi.sin_cos();
        let r = self.radius_m;
        Vector3::new(c, s, 0.0) * (r * ddphi) + Vector3::new(-s, c, 0.0) * (r * dphi * dphi)
    }
}

/// The inputs of one gateway cycle tracking `circle` at time `t`: chains 1-3 (and 4 when
/// `f4` is `None`) get velocity feed-forward `(2 pi / p) J qd_d` plus the position loop;
/// with `f4 = Some(f)` chain 4 gets the torque for `f` newtons plus its rotor's inertia
/// `J_m theta4''_d` (without it the 0.32 kg m^2 rotor could not follow the carriage).
pub(crate) fn track(plant: &mut Plant, config: &Config, circle: &Circle, t: f64, f4: Option<f64>) {
    let g = config.geometry_si();
    let pose = circle.pose(t);
    let cfg = g.configure(&pose).expect("circle in the workspace");
    let targets = nominal_angles(config, &pose);
    let per_m = 2.0 * PI / g.pitch;
    let rates = cfg.jacobian() * circle.rate(t) * per_m;
    let chains: &[Chain] = if f4.is_some() {
        &Chain::ALL[..3]
    } else {
        &Chain::ALL
    };
    for &c in chains {
        let i = c.index();
        let theta = plant.drive(c).position_rad;
        let rad_s = rates[i] + KP * (targets[i] - theta);
        plant
            .set_drive_input(c, DriveInput::Velocity { rad_s })
            .expect("finite");
    }
    if let Some(f) = f4 {
        // z4 = -y: theta4'' = -(2 pi / p) y''.
        let rotor = config.motor_params().j * (-circle.accel(t)[0] * per_m);
        let nm = config.screw().load_torque(f).expect("finite") + rotor;
        plant
            .set_drive_input(Chain::Four, DriveInput::Torque { nm })
            .expect("finite");
    }
}
