//! What the gateway asks of each node at start-up, as a list of SDO operations: identity
//! checks, then the configuration writes (PDO mappings by the CiA 301 procedure, modes,
//! interpolation period, rated torque, heartbeats both ways, abort-connection reaction).
//!
//! A drive described by its vendor's EDS (`canopen.drive.eds`, docs/canopen.md "Real
//! drives") gets a plan shaped by it: no write to an object the EDS marks read-only or lacks,
//! the rated torque 0x6076 read instead of written, a fixed PDO mapping uploaded and compared
//! instead of remapped, its units (0x608F, 0x60A9) and its gear and feed (0x6091, 0x6092)
//! checked, the revision (0x1018:03) checked when configured, and the homing of
//! `reference = "homing"` (CiA 402 mode 6) run by SDO before the cyclic mode is set.

use canopen::eds::Eds;
use canopen::pdo::{MappingEntry, PdoCobId, PdoConfig as PdoSetup, PdoId, TransmissionType};
use canopen::{Duration, NodeId};
use hilgate_config::{Config, DriveConfig, DriveMode, PdoSet, Reference, VelocityUnit};

use super::SetupError;

/// What an upload must show.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Expect {
    /// The whole u32 value.
    U32(u32),
    /// The low 16 bits of 0x1000: the device profile (402 for drives).
    Profile(u16),
    /// An i8 (0x6061 modes of operation display); retried until it shows, within the timeout.
    ModeDisplay(i8),
    /// 0x6076 read from the drive: the unit of its torque objects (mN m), kept by the node.
    RatedTorque,
    /// A unit object of the drive must equal the configuration's value.
    Unit(u32),
    /// The statusword masked by `mask` must show `value` (a CiA 402 state), retried within
    /// the enable timeout.
    State { mask: u16, value: u16 },
    /// The statusword during homing: bit 12 and bit 10 (attained, reached) end it, bit 13
    /// (homing error) fails it; retried within `timeout_ms`.
    Homing { method: i8, timeout_ms: u32 },
}

/// One SDO operation of the plan.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum SdoOp {
    Check {
        index: u16,
        sub: u8,
        expect: Expect,
        what: &'static str,
    },
    Write {
        index: u16,
        sub: u8,
        data: heapless::Vec<u8, 4>,
        what: &'static str,
    },
    /// A fixed PDO mapping (`index` 0x1600.. / 0x1A00..): its count and entries uploaded and
    /// compared with `expected` (raw mapping entries), nothing written.
    VerifyMapping {
        index: u16,
        expected: heapless::Vec<u32, 8>,
    },
}

impl SdoOp {
    /// Whether an abort "object does not exist" is fine: disabling a PDO the node does not
    /// have (a sensor without RPDOs) leaves it as disabled as it can be.
    pub(crate) fn absent_ok(&self) -> bool {
        matches!(
            self,
            SdoOp::Write {
                what: UNUSED_PDO,
                ..
            }
        )
    }
}

const UNUSED_PDO: &str = "unused PDO disabled";
/// The homing sequence's last operation: the power stage off again (also after a failure).
pub(crate) const HOMING_OFF: &str = "controlword shutdown (after homing)";
/// The homing sequence's first controlword.
pub(crate) const HOMING_FIRST: &str = "controlword shutdown (homing)";

impl SdoOp {
    fn write(index: u16, sub: u8, data: &[u8], what: &'static str) -> SdoOp {
        let mut v = heapless::Vec::new();
        let _ = v.extend_from_slice(&data[..data.len().min(4)]);
        SdoOp::Write {
            index,
            sub,
            data: v,
            what,
        }
    }

    pub(crate) fn object(&self) -> (u16, u8) {
        match *self {
            SdoOp::Check { index, sub, .. } | SdoOp::Write { index, sub, .. } => (index, sub),
            SdoOp::VerifyMapping { index, .. } => (index, 0),
        }
    }

    pub(crate) fn what(&self) -> &'static str {
        match *self {
            SdoOp::Check { what, .. } | SdoOp::Write { what, .. } => what,
            SdoOp::VerifyMapping { .. } => "fixed PDO mapping",
        }
    }

    fn check(index: u16, sub: u8, expect: Expect, what: &'static str) -> SdoOp {
        SdoOp::Check {
            index,
            sub,
            expect,
            what,
        }
    }
}

