//! `/pose/desired`, `/pose/actual`, `/pose/measured`: the platform pose (`hilgate.Pose`).

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::{Payload, nan_if_null, number, one_of, t_us};

/// Where a pose comes from; each source has its own topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PoseSource {
    /// The reference trajectory (`/pose/desired`).
    Desired,
    /// The emulator's true pose, in simulated runs only (`/pose/actual`).
    Actual,
    /// The vision node's measurement (`/pose/measured`).
    Measured,
}

impl PoseSource {
    /// All sources, in topic order.
    pub const ALL: [PoseSource; 3] = [
        PoseSource::Desired,
        PoseSource::Actual,
        PoseSource::Measured,
    ];
}

/// The platform pose (y, z, beta) from one source. Reading back, `null` is NaN.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseRecord {
    /// Time the pose refers to (us, run time base).
    pub t_us: u64,
    /// Desired, actual (emulator truth) or measured (vision).
    pub which: PoseSource,
    /// Platform position along y (mm).
    #[serde(deserialize_with = "nan_if_null")]
    pub y_mm: f64,
    /// Platform position along z (mm).
    #[serde(deserialize_with = "nan_if_null")]
    pub z_mm: f64,
    /// Platform orientation beta (deg).
    #[serde(deserialize_with = "nan_if_null")]
    pub beta_deg: f64,
}

impl Payload for PoseRecord {
    const SCHEMA_NAME: &'static str = "hilgate.Pose";
    const TITLE: &'static str =
        "Platform pose (y, z, beta): desired, actual (emulator truth) or measured (vision)";

    fn properties() -> Value {
        json!({
            "t_us": t_us(),
            "which": one_of("source of the pose", &["desired", "actual", "measured"]),
            "y_mm": number("platform position y [mm]"),
            "z_mm": number("platform position z [mm]"),
            "beta_deg": number("platform orientation beta [deg]"),
        })
    }

    fn required() -> &'static [&'static str] {
        &["t_us", "which", "y_mm", "z_mm", "beta_deg"]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serialises_and_matches_its_schema() {
        let r = PoseRecord {
            t_us: 4000,
            which: PoseSource::Measured,
            y_mm: 30.0,
            z_mm: -30.5,
            beta_deg: f64::NAN,
        };
        assert_eq!(
            serde_json::to_string(&r).unwrap(),
            r#"{"t_us":4000,"which":"measured","y_mm":30.0,"z_mm":-30.5,"beta_deg":null}"#
        );
        crate::record::test_util::assert_matches_schema(&r);
    }

    #[test]
    fn reads_back_what_it_wrote_null_as_nan() {
        let r = PoseRecord {
            t_us: 4000,
            which: PoseSource::Desired,
            y_mm: 30.25,
            z_mm: -30.5,
            beta_deg: f64::NAN,
        };
        let back: PoseRecord = serde_json::from_slice(&serde_json::to_vec(&r).unwrap()).unwrap();
        assert_eq!((back.t_us, back.which), (4000, PoseSource::Desired));
        assert_eq!((back.y_mm, back.z_mm), (30.25, -30.5));
        assert!(back.beta_deg.is_nan());
    }
}
