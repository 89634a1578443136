//! `dbc/hilgate.dbc` against the configuration: every PDO of the default layout has a message
//! with the configured COB-ID, length, signals in mapping order with the mapped bit lengths and
//! signedness, and the drive scaling; every other CANopen frame of the network is described.
//! Its value tables name exactly what `canopen` decodes: the CiA 402 state of the statusword's
//! state bits, the controlword's command, the NMT commands, the heartbeat states and the EMCY
//! error codes.

use std::collections::BTreeMap;

use can_dbc::{ByteOrder, Dbc, Message, MessageId, ValueType};
use canopen::cia402::{Command, Controlword, State, Statusword};
use canopen::emcy::ErrorCode;
use canopen::wire::heartbeat::HeartbeatState;
use canopen::wire::nmt::Command as NmtCommand;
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

/// The signals a mapped object is split into, from its bit 0 up (`None`: one signal, the
/// whole object). The statusword and the controlword are split so that a value table can name
/// their state bits and command bits; together their signals are the whole word.
fn split(index: u16) -> Option<&'static [(&'static str, u64)]> {
    match index {
        0x6041 => Some(&[
            ("state", 7),
            ("warning", 1),
            ("manufacturer_b8", 1),
            ("remote", 1),
            ("target_reached", 1),
            ("internal_limit", 1),
            ("follows_command", 1),
            ("op_mode_b13", 1),
            ("manufacturer_b14_15", 2),
        ]),
        0x6040 => Some(&[
            ("command", 4),
            ("op_mode_b4_6", 3),
            ("fault_reset", 1),
            ("halt", 1),
            ("op_mode_b9", 1),
            ("reserved_b10", 1),
            ("manufacturer_b11_15", 5),
        ]),
        _ => None,
    }
}

fn check_pdo(dbc: &Dbc, cob: u16, p: &PdoConfig, inc_per_rev: f64, rated_nm: f64) {
    let m = message(dbc, cob);
    let bits: u32 = p.map.iter().map(|e| u32::from(e.bits)).sum();
    assert_eq!(m.size, u64::from(bits.div_ceil(8)), "{}: length", m.name);
    let expected: usize = p
        .map
        .iter()
        .map(|e| split(e.index).map_or(1, <[_]>::len))
        .sum();
    assert_eq!(
        m.signals.len(),
        expected,
        "{}: one signal per mapped object (the split ones: their parts)",
        m.name
    );
    let mut signals = m.signals.iter();
    let mut start = 0u64;
    for e in &p.map {
        if let Some(parts) = split(e.index) {
            assert_eq!(
                parts.iter().map(|(_, n)| n).sum::<u64>(),
                u64::from(e.bits),
                "{e}: the parts are the whole object"
            );
            for (name, size) in parts {
                let s = signals.next().unwrap();
                assert_eq!(
                    (s.name.as_str(), s.start_bit, s.size),
                    (*name, start, *size),
                    "{}: part of {e}",
                    m.name
                );
                assert_eq!(
                    s.byte_order,
                    ByteOrder::LittleEndian,
                    "{}.{}",
                    m.name,
                    s.name
                );
                assert_eq!(s.value_type, ValueType::Unsigned, "{}.{}", m.name, s.name);
                assert_eq!((s.factor, s.offset), (1.0, 0.0), "{}.{}", m.name, s.name);
                start += size;
            }
            continue;
        }
        let s = signals.next().unwrap();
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

/// The value table of `signal` in message `id`, raw value to name.
fn table(dbc: &Dbc, id: u16, signal: &str) -> BTreeMap<i64, String> {
    dbc.value_descriptions_for_signal(MessageId::Standard(id), signal)
        .unwrap_or_else(|| panic!("0x{id:03X} {signal} has no value table"))
        .iter()
        .map(|d| (d.id, d.description.clone()))
        .collect()
}

/// What `canopen` decodes, raw value to name, over every raw value of the signal.
fn decoded(values: impl Iterator<Item = (i64, Option<String>)>) -> BTreeMap<i64, String> {
    values.filter_map(|(v, n)| n.map(|n| (v, n))).collect()
}

fn command_name(c: Command) -> &'static str {
    match c {
        Command::Shutdown => "shutdown",
        Command::SwitchOn => "switch on",
        Command::EnableOperation => "enable operation",
        Command::DisableVoltage => "disable voltage",
        Command::QuickStop => "quick stop",
        // Bit 7 is its own signal (`fault_reset`), outside the 4-bit command.
        Command::FaultReset => unreachable!("bits 0-3 never decode as fault reset"),
    }
}

#[test]
fn the_value_tables_name_what_canopen_decodes() {
    let dbc = Dbc::try_from(DBC).unwrap();
    let c = load_default().unwrap();
    // The statusword's state bits (0-6): every value that is a CiA 402 state, by its name.
    let states = decoded((0..128).map(|v| {
        let s = Statusword(v as u16).state().map(State::name);
        (v, s.map(str::to_string))
    }));
    assert_eq!(
        states.len(),
        24,
        "8 states over the don't-care bits 4 and 5"
    );
    assert_eq!(states[&0x27], "operation enabled");
    // The controlword's command bits (0-3): every value is some command.
    let commands = decoded((0..16).map(|v| {
        (
            v,
            Some(command_name(Controlword(v as u16).command()).to_string()),
        )
    }));
    assert_eq!(commands[&0x0F], "enable operation");
    for d in &c.canopen.drive {
        let n = u16::from(d.node_id);
        assert_eq!(table(&dbc, 0x180 + n, "state"), states, "TPDO1 of node {n}");
        assert_eq!(
            table(&dbc, 0x200 + n, "command"),
            commands,
            "RPDO1 of node {n}"
        );
    }
    // EMCY error codes: every code canopen knows, with its description.
    let codes = decoded((0..=u16::MAX).map(|v| {
        let code = ErrorCode::from(v);
        let known = !matches!(code, ErrorCode::Unknown(_));
        (i64::from(v), known.then(|| code.description().to_string()))
    }));
    assert_eq!(codes[&0x3210], "DC link over-voltage");
    let mut nodes: Vec<u8> = c.canopen.drive.iter().map(|d| d.node_id).collect();
    nodes.push(c.canopen.vision.node_id);
    for n in nodes {
        let n = u16::from(n);
        assert_eq!(
            table(&dbc, 0x80 + n, "error_code"),
            codes,
            "EMCY of node {n}"
        );
        assert_eq!(table(&dbc, 0x700 + n, "state")[&5], "operational");
    }
    // Heartbeat states and NMT command specifiers: each one canopen knows.
    let hb = table(&dbc, 0x700 + u16::from(c.canopen.master_node_id), "state");
    for (v, name) in &hb {
        let s = HeartbeatState::from(*v as u8);
        assert!(!matches!(s, HeartbeatState::Unknown(_)), "{v} {name}");
    }
    assert_eq!(
        hb.keys().copied().collect::<Vec<_>>(),
        [0, 4, 5, 127],
        "boot-up, stopped, operational, pre-operational"
    );
    let nmt = table(&dbc, 0x000, "command");
    assert_eq!(
        nmt.keys().copied().collect::<Vec<_>>(),
        [1, 2, 128, 129, 130]
    );
    for v in nmt.keys() {
        assert!(
            !matches!(NmtCommand::from(*v as u8), NmtCommand::Unknown(_)),
            "{v}"
        );
    }
}
