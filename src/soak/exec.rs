//! One soak run: the gateway and the in-process hil-sim in lockstep on a virtual clock over
//! the in-memory bus, a [`canbus::FaultBus`] between the gateway and the bus, the run's own
//! log and summary as `hilgate run` writes them (`run::RunSink`, `run.mcap`,
//! `summary.json`).
//!
//! The loop is `harness::lockstep`'s on one bus, plus what the fault bus needs: the time
//! steps also to [`FaultBus::next_wakeup`], a refused send is logged as not sent
//! (`/can/frames` `"sent": false`) and its bus events go to the gateway at once, a lost link
//! on a receive is the gateway's event (as `harness::realtime` does), and every bus event is
//! traced on `/gateway/calls` before the gateway handles it. The fault-bus faults are armed
//! when the gateway sends the SYNC they start after. Nothing reads the wall clock: a seed
//! gives the same run.
//!
//! When the gateway is done, the simulator goes on alone for the drives' heartbeat consumer
//! time and a margin (the gateway's heartbeat has stopped, as when its process ends), so the
//! drives it could not reach show where CiA 301 leaves them.

use std::collections::BTreeMap;
use std::path::Path;

use canbus::{
    Bus, BusError, BusEvent, BusEventKind, BusState, ErrorFrame, FaultBus, FaultConfig, FaultSpec,
    Filter, MemoryBus, VirtualClock,
};
use canopen::cia402::State;
use canopen::{CanId, Duration, Frame, Instant};
use hil_sim::sim::Simulator;

use super::fault::{DrawnFault, Injection};
use crate::gateway::{Gateway, GatewayEvent, Phase};
use crate::harness::lockstep::{Call, Direction, Observer};
use crate::harness::realtime::bus_call;
use crate::run::{self, BusSummary, ControlLaw, RunError, RunPlan, RunSink, Summary};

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
    #[error("in-memory bus: {0}")]
    Bus(#[from] BusError),
    #[error("the run stalled at {at} in phase {phase:?}: neither side has anything to do")]
    Stalled { at: Instant, phase: Phase },
    #[error("the run reached its simulated-time limit at {at} in phase {phase:?}")]
    TimeLimit { at: Instant, phase: Phase },
}

/// The run's sink, with the SYNC count and the gateway's first reaction.
struct Watch<'a> {
    sink: &'a mut RunSink,
    syncs: u64,
    injected_at: Option<Instant>,
    reacted_at: Option<(Instant, u64)>,
}

impl Watch<'_> {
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
        if let (Some(at), Some(_), None) = (reaction, self.injected_at, self.reacted_at) {
            self.reacted_at = Some((at, self.syncs));
        }
        self.sink.event(ev, truth);
    }
}

fn is_sync(f: &Frame) -> bool {
    f.id() == CanId::std(canopen::node::cob::SYNC)
}

