//! `can dump`: every frame decoded as CANopen — NMT, SYNC, heartbeat, EMCY with its text, SDO
//! transfers, and the PDOs by the mapping in the configuration, with names and types from the
//! EDS files.

use std::collections::HashMap;
use std::fmt::Write as _;

use canopen::eds::Eds;
use canopen::od::DataType;
use canopen::wire::emcy::EmcyRepr;
use canopen::wire::heartbeat::HeartbeatRepr;
use canopen::wire::nmt::NmtRepr;
use canopen::wire::sdo::{ClientRepr, InitiateData, ServerRepr};
use canopen::{CanId, Frame};
use hilgate_config::{Config, DriveMode, PdoConfig};

use super::value::hex_bytes;

/// A decoded mapped object: its name and type from the EDS.
#[derive(Debug, Clone)]
struct Field {
    name: String,
    data_type: Option<DataType>,
    bits: u8,
}

/// Decodes frames of the configured network into one line of text each.
#[derive(Debug, Default)]
pub struct Decoder {
    /// COB-ID -> ("TPDO1 node 3", fields).
    pdos: HashMap<u16, (String, Vec<Field>)>,
}

impl Decoder {
    /// A decoder for the drives and the vision node of `config`, naming mapped objects from
    /// the drive and vision EDS files.
    pub fn new(config: &Config, drive_eds: &Eds, vision_eds: &Eds) -> Decoder {
        let mut d = Decoder::default();
        for drive in &config.canopen.drive {
            let set = match drive.mode {
                DriveMode::Csv => &config.canopen.pdo.csv,
                DriveMode::Cst => &config.canopen.pdo.cst,
            };
            d.add(drive.node_id, set.rpdo.iter(), false, drive_eds);
            d.add(drive.node_id, set.tpdo.iter(), true, drive_eds);
        }
        let vision = config.canopen.vision.node_id;
        d.add(
            vision,
            config.canopen.pdo.vision.rpdo.iter(),
            false,
            vision_eds,
        );
        d.add(
            vision,
            config.canopen.pdo.vision.tpdo.iter(),
            true,
            vision_eds,
        );
        d
    }

    fn add<'a>(
        &mut self,
        node: u8,
        pdos: impl Iterator<Item = &'a PdoConfig>,
        tx: bool,
        eds: &Eds,
    ) {
        for p in pdos {
            let cob = p.cob_id(node, tx);
            let kind = if tx { "TPDO" } else { "RPDO" };
            let fields = p
                .map
                .iter()
                .map(|e| {
                    let sub = eds
                        .object(e.index)
                        .and_then(|o| o.subs.iter().find(|s| s.sub == e.sub).map(|s| (o, s)));
                    let name = match sub {
                        Some((o, s)) if o.subs.len() > 1 => {
                            snake(&format!("{} {}", o.name, s.name))
                        }
                        Some((o, _)) => snake(&o.name),
                        None => format!("obj_{:04x}_{:02x}", e.index, e.sub),
                    };
                    Field {
                        name,
                        data_type: sub.map(|(_, s)| s.data_type),
                        bits: e.bits,
                    }
                })
                .collect();
            self.pdos
                .insert(cob, (format!("{kind}{} node {node}", p.number), fields));
        }
    }

    /// One line describing `frame`.
    pub fn describe(&self, frame: &Frame) -> String {
        let CanId::Standard(id) = frame.id() else {
            return format!("extended frame {frame} (not CANopen)");
        };
        let data = frame.data();
        match id {
            0x000 => match NmtRepr::parse(frame) {
                Ok(nmt) => format!("NMT {:?} -> {:?}", nmt.command, nmt.target),
                Err(e) => format!("NMT malformed: {e}"),
            },
            0x080 => match data.first() {
                Some(c) => format!("SYNC counter {c}"),
                None => "SYNC".to_string(),
            },
            0x081..=0x0FF => match EmcyRepr::parse(frame) {
                Ok(e) if e.is_reset() => format!("EMCY node {} error reset", e.node),
                Ok(e) => format!(
                    "EMCY node {} {} register 0x{:02X} data {}",
                    e.node,
                    e.code,
                    e.register.0,
                    hex_bytes(&e.manufacturer)
                ),
                Err(err) => format!("EMCY malformed: {err}"),
            },
            0x580..=0x5FF => format!("SDO node {} -> {}", id - 0x580, describe_server(data)),
            0x600..=0x67F => format!("SDO {} -> node {}", describe_client(data), id - 0x600),
            0x700..=0x77F if frame.is_remote() => {
                format!("node guarding request node {}", id - 0x700)
            }
            0x700..=0x77F => match HeartbeatRepr::parse(frame) {
                Ok(hb) => format!("heartbeat node {} {:?}", hb.node, hb.state),
                Err(e) => format!("heartbeat malformed: {e}"),
            },
            _ => match self.pdos.get(&id) {
                Some((name, fields)) => format!("{name} {}", decode_pdo(fields, data)),
                None => format!("frame {frame}"),
            },
        }
    }
}

