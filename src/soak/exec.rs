//! One soak run: the gateway and the in-process hil-sim in lockstep on a virtual clock over
//! the in-memory bus, a [`canbus::FaultBus`] between the gateway and the bus, the run's own
//! log and summary as `hilgate run` writes them (`run::RunSink`, `run.mcap`,
//! `summary.json`).
//!
//! The loop is [`lockstep::step`], every lockstep run's, over a [`FaultBus`] on the gateway's
//! side: the time steps also to the fault bus's next window, a refused send is logged as not
//! sent (`/can/frames` `"sent": false`) and its bus events go to the gateway at once, a lost
//! link on a receive is the gateway's event, and every bus event is traced on
//! `/gateway/calls` before the gateway handles it. The fault-bus faults are armed when the
//! gateway sends the SYNC they start after. Nothing reads the wall clock: a seed gives the
//! same run.
//!
//! When the gateway is done, the simulator goes on alone for the drives' heartbeat consumer
//! time and a margin (the gateway's heartbeat has stopped, as when its process ends), so the
//! drives it could not reach show where CiA 301 leaves them.

use std::cell::Cell;
use std::collections::BTreeMap;
use std::path::Path;

use canbus::{Bus, BusState, ErrorFrame, FaultBus, FaultConfig, FaultSpec, Filter, MemoryEndpoint};
use canopen::cia402::State;
use canopen::{CanId, Duration, Frame, Instant};
use hil_sim::sim::Simulator;

use super::fault::{DrawnFault, Injection};
use crate::gateway::{GatewayEvent, Phase};
use crate::harness::lockstep::{self, Call, Direction, FaultRig, LockstepError, Observer};
use crate::run::{self, RunError, RunPlan, RunSink, Summary};

/// How long the simulator runs on alone after the gateway is done, past the drives' heartbeat
/// consumer time: their quick stop (0x6007 = 3) has begun by then.
const SETTLE_MARGIN: Duration = Duration::from_millis(500);

/// The simulated time a run may take (start-up, motion, stop).
const LIMIT: Duration = Duration::from_secs(600);

/// What one run gave.
#[derive(Debug, Clone)]
pub struct Executed {
    pub summary: Summary,
    /// The simulator's drive states (chains 1-4) when the gateway was done.
    pub drives_at_end: [Option<State>; 4],
    /// The same after the heartbeat consumer time and [`SETTLE_MARGIN`].
    pub drives_settled: [Option<State>; 4],
    /// SYNCs the gateway sent in all.
    pub syncs: u64,
    /// When the gateway sent the SYNC the fault starts after.
    pub injected_at: Option<Instant>,
    /// When the gateway first reacted after it: its safe stop, a warning, or its fault; and
    /// how many SYNCs it had sent by then.
    pub reacted_at: Option<(Instant, u64)>,
    /// Whether the fault was injected (its SYNC was reached).
    pub injected: bool,
}

/// Why the harness stopped before the gateway was done.
#[derive(Debug, thiserror::Error)]
pub enum ExecError {
    #[error(transparent)]
    Run(#[from] RunError),
    #[error(transparent)]
    Lockstep(#[from] LockstepError),
}

/// The run's sink, with the SYNC count and the gateway's first reaction.
struct Watch<'a> {
    sink: &'a mut RunSink,
    /// SYNCs sent, and when the one the fault starts after went out (counted where the frames
    /// go onto the bus, read here).
    syncs: &'a Cell<u64>,
    injected_at: &'a Cell<Option<Instant>>,
    reacted_at: Option<(Instant, u64)>,
}

impl Observer for Watch<'_> {
    fn frame_on(&mut self, at: Instant, dir: Direction, bus: Option<u8>, frame: &Frame) {
        self.sink.frame_on(at, dir, bus, frame);
    }
    fn call(&mut self, at: Instant, call: Call) {
        self.sink.call(at, call);
    }
    fn not_sent(&mut self, at: Instant, frame: &Frame, errno: Option<i32>) {
        self.sink.not_sent(at, frame, errno);
    }
    fn event(&mut self, ev: &GatewayEvent, truth: Option<[f64; 3]>) {
        let reaction = match ev {
            GatewayEvent::PhaseChanged {
                at,
                phase: Phase::SafeStop,
            }
            | GatewayEvent::Warning { at, .. }
            | GatewayEvent::Finished {
                at,
                outcome: crate::gateway::Outcome::Faulted(_),
            } => Some(*at),
            _ => None,
        };
        if let (Some(at), Some(_), None) = (reaction, self.injected_at.get(), self.reacted_at) {
            self.reacted_at = Some((at, self.syncs.get()));
        }
        self.sink.event(ev, truth);
    }
}

fn is_sync(f: &Frame) -> bool {
    f.id() == CanId::std(canopen::node::cob::SYNC)
}

