//! A real drive's description (`[[canopen.drive]]` keys beyond node and identity, issue 14
//! item 3): its vendor's EDS, its units, and how its position is referenced before the
//! motion. Every key is optional; a drive without any of them is the emulated drive of
//! `config/drive.eds`, started exactly as before (docs/canopen.md, "Real drives").

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::schema::DriveConfig;
use crate::validate::Checker;

/// The unit of a drive's velocity objects (0x606C velocity actual, 0x60FF target velocity),
/// times `velocity_factor`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VelocityUnit {
    /// Encoder increments per second (the emulated drive's unit).
    IncrementsPerS,
    /// Motor revolutions per minute.
    Rpm,
}

/// How the drive's position is referenced before the motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reference {
    /// CiA 402 homing mode (6) with `homing_method` (0x6098), run by SDO before the cyclic
    /// mode is set.
    Homing,
    /// An absolute encoder: the position actual reads `encoder_offset_increments` at the home
    /// pose.
    Absolute,
}

/// The default `homing_timeout_ms`.
pub const DEFAULT_HOMING_TIMEOUT_MS: u32 = 30_000;

/// Why a drive's EDS could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DriveEdsError {
    #[error(
        "canopen.drive (chain {chain}): cannot read eds = {path:?}: {message}; check the path (relative to the configuration file)"
    )]
    Read {
        chain: u8,
        path: PathBuf,
        message: String,
    },
    #[error("canopen.drive (chain {chain}): eds = {path:?}: {error}")]
    Parse {
        chain: u8,
        path: PathBuf,
        error: Box<canopen::eds::EdsError>,
    },
}

impl DriveConfig {
    /// The drive's EDS, read and parsed; `None` without `eds`.
    ///
    /// # Errors
    /// [`DriveEdsError`] naming the chain and the file.
    pub fn read_eds(&self) -> Result<Option<canopen::eds::Eds>, DriveEdsError> {
        let Some(path) = &self.eds else {
            return Ok(None);
        };
        let text = std::fs::read_to_string(path).map_err(|e| DriveEdsError::Read {
            chain: self.chain,
            path: path.clone(),
            message: e.to_string(),
        })?;
        canopen::eds::Eds::parse(&text)
            .map(Some)
            .map_err(|error| DriveEdsError::Parse {
                chain: self.chain,
                path: path.clone(),
                error: Box::new(error),
            })
    }

    /// `homing_timeout_ms`, or [`DEFAULT_HOMING_TIMEOUT_MS`].
    pub fn homing_timeout_ms(&self) -> u32 {
        self.homing_timeout_ms.unwrap_or(DEFAULT_HOMING_TIMEOUT_MS)
    }

    /// The gear (0x6091) as (motor revolutions, shaft revolutions); `None` without
    /// `gear_motor_revs` and `gear_shaft_revs`: the motor turns the screw directly.
    pub fn gear(&self) -> Option<(u32, u32)> {
        match (self.gear_motor_revs, self.gear_shaft_revs) {
            (None, None) => None,
            (m, s) => Some((m.unwrap_or(1), s.unwrap_or(1))),
        }
    }

    /// The gear ratio: motor revolutions per screw revolution; `None` without a gear (the
    /// conversions then keep their ungeared expressions, docs/canopen.md "Gear and feed").
    pub fn gear_ratio(&self) -> Option<f64> {
        self.gear().map(|(m, s)| f64::from(m) / f64::from(s))
    }

    /// The feed constant (0x6092) the gateway's units need, as (position units, shaft
    /// revolutions): position units are motor encoder increments (`increments`, 0x608F:01,
    /// per motor revolution), so one screw revolution is `increments * gear_motor_revs /
    /// gear_shaft_revs` of them; `None` when that does not fit in a u32.
    pub fn feed_constant(&self, increments: u32) -> Option<(u32, u32)> {
        let (m, s) = self.gear().unwrap_or((1, 1));
        increments.checked_mul(m).map(|f| (f, s))
    }
}

