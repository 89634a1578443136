//! The simulator's configuration: `[simulation]` and its sub-tables, read by `hil-sim`.
//!
//! | table | what |
//! |---|---|
//! | `[simulation]` | seed, the lumped disturbance of eq. 16, the integration sub-step, the start pose |
//! | `[simulation.drive]` | what the emulated drives add to eq. 14: encoder, brake, quick stop |
//! | `[simulation.chain]` | axial compliance of each chain between screw nut and slider |
//! | `[simulation.perturbation]` | how the true plant differs from the nominal model |
//! | `[simulation.friction]` | friction of each slider (Coulomb, tanh-smoothed, plus viscous) |
//! | `[simulation.vision]` | the emulated binocular vision system |
//! | `[[simulation.fault]]` | faults injected on demand (`faults.rs`) |
//!
//! The model behind every key is in `docs/plant.md`; [`check_simulation`] gives the allowed
//! ranges.

use serde::{Deserialize, Serialize};

use crate::schema::Config;
use crate::validate::Checker;

/// The simulated plant (hil-sim) and the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationConfig {
    /// Seed of every random stream of the simulator (ChaCha8; see `docs/plant.md`).
    pub seed: u64,
    /// Amplitude of the lumped disturbance `d(t) = amplitude * rand` of eq. 16 (rad/s^3),
    /// added to each motor's `theta'''`; 0 turns it off.
    pub disturbance_amplitude: f64,
    /// How long each random sample of `d(t)` is held (us).
    pub disturbance_hold_us: u32,
    /// Plant integration sub-step (us); must divide `canopen.cycle_us`.
    pub sub_step_us: u32,
    /// How often the configuration-dependent rigid-body terms `M`, `C`, `G` are re-evaluated
    /// (us, a multiple of `sub_step_us`); the kinematics and chain forces are exact at every
    /// sub-step. Equal to `sub_step_us` for the reference (slowest) integration.
    pub dynamics_update_us: u32,
    /// Time a virtual drive or the vision node takes from power-on to its boot-up message (ms).
    pub boot_delay_ms: u32,
    /// Platform pose the plant is assembled at: `y` (mm).
    pub initial_y_mm: f64,
    /// Platform pose the plant is assembled at: `z` (mm).
    pub initial_z_mm: f64,
    /// Platform pose the plant is assembled at: `beta` (deg).
    pub initial_beta_deg: f64,
    /// The emulated drives.
    pub drive: DriveSimConfig,
    /// Axial compliance of the chains.
    pub chain: ChainComplianceConfig,
    /// True-versus-nominal parameter differences.
    pub perturbation: PerturbationConfig,
    /// Slider friction.
    pub friction: FrictionConfig,
    /// The emulated vision system.
    pub vision: VisionSimConfig,
    /// Faults hil-sim injects on demand, `[[simulation.fault]]` (`faults.rs`); none by default.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fault: Vec<crate::faults::SimFault>,
    /// Per-drive emulation choices, `[[simulation.emulation]]` (one per chain at most); a
    /// chain without one is the drive of `config/drive.eds` with the eq. 14 speed loop.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub emulation: Vec<DriveEmulation>,
}

/// The speed loop of an emulated drive in velocity modes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpeedLoop {
    /// The paper's eq. 14 loop (type 0: a steady-state error; a CSV target of 100 000 inc/s
    /// settles at about 108 000 with the default plant).
    #[default]
    Eq14,
    /// A PI speed loop like a commercial drive's: `w_cmd = w_ref + kp e + ki integral(e)`,
    /// `e = w_ref - w`, around the eq. 14 loop, at the SYNC rate: the target is reached in
    /// steady state (docs/hil-sim.md).
    Pi,
}

/// The default `speed_pi_kp`.
pub const DEFAULT_SPEED_PI_KP: f64 = 0.5;
/// The default `speed_pi_ki_per_s`.
pub const DEFAULT_SPEED_PI_KI_PER_S: f64 = 30.0;
/// The default `homing_time_ms`.
pub const DEFAULT_HOMING_TIME_MS: u32 = 50;

