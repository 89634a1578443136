//! The simulator: four [`VirtualDrive`]s, the [`VisionNode`] and the [`Plant`], sans-IO over
//! CAN frames.
//!
//! # Method kinds and poll order
//!
//! - inputs: [`handle_frame`](Simulator::handle_frame)`(now, &frame)` for every frame on the
//!   bus (the simulator never sees its own; with several buses
//!   [`handle_frame_on`](Simulator::handle_frame_on)`(bus, now, &frame)`),
//!   [`handle_timeout`](Simulator::handle_timeout)
//!   `(now)` once `now` reaches [`poll_timeout`](Simulator::poll_timeout);
//! - outputs, after every input: [`poll_transmit`](Simulator::poll_transmit) until `None`,
//!   then [`poll_timeout`](Simulator::poll_timeout);
//! - getters: [`true_pose`](Simulator::true_pose), [`plant`](Simulator::plant),
//!   [`late_targets`](Simulator::late_targets), [`drive_state`](Simulator::drive_state),
//!   [`state_digest`](Simulator::state_digest), ...
//!
//! A lockstep harness steps the gateway and the simulator to the earliest of their
//! deadlines, moving frames between them; [`run_realtime`](Simulator::run_realtime) drives
//! the simulator from a bus in a thread of its own (SocketCAN, or the in-memory bus on a
//! monotonic clock).
//!
//! # Time model
//!
//! Two clocks, kept apart on purpose:
//!
//! - **Protocol time** is the `now` of each call (wall clock on a real bus, the harness's
//!   virtual clock in lockstep). It runs the CANopen timers: boot delay, heartbeat producer
//!   and consumer, SDO timeouts, EMCY inhibit, PDO event timers, the CiA 402 fault reaction
//!   and quick-stop fallback, and faults on the protocol clock.
//! - **Simulated (plant) time** advances by exactly `canopen.cycle_us` per SYNC received
//!   (COB-ID 0x080, the SYNC of the network), whatever the wall-clock jitter between SYNCs:
//!   SYNC `k` is simulated time `k * cycle_us`. Without SYNCs the plant stands still.
//!
//! At SYNC `k`, in this order:
//! 1. the plant advances from `(k-1) * cycle_us` to `k * cycle_us` with the drive inputs in
//!    effect (the targets latched at SYNC `k-1`, or changed since by a state change);
//! 2. faults on the SYNC clock that are due start;
//! 3. every drive samples its motor's actual values into 0x6064/0x606C/0x6077 and its
//!    statusword; the vision node captures and publishes camera frames;
//! 4. every node runs its PDO engine on the SYNC: TPDOs out (carrying step 3), latched RPDOs
//!    into the dictionaries;
//! 5. the targets latched in step 4 take effect for the next interval (the drives' commands
//!    go to the plant).
//!
//! [`run_realtime`](Simulator::run_realtime) does step 1 ahead of time
//! ([`advance_ahead`](Simulator::advance_ahead)): once a SYNC's frames are out it integrates
//! the next interval, so at the next SYNC the TPDOs go out at once, as a drive's do, instead
//! of after a cycle's worth of sub-steps (in the TCG guest up to 16 ms of a 50 ms cycle). The
//! result is the same bits; a drive input that changes before that SYNC drops it.
//!
//! # Determinism
//!
//! Everything random draws from the seeded streams of [`crate::rng`] (plant disturbance,
//! vision noise, frame loss). Given the same configuration and the same sequence of
//! `(now, frame)` inputs and `handle_timeout(now)` calls, two simulators end in bit-identical
//! states: [`state_digest`](Simulator::state_digest) hashes the plant state, every object
//! dictionary, the CiA 402 devices, the counters, the random streams' positions and the
//! frames queued.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};

use canbus::{Bus, BusError, BusStats, Filter, RouteError, Routes};
use canopen::cia402::State;
use canopen::od::ObjectDictionary;
use canopen::{CanId, Duration, Frame, Instant, NodeId};
use hilgate_config::Config;
use mechanism::Pose;