/// Arms a fault-bus fault now (right after the SYNC it starts after).
fn arm(bus: &mut FaultBus<MemoryEndpoint>, injection: &Injection) {
    let now = bus.inner().now();
    match injection {
        Injection::Sim(_) => {}
        Injection::BusOff { duration } => bus.bus_off_for(*duration),
        Injection::LinkDown { duration } => {
            bus.config_mut().link_down.push(canbus::fault::Window {
                start: now,
                duration: *duration,
            });
        }
        Injection::ErrorPassive { recover_after } => {
            let passive = ErrorFrame::new(
                canbus::event::CAN_ERR_CRTL | canbus::event::CAN_ERR_CNT,
                [0, 0x30, 0, 0, 0, 0, 128, 0],
            );
            let cfg = bus.config_mut();
            cfg.error_frames.push((now, passive));
            cfg.error_frames.push((
                now + *recover_after,
                ErrorFrame::for_state(BusState::ErrorActive),
            ));
            cfg.error_frames.sort_by_key(|(t, _)| *t);
        }
        Injection::TpdoLoss { probability } => {
            let mut rx = canbus::fault::DirectionFaults::default();
            // TPDO1..4 of every node: 0x180, 0x280, 0x380, 0x480 + node.
            let tpdos = [0x180u16, 0x280, 0x380, 0x480]
                .into_iter()
                .map(|b| Filter::masked(CanId::std(b), 0x780))
                .collect::<Vec<_>>();
            rx.drop = FaultSpec::with_probability(*probability).only(tpdos);
            let tx = bus.config().tx.clone();
            bus.set_faults(rx, tx);
        }
        Injection::TxQueueFull { probability } => {
            // RPDO1..4 of every node: 0x200, 0x300, 0x400, 0x500 + node.
            let rpdos = [0x200u16, 0x300, 0x400, 0x500]
                .into_iter()
                .map(|b| Filter::masked(CanId::std(b), 0x780))
                .collect::<Vec<_>>();
            bus.config_mut().tx_queue_full = FaultSpec::with_probability(*probability).only(rpdos);
        }
    }
}

/// Runs `plan` (in-process, lockstep) with `fault`, into `plan.folder`.
pub fn execute(plan: &RunPlan, fault: &DrawnFault, bus_seed: u64) -> Result<Executed, ExecError> {
    std::fs::create_dir_all(&plan.folder).map_err(|source| RunError::Folder {
        path: plan.folder.clone(),
        source,
    })?;
    let mut config = plan.config.clone();
    if let Injection::Sim(f) = &fault.injection {
        config.simulation.fault.push(f.clone());
    }
    let plan = RunPlan {
        config,
        ..plan.clone()
    };
    write(
        &plan.folder.join("config.toml"),
        &toml::to_string(&plan.config).unwrap_or_default(),
    )?;
    let mut gw = run::gateway(&plan)?;
    let (producer, writer) = match run::logger(&plan, None)? {
        Some((p, w)) => (Some(p), Some(w)),
        None => (None, None),
    };
    let mut sink =
        RunSink::new(producer, run::summary_builder(&plan, gw.law()), true).wait_when_full();
    let scope = writer
        .as_ref()
        .map(|w| crate::diag::RunLogScope::enter(w.sender(), sink.clock()));
    let mut sim = Simulator::new(&plan.config, Instant::ZERO)
        .map_err(|e| RunError::Setup(format!("simulator: {e}")))?;
    let syncs = Cell::new(0u64);
    let injected_at = Cell::new(None);
    let mut watch = Watch {
        sink: &mut sink,
        syncs: &syncs,
        injected_at: &injected_at,
        reacted_at: None,
    };
    let mut rig = FaultRig::new(FaultConfig::new(bus_seed));
    let arm_at_its_sync = |now: Instant, f: &Frame, bus: &mut FaultBus<MemoryEndpoint>| {
        if is_sync(f) {
            syncs.set(syncs.get() + 1);
            if syncs.get() == fault.at_sync {
                injected_at.set(Some(now));
                arm(bus, &fault.injection);
            }
        }
    };
    let limit = Instant::ZERO + LIMIT;
    let end = lockstep::step(
        &mut gw,
        &mut sim,
        rig.wiring(),
        limit,
        &mut watch,
        None,
        arm_at_its_sync,
    );
    let (syncs, injected_at, reacted_at) = (syncs.get(), injected_at.get(), watch.reacted_at);
    let end = end?;
    let drives_at_end = drive_states(&sim);
    // The gateway is done: its heartbeat has stopped. The simulator runs on alone.
    let settle_until = end
        + Duration::from_millis(u64::from(plan.config.canopen.heartbeat_consumer_timeout_ms))
        + SETTLE_MARGIN;
    while let Some(t) = sim.poll_timeout().filter(|t| *t <= settle_until) {
        let now = rig.clock.set(t.max(rig.clock.now()));
        sim.handle_timeout(now);
        while sim.poll_transmit().is_some() {}
    }
    let drives_settled = drive_states(&sim);
    drop(scope);
    let summary = run::conclude(&plan, &gw, &mut sink, writer, BTreeMap::new(), |_| {})?;
    Ok(Executed {
        summary,
        drives_at_end,
        drives_settled,
        syncs,
        injected_at,
        reacted_at,
        injected: injected_at.is_some(),
    })
}

fn drive_states(sim: &Simulator) -> [Option<State>; 4] {
    [1u8, 2, 3, 4].map(|c| sim.drive_state(c))
}

fn write(path: &Path, text: &str) -> Result<(), RunError> {
    std::fs::write(path, text).map_err(|source| RunError::Folder {
        path: path.to_path_buf(),
        source,
    })
}