/// How one chain's drive is emulated (`[[simulation.emulation]]`, docs/hil-sim.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveEmulation {
    /// The chain 1..=4 whose drive this is.
    pub chain: u8,
    /// Speed loop in CSV/PV; absent: `eq14`.
    #[serde(default)]
    pub speed_loop: SpeedLoop,
    /// `speed_loop = "pi"`: proportional gain on the speed error (rad/s per rad/s).
    #[serde(default = "default_speed_pi_kp")]
    pub speed_pi_kp: f64,
    /// `speed_loop = "pi"`: integral gain on the speed error (1/s).
    #[serde(default = "default_speed_pi_ki_per_s")]
    pub speed_pi_ki_per_s: f64,
    /// The drive's dictionary from this EDS (relative to the configuration file) instead of
    /// `config/drive.eds`: its identity, read-only objects and fixed PDO mappings, its units
    /// (0x608F, 0x60A9, 0x6076 as its defaults give them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eds: Option<std::path::PathBuf>,
    /// Position actual at the home pose at power-on (increments): an incremental encoder
    /// that has not been homed yet; homing (mode 6) makes it 0x607C.
    #[serde(default)]
    pub power_on_position_increments: i32,
    /// How long the emulated homing takes (ms); the axis is at its home switch already, so it
    /// does not move.
    #[serde(default = "default_homing_time_ms")]
    pub homing_time_ms: u32,
    /// The home switch is never found: homing ends in a homing error (statusword bit 13).
    #[serde(default)]
    pub homing_error: bool,
}

fn default_speed_pi_kp() -> f64 {
    DEFAULT_SPEED_PI_KP
}
fn default_speed_pi_ki_per_s() -> f64 {
    DEFAULT_SPEED_PI_KI_PER_S
}
fn default_homing_time_ms() -> u32 {
    DEFAULT_HOMING_TIME_MS
}

impl SimulationConfig {
    /// The emulation of `chain`'s drive, if configured.
    pub fn emulation_of(&self, chain: u8) -> Option<&DriveEmulation> {
        self.emulation.iter().find(|e| e.chain == chain)
    }
}

/// What the emulated drives add to the motor model of eq. 14.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveSimConfig {
    /// Encoder resolution (increments per motor revolution) of position actual value 0x6064.
    pub encoder_increments_per_rev: u32,
    /// A disabled drive engages its holding brake (rotor locked) instead of letting the
    /// rotor coast with the power stage off.
    pub brake_when_disabled: bool,
    /// Deceleration of the quick-stop velocity ramp (rad/s^2 at the motor).
    pub quick_stop_decel_rad_s2: f64,
}

/// Axial compliance of each chain (screw, nut, bearings, coupling) between the screw nut and
/// the slider: `F = k (s - z(q) - err) + c (s' - z'(q))`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainComplianceConfig {
    /// Axial stiffness `k` of every chain (N/m).
    pub stiffness_n_per_m: f64,
    /// Damping ratio of the lowest slider-side mode at the initial pose; the damping `c` of
    /// every chain follows from it (stiffness-proportional damping, `docs/plant.md`).
    pub damping_ratio: f64,
}

/// How the true plant differs from the nominal model the gateway uses. Percentages: the true
/// value is `nominal * (1 + pct / 100)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerturbationConfig {
    /// Winding resistance `Rp` of every motor (%).
    pub r_p_pct: f64,
    /// Winding inductance `Lp` of every motor (%).
    pub l_p_pct: f64,
    /// Rotor inertia `J` of every motor (%).
    pub j_pct: f64,
    /// Torque constant `Ktp` of every motor (%): torque and back-EMF.
    pub k_tp_pct: f64,
    /// Every mass and inertia of the mechanism (%).
    pub mass_pct: f64,
    /// Geometry error of chains 1-4 (mm): the true slider position for a pose is the nominal
    /// one plus this offset.
    pub geometry_error_mm: [f64; 4],
}

/// Friction of each slider on its guide: `-(Fc tanh(v / w) + b v)` along the slider axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionConfig {
    /// Coulomb friction `Fc` of sliders 1-4 (N).
    pub coulomb_n: [f64; 4],
    /// Viscous friction `b` of sliders 1-4 (N s/m).
    pub viscous_n_s_per_m: [f64; 4],
    /// Velocity `w` of the tanh that smooths the Coulomb term near zero velocity (m/s).
    pub tanh_width_m_s: f64,
}

/// The emulated binocular vision system (the paper's pose measurement).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisionSimConfig {
    /// Measurement rate (Hz).
    pub rate_hz: f64,
    /// Age of a measurement when it is sent (ms).
    pub latency_ms: f64,
    /// Standard deviation of the white measurement noise in `y` (mm).
    pub noise_std_y_mm: f64,
    /// Standard deviation of the white measurement noise in `z` (mm).
    pub noise_std_z_mm: f64,
    /// Standard deviation of the white measurement noise in `beta` (deg).
    pub noise_std_beta_deg: f64,
    /// Constant measurement bias in `y` (mm).
    pub bias_y_mm: f64,
    /// Constant measurement bias in `z` (mm).
    pub bias_z_mm: f64,
    /// Constant measurement bias in `beta` (deg).
    pub bias_beta_deg: f64,
}

