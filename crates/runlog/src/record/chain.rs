//! `/chain/1` .. `/chain/4`: one chain's controller state per cycle (`hilgate.ChainState`).
//!
//! The quantities follow the backstepping sliding-mode law of docs (shared notes
//! `control-law.md`): errors e1 = theta - theta_d, e2, e3, the sliding variable
//! s = k1 e1 + k2 e2 + e3, the adaptive estimate dhat (dhat' = gamma s) and the switching
//! term that stands in for sgn(s).

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::{Payload, boolean, integer, nan_if_null, number, one_of, t_us};

/// The drive's cyclic mode, which says what [`ChainRecord::target`] means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DriveMode {
    /// Cyclic synchronous velocity: `target` is the target velocity (0x60FF).
    Csv,
    /// Cyclic synchronous torque: `target` is the target torque (0x6071).
    Cst,
}

/// One chain's controller state in one cycle.
///
/// A quantity that does not apply in a mode (e.g. `u` of the force-controlled chain) is NaN,
/// written as JSON `null` (and read back as NaN).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ChainRecord {
    /// Time of the cycle (us, run time base).
    pub t_us: u64,
    /// Chain number, 1..=4 (chain 4 is the redundant, force-controlled one). A record with
    /// another number is not written (counted in [`crate::RunStats::invalid`]).
    pub chain: u8,
    /// Desired motor angle (rad).
    #[serde(deserialize_with = "nan_if_null")]
    pub theta_d_rad: f64,
    /// Motor angle, from the drive's position actual value (rad).
    #[serde(deserialize_with = "nan_if_null")]
    pub theta_rad: f64,
    /// Motor speed, observer estimate (rad/s).
    #[serde(deserialize_with = "nan_if_null")]
    pub theta_dot_rad_s: f64,
    /// Motor acceleration, observer estimate (rad/s^2).
    #[serde(deserialize_with = "nan_if_null")]
    pub theta_ddot_rad_s2: f64,
    /// Control input u of the motor model (eq. 14): the "Kv-scaled speed", u = Kv w_ref,
    /// in the controller's units.
    #[serde(deserialize_with = "nan_if_null")]
    pub u: f64,
    /// Sliding variable s = k1 e1 + k2 e2 + e3 (rad/s^2).
    #[serde(deserialize_with = "nan_if_null")]
    pub s: f64,
    /// Adaptive estimate of the lumped disturbance D (rad/s^3).
    #[serde(deserialize_with = "nan_if_null")]
    pub dhat: f64,
    /// w, what stands in for sgn(s): sgn(s) for smc and paper, the shunting neuron's output
    /// x/B for bio (in [-D/B, 1]), 0 for pd; dimensionless.
    #[serde(deserialize_with = "nan_if_null")]
    pub switching: f64,
    /// Slider force of this chain from the force distribution (eq. 12) (N).
    #[serde(deserialize_with = "nan_if_null")]
    pub force_n: f64,
    /// What was sent to the drive: CSV target velocity (0x60FF) (drive velocity units), or
    /// CST target torque (0x6071) (per mille of rated torque).
    pub target: i32,
    /// The drive mode that gives `target` its meaning.
    pub mode: DriveMode,
    /// Following error theta_d - theta (rad).
    #[serde(deserialize_with = "nan_if_null")]
    pub following_error_rad: f64,
    /// The online identification of the rotor inertia (chains 1-3, when
    /// `controller.identification` is on; absent otherwise, and in logs written before it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identification: Option<ChainIdentification>,
}

/// One chain's online identification in one cycle (docs/control.md section 10d).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ChainIdentification {
    /// Identified rotor inertia J (kg m^2).
    pub j_kg_m2: f64,
    /// Whether the law uses it (enough excited samples).
    pub in_use: bool,
}

impl ChainRecord {
    /// Chain numbers that have a topic.
    pub const CHAINS: core::ops::RangeInclusive<u8> = 1..=4;
}

impl Payload for ChainRecord {
    const SCHEMA_NAME: &'static str = "hilgate.ChainState";
    const TITLE: &'static str = "One chain's controller state in one control cycle";

    fn properties() -> Value {
        json!({
            "t_us": t_us(),
            "chain": integer("chain number (4: the redundant, force-controlled chain)", 1, 4),
            "theta_d_rad": number("desired motor angle [rad]"),
            "theta_rad": number("motor angle from the drive's position actual value [rad]"),
            "theta_dot_rad_s": number("motor speed, observer estimate [rad/s]"),
            "theta_ddot_rad_s2": number("motor acceleration, observer estimate [rad/s^2]"),
            "u": number("control input u (Kv-scaled speed, u = Kv w_ref) [controller units]"),
            "s": number("sliding variable s = k1 e1 + k2 e2 + e3 [rad/s^2]"),
            "dhat": number("adaptive disturbance estimate [rad/s^3]"),
            "switching": number("w, the term in place of sgn(s): sgn(s) (smc, paper), shunting output x/B (bio), 0 (pd) [1]"),
            "force_n": number("slider force from the force distribution [N]"),
            "target": integer(
                "sent to the drive: csv target velocity 0x60FF [drive units] or cst target \
                 torque 0x6071 [per mille of rated torque]",
                i64::from(i32::MIN),
                i32::MAX as u64,
            ),
            "mode": one_of("drive mode: csv (velocity) or cst (torque)", &["csv", "cst"]),
            "following_error_rad": number("following error theta_d - theta [rad]"),
            "identification": {
                "type": "object",
                "description": "online identification of the rotor inertia (controller.identification; absent when off)",
                "properties": {
                    "j_kg_m2": { "type": "number", "description": "identified rotor inertia J [kg m^2]" },
                    "in_use": boolean("the law uses the identified J (enough excited samples)"),
                },
                "required": ["j_kg_m2", "in_use"],
            },
        })
    }

    fn required() -> &'static [&'static str] {
        &[
            "t_us",
            "chain",
            "theta_d_rad",
            "theta_rad",
            "theta_dot_rad_s",
            "theta_ddot_rad_s2",
            "u",
            "s",
            "dhat",
            "switching",
            "force_n",
            "target",
            "mode",
            "following_error_rad",
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serialises_and_matches_its_schema() {
        let r = ChainRecord {
            t_us: 2000,
            chain: 4,
            theta_d_rad: 1.0,
            theta_rad: 0.5,
            theta_dot_rad_s: 0.25,
            theta_ddot_rad_s2: -2.0,
            u: f64::NAN,
            s: 0.0,
            dhat: 3.0,
            switching: -1.0,
            force_n: 12.5,
            target: -300,
            mode: DriveMode::Cst,
            following_error_rad: 0.5,
            identification: None,
        };
        let v = serde_json::to_value(r).unwrap();
        assert_eq!(v["mode"], "cst");
        assert_eq!(v["u"], Value::Null);
        assert_eq!(v["target"], -300);
        crate::record::test_util::assert_matches_schema(&r);
        let back: ChainRecord = serde_json::from_value(v).unwrap();
        assert!(back.u.is_nan());
        assert_eq!(ChainRecord { u: 0.0, ..back }, ChainRecord { u: 0.0, ..r });
    }
}
