//! Faults hil-sim injects on demand: `[[simulation.fault]]` in the configuration, or
//! `hil-sim --fault SPEC` on the command line (same keys, see [`SimFault`]'s `FromStr`).
//!
//! ```toml
//! [[simulation.fault]]
//! kind = "drive_fault"   # drive_fault | heartbeat_stop | drive_reboot | frame_loss | late_tpdo | bus_off
//!                        # | vision_occluded
//! at_s = 2.0             # when it starts, on `clock`
//! clock = "sync"         # sync (default): simulated time, SYNC count * canopen.cycle_us;
//!                        # protocol: seconds since the simulator started (its `now`)
//! node = 2               # the node it hits (drive_fault, heartbeat_stop, drive_reboot: required;
//!                        # frame_loss, late_tpdo: optional, default every node of the simulator)
//! code = 0x2310          # drive_fault: 0x603F / EMCY error code (default 0x5000)
//! duration_s = 0.5       # how long it lasts, always protocol time (bus_off: required;
//!                        # heartbeat_stop, frame_loss, late_tpdo, vision_occluded: default
//!                        # for ever)
//! fraction = 0.1         # frame_loss: share of the frames sent that are dropped, 0 < f <= 1
//! every = 5              # late_tpdo: every n-th SYNC from the start (default 1)
//! delay_us = 800         # late_tpdo: hold that SYNC's TPDOs this long; 0 (default) drops them
//! ```
//!
//! On the command line: `KIND,KEY=VALUE,...` with the same keys, e.g.
//! `--fault drive_fault,at_s=2,node=2,code=0x2310`.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::Issue;
use crate::schema::Config;

/// What a fault does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// The drive faults with `code`: EMCY, fault reaction, fault state (until fault reset).
    DriveFault,
    /// The node stops sending heartbeats (everything else goes on).
    HeartbeatStop,
    /// The node power-cycles: boot-up again after the boot delay, PDO configuration lost.
    DriveReboot,
    /// A `fraction` of the frames the simulator sends is dropped (seeded).
    FrameLoss,
    /// On every `every`-th SYNC the TPDOs are dropped or held back by `delay_us`.
    LateTpdo,
    /// No frame in or out for `duration_s`; then every node sends EMCY 0x8140.
    BusOff,
    /// The vision node's marker is occluded: its frames go on, with the status 0x2001 "marker
    /// occluded" and "pose valid" cleared (the noise stream moves as in a clean run).
    VisionOccluded,
}

impl FaultKind {
    pub const ALL: [FaultKind; 7] = [
        FaultKind::DriveFault,
        FaultKind::HeartbeatStop,
        FaultKind::DriveReboot,
        FaultKind::FrameLoss,
        FaultKind::LateTpdo,
        FaultKind::BusOff,
        FaultKind::VisionOccluded,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FaultKind::DriveFault => "drive_fault",
            FaultKind::HeartbeatStop => "heartbeat_stop",
            FaultKind::DriveReboot => "drive_reboot",
            FaultKind::FrameLoss => "frame_loss",
            FaultKind::LateTpdo => "late_tpdo",
            FaultKind::BusOff => "bus_off",
            FaultKind::VisionOccluded => "vision_occluded",
        }
    }
}

impl fmt::Display for FaultKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The clock a fault's start time `at_s` is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultClock {
    /// Simulated time: SYNCs received times `canopen.cycle_us` (deterministic).
    #[default]
    Sync,
    /// Protocol time: since the simulator started (wall clock on a real bus).
    Protocol,
}

/// One fault, `[[simulation.fault]]`. See the [module documentation](self).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimFault {
    pub kind: FaultKind,
    /// Start (s) on `clock`.
    pub at_s: f64,
    #[serde(default)]
    pub clock: FaultClock,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub node: Option<u8>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub code: Option<u16>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fraction: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub every: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay_us: Option<u32>,
}

impl SimFault {
    /// A fault of `kind` at `at_s` simulated seconds, every other key unset.
    pub fn new(kind: FaultKind, at_s: f64) -> Self {
        Self {
            kind,
            at_s,
            clock: FaultClock::Sync,
            node: None,
            duration_s: None,
            code: None,
            fraction: None,
            every: None,
            delay_us: None,
        }
    }