use crate::drive::{DriveActuals, DriveCommand, DriveError, DriveParams, VirtualDrive};
use crate::fault::{FaultAction, FaultInjector, FaultStats, TpdoVerdict};
use crate::plant::{Chain, DriveInput, Plant, PlantError};
use crate::vision::{VisionError, VisionNode, VisionParams};
use canopen::slave::{Outgoing, TxKind};

/// The SYNC COB-ID that advances simulated time.
pub const SYNC_ID: CanId = CanId::Standard(0x080);
/// The drive fault code raised on every drive when the plant fails (device hardware).
pub const PLANT_FAILURE_CODE: u16 = 0x5000;
/// The EMCY every node sends after a bus-off (recovered from bus-off).
pub const BUS_OFF_RECOVERED_CODE: u16 = 0x8140;

/// Why a simulator could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("plant: {0}")]
    Plant(#[from] PlantError),
    #[error("drive: {0}")]
    Drive(#[from] DriveError),
    #[error("vision node: {0}")]
    Vision(#[from] VisionError),
    #[error("canopen.drive: chain {chain} has no drive; each of chains 1..4 needs one")]
    MissingChain { chain: u8 },
    #[error("node ID {id} is not 1..127 (canopen.drive / canopen.vision)")]
    BadNodeId { id: u8 },
}

/// Why [`Simulator::run_realtime`] stopped early.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("CAN bus: {0}")]
    Bus(#[from] BusError),
}

/// Counters of the simulator's traffic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct SimStats {
    /// Frames handed to `handle_frame`.
    pub rx: u64,
    /// Of those, SYNCs.
    pub syncs: u64,
    /// Frames returned by `poll_transmit`.
    pub tx: u64,
}

/// What [`Simulator::run_realtime`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RunReport {
    pub sim: SimStats,
    /// Frames the bus refused to send (TX queue full, bus-off).
    pub send_failures: u64,
    /// Times the interface went away (the bus reopens it).
    pub link_errors: u64,
    pub bus: BusStats,
}

/// A TPDO held back by a `late_tpdo` fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Delayed {
    at: Instant,
    seq: u64,
    frame: Frame,
}

/// Four virtual drives, the vision node and the plant. See the [module documentation](self).
#[derive(Debug)]
pub struct Simulator {
    cycle_us: u64,
    master: Option<NodeId>,
    plant: Plant,
    plant_error: Option<PlantError>,
    /// By chain: index 0 is chain 1.
    drives: Vec<VirtualDrive>,
    vision: VisionNode,
    faults: FaultInjector,
    actions: Vec<FaultAction>,
    syncs: u64,
    tx: VecDeque<Frame>,
    delayed: Vec<Delayed>,
    delayed_seq: u64,
    stats: SimStats,
    last_now: Instant,
    /// The bus of each drive (by chain, as `drives`), and of the vision node.
    drive_bus: [u8; 4],
    vision_bus: u8,
    /// Bit `b`: bus `b` exists; all set in `sync_seen` completes a cycle's SYNC.
    all_buses: u32,
    /// The buses whose SYNC of the cycle under way has arrived.
    sync_seen: u32,
    /// The plant integrated ahead to the next SYNC ([`advance_ahead`](Simulator::advance_ahead)),
    /// dropped when a drive input changes before that SYNC.
    ahead: Option<Plant>,
    lookahead: LookaheadStats,
}

/// What [`Simulator::advance_ahead`] did: how often it integrated the next interval ahead of
/// its SYNC, and how often a SYNC found that plant valid (used) or a drive input had changed
/// first (dropped, integrated again at the SYNC). Not part of
/// [`state_digest`](Simulator::state_digest): it says when the work was done, not what the
/// state is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LookaheadStats {
    pub integrated: u64,
    pub used: u64,
    pub dropped: u64,
}

