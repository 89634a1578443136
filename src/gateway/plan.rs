//! What the gateway asks of each node at start-up, as a list of SDO operations: identity
//! checks, then the configuration writes (PDO mappings by the CiA 301 procedure, modes,
//! interpolation period, rated torque, heartbeats both ways, abort-connection reaction).

use canopen::pdo::{MappingEntry, PdoCobId, PdoConfig as PdoSetup, PdoId, TransmissionType};
use canopen::{Duration, NodeId};
use hilgate_config::{Config, DriveMode, PdoSet};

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
        }
    }

    pub(crate) fn what(&self) -> &'static str {
        match *self {
            SdoOp::Check { what, .. } | SdoOp::Write { what, .. } => what,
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

/// The SDO writes that set up all four RPDOs and TPDOs of a node for `set`: the configured
/// ones by the reconfiguration procedure, the others destroyed.
fn pdo_writes(node: NodeId, set: &PdoSet, ops: &mut Vec<SdoOp>) -> Result<(), SetupError> {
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

/// The start-up plan of one drive.
pub(crate) fn drive_plan(
    config: &Config,
    chain: u8,
    node: NodeId,
    mode: DriveMode,
    vendor: u32,
    product: u32,
) -> Result<Vec<SdoOp>, SetupError> {
    let mut ops = Vec::new();
    identity(vendor, product, Some(402), &mut ops);
    let set = match mode {
        DriveMode::Csv => &config.canopen.pdo.csv,
        DriveMode::Cst => &config.canopen.pdo.cst,
    };
    pdo_writes(node, set, &mut ops)?;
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
    ops.push(SdoOp::write(
        0x6076,
        0,
        &config.motor_of(chain).rated_torque_mnm.to_le_bytes(),
        "motor rated torque",
    ));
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
    Ok(ops)
}

/// The start-up plan of the vision node.
pub(crate) fn vision_plan(config: &Config, node: NodeId) -> Result<Vec<SdoOp>, SetupError> {
    let v = &config.canopen.vision;
    let mut ops = Vec::new();
    identity(v.vendor_id, v.product_code, None, &mut ops);
    pdo_writes(node, &config.canopen.pdo.vision, &mut ops)?;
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
}