impl SimulationConfig {
    /// The initial pose in SI units (m, m, rad).
    pub fn initial_pose(&self) -> mechanism::Pose {
        mechanism::Pose::from_mm_deg(self.initial_y_mm, self.initial_z_mm, self.initial_beta_deg)
    }
}

/// Collects issues for the keys of `[simulation]`'s sub-tables and new keys.
/// `key[i]` in `min ..= max` for each of four values.
fn each(c: &mut Checker, key: &str, values: &[f64; 4], min: f64, max: f64) {
    for (i, v) in values.iter().enumerate() {
        c.range(&format!("{key}[{i}]"), *v, min, max);
    }
}

/// Checks the keys the simulator added to `[simulation]` (the original four are checked in
/// `validate.rs`); every message names the key and the allowed range.
pub(crate) fn check_simulation(config: &Config, c: &mut Checker) {
    let s = &config.simulation;
    c.int_range(
        "simulation.dynamics_update_us",
        s.dynamics_update_us.into(),
        1,
        100_000,
    );
    if s.sub_step_us > 0 && !s.dynamics_update_us.is_multiple_of(s.sub_step_us) {
        c.push(
            "simulation.dynamics_update_us",
            format!(
                "{} us must be a multiple of simulation.sub_step_us = {} us",
                s.dynamics_update_us, s.sub_step_us
            ),
        );
    }
    c.int_range(
        "simulation.boot_delay_ms",
        s.boot_delay_ms.into(),
        0,
        60_000,
    );
    c.range("simulation.initial_y_mm", s.initial_y_mm, -1000.0, 1000.0);
    c.range("simulation.initial_z_mm", s.initial_z_mm, -1000.0, 1000.0);
    c.range(
        "simulation.initial_beta_deg",
        s.initial_beta_deg,
        -90.0,
        90.0,
    );
    let pose_finite =
        s.initial_y_mm.is_finite() && s.initial_z_mm.is_finite() && s.initial_beta_deg.is_finite();
    let geometry = config.geometry_si();
    if pose_finite
        && geometry.validate().is_ok()
        && let Err(e) = geometry.configure(&s.initial_pose())
    {
        c.push(
            "simulation.initial_y_mm",
            format!(
                "the initial pose ({} mm, {} mm, {} deg) is outside the workspace: {e}; move \
                 it towards (0, 0, 0)",
                s.initial_y_mm, s.initial_z_mm, s.initial_beta_deg
            ),
        );
    }

    let d = &s.drive;
    c.int_range(
        "simulation.drive.encoder_increments_per_rev",
        d.encoder_increments_per_rev.into(),
        4,
        1 << 30,
    );
    c.positive(
        "simulation.drive.quick_stop_decel_rad_s2",
        d.quick_stop_decel_rad_s2,
        1e7,
    );

    for (i, e) in s.emulation.iter().enumerate() {
        let key = format!("simulation.emulation[{i}]");
        c.int_range(&format!("{key}.chain"), e.chain.into(), 1, 4);
        if s.emulation.iter().filter(|o| o.chain == e.chain).count() > 1 {
            c.push(
                format!("{key}.chain"),
                format!(
                    "chain {} has more than one [[simulation.emulation]]",
                    e.chain
                ),
            );
        }
        c.range(&format!("{key}.speed_pi_kp"), e.speed_pi_kp, 0.0, 10.0);
        c.range(
            &format!("{key}.speed_pi_ki_per_s"),
            e.speed_pi_ki_per_s,
            0.0,
            1000.0,
        );
        c.int_range(
            &format!("{key}.homing_time_ms"),
            e.homing_time_ms.into(),
            0,
            600_000,
        );
    }

    let ch = &s.chain;
    c.range(
        "simulation.chain.stiffness_n_per_m",
        ch.stiffness_n_per_m,
        1e4,
        1e10,
    );
    c.range("simulation.chain.damping_ratio", ch.damping_ratio, 0.0, 2.0);

    let p = &s.perturbation;
    for (key, v) in [
        ("simulation.perturbation.r_p_pct", p.r_p_pct),
        ("simulation.perturbation.l_p_pct", p.l_p_pct),
        ("simulation.perturbation.j_pct", p.j_pct),
        ("simulation.perturbation.k_tp_pct", p.k_tp_pct),
        ("simulation.perturbation.mass_pct", p.mass_pct),
    ] {
        c.range(key, v, -50.0, 100.0);
    }
    each(
        c,
        "simulation.perturbation.geometry_error_mm",
        &p.geometry_error_mm,
        -5.0,
        5.0,
    );

    let f = &s.friction;
    each(c, "simulation.friction.coulomb_n", &f.coulomb_n, 0.0, 1e4);
    each(
        c,
        "simulation.friction.viscous_n_s_per_m",
        &f.viscous_n_s_per_m,
        0.0,
        1e5,
    );
    c.range(
        "simulation.friction.tanh_width_m_s",
        f.tanh_width_m_s,
        1e-5,
        1.0,
    );

    let v = &s.vision;
    c.positive("simulation.vision.rate_hz", v.rate_hz, 10_000.0);
    c.range("simulation.vision.latency_ms", v.latency_ms, 0.0, 1000.0);
    c.range(
        "simulation.vision.noise_std_y_mm",
        v.noise_std_y_mm,
        0.0,
        100.0,
    );
    c.range(
        "simulation.vision.noise_std_z_mm",
        v.noise_std_z_mm,
        0.0,
        100.0,
    );
    c.range(
        "simulation.vision.noise_std_beta_deg",
        v.noise_std_beta_deg,
        0.0,
        10.0,
    );
    c.range("simulation.vision.bias_y_mm", v.bias_y_mm, -100.0, 100.0);
    c.range("simulation.vision.bias_z_mm", v.bias_z_mm, -100.0, 100.0);
    c.range(
        "simulation.vision.bias_beta_deg",
        v.bias_beta_deg,
        -10.0,
        10.0,
    );
}