/// Makes every relative `eds` path (of the drives and of their emulations) relative to `base` (the configuration
/// file's directory), as `load_file` does.
pub(crate) fn resolve_paths(config: &mut crate::Config, base: &Path) {
    let paths = config
        .canopen
        .drive
        .iter_mut()
        .map(|d| &mut d.eds)
        .chain(config.simulation.emulation.iter_mut().map(|e| &mut e.eds));
    for p in paths.flatten() {
        if p.is_relative() {
            *p = base.join(&*p);
        }
    }
}

/// The range checks of the keys of this module.
/// `motor_increments`: the resolution of the drive's motor (the default of `increments_per_rev`).
pub(crate) fn check(c: &mut Checker, key: &str, d: &DriveConfig, motor_increments: u32) {
    if let Some(f) = d.velocity_factor
        && !(f.is_finite() && f > 0.0)
    {
        c.push(
            format!("{key}.velocity_factor"),
            format!("{f} is not a positive factor (one drive velocity unit in velocity_unit)"),
        );
    }
    if d.velocity_factor.is_some() && d.velocity_unit.is_none() {
        c.push(
            format!("{key}.velocity_factor"),
            "needs velocity_unit (\"increments_per_s\" or \"rpm\")",
        );
    }
    if d.increments_per_rev == Some(0) {
        c.push(
            format!("{key}.increments_per_rev"),
            "0 is not a resolution; use the drive's 0x608F:01",
        );
    }
    match d.reference {
        Some(Reference::Homing) if d.homing_method.is_none() => c.push(
            format!("{key}.homing_method"),
            "reference = \"homing\" needs homing_method (the drive's 0x6098 method)",
        ),
        Some(Reference::Absolute) if d.encoder_offset_increments.is_none() => c.push(
            format!("{key}.encoder_offset_increments"),
            "reference = \"absolute\" needs encoder_offset_increments (position actual at the home pose)",
        ),
        _ => {}
    }
    if d.reference != Some(Reference::Homing)
        && (d.homing_method.is_some() || d.homing_timeout_ms.is_some())
    {
        c.push(
            format!("{key}.homing_method"),
            "homing_method and homing_timeout_ms need reference = \"homing\"",
        );
    }
    if d.reference != Some(Reference::Absolute) && d.encoder_offset_increments.is_some() {
        c.push(
            format!("{key}.encoder_offset_increments"),
            "needs reference = \"absolute\"",
        );
    }
    for (value, name, object) in [
        (d.gear_motor_revs, "gear_motor_revs", "0x6091:01"),
        (d.gear_shaft_revs, "gear_shaft_revs", "0x6091:02"),
    ] {
        if value == Some(0) {
            c.push(
                format!("{key}.{name}"),
                format!("0 revolutions is not a gear; use the drive's {object} (1 or more)"),
            );
        }
    }
    if d.feed_constant(d.increments_per_rev.unwrap_or(motor_increments))
        .is_none()
    {
        c.push(
            format!("{key}.gear_motor_revs"),
            "increments_per_rev * gear_motor_revs (the feed constant 0x6092:01) exceeds 2^32 - 1",
        );
    }
    if d.homing_timeout_ms == Some(0) {
        c.push(format!("{key}.homing_timeout_ms"), "must be at least 1 ms");
    }
}

#[cfg(test)]
mod tests {
    use crate::{ConfigError, DEFAULT_TOML, from_toml_str, load_file};

    const FIRST_DRIVE: &str = "[[canopen.drive]]\nchain = 1\n";

    fn with_drive_keys(keys: &str) -> String {
        assert!(DEFAULT_TOML.contains(FIRST_DRIVE), "default.toml layout");
        DEFAULT_TOML.replacen(FIRST_DRIVE, &format!("{FIRST_DRIVE}{keys}\n"), 1)
    }