/// 0x60C2 interpolation period as (value, exponent), value * 10^exponent s: the largest
/// exponent that represents `cycle` exactly with a value up to 255 (2000 us -> 2 * 10^-3);
/// without an exact form, the value rounded at the finest exponent that fits.
pub(crate) fn interpolation_period(cycle: Duration) -> (u8, i8) {
    let cycle = cycle.as_micros();
    let mut exact = None;
    for exp in -6i8..=0 {
        let div = 10u64.pow(u32::from((exp + 6) as u8));
        if cycle.is_multiple_of(div) && cycle / div <= 255 {
            exact = Some((cycle / div, exp));
        }
    }
    if let Some((v, e)) = exact {
        return (v as u8, e);
    }
    for exp in -6i8..=0 {
        let div = 10u64.pow(u32::from((exp + 6) as u8));
        let v = (cycle + div / 2) / div;
        if v <= 255 {
            return (v as u8, exp);
        }
    }
    (255, 0)
}

/// Whether the EDS lets the master write `index:sub` (it has the object, not `ro`/`const`);
/// without an EDS every object is written as before.
fn writable(eds: Option<&Eds>, index: u16, sub: u8) -> bool {
    let Some(eds) = eds else { return true };
    entry(eds, index, sub).is_some_and(|s| s.access.writable())
}

fn entry(eds: &Eds, index: u16, sub: u8) -> Option<&canopen::eds::EdsSubObject> {
    eds.object(index)?.subs.iter().find(|s| s.sub == sub)
}

/// Whether the EDS shows a fixed mapping at mapping object `index`: its count or its first
/// entry not writable.
fn fixed_mapping(eds: Option<&Eds>, index: u16) -> bool {
    eds.is_some_and(|e| e.object(index).is_some())
        && !(writable(eds, index, 0) && writable(eds, index, 1))
}

/// The SDO writes that set up all four RPDOs and TPDOs of a node for `set`: the configured
/// ones by the reconfiguration procedure, the others destroyed. With an EDS, a configured
/// PDO whose mapping is fixed is verified instead (its mapping writes are then refused by
/// [`writable`] in [`drive_plan`]).
fn pdo_writes(
    node: NodeId,
    set: &PdoSet,
    eds: Option<&Eds>,
    ops: &mut Vec<SdoOp>,
) -> Result<(), SetupError> {
    for (tx, list) in [(false, &set.rpdo), (true, &set.tpdo)] {
        for number in 1..=4u8 {
            let id = if tx {
                PdoId::tpdo(number.into())
            } else {
                PdoId::rpdo(number.into())
            };
            let can = canopen::CanId::std(hilgate_config::default_cob_id(number, node.get(), tx));
            let cob = PdoCobId::new(can, true);
            match list.iter().find(|p| p.number == number) {
                Some(p) => {
                    let entries: Vec<MappingEntry> = p
                        .map
                        .iter()
                        .map(|e| MappingEntry {
                            index: e.index,
                            sub: e.sub,
                            bits: e.bits,
                        })
                        .collect();
                    let refused = |error| SetupError::PdoSetup {
                        node: node.get(),
                        pdo: id,
                        error,
                    };
                    let setup = PdoSetup::new(id, cob, TransmissionType::from_u8(p.transmission))
                        .with_mapping(&entries)
                        .map_err(refused)?;
                    setup.validate().map_err(refused)?;
                    if fixed_mapping(eds, id.mapping_index()) {
                        let mut expected = heapless::Vec::new();
                        for e in &entries {
                            let _ = expected.push(e.raw());
                        }
                        ops.push(SdoOp::VerifyMapping {
                            index: id.mapping_index(),
                            expected,
                        });
                    }
                    for w in setup.writes() {
                        ops.push(SdoOp::write(w.index, w.sub, w.data(), "PDO configuration"));
                    }
                }
                None => {
                    let w = PdoSetup::destroy(id, cob);
                    ops.push(SdoOp::write(w.index, w.sub, w.data(), UNUSED_PDO));
                }
            }
        }
    }
    Ok(())
}

/// Heartbeat producer time of the node and its consumer entry for the master's heartbeat.
fn heartbeat_writes(config: &Config, ops: &mut Vec<SdoOp>) {
    let co = &config.canopen;
    ops.push(SdoOp::write(
        0x1017,
        0,
        &co.heartbeat_producer_ms.to_le_bytes(),
        "heartbeat producer time",
    ));
    let entry = (u32::from(co.master_node_id) << 16) | u32::from(co.heartbeat_consumer_timeout_ms);
    ops.push(SdoOp::write(
        0x1016,
        1,
        &entry.to_le_bytes(),
        "heartbeat consumer of the gateway",
    ));
}

fn identity(vendor: u32, product: u32, profile: Option<u16>, ops: &mut Vec<SdoOp>) {
    if let Some(p) = profile {
        ops.push(SdoOp::Check {
            index: 0x1000,
            sub: 0,
            expect: Expect::Profile(p),
            what: "device type",
        });
    }
    ops.push(SdoOp::Check {
        index: 0x1018,
        sub: 1,
        expect: Expect::U32(vendor),
        what: "vendor ID",
    });
    ops.push(SdoOp::Check {
        index: 0x1018,
        sub: 2,
        expect: Expect::U32(product),
        what: "product code",
    });
}

