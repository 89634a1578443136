//! `dbc/hilgate.dbc` against the configuration: every PDO of the default layout has a message
//! with the configured COB-ID, length, signals in mapping order with the mapped bit lengths and
//! signedness, and the drive scaling; every other CANopen frame of the network is described.

use can_dbc::{ByteOrder, Dbc, Message, MessageId, ValueType};
use hilgate_config::{DriveMode, PdoConfig, load_default};

const DBC: &str = include_str!("../dbc/hilgate.dbc");

fn message(dbc: &Dbc, id: u16) -> &Message {
    dbc.messages
        .iter()
        .find(|m| m.id == MessageId::Standard(id))
        .unwrap_or_else(|| panic!("dbc/hilgate.dbc has no message 0x{id:03X}"))
}

/// Signed objects of the layout.
fn signed(index: u16) -> bool {
    matches!(index, 0x6064 | 0x606C | 0x6077 | 0x6071 | 0x60FF | 0x2000)
}

fn check_pdo(dbc: &Dbc, cob: u16, p: &PdoConfig, inc_per_rev: f64, rated_nm: f64) {
    let m = message(dbc, cob);
    let bits: u32 = p.map.iter().map(|e| u32::from(e.bits)).sum();
    assert_eq!(m.size, u64::from(bits.div_ceil(8)), "{}: length", m.name);
    assert_eq!(
        m.signals.len(),
        p.map.len(),
        "{}: one signal per mapped object",
        m.name
    );
    let mut start = 0u64;
    for (s, e) in m.signals.iter().zip(&p.map) {
        assert_eq!(s.start_bit, start, "{}.{} start bit", m.name, s.name);
        assert_eq!(
            s.size,
            u64::from(e.bits),
            "{}.{} length ({e})",
            m.name,
            s.name
        );
        assert_eq!(
            s.byte_order,
            ByteOrder::LittleEndian,
            "{}.{}",
            m.name,
            s.name
        );
        let expect = if signed(e.index) {
            ValueType::Signed
        } else {
            ValueType::Unsigned
        };
        assert_eq!(
            s.value_type, expect,
            "{}.{} signedness ({e})",
            m.name, s.name
        );
        let factor = match e.index {
            0x6064 | 0x606C | 0x60FF => std::f64::consts::TAU / inc_per_rev,
            0x6077 | 0x6071 => rated_nm / 1000.0,
            0x2000 if e.sub == 3 => 1e-6,
            0x2000 => 1e-3,
            _ => 1.0,
        };
        assert!(
            (s.factor - factor).abs() <= 1e-12 * factor,
            "{}.{} factor {} != {factor}",
            m.name,
            s.name,
            s.factor
        );
        start += u64::from(e.bits);
    }
}

#[test]
fn the_dbc_describes_the_configured_pdos() {
    let dbc = Dbc::try_from(DBC).expect("dbc/hilgate.dbc parses");
    let c = load_default().unwrap();
    let inc = f64::from(c.motor.encoder_increments_per_rev);
    let rated4 = f64::from(c.motor_of(4).rated_torque_mnm) * 1e-3;
    let rated = f64::from(c.motor.rated_torque_mnm) * 1e-3;
    let cob = |tx: bool, n: u8, node: u8| hilgate_config::default_cob_id(n, node, tx);
    for d in &c.canopen.drive {
        let set = match d.mode {
            DriveMode::Csv => &c.canopen.pdo.csv,
            DriveMode::Cst => &c.canopen.pdo.cst,
        };
        let rated = if d.chain == 4 { rated4 } else { rated };
        for p in &set.rpdo {
            check_pdo(&dbc, cob(false, p.number, d.node_id), p, inc, rated);
        }
        for p in &set.tpdo {
            check_pdo(&dbc, cob(true, p.number, d.node_id), p, inc, rated);
        }
    }
    for p in &c.canopen.pdo.vision.tpdo {
        check_pdo(
            &dbc,
            cob(true, p.number, c.canopen.vision.node_id),
            p,
            inc,
            rated,
        );
    }
}

#[test]
fn the_dbc_describes_every_other_frame_of_the_network() {
    let dbc = Dbc::try_from(DBC).unwrap();
    let c = load_default().unwrap();
    assert_eq!(message(&dbc, 0x000).size, 2, "NMT");
    assert_eq!(message(&dbc, 0x080).size, 0, "SYNC without counter");
    let mut nodes: Vec<u8> = c.canopen.drive.iter().map(|d| d.node_id).collect();
    nodes.push(c.canopen.vision.node_id);
    for n in &nodes {
        let n = u16::from(*n);
        assert_eq!(message(&dbc, 0x80 + n).size, 8, "EMCY of node {n}");
        assert_eq!(message(&dbc, 0x580 + n).size, 8, "SDO response of node {n}");
        assert_eq!(message(&dbc, 0x600 + n).size, 8, "SDO request to node {n}");
        assert_eq!(message(&dbc, 0x700 + n).size, 1, "heartbeat of node {n}");
    }
    assert_eq!(
        message(&dbc, 0x700 + u16::from(c.canopen.master_node_id)).size,
        1,
        "gateway heartbeat"
    );
    let ids: std::collections::HashSet<_> = dbc.messages.iter().map(|m| m.id).collect();
    assert_eq!(ids.len(), dbc.messages.len(), "message IDs are unique");
}
