//! Process data: the drives' and the vision node's PDOs as the gateway configured them, with
//! the scaling between drive units and the SI units of the control law.

use canopen::od::DataType;
use canopen::od::Value;
use canopen::pdo::{CompiledMapping, MappingEntry};
use canopen::{CanId, Frame};
use hilgate_config::{Config, PdoConfig, VelocityUnit};

use super::SetupError;

/// Objects the cycle reads and writes.
pub(crate) mod obj {
    pub(crate) const CONTROLWORD: u16 = 0x6040;
    pub(crate) const STATUSWORD: u16 = 0x6041;
    pub(crate) const POSITION_ACTUAL: u16 = 0x6064;
    pub(crate) const VELOCITY_ACTUAL: u16 = 0x606C;
    pub(crate) const TORQUE_ACTUAL: u16 = 0x6077;
    pub(crate) const TARGET_VELOCITY: u16 = 0x60FF;
    pub(crate) const TARGET_TORQUE: u16 = 0x6071;
    pub(crate) const VISION_POSE: u16 = 0x2000;
    pub(crate) const VISION_STATUS: u16 = 0x2001;
    pub(crate) const VISION_FRAME: u16 = 0x2002;
}

/// The data type of an object the layout may map (for sign extension and checks).
pub(crate) fn data_type(index: u16, sub: u8) -> DataType {
    match (index, sub) {
        (0x6040 | 0x6041 | 0x2002, _) => DataType::Unsigned16,
        (0x6064 | 0x606C | 0x60FF | 0x607A | 0x2000, _) => DataType::Integer32,
        (0x6071 | 0x6077, _) => DataType::Integer16,
        (0x6060 | 0x6061, _) => DataType::Integer8,
        (0x2001, _) => DataType::Unsigned8,
        _ => DataType::Unsigned32,
    }
}

/// A PDO of the layout, compiled, with its COB-ID.
#[derive(Debug, Clone)]
pub(crate) struct Pdo {
    pub(crate) cob: u16,
    pub(crate) transmission: u8,
    pub(crate) mapping: CompiledMapping,
}

impl Pdo {
    pub(crate) fn compile(node: u8, p: &PdoConfig, tx: bool) -> Result<Pdo, SetupError> {
        let cob = p.cob_id(node, tx);
        let entries: Vec<MappingEntry> = p
            .map
            .iter()
            .map(|e| MappingEntry {
                index: e.index,
                sub: e.sub,
                bits: e.bits,
            })
            .collect();
        let mapping =
            CompiledMapping::from_typed(entries.iter().map(|e| (*e, data_type(e.index, e.sub))))
                .map_err(|error| SetupError::PdoMapping {
                    node,
                    pdo: p.number,
                    error,
                })?;
        Ok(Pdo {
            cob,
            transmission: p.transmission,
            mapping,
        })
    }

    /// Field position of `index`, if mapped.
    pub(crate) fn field(&self, index: u16, sub: u8) -> Option<usize> {
        self.mapping.position(index, sub)
    }
}

/// Where an object sits in a set of PDOs: (pdo slot, field).
pub(crate) type Slot = Option<(usize, usize)>;

pub(crate) fn find(pdos: &[Pdo], index: u16, sub: u8) -> Slot {
    pdos.iter()
        .enumerate()
        .find_map(|(i, p)| p.field(index, sub).map(|f| (i, f)))
}

/// Scaling between a drive's units and the motor's SI units (per drive: its encoder, its
/// velocity unit, its rated torque and its reference offset; docs/canopen.md "Real drives").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveUnits {
    /// Encoder increments per radian.
    pub inc_per_rad: f64,
    /// Velocity units (0x606C, 0x60FF) per rad/s: `inc_per_rad` for increments per second.
    pub velocity_per_rad_s: f64,
    /// Rated torque (N m): the unit of the per-mille torque objects.
    pub rated_torque_nm: f64,
    /// Position actual at the home pose (increments): `encoder_offset_increments` of an
    /// absolute encoder, 0 otherwise.
    pub offset_inc: i32,
    /// Gear ratio (0x6091): motor revolutions per screw revolution; `None` without a gear.
    /// The law's angle, speed and torque are the screw's (eq. 9: theta = 2 pi z / p); the
    /// drive's objects are the motor's: angle and speed times the ratio, torque divided by it
    /// (an ideal gear, no loss nor backlash). `None` keeps the ungeared expressions exactly.
    pub gear: Option<f64>,
}

