//! Lockstep: the gateway and a simulated network stepped in one thread over the in-memory
//! bus, time jumping to the earliest deadline of either side (quinn-proto's `Pair` style).
//!
//! Frames go through a real [`canbus::MemoryBus`] (broadcast, filters, ordering), so a
//! [`canbus::FaultBus`] can be slipped in; the clock is the bus's [`VirtualClock`]. Nothing
//! here reads the wall clock: the same inputs give the same frames, in the same order, at the
//! same instants.
//!
//! Several buses ([`run_on_buses`]): each side is a [`BusSet`] over one endpoint on every
//! segment of the hub, routed by the same [`Routes`], so every frame goes on its node's bus
//! (broadcasts on all) and each side receives in the order of the sends; the network is
//! told which bus a frame came on ([`SimNetwork::handle_frame_on`]), the observer which bus a
//! frame was on ([`Observer::frame_on`]).

use canbus::{
    Bus, BusError, BusSet, FaultBus, FaultConfig, Filter, Members, MemoryBus, MemoryEndpoint,
    RouteError, Routes, VirtualClock,
};
use canopen::{Duration, Frame, Instant};

use super::bus_watch::{BusWatch, Refused};
use crate::gateway::{CycleLaw, Gateway, GatewayEvent, Phase};

/// A simulated network the harness can step: the device side of the bus.
pub trait SimNetwork {
    fn handle_frame(&mut self, now: Instant, frame: &Frame);
    /// A frame on bus `bus` of several; a network that does not know buses takes it as
    /// [`handle_frame`](Self::handle_frame).
    fn handle_frame_on(&mut self, _bus: u8, now: Instant, frame: &Frame) {
        self.handle_frame(now, frame);
    }
    fn handle_timeout(&mut self, now: Instant);
    fn poll_transmit(&mut self) -> Option<Frame>;
    fn poll_timeout(&self) -> Option<Instant>;
    /// The true platform pose (y, z in m, beta in rad), where the network simulates one.
    fn true_pose(&self) -> Option<[f64; 3]> {
        None
    }
}

impl SimNetwork for hil_sim::sim::Simulator {
    fn handle_frame(&mut self, now: Instant, frame: &Frame) {
        hil_sim::sim::Simulator::handle_frame(self, now, frame);
    }
    fn handle_frame_on(&mut self, bus: u8, now: Instant, frame: &Frame) {
        hil_sim::sim::Simulator::handle_frame_on(self, bus, now, frame);
    }
    fn handle_timeout(&mut self, now: Instant) {
        hil_sim::sim::Simulator::handle_timeout(self, now);
    }
    fn poll_transmit(&mut self) -> Option<Frame> {
        hil_sim::sim::Simulator::poll_transmit(self)
    }
    fn poll_timeout(&self) -> Option<Instant> {
        hil_sim::sim::Simulator::poll_timeout(self)
    }
    fn true_pose(&self) -> Option<[f64; 3]> {
        let p = hil_sim::sim::Simulator::true_pose(self);
        Some([p.y, p.z, p.beta])
    }
}

/// Which way a frame went, seen from the gateway (the workspace's one direction type).
pub use canopen::Direction;
/// A call on the gateway other than a received frame ([`Gateway::handle_timeout`],
/// [`Gateway::request_stop`]), as the shells trace it for the log (`/gateway/calls`): with
/// the received frames, every input of the run, for exact replay.
pub use runlog::Call;

/// What the harness reports to its caller as the run goes.
pub trait Observer {
    /// A frame the gateway sent (when polled) or is about to handle (before `handle_frame`).
    fn frame(&mut self, _at: Instant, _dir: Direction, _frame: &Frame) {}
    /// [`frame`](Self::frame), with the bus it was on when there are several (`None`: every
    /// bus, or the only one). Observers that do not log buses keep this default.
    fn frame_on(&mut self, at: Instant, dir: Direction, _bus: Option<u8>, frame: &Frame) {
        self.frame(at, dir, frame);
    }
    /// A call the harness is about to make on the gateway, with the `now` it passes.
    fn call(&mut self, _at: Instant, _call: Call) {}
    /// A frame the gateway sent that the bus refused (not on the wire), with the errno the
    /// bus gave; the real-time shell reports it here instead of [`frame`](Self::frame).
    fn not_sent(&mut self, _at: Instant, _frame: &Frame, _errno: Option<i32>) {}
    /// A gateway event; `truth` is the simulated pose at this instant, if any.
    fn event(&mut self, _event: &GatewayEvent, _truth: Option<[f64; 3]>) {}
}

/// An observer that ignores everything.
#[derive(Debug, Default)]
pub struct Ignore;
impl Observer for Ignore {}