    /// Every problem of this fault against `config`, as (key suffix, message).
    pub fn problems(&self, config: &Config) -> Vec<(&'static str, String)> {
        let mut out = Vec::new();
        if !self.at_s.is_finite() || self.at_s < 0.0 || self.at_s > 1e6 {
            out.push(("at_s", format!("{} must be 0 ..= 1e6 s", self.at_s)));
        }
        if let Some(d) = self.duration_s
            && (!d.is_finite() || d <= 0.0 || d > 1e6)
        {
            out.push((
                "duration_s",
                format!("{d} must be greater than 0 and at most 1e6 s"),
            ));
        }
        let co = &config.canopen;
        let is_drive = |n: u8| co.drive.iter().any(|d| d.node_id == n);
        let is_sim_node = |n: u8| is_drive(n) || co.vision.node_id == n;
        let drives: Vec<String> = co.drive.iter().map(|d| d.node_id.to_string()).collect();
        let nodes = format!(
            "{} or the vision node {}",
            drives.join(", "),
            co.vision.node_id
        );
        let needs_node = matches!(
            self.kind,
            FaultKind::DriveFault | FaultKind::HeartbeatStop | FaultKind::DriveReboot
        );
        match self.node {
            None if needs_node => out.push((
                "node",
                format!(
                    "{} needs `node`: one of the simulated nodes {nodes}",
                    self.kind
                ),
            )),
            Some(n) if self.kind == FaultKind::DriveFault && !is_drive(n) => out.push((
                "node",
                format!(
                    "{n} is not a drive; drive_fault hits one of the drives {}",
                    drives.join(", ")
                ),
            )),
            Some(n) if !is_sim_node(n) => out.push((
                "node",
                format!("{n} is not a simulated node; use one of {nodes}"),
            )),
            _ => {}
        }
        let allowed: &[&str] = match self.kind {
            FaultKind::DriveFault => &["code"],
            FaultKind::HeartbeatStop | FaultKind::DriveReboot => &[],
            FaultKind::FrameLoss => &["fraction"],
            FaultKind::LateTpdo => &["every", "delay_us"],
            FaultKind::BusOff | FaultKind::VisionOccluded => &[],
        };
        let given = [
            ("code", self.code.is_some()),
            ("fraction", self.fraction.is_some()),
            ("every", self.every.is_some()),
            ("delay_us", self.delay_us.is_some()),
        ];
        for (key, set) in given {
            if set && !allowed.contains(&key) {
                out.push((
                    key_name(key),
                    format!("`{key}` does not apply to {}; remove it", self.kind),
                ));
            }
        }
        if self.kind == FaultKind::DriveReboot && self.duration_s.is_some() {
            out.push((
                "duration_s",
                "drive_reboot is instantaneous; remove `duration_s`".into(),
            ));
        }
        if self.kind == FaultKind::DriveFault && self.duration_s.is_some() {
            out.push((
                "duration_s",
                "a drive fault lasts until the master resets it; remove `duration_s`".into(),
            ));
        }
        if self.kind == FaultKind::BusOff && self.duration_s.is_none() {
            out.push((
                "duration_s",
                "bus_off needs `duration_s` (protocol seconds)".into(),
            ));
        }
        if let Some(0) = self.code {
            out.push((
                "code",
                "0x0000 means \"no error\"; use a CiA 301/402 error code such as 0x2310".into(),
            ));
        }
        match (self.kind, self.fraction) {
            (FaultKind::FrameLoss, None) => out.push((
                "fraction",
                "frame_loss needs `fraction` (0 < fraction <= 1)".into(),
            )),
            (_, Some(f)) if !(f > 0.0 && f <= 1.0) => out.push((
                "fraction",
                format!("{f} must be greater than 0 and at most 1"),
            )),
            _ => {}
        }
        if let Some(0) = self.every {
            out.push((
                "every",
                "0 is no SYNC period; use 1 (every SYNC) or more".into(),
            ));
        }
        if let Some(d) = self.delay_us
            && d > 1_000_000
        {
            out.push(("delay_us", format!("{d} us is above the 1 s limit")));
        }
        out
    }
}

fn key_name(key: &str) -> &'static str {
    match key {
        "code" => "code",
        "fraction" => "fraction",
        "every" => "every",
        _ => "delay_us",
    }
}

fn parse_int(text: &str) -> Option<u64> {
    let t = text.trim();
    match t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
        Some(hex) => u64::from_str_radix(hex, 16).ok(),
        None => t.parse().ok(),
    }
}