#[cfg(test)]
mod tests {
    use crate::{ConfigError, DEFAULT_TOML, from_toml_str, load_default};

    fn issues(replace: &str, by: &str) -> Vec<String> {
        assert!(
            DEFAULT_TOML.contains(replace),
            "default.toml has no `{replace}`"
        );
        let text = DEFAULT_TOML.replacen(replace, by, 1);
        match from_toml_str(&text, "test.toml") {
            Err(ConfigError::Invalid { issues, .. }) => {
                issues.iter().map(ToString::to_string).collect()
            }
            other => panic!("expected validation issues, got {other:?}"),
        }
    }

    #[test]
    fn default_simulation_tables_load() {
        let c = load_default().expect("default config");
        let s = &c.simulation;
        assert_eq!(s.sub_step_us, 100);
        assert_eq!(s.dynamics_update_us % s.sub_step_us, 0);
        assert_eq!(s.chain.stiffness_n_per_m, 2.0e7);
        assert_eq!(s.perturbation.geometry_error_mm.len(), 4);
        assert!(s.vision.rate_hz > 0.0);
    }

    #[test]
    fn bad_simulation_keys_are_named_with_their_range() {
        let found = issues("damping_ratio = 0.1", "damping_ratio = -0.5");
        assert_eq!(found.len(), 1, "{found:?}");
        assert!(
            found[0].starts_with("simulation.chain.damping_ratio: -0.5"),
            "{found:?}"
        );
        assert!(found[0].contains("0 ..= 2"), "{found:?}");

        let found = issues(
            "geometry_error_mm = [0.02, -0.02, 0.01, 0.05]",
            "geometry_error_mm = [9.0, -0.02, 0.01, 0.05]",
        );
        assert!(
            found
                .iter()
                .any(|m| m.starts_with("simulation.perturbation.geometry_error_mm[0]: 9")),
            "{found:?}"
        );
    }

    #[test]
    fn dynamics_update_must_be_a_multiple_of_the_sub_step() {
        let found = issues("dynamics_update_us = 2000", "dynamics_update_us = 2050");
        assert_eq!(found.len(), 1, "{found:?}");
        assert!(
            found[0].contains("multiple of simulation.sub_step_us"),
            "{found:?}"
        );
    }

    #[test]
    fn initial_pose_outside_the_workspace_is_refused() {
        let found = issues("initial_y_mm = 0.0", "initial_y_mm = 400.0");
        assert!(
            found.iter().any(|m| m.contains("outside the workspace")),
            "{found:?}"
        );
    }
}