/// Why a lockstep run stopped before the gateway finished.
#[derive(Debug, thiserror::Error)]
pub enum LockstepError {
    #[error("in-memory bus: {0}")]
    Bus(#[from] BusError),
    #[error("bus routes: {0}")]
    Routes(#[from] RouteError),
    #[error(
        "the run stalled at {at}: neither side has anything to do and the gateway is in {phase:?}"
    )]
    Stalled { at: Instant, phase: Phase },
    #[error("the run reached its time limit at {at} in phase {phase:?}")]
    TimeLimit { at: Instant, phase: Phase },
}

/// Runs `gateway` against `sim` until the gateway is done (or `limit` is reached).
pub fn run<L: CycleLaw, S: SimNetwork>(
    gateway: &mut Gateway<L>,
    sim: &mut S,
    limit: Instant,
    observer: &mut impl Observer,
) -> Result<Instant, LockstepError> {
    run_until(gateway, sim, limit, observer, None)
}

/// [`run`], with a stop request: once `stop` is set (SIGINT/SIGTERM), the gateway is asked
/// for a controlled stop at the next step and the run goes on until it is done.
pub fn run_until<L: CycleLaw, S: SimNetwork>(
    gateway: &mut Gateway<L>,
    sim: &mut S,
    limit: Instant,
    observer: &mut impl Observer,
    stop: Option<&std::sync::atomic::AtomicBool>,
) -> Result<Instant, LockstepError> {
    run_on_buses(gateway, sim, limit, observer, stop, &Routes::single())
}

/// [`run_until`] over the buses of `routes` (`hil_sim::sim::bus_routes` of the
/// configuration): one in-memory hub with a segment per bus. With one bus it is
/// [`run_until`].
pub fn run_on_buses<L: CycleLaw, S: SimNetwork>(
    gateway: &mut Gateway<L>,
    sim: &mut S,
    limit: Instant,
    observer: &mut impl Observer,
    stop: Option<&std::sync::atomic::AtomicBool>,
    routes: &Routes,
) -> Result<Instant, LockstepError> {
    let mut rig = BusRig::new(routes)?;
    step(
        gateway,
        sim,
        rig.wiring(),
        limit,
        observer,
        stop,
        |_, _, _| {},
    )
}

/// The in-memory buses of a lockstep run: one hub with a segment per bus of `routes`, the
/// gateway's and the simulator's ends each a [`BusSet`] over all segments, the virtual clock
/// at zero. [`run_on_buses`] runs on it; a test keeps `hub` to put an event on one segment
/// ([`MemoryBus::inject_event_on`]). [`wiring`](Self::wiring) lends the ends to [`step`].
#[derive(Debug)]
pub struct BusRig {
    pub clock: VirtualClock,
    pub hub: MemoryBus,
    pub gateway_bus: BusSet<MemoryEndpoint>,
    pub sim_bus: BusSet<MemoryEndpoint>,
}

impl BusRig {
    pub fn new(routes: &Routes) -> Result<Self, RouteError> {
        let clock = VirtualClock::new(Instant::ZERO);
        let hub = MemoryBus::lockstep(clock.clone());
        let segments = u32::MAX >> (32 - routes.bus_count());
        // In virtual time every SYNC of a cycle is sent at one instant: no skew to bound.
        let no_limit = Duration::from_secs(1);
        let side = || hub.endpoint_on_segments(segments, vec![Filter::ALL], false);
        let gateway_bus = BusSet::new(side(), routes.clone(), no_limit)?;
        let sim_bus = BusSet::new(side(), routes.clone(), no_limit)?;
        Ok(Self {
            clock,
            hub,
            gateway_bus,
            sim_bus,
        })
    }

    pub fn wiring(&mut self) -> Wiring<'_, BusSet<MemoryEndpoint>, BusSet<MemoryEndpoint>> {
        Wiring {
            gateway_bus: &mut self.gateway_bus,
            sim_bus: &mut self.sim_bus,
            clock: &self.clock,
        }
    }
}

/// The gateway's end of the bus in a lockstep run. A bus with timers of its own (a
/// [`FaultBus`]'s fault windows) says when they next fire, and the clock steps there too.
pub trait LockstepBus: Bus {
    fn next_wakeup(&self) -> Option<Instant> {
        None
    }
}

impl<M: Members> LockstepBus for BusSet<M> {}
impl LockstepBus for MemoryEndpoint {}
impl<B: Bus> LockstepBus for FaultBus<B> {
    fn next_wakeup(&self) -> Option<Instant> {
        FaultBus::next_wakeup(self)
    }
}

/// The two ends of the in-memory bus of a lockstep run and the virtual clock they are on.
#[derive(Debug)]
pub struct Wiring<'a, G, S> {
    pub gateway_bus: &'a mut G,
    pub sim_bus: &'a mut S,
    pub clock: &'a VirtualClock,
}

/// One in-memory lockstep bus with a [`FaultBus`] on the gateway's end (the soak, the tests
/// of lost frames): the virtual clock at zero, the gateway's faulty end and the simulator's
/// plain one. [`wiring`](Self::wiring) lends them to [`step`].
#[derive(Debug)]
pub struct FaultRig {
    pub clock: VirtualClock,
    pub gateway_bus: FaultBus<MemoryEndpoint>,
    pub sim_bus: MemoryEndpoint,
}

