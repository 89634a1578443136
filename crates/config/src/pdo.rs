//! The process-data layout: which objects each drive and the vision node carry in which PDO.
//!
//! The gateway configures these mappings by SDO at start-up, encodes/decodes its PDOs by them,
//! `dbc/hilgate.dbc` describes them, and the bus-load budget is computed from them.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// One mapped object: `index:sub:bits`, written `"0x6040:0x00:16"` in TOML.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MapEntry {
    pub index: u16,
    pub sub: u8,
    pub bits: u8,
}

impl MapEntry {
    /// The CiA 301 mapping-record value: index << 16 | sub << 8 | bits.
    pub fn raw(self) -> u32 {
        (u32::from(self.index) << 16) | (u32::from(self.sub) << 8) | u32::from(self.bits)
    }
}

impl fmt::Display for MapEntry {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "0x{:04X}:0x{:02X}:{}", self.index, self.sub, self.bits)
    }
}

/// Why a text is not a PDO mapping entry `INDEX:SUB:BITS`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{text}` {problem}; write a mapped object as \"INDEX:SUB:BITS\", e.g. \"0x6040:0x00:16\"")]
pub struct MapEntryError {
    /// The text as given.
    pub text: String,
    /// Which part of it is wrong.
    pub problem: MapEntryProblem,
}

/// The part of a mapping entry that is wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum MapEntryProblem {
    #[error("is not INDEX:SUB:BITS")]
    Fields,
    #[error("has a bad index")]
    Index,
    #[error("has a bad sub-index")]
    SubIndex,
    #[error("has a bad bit length (1 ..= 64)")]
    Bits,
}

impl FromStr for MapEntry {
    type Err = MapEntryError;
    fn from_str(s: &str) -> Result<MapEntry, MapEntryError> {
        let bad = |problem| MapEntryError {
            text: s.to_owned(),
            problem,
        };
        let parts: Vec<&str> = s.split(':').collect();
        if parts.len() != 3 {
            return Err(bad(MapEntryProblem::Fields));
        }
        let num = |p: &str| -> Option<u32> {
            let p = p.trim();
            match p.strip_prefix("0x").or_else(|| p.strip_prefix("0X")) {
                Some(hex) => u32::from_str_radix(hex, 16).ok(),
                None => p.parse().ok(),
            }
        };
        let index = num(parts[0])
            .filter(|v| *v <= 0xFFFF)
            .ok_or_else(|| bad(MapEntryProblem::Index))?;
        let sub = num(parts[1])
            .filter(|v| *v <= 0xFF)
            .ok_or_else(|| bad(MapEntryProblem::SubIndex))?;
        let bits = num(parts[2])
            .filter(|v| (1..=64).contains(v))
            .ok_or_else(|| bad(MapEntryProblem::Bits))?;
        Ok(MapEntry {
            index: index as u16,
            sub: sub as u8,
            bits: bits as u8,
        })
    }
}

impl Serialize for MapEntry {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for MapEntry {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<MapEntry, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// One PDO: its number (1..4, giving the predefined COB-ID), transmission type and mapping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdoConfig {
    /// PDO number 1 ..= 4 (COB-ID from the predefined connection set).
    pub number: u8,
    /// CiA 301 transmission type: 1 ..= 240 synchronous every n-th SYNC (TPDOs), 255/254
    /// event driven. RPDOs of the cyclic modes use 1 (take effect at the next SYNC).
    pub transmission: u8,
    pub map: Vec<MapEntry>,
}

/// The COB-ID of PDO `number` (1..=4) of `node` in the predefined connection set (CiA 301):
/// TPDOn = 0x180 + 0x100 (n - 1) + node, RPDOn = 0x200 + 0x100 (n - 1) + node.
pub fn default_cob_id(number: u8, node: u8, tx: bool) -> u16 {
    let base: u16 = if tx { 0x180 } else { 0x200 };
    base + 0x100 * (u16::from(number.clamp(1, 4)) - 1) + u16::from(node)
}

impl PdoConfig {
    /// This PDO's COB-ID on `node` ([`default_cob_id`]).
    pub fn cob_id(&self, node: u8, tx: bool) -> u16 {
        default_cob_id(self.number, node, tx)
    }

    /// Bytes on the wire.
    pub fn len_bytes(&self) -> usize {
        let bits: usize = self.map.iter().map(|e| usize::from(e.bits)).sum();
        bits.div_ceil(8)
    }
}

/// The RPDOs and TPDOs of one kind of node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdoSet {
    #[serde(default)]
    pub rpdo: Vec<PdoConfig>,
    #[serde(default)]
    pub tpdo: Vec<PdoConfig>,
}

