//! The replayed transmissions against the recorded ones: every frame byte for byte, and the
//! commands (the RPDOs' target velocity / torque) per chain in drive and physical units.

use std::collections::BTreeMap;

use canopen::{CanId, Frame};
use hilgate_config::{Config, DriveMode};
use serde::Serialize;

use crate::gateway::DriveUnits;
use runlog::TracedFrame;

/// The SYNC COB-ID (CiA 301 predefined connection set); the gateway sends SYNC without a
/// counter.
const SYNC_COB: u16 = 0x080;

/// Where each chain's command sits in its RPDO (the one that maps the controlword 0x6040 and
/// the target, as the gateway picks it).
#[derive(Debug, Clone, PartialEq)]
pub struct RpdoLayout {
    chains: Vec<ChainRpdo>,
}

#[derive(Debug, Clone, PartialEq)]
struct ChainRpdo {
    chain: u8,
    mode: DriveMode,
    cob: u16,
    /// (bit offset, bits) of the controlword and of the target.
    controlword: (u32, u8),
    target: (u32, u8),
    units: DriveUnits,
}

/// One chain's command as an RPDO carries it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Command {
    pub chain: u8,
    /// `csv` (target velocity 0x60FF) or `cst` (target torque 0x6071).
    pub mode: &'static str,
    pub controlword: u16,
    /// Drive units: increments/s (csv) or per mille of the rated torque (cst).
    pub target: i32,
    pub target_unit: &'static str,
    /// Physical units: motor speed in rad/s (csv) or motor torque in N m (cst).
    pub target_si: f64,
    pub target_si_unit: &'static str,
}

fn mode_name(mode: DriveMode) -> &'static str {
    match mode {
        DriveMode::Csv => "csv",
        DriveMode::Cst => "cst",
    }
}

fn units_of(mode: DriveMode) -> (&'static str, &'static str) {
    match mode {
        DriveMode::Csv => ("inc/s", "rad/s"),
        DriveMode::Cst => ("per mille", "N m"),
    }
}

/// Why a configuration's RPDO layout cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LayoutError {
    /// A chain has no drive.
    #[error("no drive for chain {chain}: give each of chains 1..4 a `[[canopen.drive]]`")]
    NoDrive { chain: u8 },
    /// No RPDO of the chain's mode maps both the controlword and the target.
    #[error(
        "chain {chain}: no RPDO of its mode maps the controlword 0x6040 and 0x{target:04X}; map both in one RPDO (`[canopen.pdo]`)"
    )]
    NoCommandRpdo { chain: u8, target: u16 },
}

impl RpdoLayout {
    /// The layout of `config`'s drives.
    pub fn of(config: &Config) -> Result<RpdoLayout, LayoutError> {
        let mut chains = Vec::new();
        for chain in 1..=4u8 {
            let d = config.drive(chain).ok_or(LayoutError::NoDrive { chain })?;
            let (set, target) = match d.mode {
                DriveMode::Csv => (&config.canopen.pdo.csv, 0x60FF),
                DriveMode::Cst => (&config.canopen.pdo.cst, 0x6071),
            };
            let offset = |p: &hilgate_config::PdoConfig, index: u16| {
                let mut bits = 0u32;
                for e in &p.map {
                    if e.index == index && e.sub == 0 {
                        return Some((bits, e.bits));
                    }
                    bits += u32::from(e.bits);
                }
                None
            };
            let (p, cw, tg) = set
                .rpdo
                .iter()
                .find_map(|p| Some((p, offset(p, 0x6040)?, offset(p, target)?)))
                .ok_or(LayoutError::NoCommandRpdo { chain, target })?;
            chains.push(ChainRpdo {
                chain,
                mode: d.mode,
                cob: p.cob_id(d.node_id, false),
                controlword: cw,
                target: tg,
                units: DriveUnits::of_chain(config, chain),
            });
        }
        Ok(RpdoLayout { chains })
    }