impl FaultRig {
    pub fn new(faults: FaultConfig) -> Self {
        let clock = VirtualClock::new(Instant::ZERO);
        let hub = MemoryBus::lockstep(clock.clone());
        Self {
            gateway_bus: FaultBus::new(hub.endpoint(), faults),
            sim_bus: hub.endpoint(),
            clock,
        }
    }

    pub fn wiring(&mut self) -> Wiring<'_, FaultBus<MemoryEndpoint>, MemoryEndpoint> {
        Wiring {
            gateway_bus: &mut self.gateway_bus,
            sim_bus: &mut self.sim_bus,
            clock: &self.clock,
        }
    }
}

/// The loop of every lockstep run: frames are moved until both sides are quiet at an
/// instant, then the clock jumps to the earliest deadline of the gateway, the simulator or
/// the gateway's bus. A frame the bus refuses is traced as not sent and its bus events (a lost
/// link) go to the gateway at once, as the real-time shell does; so do the events a receive
/// brings. `on_sent` sees every frame the bus took from the gateway, with the bus (a soak
/// arms its faults on the SYNC they start after). Returns the instant the gateway was done.
pub fn step<L, N, G, S>(
    gateway: &mut Gateway<L>,
    sim: &mut N,
    wiring: Wiring<'_, G, S>,
    limit: Instant,
    observer: &mut impl Observer,
    stop: Option<&std::sync::atomic::AtomicBool>,
    mut on_sent: impl FnMut(Instant, &Frame, &mut G),
) -> Result<Instant, LockstepError>
where
    L: CycleLaw,
    N: SimNetwork,
    G: LockstepBus,
    S: Bus,
{
    let Wiring {
        gateway_bus: gw_bus,
        sim_bus,
        clock,
    } = wiring;
    let mut watch = BusWatch::default();
    let mut stop_sent = false;
    let mut now = clock.now();
    observer.call(now, Call::Timeout);
    gateway.handle_timeout(now);
    loop {
        // Move frames until both sides are quiet at this instant.
        loop {
            let mut moved = false;
            let mut refused = Refused::Nothing;
            while let Some(f) = gateway.poll_transmit() {
                moved = true;
                let bus = gw_bus.tx_bus(&f);
                match gw_bus.send(&f) {
                    Ok(()) => {
                        observer.frame_on(now, Direction::Tx, bus, &f);
                        on_sent(now, &f, gw_bus);
                    }
                    Err(e) => {
                        observer.not_sent(now, &f, e.errno());
                        refused.add(&e);
                    }
                }
            }
            watch.after_sends(refused, gateway, gw_bus, observer);
            while let Some(r) = sim_bus.try_recv()? {
                match sim_bus.rx_bus() {
                    Some(bus) => sim.handle_frame_on(bus, r.at, &r.frame),
                    None => sim.handle_frame(r.at, &r.frame),
                }
                moved = true;
            }
            while let Some(f) = sim.poll_transmit() {
                sim_bus.send(&f)?;
                moved = true;
            }
            loop {
                match gw_bus.try_recv() {
                    Ok(Some(r)) => {
                        observer.frame_on(r.at, Direction::Rx, gw_bus.rx_bus(), &r.frame);
                        gateway.handle_frame(r.at, &r.frame);
                        moved = true;
                    }
                    Ok(None) => break,
                    Err(e) => {
                        watch.on_recv_error(e, gateway, gw_bus, observer)?;
                        break;
                    }
                }
            }
            moved |= watch.drain(gateway, gw_bus, observer);
            while let Some(ev) = gateway.poll_event() {
                observer.event(&ev, sim.true_pose());
            }
            if !moved {
                break;
            }
        }
        if gateway.phase() == Phase::Done {
            return Ok(now);
        }
        if !stop_sent && stop.is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed)) {
            stop_sent = true;
            observer.call(now, Call::Stop);
            gateway.request_stop(now);
            continue;
        }
        let next = canopen::time::earliest(gateway.poll_timeout(), sim.poll_timeout());
        let next = canopen::time::earliest(next, gw_bus.next_wakeup().filter(|t| *t > now));
        let Some(next) = next else {
            return Err(LockstepError::Stalled {
                at: now,
                phase: gateway.phase(),
            });
        };
        if next > limit {
            return Err(LockstepError::TimeLimit {
                at: now,
                phase: gateway.phase(),
            });
        }
        if next > now {
            now = clock.set(next);
        }
        if gateway.poll_timeout().is_some_and(|t| t <= now) {
            observer.call(now, Call::Timeout);
            gateway.handle_timeout(now);
        }
        if sim.poll_timeout().is_some_and(|t| t <= now) {
            sim.handle_timeout(now);
        }
    }
}