impl DriveUnits {
    /// The units of the drive of `chain`: its `[[canopen.drive]]` units, or those of its
    /// motor (resolution, rated torque; increments per second) where it gives none. 0x6076
    /// read from a drive with an EDS replaces `rated_torque_nm` at start-up.
    pub fn of_chain(c: &Config, chain: u8) -> DriveUnits {
        let m = c.motor_of(chain);
        let d = c.drive(chain);
        let increments = d
            .and_then(|d| d.increments_per_rev)
            .unwrap_or(m.encoder_increments_per_rev);
        let inc_per_rad = f64::from(increments) / std::f64::consts::TAU;
        let factor = d.and_then(|d| d.velocity_factor).unwrap_or(1.0);
        let velocity_per_rad_s = match d.and_then(|d| d.velocity_unit) {
            None => inc_per_rad,
            Some(VelocityUnit::IncrementsPerS) => inc_per_rad / factor,
            // One unit is `factor` rev/min = factor * 2 pi / 60 rad/s.
            Some(VelocityUnit::Rpm) => 60.0 / (factor * std::f64::consts::TAU),
        };
        DriveUnits {
            inc_per_rad,
            velocity_per_rad_s,
            rated_torque_nm: f64::from(m.rated_torque_mnm) * 1e-3,
            offset_inc: d.and_then(|d| d.encoder_offset_increments).unwrap_or(0),
            gear: d.and_then(|d| d.gear_ratio()),
        }
    }
    /// Screw angle (rad from home) of a position actual (motor increments).
    pub fn position_rad(&self, inc: i32) -> f64 {
        let motor = f64::from(inc.wrapping_sub(self.offset_inc)) / self.inc_per_rad;
        match self.gear {
            None => motor,
            Some(r) => motor / r,
        }
    }
    /// Screw speed (rad/s) of a velocity actual (the motor's, in the drive's unit).
    pub fn velocity_rad_s(&self, inc_s: i32) -> f64 {
        let motor = f64::from(inc_s) / self.velocity_per_rad_s;
        match self.gear {
            None => motor,
            Some(r) => motor / r,
        }
    }
    /// Screw torque (N m) of a torque actual (per mille of the motor's rated torque).
    pub fn torque_nm(&self, permille: i16) -> f64 {
        let motor = f64::from(permille) * 1e-3 * self.rated_torque_nm;
        match self.gear {
            None => motor,
            Some(r) => motor * r,
        }
    }
    /// Target velocity in the drive's unit (increments/s by default) of a screw speed (rad/s),
    /// saturated to i32 (`true` when it saturated).
    pub fn velocity_inc_s(&self, rad_s: f64) -> (i32, bool) {
        match self.gear {
            None => saturate_i32(rad_s * self.velocity_per_rad_s),
            Some(r) => saturate_i32(rad_s * r * self.velocity_per_rad_s),
        }
    }
    /// Target torque in per mille of the motor's rated torque of a screw torque (N m),
    /// saturated to i16.
    pub fn torque_permille(&self, nm: f64) -> (i16, bool) {
        let motor = match self.gear {
            None => nm,
            Some(r) => nm / r,
        };
        let v = (motor / self.rated_torque_nm * 1e3).round();
        if !v.is_finite() {
            return (0, true);
        }
        let c = v.clamp(f64::from(i16::MIN), f64::from(i16::MAX));
        (c as i16, c != v)
    }
}

fn saturate_i32(v: f64) -> (i32, bool) {
    let r = v.round();
    if !r.is_finite() {
        return (0, true);
    }
    let c = r.clamp(f64::from(i32::MIN), f64::from(i32::MAX));
    (c as i32, c != r)
}

/// Reads an integer field of a received PDO.
/// The value of `slot` in `data`, the payload of PDO number `pdo_index` (`pdo`): `None` when
/// the slot is unmapped or lives in another PDO.
pub(crate) fn slot_value(pdo: &Pdo, pdo_index: usize, data: &[u8], slot: Slot) -> Option<i64> {
    let (pi, f) = slot?;
    if pi == pdo_index {
        get_i64(pdo, data, f)
    } else {
        None
    }
}

pub(crate) fn get_i64(pdo: &Pdo, data: &[u8], field: usize) -> Option<i64> {
    Some(match pdo.mapping.get(data, field)? {
        Value::I8(v) => v.into(),
        Value::I16(v) => v.into(),
        Value::I32(v) => v.into(),
        Value::I64(v) => v,
        Value::U8(v) => v.into(),
        Value::U16(v) => v.into(),
        Value::U32(v) => v.into(),
        Value::U64(v) => v as i64,
        Value::Bool(b) => b.into(),
        _ => return None,
    })
}

/// Encodes an RPDO from (field, value) pairs; unmentioned fields are zero.
pub(crate) fn encode(pdo: &Pdo, values: &[(usize, Value)]) -> Frame {
    let mut buf = [0u8; 8];
    for &(field, v) in values {
        let _ = pdo.mapping.set(&mut buf, field, v);
    }
    let len = pdo.mapping.byte_len();
    Frame::new(CanId::std(pdo.cob), &buf[..len])
        .unwrap_or_else(|_| Frame::from_array(CanId::std(pdo.cob), buf))
}

#[cfg(test)]
mod tests {
    use super::DriveUnits;

    fn units(gear: Option<f64>) -> DriveUnits {
        DriveUnits {
            inc_per_rad: 4096.0 / std::f64::consts::TAU,
            velocity_per_rad_s: 4096.0 / std::f64::consts::TAU,
            rated_torque_nm: 2.0,
            offset_inc: 0,
            gear,
        }
    }

    #[test]
    fn a_gear_turns_the_motor_faster_than_the_screw_and_divides_its_torque() {
        let (direct, geared) = (units(None), units(Some(3.0)));
        // One screw revolution is 3 motor revolutions of 4096 increments.
        let rev = std::f64::consts::TAU;
        assert!((geared.position_rad(3 * 4096) - rev).abs() < 1e-12);
        assert!((direct.position_rad(4096) - rev).abs() < 1e-12);
        assert!((geared.velocity_rad_s(3 * 4096) - rev).abs() < 1e-12);
        assert_eq!(geared.velocity_inc_s(rev), (3 * 4096, false));
        assert_eq!(direct.velocity_inc_s(rev), (4096, false));
        // 3 N m at the screw is 1 N m of the motor: 500 per mille of 2 N m.
        assert_eq!(geared.torque_permille(3.0), (500, false));
        assert_eq!(direct.torque_permille(3.0), (1500, false));
        assert!((geared.torque_nm(500) - 3.0).abs() < 1e-12);
    }
}