    /// The command in `frame`, if it is a chain's RPDO.
    pub fn decode(&self, frame: &Frame) -> Option<Command> {
        let CanId::Standard(id) = frame.id() else {
            return None;
        };
        let c = self.chains.iter().find(|c| c.cob == id)?;
        let mut b = [0u8; 8];
        let data = frame.data();
        b[..data.len()].copy_from_slice(data);
        let word = u64::from_le_bytes(b);
        let field = |(off, bits): (u32, u8)| -> Option<i64> {
            let bits = u32::from(bits);
            if bits == 0 || bits > 32 || off + bits > 8 * data.len() as u32 {
                return None;
            }
            let raw = (word >> off) & ((1u64 << bits) - 1);
            // Sign-extend: the targets are INTEGER32 / INTEGER16.
            let shift = 64 - bits;
            Some(((raw << shift) as i64) >> shift)
        };
        let controlword = field(c.controlword)? as u16;
        let target = field(c.target)? as i32;
        let (target_unit, target_si_unit) = units_of(c.mode);
        let target_si = match c.mode {
            DriveMode::Csv => c.units.velocity_rad_s(target),
            DriveMode::Cst => c.units.torque_nm(target as i16),
        };
        Some(Command {
            chain: c.chain,
            mode: mode_name(c.mode),
            controlword,
            target,
            target_unit,
            target_si,
            target_si_unit,
        })
    }

    fn chain(&self, chain: u8) -> Option<&ChainRpdo> {
        self.chains.iter().find(|c| c.chain == chain)
    }
}

/// A frame as the report shows it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct FrameView {
    pub id: u32,
    pub extended: bool,
    pub rtr: bool,
    pub len: u8,
    pub data: Vec<u8>,
}

impl FrameView {
    fn of(f: &Frame) -> FrameView {
        FrameView {
            id: f.id().raw(),
            extended: f.id().is_extended(),
            rtr: f.is_remote(),
            len: f.dlc(),
            data: if f.is_remote() {
                Vec::new()
            } else {
                f.data().to_vec()
            },
        }
    }
}

/// The first sent frame that differs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Mismatch {
    /// Index among the sent frames (from 0).
    pub frame: usize,
    /// Recorded time of the frame (us), or of the last recorded one if the replay sent more.
    pub t_us: u64,
    /// SYNCs sent up to this frame: the `cycle` of the `/cycle` record of that cycle.
    pub cycle: u64,
    pub recorded: Option<FrameView>,
    pub replayed: Option<FrameView>,
    /// The commands, if the frame is a chain's RPDO.
    pub recorded_command: Option<Command>,
    pub replayed_command: Option<Command>,
}

/// The commands of one chain, replayed against recorded.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChainDiff {
    pub chain: u8,
    pub mode: &'static str,
    /// Commands found in both (same cycle, same place in the cycle).
    pub commands: u64,
    /// Of those, with another target or controlword.
    pub differing: u64,
    /// max |replayed - recorded| and the rms of the difference of the target, drive units.
    pub max_abs_diff: f64,
    pub rms_diff: f64,
    pub unit: &'static str,
    /// The same in physical units.
    pub max_abs_diff_si: f64,
    pub rms_diff_si: f64,
    pub si_unit: &'static str,
}

/// Replayed against recorded.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    pub recorded_frames: usize,
    pub replayed_frames: usize,
    /// Frames compared (index by index): all of them, or for a log that was not finished
    /// only as many as it holds.
    pub frames_compared: usize,
    pub differing_frames: usize,
    /// SYNCs among the recorded frames compared: control cycles.
    pub cycles: u64,
    /// Commands (RPDOs) compared, all chains.
    pub commands: u64,
    pub differing_commands: u64,
    /// Recorded commands with no replayed counterpart in the same cycle, and the reverse.
    pub unpaired_commands: u64,
    /// Every frame equal, none missing, none extra.
    pub identical: bool,
    pub first_mismatch: Option<Mismatch>,
    pub chains: Vec<ChainDiff>,
}