/// `Statusword` -> `statusword`, `Velocity actual value` -> `velocity_actual_value`.
fn snake(name: &str) -> String {
    let mut s = String::new();
    for c in name.chars() {
        if c.is_ascii_alphanumeric() {
            s.push(c.to_ascii_lowercase());
        } else if !s.ends_with('_') && !s.is_empty() {
            s.push('_');
        }
    }
    s.trim_end_matches('_').to_string()
}

fn decode_pdo(fields: &[Field], data: &[u8]) -> String {
    let total: usize = fields.iter().map(|f| usize::from(f.bits)).sum();
    if data.len() * 8 < total {
        return format!(
            "too short: {} bytes for {total} mapped bits ({})",
            data.len(),
            hex_bytes(data)
        );
    }
    let mut out = String::new();
    let mut bit = 0usize;
    for f in fields {
        let mut raw: u64 = 0;
        for i in 0..usize::from(f.bits) {
            let b = bit + i;
            if data[b / 8] >> (b % 8) & 1 == 1 {
                raw |= 1 << i;
            }
        }
        bit += usize::from(f.bits);
        let signed = matches!(
            f.data_type,
            Some(
                DataType::Integer8
                    | DataType::Integer16
                    | DataType::Integer32
                    | DataType::Integer64
            )
        );
        if !out.is_empty() {
            out.push(' ');
        }
        if signed && f.bits < 64 {
            let shift = 64 - u32::from(f.bits);
            let v = ((raw << shift) as i64) >> shift;
            let _ = write!(out, "{}={v}", f.name);
        } else if f.bits <= 16 && !signed {
            let _ = write!(
                out,
                "{}=0x{raw:0w$X}",
                f.name,
                w = usize::from(f.bits).div_ceil(4)
            );
        } else {
            let _ = write!(out, "{}={raw}", f.name);
        }
    }
    if data.len() * 8 > total.next_multiple_of(8) {
        let _ = write!(out, " (+{} unmapped bytes)", data.len() - total.div_ceil(8));
    }
    out
}

fn initiate(data: &InitiateData) -> String {
    match *data {
        InitiateData::Expedited { data, len: Some(n) } => {
            format!("expedited {}", hex_bytes(&data[..usize::from(n.min(4))]))
        }
        InitiateData::Expedited { data, len: None } => {
            format!("expedited {} (size not indicated)", hex_bytes(&data))
        }
        InitiateData::Segmented { size: Some(n) } => format!("segmented, {n} bytes"),
        InitiateData::Segmented { size: None } => "segmented".to_string(),
    }
}

fn describe_client(data: &[u8]) -> String {
    match ClientRepr::parse_bytes(data) {
        Ok(ClientRepr::InitiateUpload { index, sub }) => format!("upload {index:04X}:{sub:02X}"),
        Ok(ClientRepr::InitiateDownload { index, sub, data }) => {
            format!("download {index:04X}:{sub:02X} {}", initiate(&data))
        }
        Ok(ClientRepr::Abort(a)) => format!("abort {:04X}:{:02X} {}", a.index, a.sub, a.code),
        Ok(other) => format!("{other:?}"),
        Err(_) => format!("block data {}", hex_bytes(data)),
    }
}

fn describe_server(data: &[u8]) -> String {
    match ServerRepr::parse_bytes(data) {
        Ok(ServerRepr::InitiateUpload { index, sub, data }) => {
            format!("upload {index:04X}:{sub:02X} {}", initiate(&data))
        }
        Ok(ServerRepr::InitiateDownload { index, sub }) => {
            format!("download {index:04X}:{sub:02X} ok")
        }
        Ok(ServerRepr::Abort(a)) => format!("abort {:04X}:{:02X} {}", a.index, a.sub, a.code),
        Ok(other) => format!("{other:?}"),
        Err(_) => format!("block data {}", hex_bytes(data)),
    }
}