/// The start-up plan of one drive; `eds` is its vendor's EDS when configured (module docs).
pub(crate) fn drive_plan(
    config: &Config,
    d: &DriveConfig,
    node: NodeId,
    eds: Option<&Eds>,
) -> Result<Vec<SdoOp>, SetupError> {
    let chain = d.chain;
    let mode = d.mode;
    let mut ops = Vec::new();
    identity(d.vendor_id, d.product_code, Some(402), &mut ops);
    if let Some(revision) = d.revision {
        ops.push(SdoOp::check(
            0x1018,
            3,
            Expect::U32(revision),
            "revision number",
        ));
    }
    if let Some(eds) = eds {
        unit_checks(config, d, eds, &mut ops);
    }
    let set = match mode {
        DriveMode::Csv => &config.canopen.pdo.csv,
        DriveMode::Cst => &config.canopen.pdo.cst,
    };
    pdo_writes(node, set, eds, &mut ops)?;
    if d.reference == Some(Reference::Homing) {
        homing(d, &mut ops);
    }
    let mode_code: i8 = match mode {
        DriveMode::Csv => 9,
        DriveMode::Cst => 10,
    };
    ops.push(SdoOp::write(
        0x6060,
        0,
        &mode_code.to_le_bytes(),
        "modes of operation",
    ));
    let (value, exp) = interpolation_period(config.canopen.cycle());
    ops.push(SdoOp::write(
        0x60C2,
        1,
        &[value],
        "interpolation period value",
    ));
    ops.push(SdoOp::write(
        0x60C2,
        2,
        &exp.to_le_bytes(),
        "interpolation period exponent",
    ));
    match eds {
        // The drive's own rated torque is the unit of its torque objects.
        Some(e) if e.object(0x6076).is_some() => ops.push(SdoOp::check(
            0x6076,
            0,
            Expect::RatedTorque,
            "motor rated torque",
        )),
        Some(_) => {}
        None => ops.push(SdoOp::write(
            0x6076,
            0,
            &config.motor_of(chain).rated_torque_mnm.to_le_bytes(),
            "motor rated torque",
        )),
    }
    // Abort connection option: quick stop when the gateway's heartbeat is lost.
    ops.push(SdoOp::write(
        0x6007,
        0,
        &3i16.to_le_bytes(),
        "abort connection option",
    ));
    heartbeat_writes(config, &mut ops);
    ops.push(SdoOp::Check {
        index: 0x6061,
        sub: 0,
        expect: Expect::ModeDisplay(mode_code),
        what: "modes of operation display",
    });
    if eds.is_some() {
        ops.retain(|op| match *op {
            SdoOp::Write { index, sub, .. } => writable(eds, index, sub),
            SdoOp::Check { .. } | SdoOp::VerifyMapping { .. } => true,
        });
    }
    Ok(ops)
}

/// 0x60A9 SI unit velocity (CiA 402-2, the units of IEC 61800-7): prefix (power of ten, as
/// an i8) in bits 24..31, the unit in bits 16..23 (0xB4 revolution, 0xB5 increment), the
/// time in bits 8..15 (0x47 minute, 0x03 second). `None` when the factor is no power of ten.
/// The rpm codes match vendors' manuals; 0xB5 (increment) is not yet checked against a drive.
pub(crate) fn velocity_unit_code(unit: VelocityUnit, factor: f64) -> Option<u32> {
    let exp = factor.log10().round();
    if !(-9.0..=9.0).contains(&exp) || 10f64.powi(exp as i32) != factor {
        return None;
    }
    let prefix = u32::from((exp as i8) as u8) << 24;
    Some(match unit {
        VelocityUnit::Rpm => prefix | 0x00B4_4700,
        VelocityUnit::IncrementsPerS => prefix | 0x00B5_0300,
    })
}