fn input_of(command: DriveCommand) -> DriveInput {
    match command {
        DriveCommand::Disabled => DriveInput::Disabled,
        DriveCommand::Velocity { rad_s } => DriveInput::Velocity { rad_s },
        DriveCommand::Torque { nm } => DriveInput::Torque { nm },
        DriveCommand::QuickStop => DriveInput::QuickStop,
    }
}

fn chain_of(i: usize) -> Chain {
    Chain::ALL[i]
}

/// FNV-1a, 64 bit: stable across runs, platforms and Rust releases.
#[derive(Debug, Clone, Copy)]
struct Digest(u64);

impl Digest {
    const fn new() -> Self {
        Digest(0xCBF2_9CE4_8422_2325)
    }
    fn bytes(&mut self, data: &[u8]) {
        for b in data {
            self.0 ^= u64::from(*b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01B3);
        }
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    fn u128(&mut self, v: u128) {
        self.bytes(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
    fn frame(&mut self, f: &Frame) {
        self.u64(u64::from(f.id().raw()) | (u64::from(f.is_remote()) << 40));
        self.u64(u64::from(f.dlc()));
        self.bytes(&f.padded());
    }
    fn od(&mut self, od: &ObjectDictionary) {
        for obj in od.objects() {
            for sub in obj.subs() {
                self.u64((u64::from(obj.index()) << 8) | u64::from(sub.sub()));
                match sub.value() {
                    Some(v) => self.u64(v.to_raw()),
                    None => {
                        self.u64(sub.bytes().len() as u64);
                        self.bytes(sub.bytes());
                    }
                }
            }
        }
    }
}

/// The routes of the network `config` describes: each node on its `bus`, one bus without
/// `[[canopen.bus]]`. The gateway's side and the simulator's route alike (docs/canopen.md).
pub fn bus_routes(config: &Config) -> Result<Routes, RouteError> {
    let co = &config.canopen;
    if co.bus.is_empty() {
        return Ok(Routes::single());
    }
    let mut routes = Routes::new(co.bus_count())?;
    for (node, bus) in co.node_buses() {
        routes.assign(node, bus)?;
    }
    Ok(routes)
}

impl Simulator {
    /// The simulator of `config`, every node powered on at `now` (boot-up messages after
    /// `simulation.boot_delay_ms`), the plant at rest at the initial pose, the faults of
    /// `simulation.fault` scheduled with protocol time counted from `now`.
    pub fn new(config: &Config, now: Instant) -> Result<Self, SimError> {
        let plant = Plant::new(config)?;
        let mut drives = Vec::with_capacity(4);
        for chain in 1..=4u8 {
            let d = config
                .drive(chain)
                .ok_or(SimError::MissingChain { chain })?;
            let params =
                DriveParams::from_config(config, d).ok_or(SimError::BadNodeId { id: d.node_id })?;
            drives.push(VirtualDrive::new(params)?);
        }
        let vision_params = VisionParams::from_config(config).ok_or(SimError::BadNodeId {
            id: config.canopen.vision.node_id,
        })?;
        let vision = VisionNode::new(vision_params)?;
        let faults = FaultInjector::new(&config.simulation.fault, config.simulation.seed, now);
        let co = &config.canopen;
        let bus_of = |name: Option<&str>| co.bus_index(name).unwrap_or(0).min(31) as u8;
        let mut drive_bus = [0u8; 4];
        for (chain, slot) in (1..=4u8).zip(drive_bus.iter_mut()) {
            *slot = bus_of(config.drive(chain).and_then(|d| d.bus.as_deref()));
        }
        let buses = co.bus_count().min(32);
        let mut sim = Self {
            cycle_us: config.canopen.cycle().as_micros(),
            master: NodeId::new(config.canopen.master_node_id),
            plant,
            plant_error: None,
            drives,
            vision,
            faults,
            actions: Vec::with_capacity(8),
            syncs: 0,
            tx: VecDeque::with_capacity(64),
            delayed: Vec::with_capacity(16),
            delayed_seq: 0,
            stats: SimStats::default(),
            last_now: now,
            drive_bus,
            vision_bus: bus_of(co.vision.bus.as_deref()),
            all_buses: if buses == 32 {
                u32::MAX
            } else {
                (1u32 << buses) - 1
            },
            sync_seen: 0,
            ahead: None,
            lookahead: LookaheadStats::default(),
        };
        for i in 0..sim.drives.len() {
            sim.drives[i].power_on(now);
            let actuals = sim.actuals(i);
            sim.drives[i].sample(now, &actuals);
        }
        sim.vision.power_on(now);
        let pose = sim.plant.pose();
        sim.vision.sample(now, 0, pose);
        sim.collect(now, false);
        sim.push_commands();
        Ok(sim)
    }

    // ---- inputs --------------------------------------------------------------------------

    /// A frame from the bus, received at `now`; with several buses (`[[canopen.bus]]`), a
    /// frame every node sees at once (a SYNC completes the cycle's SYNC).
    pub fn handle_frame(&mut self, now: Instant, frame: &Frame) {
        self.deliver(None, now, frame);
    }

    /// A frame received at `now` on bus `bus` (its index in `[[canopen.bus]]`): only the
    /// nodes on that bus see it. A SYNC advances the plant (the cycle's steps above) once the
    /// SYNC of every bus has arrived, at the last one's `now`: the buses' SYNCs of a cycle
    /// are sent back to back (docs/canopen.md, "Several buses"), so no drive answers before
    /// its own bus's SYNC, and the frames are those of one bus. With one bus this is
    /// [`handle_frame`](Self::handle_frame).
    pub fn handle_frame_on(&mut self, bus: u8, now: Instant, frame: &Frame) {
        self.deliver(Some(bus), now, frame);
    }

    fn deliver(&mut self, bus: Option<u8>, now: Instant, frame: &Frame) {
        let now = self.clock(now);
        self.fault_timeouts(now);
        if self.faults.bus_off() {
            self.faults.count_bus_off_loss();
            return;
        }
        self.stats.rx += 1;
        if frame.id() == SYNC_ID && !frame.is_remote() && frame.dlc() <= 1 {
            if let Some(b) = bus
                && self.all_buses != 1
            {
                self.sync_seen |= 1u32 << b.min(31);
                if self.sync_seen & self.all_buses != self.all_buses {
                    return;
                }
            }
            self.sync_seen = 0;
            self.on_sync(now, frame);
        } else {
            let on = |b: u8| bus.is_none_or(|x| x == b);
            for (d, &b) in self.drives.iter_mut().zip(&self.drive_bus) {
                if on(b) {
                    d.handle_frame(now, frame);
                }
            }
            if on(self.vision_bus) {
                self.vision.handle_frame(now, frame);
            }
            self.collect(now, false);
        }
        self.push_commands();
    }

    /// Time passed: every timer due at `now` fires.
    pub fn handle_timeout(&mut self, now: Instant) {
        let now = self.clock(now);
        self.fault_timeouts(now);
        for d in &mut self.drives {
            d.handle_timeout(now);
        }
        self.vision.handle_timeout(now);
        self.collect(now, false);
        // Held-back TPDOs whose delay is over, in the order they were held.
        if self.delayed.iter().any(|d| d.at <= now) {
            self.delayed.sort_by_key(|d| (d.at, d.seq));
            let due = self.delayed.iter().take_while(|d| d.at <= now).count();
            for d in self.delayed.drain(..due) {
                if self.faults.bus_off() {
                    self.faults.count_bus_off_loss();
                } else {
                    self.tx.push_back(d.frame);
                }
            }
        }
        self.push_commands();
    }

    fn clock(&mut self, now: Instant) -> Instant {
        // The nodes' timers assume time does not go back; a stamp older than the last input
        // (a receive stamp racing a timeout) is taken as the last input's time.
        self.last_now = self.last_now.max(now);
        self.last_now
    }

    fn fault_timeouts(&mut self, now: Instant) {
        let mut actions = core::mem::take(&mut self.actions);
        actions.clear();
        self.faults.handle_timeout(now, &mut actions);
        self.apply(now, &actions);
        self.actions = actions;
    }

    fn on_sync(&mut self, now: Instant, frame: &Frame) {
        self.syncs += 1;
        self.stats.syncs += 1;
        let t_us = self.syncs * self.cycle_us;
        // 1. The plant, with the targets in effect: integrated ahead already if no input
        // changed since (`advance_ahead`; `advance_to` is then a no-op, or the same error).
        if let Some(p) = self.ahead.take() {
            if p.clock_us() == t_us {
                self.plant = p;
                self.lookahead.used += 1;
            } else {
                self.lookahead.dropped += 1;
            }
        }
        if self.plant_error.is_none()
            && let Err(e) = self.plant.advance_to(t_us)
        {
            self.plant_error = Some(e);
            for d in &mut self.drives {
                d.inject_fault(now, PLANT_FAILURE_CODE);
            }
        }
        // 2. Faults on the SYNC clock.
        let mut actions = core::mem::take(&mut self.actions);
        actions.clear();
        self.faults.on_sync(now, t_us, &mut actions);
        self.apply(now, &actions);
        self.actions = actions;
        // 3. Actual values.
        for i in 0..self.drives.len() {
            let actuals = self.actuals(i);
            self.drives[i].sample(now, &actuals);
        }
        let pose = self.plant.pose();
        self.vision.set_occluded(self.faults.vision_occluded());
        self.vision.sample(now, t_us, pose);
        // Frames the sampling produced (event-driven TPDOs, EMCYs) are not of this SYNC.
        self.collect(now, false);
        // 4. PDOs, and 5. the new targets (inside each drive's SYNC handling).
        for d in &mut self.drives {
            d.handle_frame(now, frame);
        }
        self.vision.handle_frame(now, frame);
        self.collect(now, true);
    }

    fn actuals(&self, i: usize) -> DriveActuals {
        let r = self.plant.drive(chain_of(i));
        DriveActuals {
            position_rad: r.position_rad,
            velocity_rad_s: r.velocity_rad_s,
            torque_nm: r.torque_nm,
            quick_stop_complete: r.quick_stop_complete,
        }
    }

    fn apply(&mut self, now: Instant, actions: &[FaultAction]) {
        for &a in actions {
            match a {
                FaultAction::DriveFault { node, code, until } => {
                    if let Some(d) = self.drives.iter_mut().find(|d| d.node_id() == node) {
                        d.inject_fault_until(now, code, until);
                    }
                }
                FaultAction::MuteHeartbeat { node, muted } => {
                    if let Some(d) = self.drives.iter_mut().find(|d| d.node_id() == node) {
                        d.set_heartbeat_muted(muted);
                    } else if self.vision.node_id() == node {
                        self.vision.set_heartbeat_muted(muted);
                    }
                }
                FaultAction::Reboot { node } => {
                    if let Some(i) = self.drives.iter().position(|d| d.node_id() == node) {
                        self.drives[i].reboot(now);
                        let actuals = self.actuals(i);
                        self.drives[i].sample(now, &actuals);
                    } else if self.vision.node_id() == node {
                        self.vision.power_on(now);
                    }
                }
                FaultAction::BusOffEnded => {
                    for d in &mut self.drives {
                        d.signal_emcy(now, BUS_OFF_RECOVERED_CODE);
                    }
                    self.vision.signal_emcy(now, BUS_OFF_RECOVERED_CODE);
                }
            }
        }
    }

    /// Move the nodes' frames to the transmit queue through the faults. `at_sync`: the
    /// TPDOs among them were sampled at the present SYNC.
    fn collect(&mut self, now: Instant, at_sync: bool) {
        let n = self.drives.len();
        for i in 0..=n {
            loop {
                let (node, out) = if i < n {
                    let d = &mut self.drives[i];
                    (d.node_id(), d.poll_outgoing())
                } else {
                    (self.vision.node_id(), self.vision.poll_outgoing())
                };
                let Some(out) = out else { break };
                self.route(now, node, out, at_sync);
            }
        }
    }

    fn route(&mut self, now: Instant, node: NodeId, out: Outgoing, at_sync: bool) {
        if self.faults.bus_off() {
            self.faults.count_bus_off_loss();
            return;
        }
        if self.faults.drop_frame(node) {
            return;
        }
        if at_sync && matches!(out.kind, TxKind::Tpdo { .. }) {
            match self.faults.tpdo_verdict(node) {
                TpdoVerdict::Send => {}
                TpdoVerdict::Drop => return,
                TpdoVerdict::Delay(d) => {
                    self.delayed_seq += 1;
                    self.delayed.push(Delayed {
                        at: now + d,
                        seq: self.delayed_seq,
                        frame: out.frame,
                    });
                    return;
                }
            }
        }
        self.tx.push_back(out.frame);
    }

    /// The drives' commands into the plant (only when they change).
    fn push_commands(&mut self) {
        for i in 0..self.drives.len() {
            let chain = chain_of(i);
            let input = input_of(self.drives[i].command());
            if self.plant.drive_input(chain) != input {
                // A non-finite target cannot come out of the drive's integer objects.
                let _ = self.plant.set_drive_input(chain, input);
                if self.ahead.take().is_some() {
                    self.lookahead.dropped += 1;
                }
            }
        }
    }

    /// Integrates the plant ahead to the next SYNC's simulated time, `(syncs + 1) *
    /// cycle_us`, with the drive inputs in effect now, so that at that SYNC (step 1 of the
    /// cycle, module doc) the state is there already and the TPDOs go out at once, as a real
    /// drive's do. Call it when idle between SYNCs: [`run_realtime`](Self::run_realtime) does
    /// after each burst of frames it sent, and a lockstep harness need not.
    ///
    /// The result is bit for bit the plant step 1 would integrate: the plant depends on
    /// nothing but its state and the drive inputs, and the integrated plant is dropped if a
    /// drive input changes before that SYNC (a CiA 402 state change, a fault reaction, an NMT
    /// command); step 1 then integrates as it would have. A plant that fails ahead fails at
    /// the SYNC with the same error. Does nothing if it is done already or the plant has
    /// failed; returns whether it integrated.
    pub fn advance_ahead(&mut self) -> bool {
        if self.ahead.is_some() || self.plant_error.is_some() {
            return false;
        }
        let mut p = self.plant.clone();
        // An error is latched in `p` and comes out of step 1's `advance_to`.
        let _ = p.advance_to((self.syncs + 1) * self.cycle_us);
        self.ahead = Some(p);
        self.lookahead.integrated += 1;
        true
    }

    // ---- outputs -------------------------------------------------------------------------

    /// The next frame to send.
    pub fn poll_transmit(&mut self) -> Option<Frame> {
        let f = self.tx.pop_front()?;
        self.stats.tx += 1;
        Some(f)
    }

    /// When [`handle_timeout`](Self::handle_timeout) must be called next.
    pub fn poll_timeout(&self) -> Option<Instant> {
        use canopen::time::earliest;
        let mut t = self.faults.poll_timeout();
        for d in &self.drives {
            t = earliest(t, d.poll_timeout());
        }
        t = earliest(t, self.vision.poll_timeout());
        earliest(t, self.delayed.iter().map(|d| d.at).min())
    }

    // ---- getters -------------------------------------------------------------------------

    /// The true platform pose (m, m, rad).
    pub fn true_pose(&self) -> Pose {
        self.plant.pose()
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The plant's failure, if it failed (every drive then faulted with 0x5000).
    pub fn plant_error(&self) -> Option<PlantError> {
        self.plant_error
    }

    /// SYNCs received.
    pub fn syncs(&self) -> u64 {
        self.syncs
    }

    /// Simulated time (us): SYNCs received times `canopen.cycle_us`.
    pub fn sim_time_us(&self) -> u64 {
        self.syncs * self.cycle_us
    }

    /// The drive of chain 1..=4.
    pub fn drive(&self, chain: u8) -> Option<&VirtualDrive> {
        self.drives.get(usize::from(chain).checked_sub(1)?)
    }

    /// The drives, chain 1 first.
    pub fn drives(&self) -> &[VirtualDrive] {
        &self.drives
    }

    /// The drive with node ID `node`.
    pub fn drive_by_node(&self, node: NodeId) -> Option<&VirtualDrive> {
        self.drives.iter().find(|d| d.node_id() == node)
    }

    pub fn vision(&self) -> &VisionNode {
        &self.vision
    }

    /// The CiA 402 state of the drive of chain 1..=4.
    pub fn drive_state(&self, chain: u8) -> Option<State> {
        self.drive(chain).map(VirtualDrive::state)
    }

    /// Late targets of each drive, chain 1 first.
    pub fn late_targets(&self) -> [u64; 4] {
        let mut out = [0; 4];
        for (o, d) in out.iter_mut().zip(&self.drives) {
            *o = d.late_targets();
        }
        out
    }

    pub fn stats(&self) -> SimStats {
        self.stats
    }

    /// What [`advance_ahead`](Self::advance_ahead) did.
    pub fn lookahead_stats(&self) -> LookaheadStats {
        self.lookahead
    }

    pub fn fault_stats(&self) -> FaultStats {
        self.faults.stats()
    }

    pub fn faults(&self) -> &FaultInjector {
        &self.faults
    }

    /// The node IDs of the simulator: the drives (chain 1 first), then the vision node.
    pub fn node_ids(&self) -> impl Iterator<Item = NodeId> + '_ {
        self.drives
            .iter()
            .map(VirtualDrive::node_id)
            .chain(core::iter::once(self.vision.node_id()))
    }

    /// The bus (index in `[[canopen.bus]]`) of each node of the simulator.
    pub fn node_buses(&self) -> impl Iterator<Item = (NodeId, u8)> + '_ {
        self.drives
            .iter()
            .zip(self.drive_bus)
            .map(|(d, b)| (d.node_id(), b))
            .chain(core::iter::once((self.vision.node_id(), self.vision_bus)))
    }

    /// Kernel acceptance filters for what the simulator consumes: NMT 0x000, SYNC 0x080,
    /// every COB-ID of its nodes (RPDOs 0x200..0x57F + node, SDO 0x600 + node, remote
    /// requests of its TPDOs) and the master's heartbeat 0x700 + `canopen.master_node_id`.
    pub fn filters(&self) -> Vec<Filter> {
        let mut f = vec![Filter::id(CanId::std(0x000)), Filter::id(SYNC_ID)];
        f.extend(self.node_ids().map(Filter::canopen_node));
        if let Some(m) = self.master {
            f.push(Filter::id(CanId::std(0x700 + u16::from(m.get()))));
        }
        f
    }

    /// A hash of the whole state (FNV-1a over the plant state's bits, every object
    /// dictionary, the CiA 402 devices, the commands, the counters, the random streams and
    /// the queued frames). Equal digests mean bit-identical runs.
    pub fn state_digest(&self) -> u64 {
        let mut h = Digest::new();
        let p = self.plant.state();
        h.u64(p.t_us);
        for b in p.bits() {
            h.u64(b);
        }
        for w in p.rng_words {
            h.u128(w);
        }
        h.u64(self.syncs);
        for d in &self.drives {
            h.od(d.od());
            h.u64(u64::from(d.statusword().raw()));
            h.u64(u64::from(d.device().controlword().raw()));
            h.u64(d.mode().raw() as u8 as u64);
            h.u64(d.late_targets());
            h.u64(d.syncs());
            h.u64(d.refusals());
            h.u64(d.node().nmt_state() as u64);
            match d.command() {
                DriveCommand::Disabled => h.u64(0),
                DriveCommand::Velocity { rad_s } => {
                    h.u64(1);
                    h.f64(rad_s);
                }
                DriveCommand::Torque { nm } => {
                    h.u64(2);
                    h.f64(nm);
                }
                DriveCommand::QuickStop => h.u64(3),
            }
        }
        h.od(self.vision.od());
        h.u128(self.vision.rng_word_pos());
        h.u64(self.vision.frames_captured());
        h.u64(self.vision.frames_published());
        h.u128(self.faults.rng_word_pos());
        let fs = self.faults.stats();
        for v in [
            fs.started,
            fs.frames_dropped,
            fs.tpdos_dropped,
            fs.tpdos_delayed,
            fs.bus_off_lost,
        ] {
            h.u64(v);
        }
        for f in &self.tx {
            h.frame(f);
        }
        for d in &self.delayed {
            h.u64(d.at.as_micros());
            h.frame(&d.frame);
        }
        h.0
    }

    // ---- real time -----------------------------------------------------------------------

    /// Run on `bus` until `stop` is set: receive with a timeout up to the next deadline,
    /// handle, transmit. For a thread of its own on SocketCAN or a paced in-memory bus
    /// ([`canbus::MemoryBus::realtime`]); a lockstep bus would spin (its `recv` never waits).
    pub fn run_realtime(
        &mut self,
        bus: impl Bus,
        stop: &AtomicBool,
    ) -> Result<RunReport, RunError> {
        self.run_realtime_with(bus, stop, Duration::from_secs(1), |_, _| {})
    }

    /// [`run_realtime`](Self::run_realtime), calling `tick(self, report)` every `period` of
    /// bus time (for a status line).
    pub fn run_realtime_with<B: Bus>(
        &mut self,
        mut bus: B,
        stop: &AtomicBool,
        period: Duration,
        mut tick: impl FnMut(&Simulator, &RunReport),
    ) -> Result<RunReport, RunError> {
        /// The longest wait, so `stop` is seen promptly.
        const MAX_WAIT: Duration = Duration::from_millis(50);
        let mut report = RunReport::default();
        let mut next_tick = bus.now() + period;
        while !stop.load(Ordering::Relaxed) {
            let now = bus.now();
            if self.poll_timeout().is_some_and(|t| t <= now) {
                self.handle_timeout(now);
            }
            while let Some(f) = self.poll_transmit() {
                match bus.send(&f) {
                    Ok(()) => {}
                    Err(BusError::TxQueueFull { .. } | BusError::BusOff) => {
                        report.send_failures += 1;
                    }
                    Err(e) if e.is_link_error() => {
                        report.send_failures += 1;
                        report.link_errors += 1;
                    }
                    Err(e) => return Err(e.into()),
                }
            }
            // The frames are out (a SYNC's TPDOs first): the next interval's plant now.
            self.advance_ahead();
            let now = bus.now();
            if now >= next_tick {
                report.sim = self.stats;
                report.bus = bus.stats();
                tick(self, &report);
                next_tick = now + period;
            }
            let wait = match self.poll_timeout() {
                Some(t) if t <= now => continue,
                Some(t) => (t - now).min(MAX_WAIT),
                None => MAX_WAIT,
            };
            match bus.recv(Some(wait)) {
                Ok(Some(r)) => match bus.rx_bus() {
                    Some(b) => self.handle_frame_on(b, r.at, &r.frame),
                    None => self.handle_frame(r.at, &r.frame),
                },
                Ok(None) => while bus.poll_event().is_some() {},
                Err(e) if e.is_link_error() => report.link_errors += 1,
                Err(e) => return Err(e.into()),
            }
        }
        report.sim = self.stats;
        report.bus = bus.stats();
        Ok(report)
    }
}