/// Commands keyed by (cycle, chain, n-th of that chain in the cycle).
fn commands(frames: &[TracedFrame], layout: &RpdoLayout) -> BTreeMap<(u64, u8, u32), Command> {
    let mut out = BTreeMap::new();
    let mut cycle = 0u64;
    let mut nth: BTreeMap<u8, u32> = BTreeMap::new();
    for f in frames {
        if is_sync(&f.frame) {
            cycle += 1;
            nth.clear();
            continue;
        }
        if let Some(c) = layout.decode(&f.frame) {
            let n = nth.entry(c.chain).or_default();
            out.insert((cycle, c.chain, *n), c);
            *n += 1;
        }
    }
    out
}

fn is_sync(f: &Frame) -> bool {
    f.id() == CanId::std(SYNC_COB) && !f.is_remote()
}

/// Compares `replayed` with `recorded` (the gateway's sent frames, in order). With
/// `complete = false` (the log was not finished) frames the replay sent past the end of the
/// recording are not counted as differences.
pub fn compare(
    recorded: &[TracedFrame],
    replayed: &[TracedFrame],
    layout: &RpdoLayout,
    complete: bool,
) -> Comparison {
    let compared = if complete {
        recorded.len().max(replayed.len())
    } else {
        recorded.len()
    };
    let replayed_cut = &replayed[..replayed.len().min(compared)];
    let mut differing = 0;
    let mut first = None;
    let mut cycle = 0u64;
    let mut cycles = 0u64;
    for i in 0..compared {
        let r = recorded.get(i);
        let p = replayed.get(i);
        if r.is_some_and(|r| is_sync(&r.frame)) {
            cycle += 1;
            cycles += 1;
        }
        if r.map(|f| f.frame) == p.map(|f| f.frame) {
            continue;
        }
        differing += 1;
        if first.is_none() {
            first = Some(Mismatch {
                frame: i,
                t_us: r.or(recorded.last()).map_or(0, |f| f.at.as_micros()),
                cycle,
                recorded: r.map(|f| FrameView::of(&f.frame)),
                replayed: p.map(|f| FrameView::of(&f.frame)),
                recorded_command: r.and_then(|f| layout.decode(&f.frame)),
                replayed_command: p.and_then(|f| layout.decode(&f.frame)),
            });
        }
    }
    let rec_cmds = commands(recorded, layout);
    let rep_cmds = commands(replayed_cut, layout);
    let mut chains: Vec<ChainDiff> = (1..=4u8)
        .filter_map(|chain| layout.chain(chain))
        .map(|c| {
            let (unit, si_unit) = units_of(c.mode);
            ChainDiff {
                chain: c.chain,
                mode: mode_name(c.mode),
                commands: 0,
                differing: 0,
                max_abs_diff: 0.0,
                rms_diff: 0.0,
                unit,
                max_abs_diff_si: 0.0,
                rms_diff_si: 0.0,
                si_unit,
            }
        })
        .collect();
    let mut unpaired = 0u64;
    for (key, r) in &rec_cmds {
        let Some(p) = rep_cmds.get(key) else {
            unpaired += 1;
            continue;
        };
        let Some(d) = chains.iter_mut().find(|d| d.chain == key.1) else {
            continue;
        };
        d.commands += 1;
        if p != r {
            d.differing += 1;
        }
        let diff = f64::from(p.target) - f64::from(r.target);
        let diff_si = p.target_si - r.target_si;
        d.max_abs_diff = d.max_abs_diff.max(diff.abs());
        d.max_abs_diff_si = d.max_abs_diff_si.max(diff_si.abs());
        // Sums of squares for now; the means are taken below.
        d.rms_diff += diff * diff;
        d.rms_diff_si += diff_si * diff_si;
    }
    unpaired += rep_cmds
        .keys()
        .filter(|k| !rec_cmds.contains_key(k))
        .count() as u64;
    for d in &mut chains {
        if d.commands > 0 {
            let n = d.commands as f64;
            d.rms_diff = (d.rms_diff / n).sqrt();
            d.rms_diff_si = (d.rms_diff_si / n).sqrt();
        }
    }
    Comparison {
        recorded_frames: recorded.len(),
        replayed_frames: replayed.len(),
        frames_compared: compared,
        differing_frames: differing,
        cycles,
        commands: chains.iter().map(|d| d.commands).sum(),
        differing_commands: chains.iter().map(|d| d.differing).sum(),
        unpaired_commands: unpaired,
        identical: differing == 0,
        first_mismatch: first,
        chains,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use canopen::{Direction, Instant};

    fn config() -> Config {
        hilgate_config::load_default().unwrap()
    }

    fn at(t: u64, frame: Frame) -> TracedFrame {
        TracedFrame {
            at: Instant::from_micros(t),
            dir: Direction::Tx,
            not_sent: None,
            frame,
            bus: None,
        }
    }

    /// The RPDO of `chain` with `target`, encoded by hand from the default layout.
    fn rpdo(layout: &RpdoLayout, chain: u8, cw: u16, target: i32) -> Frame {
        let c = layout.chain(chain).unwrap();
        let mut word = 0u64;
        let mask = |bits: u8| (1u64 << bits) - 1;
        word |= (u64::from(cw) & mask(c.controlword.1)) << c.controlword.0;
        word |= (target as u64 & mask(c.target.1)) << c.target.0;
        let len = (c.controlword.0 + u32::from(c.controlword.1))
            .max(c.target.0 + u32::from(c.target.1))
            .div_ceil(8) as usize;
        Frame::new(CanId::std(c.cob), &word.to_le_bytes()[..len]).unwrap()
    }

    #[test]
    fn decodes_the_targets_with_their_sign_and_units() {
        let cfg = config();
        let layout = RpdoLayout::of(&cfg).unwrap();
        let v = layout.decode(&rpdo(&layout, 1, 0x000F, -123_456)).unwrap();
        assert_eq!((v.chain, v.controlword, v.target), (1, 0x000F, -123_456));
        let u = DriveUnits::of_chain(&cfg, 1);
        assert_eq!(v.target_si, u.velocity_rad_s(-123_456));
        let t = layout.decode(&rpdo(&layout, 4, 0x000F, -316)).unwrap();
        assert_eq!((t.chain, t.mode, t.target), (4, "cst", -316));
        assert!(
            layout
                .decode(&Frame::from_array(CanId::std(0x080), []))
                .is_none()
        );
    }

    #[test]
    fn finds_the_first_difference_and_the_per_chain_figures() {
        let layout = RpdoLayout::of(&config()).unwrap();
        let sync = Frame::from_array(CanId::std(SYNC_COB), []);
        let cycle = |k: u64, v: i32| {
            let mut f = vec![at(2000 * k, sync)];
            for chain in 1..=4 {
                f.push(at(2000 * k + 10, rpdo(&layout, chain, 0x0F, v)));
            }
            f
        };
        let recorded: Vec<_> = (0..3).flat_map(|k| cycle(k, 100)).collect();
        let same = compare(&recorded, &recorded, &layout, true);
        assert!(same.identical);
        assert_eq!((same.cycles, same.commands), (3, 12));
        assert!(same.first_mismatch.is_none());
        let mut replayed = recorded.clone();
        replayed[7] = at(2010, rpdo(&layout, 2, 0x0F, 104)); // cycle 2, chain 2: +4
        replayed[12] = at(4010, rpdo(&layout, 2, 0x0F, 97)); // cycle 3, chain 2: -3
        let d = compare(&recorded, &replayed, &layout, true);
        assert!(!d.identical);
        assert_eq!((d.differing_frames, d.differing_commands), (2, 2));
        let m = d.first_mismatch.unwrap();
        assert_eq!((m.frame, m.cycle), (7, 2));
        assert_eq!(m.recorded_command.unwrap().target, 100);
        assert_eq!(m.replayed_command.unwrap().target, 104);
        let c2 = &d.chains[1];
        assert_eq!((c2.commands, c2.differing, c2.max_abs_diff), (3, 2, 4.0));
        assert!((c2.rms_diff - (25.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(d.chains[0].max_abs_diff, 0.0);
        // One frame missing at the end: a difference, unless the log was not finished.
        let short = &recorded[..recorded.len() - 1];
        assert!(!compare(&recorded, short, &layout, true).identical);
        assert!(compare(short, &recorded, &layout, false).identical);
    }
}