/// The unit checks of a drive against the objects its EDS has (module docs).
fn unit_checks(config: &Config, d: &DriveConfig, eds: &Eds, ops: &mut Vec<SdoOp>) {
    let increments = d
        .increments_per_rev
        .unwrap_or(config.motor_of(d.chain).encoder_increments_per_rev);
    // Gear and feed (docs/canopen.md "Gear and feed"): read and compared, never written.
    let (motor_revs, shaft_revs) = d.gear().unwrap_or((1, 1));
    // Validation refuses a feed that overflows; u32::MAX then matches no drive anyway.
    let (feed, feed_revs) = d
        .feed_constant(increments)
        .unwrap_or((u32::MAX, shaft_revs));
    let expected = [
        (
            0x608F,
            1,
            increments,
            "position encoder resolution, increments",
        ),
        (
            0x608F,
            2,
            1,
            "position encoder resolution, motor revolutions",
        ),
        (
            0x6091,
            1,
            motor_revs,
            "gear ratio, motor revolutions (gear_motor_revs)",
        ),
        (
            0x6091,
            2,
            shaft_revs,
            "gear ratio, shaft revolutions (gear_shaft_revs)",
        ),
        (
            0x6092,
            1,
            feed,
            "feed constant, position units (motor increments: increments_per_rev * gear_motor_revs)",
        ),
        (
            0x6092,
            2,
            feed_revs,
            "feed constant, shaft revolutions (gear_shaft_revs)",
        ),
    ];
    for (index, sub, value, what) in expected {
        if entry(eds, index, sub).is_some() {
            ops.push(SdoOp::check(index, sub, Expect::Unit(value), what));
        }
    }
    let unit = d.velocity_unit.unwrap_or(VelocityUnit::IncrementsPerS);
    if entry(eds, 0x60A9, 0).is_some()
        && let Some(code) = velocity_unit_code(unit, d.velocity_factor.unwrap_or(1.0))
    {
        ops.push(SdoOp::check(
            0x60A9,
            0,
            Expect::Unit(code),
            "SI unit velocity",
        ));
    }
}

/// CiA 402 homing by SDO, in NMT pre-operational before the cyclic mode: method, mode 6,
/// the power stage enabled (shutdown, switch on, enable operation), homing started
/// (controlword bit 4), awaited, and the power stage off again (shutdown).
fn homing(d: &DriveConfig, ops: &mut Vec<SdoOp>) {
    let method = d.homing_method.unwrap_or(0);
    ops.push(SdoOp::write(
        0x6098,
        0,
        &method.to_le_bytes(),
        "homing method",
    ));
    ops.push(SdoOp::write(0x6060, 0, &6i8.to_le_bytes(), "homing mode"));
    ops.push(SdoOp::check(
        0x6061,
        0,
        Expect::ModeDisplay(6),
        "modes of operation display",
    ));
    // (controlword, the state it leads to as (mask, value) of the statusword).
    for (cw, mask, value, what) in [
        (0x0006u16, 0x006F, 0x0021, HOMING_FIRST),
        (0x0007, 0x006F, 0x0023, "controlword switch on (homing)"),
        (
            0x000F,
            0x006F,
            0x0027,
            "controlword enable operation (homing)",
        ),
    ] {
        ops.push(SdoOp::write(0x6040, 0, &cw.to_le_bytes(), what));
        ops.push(SdoOp::check(0x6041, 0, Expect::State { mask, value }, what));
    }
    ops.push(SdoOp::write(
        0x6040,
        0,
        &0x001Fu16.to_le_bytes(),
        "controlword homing start",
    ));
    ops.push(SdoOp::check(
        0x6041,
        0,
        Expect::Homing {
            method,
            timeout_ms: d.homing_timeout_ms(),
        },
        "homing",
    ));
    ops.push(SdoOp::write(
        0x6040,
        0,
        &0x0006u16.to_le_bytes(),
        HOMING_OFF,
    ));
}

/// The start-up plan of the vision node.
pub(crate) fn vision_plan(config: &Config, node: NodeId) -> Result<Vec<SdoOp>, SetupError> {
    let v = &config.canopen.vision;
    let mut ops = Vec::new();
    identity(v.vendor_id, v.product_code, None, &mut ops);
    pdo_writes(node, &config.canopen.pdo.vision, None, &mut ops)?;
    heartbeat_writes(config, &mut ops);
    Ok(ops)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn us(micros: u64) -> Duration {
        Duration::from_micros(micros)
    }

    #[test]
    fn interpolation_periods() {
        assert_eq!(interpolation_period(us(2000)), (2, -3));
        assert_eq!(interpolation_period(us(2500)), (25, -4));
        assert_eq!(interpolation_period(us(250)), (25, -5));
        assert_eq!(interpolation_period(us(100_000)), (1, -1));
        // 1234 us has no exact form with a value <= 255: 123 * 10^-5 s.
        assert_eq!(interpolation_period(us(1234)), (123, -5));
    }

    #[test]
    fn velocity_unit_codes_follow_cia_402() {
        assert_eq!(
            velocity_unit_code(VelocityUnit::Rpm, 0.1),
            Some(0xFFB4_4700)
        );
        assert_eq!(
            velocity_unit_code(VelocityUnit::Rpm, 1.0),
            Some(0x00B4_4700)
        );
        assert_eq!(
            velocity_unit_code(VelocityUnit::IncrementsPerS, 1.0),
            Some(0x00B5_0300)
        );
        assert_eq!(velocity_unit_code(VelocityUnit::Rpm, 0.25), None);
    }
}