/// The layouts: drives in CSV, the drive in CST, the vision node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdoLayout {
    pub csv: PdoSet,
    pub cst: PdoSet,
    pub vision: PdoSet,
}

/// Worst-case bits per cycle of the cyclic traffic, and the load they make.
#[derive(Debug, Clone, PartialEq)]
pub struct BusLoad {
    /// (what, worst-case bits per cycle) for each contribution.
    pub items: Vec<(String, f64)>,
    pub bits_per_cycle: f64,
    /// Percent of the bus time of one cycle.
    pub load_pct: f64,
}

impl BusLoad {
    /// The cyclic traffic of `config` at its cycle and bit rate, worst case: SYNC, each
    /// drive's RPDOs and TPDOs by its mode, the vision node's TPDOs, and the heartbeats of
    /// every node and the gateway, each weighted by how often it is sent per cycle. With
    /// several `[[canopen.bus]]`, the whole network as if on bus 0 (see [`BusLoad::per_bus`]).
    pub fn of(config: &crate::Config) -> BusLoad {
        let co = &config.canopen;
        BusLoad::of_nodes(config, co.bus_bitrate(0), |_| true)
    }

    /// The load of each bus (in `[[canopen.bus]]` order; one entry without any): the SYNC
    /// and the gateway's heartbeat on every bus, each node's traffic on its own bus, against
    /// that bus's bit rate.
    pub fn per_bus(config: &crate::Config) -> Vec<BusLoad> {
        let co = &config.canopen;
        if co.bus.is_empty() {
            return vec![BusLoad::of(config)];
        }
        let nodes = co.node_buses();
        (0..co.bus_count())
            .map(|i| {
                BusLoad::of_nodes(config, co.bus_bitrate(i), |node| {
                    nodes.iter().any(|&(n, b)| n == node && b == i)
                })
            })
            .collect()
    }

    /// The traffic of the nodes `on_bus` takes, plus the SYNC and the gateway's heartbeat.
    fn of_nodes(config: &crate::Config, bitrate_bps: u32, on_bus: impl Fn(u8) -> bool) -> BusLoad {
        let co = &config.canopen;
        let cycle_s = f64::from(co.cycle_us) * 1e-6;
        let bits = |len: usize| f64::from(canopen::frame::frame_bits(false, len as u8));
        let per_cycle = |p: &PdoConfig| match p.transmission {
            1..=240 => 1.0 / f64::from(p.transmission),
            // Event-driven PDOs of the cyclic layout change every cycle.
            _ => 1.0,
        };
        let mut items = vec![("SYNC".to_string(), bits(0))];
        let mut producers = 1; // the gateway
        for d in co.drive.iter().filter(|d| on_bus(d.node_id)) {
            producers += 1;
            let set = match d.mode {
                crate::DriveMode::Csv => &co.pdo.csv,
                crate::DriveMode::Cst => &co.pdo.cst,
            };
            for (kind, list) in [("RPDO", &set.rpdo), ("TPDO", &set.tpdo)] {
                for p in list {
                    let name = format!("node {} {kind}{}", d.node_id, p.number);
                    items.push((name, bits(p.len_bytes()) * per_cycle(p)));
                }
            }
        }
        if on_bus(co.vision.node_id) {
            producers += 1;
            for p in &co.pdo.vision.tpdo {
                let name = format!("vision node {} TPDO{}", co.vision.node_id, p.number);
                items.push((name, bits(p.len_bytes()) * per_cycle(p)));
            }
        }
        let hb_per_cycle = cycle_s / (f64::from(co.heartbeat_producer_ms) * 1e-3);
        items.push((
            format!("{producers} heartbeats"),
            producers as f64 * bits(1) * hb_per_cycle,
        ));
        let bits_per_cycle: f64 = items.iter().map(|(_, b)| b).sum();
        let load_pct = 100.0 * bits_per_cycle / (f64::from(bitrate_bps) * cycle_s);
        BusLoad {
            items,
            bits_per_cycle,
            load_pct,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mapping_entry_parses_and_its_errors_say_which_part_is_wrong() {
        let e: MapEntry = "0x6040:0x00:16".parse().unwrap();
        assert_eq!(e.raw(), 0x6040_0010);
        for (text, problem) in [
            ("0x6040:16", MapEntryProblem::Fields),
            ("0x16040:0:16", MapEntryProblem::Index),
            ("0x6040:0x100:16", MapEntryProblem::SubIndex),
            ("0x6040:0:65", MapEntryProblem::Bits),
        ] {
            let err = text.parse::<MapEntry>().unwrap_err();
            assert_eq!(err.problem, problem, "{text}");
            assert!(err.to_string().starts_with(&format!("`{text}` ")), "{err}");
            assert!(err.to_string().contains("INDEX:SUB:BITS"), "{err}");
        }
    }
}