/// Why a text is not a fault specification `KIND,KEY=VALUE,...`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SimFaultParseError {
    #[error(
        "fault `{spec}`: unknown kind `{kind}`; write KIND,KEY=VALUE,... with KIND one of {known}"
    )]
    UnknownKind {
        spec: String,
        kind: String,
        /// The kinds there are, comma-separated.
        known: String,
    },
    #[error("fault `{spec}`: `{part}` is not KEY=VALUE (e.g. at_s=2.5)")]
    NotKeyValue { spec: String, part: String },
    #[error("fault `{spec}`: {key}=`{value}` is not {expected}")]
    BadValue {
        spec: String,
        key: String,
        value: String,
        expected: &'static str,
    },
    #[error(
        "fault `{spec}`: unknown key `{key}`; use at_s, clock, node, duration_s, code, \
         fraction, every, delay_us"
    )]
    UnknownKey { spec: String, key: String },
}

impl FromStr for SimFault {
    type Err = SimFaultParseError;

    /// `KIND,KEY=VALUE,...`, e.g. `drive_fault,at_s=2,node=2,code=0x2310`. `at_s` defaults
    /// to 0. Range checks against a configuration are [`SimFault::problems`].
    fn from_str(s: &str) -> Result<Self, SimFaultParseError> {
        let mut parts = s.split(',');
        let kind_text = parts.next().unwrap_or("").trim();
        let kind = FaultKind::ALL
            .into_iter()
            .find(|k| k.name() == kind_text)
            .ok_or_else(|| {
                let names: Vec<&str> = FaultKind::ALL.iter().map(|k| k.name()).collect();
                SimFaultParseError::UnknownKind {
                    spec: s.to_owned(),
                    kind: kind_text.to_owned(),
                    known: names.join(", "),
                }
            })?;
        let mut fault = SimFault::new(kind, 0.0);
        for part in parts {
            let (key, value) =
                part.split_once('=')
                    .ok_or_else(|| SimFaultParseError::NotKeyValue {
                        spec: s.to_owned(),
                        part: part.to_owned(),
                    })?;
            let (key, value) = (key.trim(), value.trim());
            let bad = |expected: &'static str| SimFaultParseError::BadValue {
                spec: s.to_owned(),
                key: key.to_owned(),
                value: value.to_owned(),
                expected,
            };
            match key {
                "at_s" => fault.at_s = value.parse().map_err(|_| bad("a number of seconds"))?,
                "duration_s" => {
                    fault.duration_s = Some(value.parse().map_err(|_| bad("a number of seconds"))?)
                }
                "fraction" => {
                    fault.fraction = Some(value.parse().map_err(|_| bad("a number 0 < f <= 1"))?)
                }
                "clock" => {
                    fault.clock = match value {
                        "sync" => FaultClock::Sync,
                        "protocol" => FaultClock::Protocol,
                        _ => return Err(bad("`sync` or `protocol`")),
                    }
                }
                "node" => {
                    fault.node = Some(
                        parse_int(value)
                            .and_then(|v| u8::try_from(v).ok())
                            .ok_or_else(|| bad("a node ID 1 ..= 127"))?,
                    )
                }
                "code" => {
                    fault.code = Some(
                        parse_int(value)
                            .and_then(|v| u16::try_from(v).ok())
                            .ok_or_else(|| bad("a 16-bit error code such as 0x2310"))?,
                    )
                }
                "every" => {
                    fault.every = Some(
                        parse_int(value)
                            .and_then(|v| u32::try_from(v).ok())
                            .ok_or_else(|| bad("a SYNC count"))?,
                    )
                }
                "delay_us" => {
                    fault.delay_us = Some(
                        parse_int(value)
                            .and_then(|v| u32::try_from(v).ok())
                            .ok_or_else(|| bad("a delay in microseconds"))?,
                    )
                }
                _ => {
                    return Err(SimFaultParseError::UnknownKey {
                        spec: s.to_owned(),
                        key: key.to_owned(),
                    });
                }
            }
        }
        Ok(fault)
    }
}