    fn issues(text: &str) -> Vec<String> {
        match from_toml_str(text, "test.toml") {
            Err(ConfigError::Invalid { issues, .. }) => {
                issues.iter().map(ToString::to_string).collect()
            }
            other => panic!("expected validation issues, got {other:?}"),
        }
    }

    #[test]
    fn an_eds_path_is_relative_to_the_configuration_file() {
        let dir = std::env::temp_dir().join(format!("hilgate-drive-eds-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("rig.toml");
        std::fs::write(&file, with_drive_keys("eds = \"vendor.eds\"")).unwrap();
        let config = load_file(&file).expect("loads");
        assert_eq!(config.canopen.drive[0].eds, Some(dir.join("vendor.eds")));
        // The file does not exist: the error names the chain and the path.
        let err = config.canopen.drive[0].read_eds().unwrap_err().to_string();
        assert!(
            err.starts_with("canopen.drive (chain 1): cannot read eds = "),
            "{err}"
        );
        assert!(err.contains("vendor.eds"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_gear_needs_revolutions_and_a_feed_that_fits_0x6092() {
        let found = issues(&with_drive_keys("gear_motor_revs = 0\ngear_shaft_revs = 0"));
        for key in ["gear_motor_revs", "gear_shaft_revs"] {
            assert!(
                found.iter().any(|m| m.starts_with(&format!(
                    "canopen.drive[0].{key}: 0 revolutions is not a gear"
                ))),
                "{key}: {found:?}"
            );
        }
        let found = issues(&with_drive_keys(
            "increments_per_rev = 131072\ngear_motor_revs = 40000",
        ));
        assert!(
            found
                .iter()
                .any(|m| m.starts_with("canopen.drive[0].gear_motor_revs: increments_per_rev *")),
            "{found:?}"
        );
        let c = from_toml_str(&with_drive_keys("gear_motor_revs = 3"), "t").expect("loads");
        let d = &c.canopen.drive[0];
        assert_eq!(d.gear(), Some((3, 1)));
        assert_eq!(d.gear_ratio(), Some(3.0));
        assert_eq!(d.feed_constant(131_072), Some((393_216, 1)));
        let c = from_toml_str(&with_drive_keys("gear_shaft_revs = 2"), "t").expect("loads");
        assert_eq!(c.canopen.drive[0].gear_ratio(), Some(0.5));
        // No keys: no gear at all (the conversions keep their ungeared expressions).
        assert_eq!(c.canopen.drive[1].gear(), None);
        assert_eq!(c.canopen.drive[1].feed_constant(4096), Some((4096, 1)));
    }

    #[test]
    fn reference_keys_need_each_other() {
        let found = issues(&with_drive_keys("reference = \"homing\""));
        assert!(
            found
                .iter()
                .any(|m| m
                    .starts_with("canopen.drive[0].homing_method: reference = \"homing\" needs")),
            "{found:?}"
        );
        let found = issues(&with_drive_keys("reference = \"absolute\""));
        assert!(
            found
                .iter()
                .any(|m| m.starts_with("canopen.drive[0].encoder_offset_increments:")),
            "{found:?}"
        );
        let found = issues(&with_drive_keys("velocity_factor = 0.1"));
        assert!(
            found.iter().any(|m| m.contains("needs velocity_unit")),
            "{found:?}"
        );
        // Complete: loads, and the default drives have none of the keys.
        let c = from_toml_str(
            &with_drive_keys(
                "reference = \"homing\"\nhoming_method = 35\nvelocity_unit = \"rpm\"\nvelocity_factor = 0.1",
            ),
            "t",
        )
        .expect("loads");
        assert_eq!(c.canopen.drive[0].homing_timeout_ms(), 30_000);
        assert!(c.canopen.drive[1].eds.is_none() && c.canopen.drive[1].reference.is_none());
    }
}