/// Arms a fault-bus fault now (right after the SYNC it starts after).
fn arm(bus: &mut FaultBus<canbus::MemoryEndpoint>, injection: &Injection) {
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
    let mut watch = Watch {
        sink: &mut sink,
        syncs: 0,
        injected_at: None,
        reacted_at: None,
    };
    let clock = VirtualClock::new(Instant::ZERO);
    let hub = MemoryBus::lockstep(clock.clone());
    let mut gw_bus = FaultBus::new(hub.endpoint(), FaultConfig::new(bus_seed));
    let mut sim_bus = hub.endpoint();
    let end = lockstep(
        &mut gw,
        &mut sim,
        &mut gw_bus,
        &mut sim_bus,
        &clock,
        &mut watch,
        fault,
    );
    let (syncs, injected_at, reacted_at) = (watch.syncs, watch.injected_at, watch.reacted_at);
    let end = end?;
    let drives_at_end = drive_states(&sim);
    // The gateway is done: its heartbeat has stopped. The simulator runs on alone.
    let settle_until = end
        + Duration::from_millis(u64::from(plan.config.canopen.heartbeat_consumer_timeout_ms))
        + SETTLE_MARGIN;
    while let Some(t) = sim.poll_timeout().filter(|t| *t <= settle_until) {
        let now = clock.set(t.max(clock.now()));
        sim.handle_timeout(now);
        while sim.poll_transmit().is_some() {}
    }
    let drives_settled = drive_states(&sim);
    drop(scope);
    let mut log_stats = None;
    if let (Some(p), Some(w)) = (sink.take_log(), writer) {
        drop(p);
        log_stats = Some(
            w.finish_with(BTreeMap::new())
                .map_err(|e| RunError::Log(format!("run.mcap: {e}")))?,
        );
    }
    let calibration = gw
        .law()
        .calibration()
        .offsets_m()
        .map(|o| o.map(|x| x * 1e3));
    let mut summary = run::summarize(
        &plan,
        &sink.summary,
        gw.stats(),
        gw.outcome().cloned(),
        log_stats,
        calibration,
    );
    summary.bus = BusSummary::of(sink.tx_not_sent, &gw.stats());
    let json = serde_json::to_string_pretty(&summary).unwrap_or_default();
    write(&plan.folder.join("summary.json"), &json)?;
    write(&plan.folder.join("summary.txt"), &run::render(&summary))?;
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

/// Whether the gateway was told the link is down (not to tell it twice).
#[derive(Default)]
struct LinkWatch {
    down: bool,
}

fn hand_over(
    gw: &mut Gateway<ControlLaw>,
    bus: &mut FaultBus<canbus::MemoryEndpoint>,
    watch: &mut Watch<'_>,
    link: &mut LinkWatch,
) -> bool {
    let iface = bus.iface();
    let mut any = false;
    while let Some(ev) = bus.poll_event() {
        any = true;
        match ev.kind {
            BusEventKind::LinkDown => link.down = true,
            BusEventKind::LinkUp => link.down = false,
            _ => {}
        }
        let now = bus.now();
        watch.sink.call(now, Call::Bus(bus_call(iface, &ev)));
        gw.handle_bus_event(now, iface, &ev);
    }
    any
}

fn link_lost(
    gw: &mut Gateway<ControlLaw>,
    bus: &mut FaultBus<canbus::MemoryEndpoint>,
    watch: &mut Watch<'_>,
    link: &mut LinkWatch,
) {
    hand_over(gw, bus, watch, link);
    if !link.down {
        link.down = true;
        let now = bus.now();
        let ev = BusEvent::new(now, BusEventKind::LinkDown);
        watch.sink.call(now, Call::Bus(bus_call(bus.iface(), &ev)));
        gw.handle_bus_event(now, bus.iface(), &ev);
    }
}

/// The lockstep loop (see the module doc); the instant the gateway was done.
fn lockstep(
    gw: &mut Gateway<ControlLaw>,
    sim: &mut Simulator,
    gw_bus: &mut FaultBus<canbus::MemoryEndpoint>,
    sim_bus: &mut canbus::MemoryEndpoint,
    clock: &VirtualClock,
    watch: &mut Watch<'_>,
    fault: &DrawnFault,
) -> Result<Instant, ExecError> {
    let limit = Instant::ZERO + LIMIT;
    let mut link = LinkWatch::default();
    let mut now = clock.now();
    watch.sink.call(now, Call::Timeout);
    gw.handle_timeout(now);
    loop {
        loop {
            let mut moved = false;
            let mut refused = None;
            while let Some(f) = gw.poll_transmit() {
                moved = true;
                match gw_bus.send(&f) {
                    Ok(()) => watch.sink.frame(now, Direction::Tx, &f),
                    Err(e) => {
                        Observer::not_sent(watch.sink, now, &f, e.errno());
                        refused = Some(refused.unwrap_or(false) | e.is_link_error());
                    }
                }
                if is_sync(&f) {
                    watch.syncs += 1;
                    if watch.syncs == fault.at_sync {
                        watch.injected_at = Some(now);
                        arm(gw_bus, &fault.injection);
                    }
                }
            }
            match refused {
                Some(true) => link_lost(gw, gw_bus, watch, &mut link),
                Some(false) => {
                    hand_over(gw, gw_bus, watch, &mut link);
                }
                None => {}
            }
            while let Some(r) = sim_bus.try_recv()? {
                sim.handle_frame(r.at, &r.frame);
                moved = true;
            }
            while let Some(f) = sim.poll_transmit() {
                sim_bus.send(&f)?;
                moved = true;
            }
            loop {
                match gw_bus.try_recv() {
                    Ok(Some(r)) => {
                        watch.sink.frame(r.at, Direction::Rx, &r.frame);
                        gw.handle_frame(r.at, &r.frame);
                        moved = true;
                    }
                    Ok(None) => break,
                    Err(e) if e.is_link_error() => {
                        link_lost(gw, gw_bus, watch, &mut link);
                        break;
                    }
                    Err(e) => return Err(e.into()),
                }
            }
            moved |= hand_over(gw, gw_bus, watch, &mut link);
            while let Some(ev) = gw.poll_event() {
                let p = sim.true_pose();
                watch.event(&ev, Some([p.y, p.z, p.beta]));
            }
            if !moved {
                break;
            }
        }
        if gw.phase() == Phase::Done {
            return Ok(now);
        }
        let next = canopen::time::earliest(gw.poll_timeout(), sim.poll_timeout());
        let next = canopen::time::earliest(next, gw_bus.next_wakeup().filter(|t| *t > now));
        let Some(next) = next else {
            return Err(ExecError::Stalled {
                at: now,
                phase: gw.phase(),
            });
        };
        if next > limit {
            return Err(ExecError::TimeLimit {
                at: now,
                phase: gw.phase(),
            });
        }
        if next > now {
            now = clock.set(next);
        }
        if gw.poll_timeout().is_some_and(|t| t <= now) {
            watch.sink.call(now, Call::Timeout);
            gw.handle_timeout(now);
        }
        if sim.poll_timeout().is_some_and(|t| t <= now) {
            sim.handle_timeout(now);
        }
    }
}