/// Checks `simulation.fault`; every message names the fault's key.
pub(crate) fn check_faults(config: &Config, issues: &mut Vec<Issue>) {
    for (i, f) in config.simulation.fault.iter().enumerate() {
        for (key, message) in f.problems(config) {
            issues.push(Issue {
                key: format!("simulation.fault[{i}].{key}"),
                message,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ConfigError, DEFAULT_TOML, from_toml_str, load_default};

    #[test]
    fn a_vision_occlusion_parses_and_takes_no_drive_keys() {
        let f: SimFault = "vision_occluded,at_s=3,duration_s=0.2".parse().unwrap();
        assert_eq!(f.kind, FaultKind::VisionOccluded);
        assert_eq!((f.at_s, f.duration_s), (3.0, Some(0.2)));
        let config = load_default().unwrap();
        assert!(f.problems(&config).is_empty());
        let mut bad = f.clone();
        bad.code = Some(0x2310);
        assert_eq!(bad.problems(&config)[0].0, "code");
    }

    #[test]
    fn cli_specs_parse() {
        let f: SimFault = "drive_fault,at_s=2,node=2,code=0x2310".parse().unwrap();
        assert_eq!(f.kind, FaultKind::DriveFault);
        assert_eq!((f.at_s, f.node, f.code), (2.0, Some(2), Some(0x2310)));
        let f: SimFault = "bus_off,at_s=1.5,duration_s=0.2,clock=protocol"
            .parse()
            .unwrap();
        assert_eq!(f.clock, FaultClock::Protocol);
        assert_eq!(f.duration_s, Some(0.2));
        let err = |spec: &str| spec.parse::<SimFault>().unwrap_err();
        assert!(matches!(
            err("explode,at_s=1"),
            SimFaultParseError::UnknownKind { ref kind, .. } if kind == "explode"
        ));
        assert!(err("explode,at_s=1").to_string().contains("unknown kind"));
        assert_eq!(
            err("late_tpdo,evry=3"),
            SimFaultParseError::UnknownKey {
                spec: "late_tpdo,evry=3".into(),
                key: "evry".into()
            }
        );
        assert!(
            err("late_tpdo,evry=3")
                .to_string()
                .contains("unknown key `evry`")
        );
        assert!(matches!(
            err("frame_loss,fraction"),
            SimFaultParseError::NotKeyValue { ref part, .. } if part == "fraction"
        ));
        assert!(err("frame_loss,fraction").to_string().contains("KEY=VALUE"));
        assert_eq!(
            err("drive_fault,node=300"),
            SimFaultParseError::BadValue {
                spec: "drive_fault,node=300".into(),
                key: "node".into(),
                value: "300".into(),
                expected: "a node ID 1 ..= 127"
            }
        );
    }

    #[test]
    fn problems_name_the_key() {
        let c = load_default().unwrap();
        let f: SimFault = "drive_fault,at_s=1".parse().unwrap();
        assert_eq!(f.problems(&c)[0].0, "node");
        let f: SimFault = "drive_fault,at_s=1,node=10".parse().unwrap();
        assert!(f.problems(&c)[0].1.contains("not a drive"));
        let f: SimFault = "frame_loss,at_s=1,fraction=1.5".parse().unwrap();
        assert_eq!(f.problems(&c)[0].0, "fraction");
        let f: SimFault = "bus_off,at_s=1".parse().unwrap();
        assert_eq!(f.problems(&c)[0].0, "duration_s");
        let f: SimFault = "late_tpdo,at_s=1,every=2,delay_us=500".parse().unwrap();
        assert!(f.problems(&c).is_empty());
    }

    #[test]
    fn toml_faults_are_validated() {
        let text = format!(
            "{DEFAULT_TOML}\n[[simulation.fault]]\nkind = \"heartbeat_stop\"\nat_s = 1.0\nnode = 42\n"
        );
        match from_toml_str(&text, "test.toml") {
            Err(ConfigError::Invalid { issues, .. }) => {
                let found: Vec<String> = issues.iter().map(ToString::to_string).collect();
                assert!(
                    found
                        .iter()
                        .any(|m| m.starts_with("simulation.fault[0].node: 42")),
                    "{found:?}"
                );
            }
            other => panic!("expected a validation issue, got {other:?}"),
        }
        let text = format!(
            "{DEFAULT_TOML}\n[[simulation.fault]]\nkind = \"drive_fault\"\nat_s = 1.0\nnode = 2\ncode = 0x2310\n"
        );
        let c = from_toml_str(&text, "test.toml").unwrap();
        assert_eq!(c.simulation.fault.len(), 1);
        assert_eq!(c.simulation.fault[0].code, Some(0x2310));
    }
}
