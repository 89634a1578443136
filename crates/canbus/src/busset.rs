//! Several CAN buses behind one [`Bus`]: each frame to the bus of its node, broadcasts to all.
//!
//! A CANopen network may be split over several buses (a 1 ms cycle that one 1 Mbit/s bus
//! cannot carry fits on two). The gateway and the simulator stay one-bus state machines: they
//! send and receive frames, and a [`BusSet`] between them and the buses does the routing:
//!
//! - **send**: a frame whose COB-ID belongs to a node ([`Routes::route`]: the node ID in its
//!   low 7 bits, as in the predefined connection set, or the addressed node of an NMT command)
//!   goes on that node's bus. Every other frame — SYNC, NMT to all, TIME, the gateway's own
//!   heartbeat, frames of nodes no route names, extended frames — goes on every bus, bus 0
//!   first, back to back: the SYNCs of one cycle are as far apart as the sends take
//!   ([`BusSet::sync_skew`], checked against the configured limit).
//! - **receive**: from all buses at once, the earliest stamp first (ties: the lower bus), and
//!   [`Bus::rx_bus`] says which bus the frame came on.
//!
//! The buses themselves are a [`Members`]: the in-memory bus as one [`MemoryEndpoint`] on
//! several segments of a hub (one queue in the order of the sends: lockstep and paced), or a
//! [`SocketCanSet`] of one SocketCAN socket per bus, waited on by one `ppoll(2)` over all of
//! them. Nothing here allocates after construction.

use std::os::fd::BorrowedFd;

use canopen::{CanId, Duration, Frame, Instant};
use nix::errno::Errno;
use nix::poll::{PollFd, PollFlags, ppoll};
use nix::sys::time::TimeSpec;

use crate::bus::{Bus, BusError, BusStats, IfaceName, Received};
use crate::event::BusEvent;
use crate::kernel::SocketCanBus;
use crate::memory::{MAX_SEGMENTS, MemoryEndpoint};

/// Marks a node no bus is assigned to in [`Routes`].
const UNROUTED: u8 = u8::MAX;

/// Which bus each CANopen node is on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Routes {
    buses: u8,
    /// `by_node[n]`: the bus of node `n`, or [`UNROUTED`].
    by_node: [u8; 128],
}

/// Why a route cannot be set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum RouteError {
    #[error("{buses} buses: a bus set has 1 ..= {MAX_SEGMENTS}")]
    BusCount { buses: usize },
    #[error("node {node} is not a CANopen node ID (1 ..= 127)")]
    Node { node: u8 },
    #[error("node {node} on bus {bus}, but there are only {buses} buses")]
    Bus { node: u8, bus: usize, buses: u8 },
    #[error("node {node} is already on bus {bus}; a node ID identifies one node on all buses")]
    Twice { node: u8, bus: u8 },
}

impl Routes {
    /// `buses` buses (1 ..= 32) and no node assigned yet: until [`assign`](Self::assign),
    /// every frame is a broadcast.
    pub fn new(buses: usize) -> Result<Routes, RouteError> {
        if buses == 0 || buses > usize::from(MAX_SEGMENTS) {
            return Err(RouteError::BusCount { buses });
        }
        Ok(Routes {
            buses: buses as u8,
            by_node: [UNROUTED; 128],
        })
    }

    /// One bus: every frame on it.
    pub fn single() -> Routes {
        Routes {
            buses: 1,
            by_node: [0; 128],
        }
    }

    /// Puts `node` on `bus`.
    pub fn assign(&mut self, node: u8, bus: usize) -> Result<(), RouteError> {
        if !(1..=127).contains(&node) {
            return Err(RouteError::Node { node });
        }
        if bus >= usize::from(self.buses) {
            return Err(RouteError::Bus {
                node,
                bus,
                buses: self.buses,
            });
        }
        match self.by_node[usize::from(node)] {
            UNROUTED => {
                self.by_node[usize::from(node)] = bus as u8;
                Ok(())
            }
            b if self.buses > 1 => Err(RouteError::Twice { node, bus: b }),
            _ => Ok(()),
        }
    }

    /// How many buses.
    pub fn bus_count(&self) -> usize {
        usize::from(self.buses)
    }

    /// The bus of `node`, if it has one.
    pub fn bus_of_node(&self, node: u8) -> Option<u8> {
        match self.by_node.get(usize::from(node)) {
            Some(&b) if b != UNROUTED => Some(b),
            _ => None,
        }
    }

    /// The bus `frame` goes on, `None` for every bus: the bus of its [`addressed_node`];
    /// SYNC, TIME, NMT to all, the frames of unassigned nodes (the gateway's own heartbeat
    /// among them) and extended frames go everywhere. On one bus: always `Some(0)`.
    pub fn route(&self, frame: &Frame) -> Option<u8> {
        if self.buses == 1 {
            return Some(0);
        }
        self.bus_of_node(addressed_node(frame)?)
    }
}

/// The node a frame is of or for, as the predefined connection set has it: a standard frame
/// with a node ID in its low 7 bits (EMCY, PDOs, SDO, heartbeat of that node), or the node an
/// NMT command (COB-ID 0) addresses (byte 1). `None` for node bits 0 (SYNC 0x080, TIME 0x100,
/// NMT to all) and extended frames.
pub fn addressed_node(frame: &Frame) -> Option<u8> {
    let CanId::Standard(id) = frame.id() else {
        return None;
    };
    let node = if id == 0 {
        *frame.data().get(1)?
    } else {
        (id & 0x7F) as u8
    };
    (node != 0).then_some(node)
}

/// The buses under a [`BusSet`], by index.
pub trait Members {
    /// How many buses.
    fn count(&self) -> usize;
    /// Sends on bus `bus` (< [`count`](Self::count)).
    fn send_on(&mut self, bus: u8, frame: &Frame) -> Result<(), BusError>;
    /// [`Bus::recv`] over all the buses: the next frame and the bus it came on.
    fn recv_any(&mut self, timeout: Option<Duration>) -> Result<Option<(u8, Received)>, BusError>;
    /// The next bus-state event of any bus, with the bus it is of (`None`: of every bus).
    fn poll_event(&mut self) -> Option<(Option<u8>, BusEvent)>;
    /// The clock every bus stamps with.
    fn now(&self) -> Instant;
    /// The counters of all buses, summed.
    fn stats(&self) -> BusStats;
    /// The interface a fault or an event of the set names ([`Bus::iface`]).
    fn iface(&self) -> IfaceName {
        IfaceName::MEMORY
    }
    /// The interface of bus `bus` ([`Bus::member_iface`]).
    fn iface_of(&self, _bus: u8) -> IfaceName {
        self.iface()
    }
}

impl Members for MemoryEndpoint {
    /// The segments of the endpoint are its buses, counted from 0: an endpoint of a set is on
    /// segments `0 .. n`.
    fn count(&self) -> usize {
        (u32::BITS - self.segments().leading_zeros()) as usize
    }
    fn send_on(&mut self, bus: u8, frame: &Frame) -> Result<(), BusError> {
        MemoryEndpoint::send_on(self, bus, frame)
    }
    fn recv_any(&mut self, timeout: Option<Duration>) -> Result<Option<(u8, Received)>, BusError> {
        self.recv_on(timeout)
    }
    fn poll_event(&mut self) -> Option<(Option<u8>, BusEvent)> {
        self.poll_event_on()
    }
    fn now(&self) -> Instant {
        Bus::now(self)
    }
    fn stats(&self) -> BusStats {
        Bus::stats(self)
    }
    /// `memory` on one segment; `memory0`, `memory1`, ... on several, so that a fault of one
    /// segment ([`MemoryBus::inject_event_on`](crate::MemoryBus::inject_event_on)) names it.
    fn iface_of(&self, bus: u8) -> IfaceName {
        if self.count() <= 1 {
            return IfaceName::MEMORY;
        }
        // `memory` and the segment's number, built without allocating.
        let mut name = *b"memory00";
        let len = if bus < 10 {
            name[6] = b'0' + bus;
            7
        } else {
            name[6] = b'0' + bus / 10 % 10;
            name[7] = b'0' + bus % 10;
            8
        };
        core::str::from_utf8(&name[..len])
            .ok()
            .and_then(IfaceName::new)
            .unwrap_or(IfaceName::MEMORY)
    }
}

/// One SocketCAN socket per bus, opened on one shared clock
/// ([`SocketCanConfig::with_clock`](crate::SocketCanConfig::with_clock)) so their receive
/// stamps compare. `recv_any` waits on all sockets with one `ppoll(2)` and keeps one frame of
/// each bus read ahead, returning the earliest stamp first.
#[derive(Debug)]
pub struct SocketCanSet {
    buses: Vec<SocketCanBus>,
    ahead: Vec<Option<Received>>,
    /// The bus whose events are drained next.
    event_from: usize,
}

impl SocketCanSet {
    /// The sockets, bus 0 first (1 ..= 32 of them).
    pub fn new(buses: Vec<SocketCanBus>) -> Result<SocketCanSet, RouteError> {
        Routes::new(buses.len())?;
        let ahead = vec![None; buses.len()];
        Ok(SocketCanSet {
            buses,
            ahead,
            event_from: 0,
        })
    }

    /// The sockets, bus 0 first.
    pub fn buses(&self) -> &[SocketCanBus] {
        &self.buses
    }

    /// Error frames, reopens and lost links of all buses: each queues an event.
    fn event_count(&self) -> u64 {
        let queued: u64 = self
            .buses
            .iter()
            .map(|b| {
                let s = b.stats();
                s.error_frames + s.reopens
            })
            .sum();
        queued + self.links_lost()
    }

    /// Reads ahead, without waiting, on every bus that has no frame read ahead. `Ok(true)`
    /// if any has one after. A bus whose link is lost (it queued its `LinkDown` event, and
    /// reopens by its policy) does not keep the others from being read: its link error
    /// comes out only when every bus has one.
    fn fill(&mut self) -> Result<bool, BusError> {
        let mut any = false;
        let mut link_error = None;
        let mut up = 0;
        for (bus, slot) in self.buses.iter_mut().zip(self.ahead.iter_mut()) {
            if slot.is_none() {
                match bus.try_recv() {
                    Ok(r) => *slot = r,
                    Err(e) if e.is_link_error() => {
                        link_error.get_or_insert(e);
                        continue;
                    }
                    Err(e) => return Err(e),
                }
            }
            up += 1;
            any |= slot.is_some();
        }
        match link_error {
            Some(e) if up == 0 => Err(e),
            _ => Ok(any),
        }
    }

    /// Links lost on all buses (each queued a `LinkDown` event; a link back counts in
    /// `reopens`).
    fn links_lost(&self) -> u64 {
        self.buses.iter().map(SocketCanBus::link_downs).sum()
    }

    /// Takes the read-ahead frame with the earliest stamp (ties: the lowest bus).
    fn take_earliest(&mut self) -> Option<(u8, Received)> {
        let mut best: Option<(usize, Instant)> = None;
        for (i, slot) in self.ahead.iter().enumerate() {
            if let Some(r) = slot
                && best.is_none_or(|(_, at)| r.at < at)
            {
                best = Some((i, r.at));
            }
        }
        let (i, _) = best?;
        self.ahead[i].take().map(|r| (i as u8, r))
    }
}

impl Members for SocketCanSet {
    fn count(&self) -> usize {
        self.buses.len()
    }

    fn send_on(&mut self, bus: u8, frame: &Frame) -> Result<(), BusError> {
        self.buses[usize::from(bus)].send(frame)
    }

    fn recv_any(&mut self, timeout: Option<Duration>) -> Result<Option<(u8, Received)>, BusError> {
        /// A bus that is down has no socket to wait on: look again this often.
        const DOWN_POLL: Duration = Duration::from_millis(10);
        let clock = self.buses[0].clock();
        let deadline = timeout.map(|d| clock.now() + d);
        loop {
            let events_before = self.event_count();
            let any = self.fill()?;
            if any {
                return Ok(self.take_earliest());
            }
            if self.event_count() != events_before {
                // An error frame or a reopen: the caller drains the events now.
                return Ok(None);
            }
            let now = clock.now();
            let mut left = deadline.map(|d| d.saturating_duration_since(now));
            if left.is_some_and(|d| d.is_zero()) {
                return Ok(None);
            }
            let mut fds: [Option<BorrowedFd<'_>>; MAX_SEGMENTS as usize] = [None; 32];
            let mut n = 0;
            for bus in &self.buses {
                match bus.fd() {
                    Some(fd) => {
                        fds[n] = Some(fd);
                        n += 1;
                    }
                    None => left = Some(left.map_or(DOWN_POLL, |l| l.min(DOWN_POLL))),
                }
            }
            let Some(first) = fds[0] else {
                // Every bus is down: wait, then let each socket try its reopen.
                let wait = left.unwrap_or(DOWN_POLL);
                std::thread::sleep(std::time::Duration::from_micros(wait.as_micros()));
                continue;
            };
            // Entries past `n` repeat the first socket and are not passed to ppoll.
            let mut polls: [PollFd<'_>; MAX_SEGMENTS as usize] =
                core::array::from_fn(|i| PollFd::new(fds[i].unwrap_or(first), PollFlags::POLLIN));
            let ts = left.map(|l| TimeSpec::from(std::time::Duration::from_micros(l.as_micros())));
            match ppoll(&mut polls[..n], ts, None) {
                Ok(_) | Err(Errno::EINTR) => {}
                Err(e) => {
                    return Err(BusError::Io {
                        op: "ppoll CAN sockets",
                        source: e.into(),
                    });
                }
            }
        }
    }

    fn poll_event(&mut self) -> Option<(Option<u8>, BusEvent)> {
        let n = self.buses.len();
        for k in 0..n {
            let i = (self.event_from + k) % n;
            if let Some(ev) = self.buses[i].poll_event() {
                self.event_from = (i + 1) % n;
                return Some((Some(i as u8), ev));
            }
        }
        None
    }

    fn now(&self) -> Instant {
        self.buses[0].now()
    }

    fn stats(&self) -> BusStats {
        sum_stats(self.buses.iter().map(Bus::stats))
    }

    /// Bus 0's: a set names one interface (the events of each socket name their own).
    fn iface(&self) -> IfaceName {
        Bus::iface(&self.buses[0])
    }

    fn iface_of(&self, bus: u8) -> IfaceName {
        self.buses
            .get(usize::from(bus))
            .map_or_else(|| self.iface(), Bus::iface)
    }
}

fn sum_stats(stats: impl Iterator<Item = BusStats>) -> BusStats {
    stats.fold(BusStats::default(), |a, s| BusStats {
        tx: a.tx + s.tx,
        rx: a.rx + s.rx,
        enobufs_retries: a.enobufs_retries + s.enobufs_retries,
        drops: a.drops + s.drops,
        reopens: a.reopens + s.reopens,
        error_frames: a.error_frames + s.error_frames,
    })
}

/// How far apart the SYNCs of one cycle went out on the buses of a set.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SyncSkew {
    /// SYNC broadcasts sent.
    pub syncs: u64,
    /// The widest first-to-last send time of one SYNC broadcast.
    pub worst: Duration,
    /// Broadcasts wider than the limit.
    pub late: u64,
}

/// Several buses as one [`Bus`], routed by [`Routes`]. See the [module docs](self).
#[derive(Debug)]
pub struct BusSet<M: Members> {
    members: M,
    routes: Routes,
    last_rx: Option<u8>,
    /// The member the last polled event is of.
    last_event: Option<u8>,
    max_skew: Duration,
    skew: SyncSkew,
}

impl<M: Members> BusSet<M> {
    /// `members` routed by `routes` (as many buses in both); a SYNC broadcast wider than
    /// `max_skew` is counted late.
    pub fn new(members: M, routes: Routes, max_skew: Duration) -> Result<BusSet<M>, RouteError> {
        if members.count() != routes.bus_count() {
            return Err(RouteError::BusCount {
                buses: members.count(),
            });
        }
        Ok(BusSet {
            members,
            routes,
            last_rx: None,
            last_event: None,
            max_skew,
            skew: SyncSkew::default(),
        })
    }

    /// The routes.
    pub fn routes(&self) -> &Routes {
        &self.routes
    }

    /// The buses.
    pub fn members(&self) -> &M {
        &self.members
    }

    /// How far apart the SYNCs went out so far.
    pub fn sync_skew(&self) -> SyncSkew {
        self.skew
    }

    /// Sends `frame` on every bus, even after one refused. `Ok` when at least one bus took
    /// it and the others refused only for a lost link (a bus-off or link-down member: its own
    /// event tells the caller, and the buses still up carry the SYNC on); otherwise the first
    /// error.
    fn broadcast(&mut self, frame: &Frame) -> Result<(), BusError> {
        let first = self.members.now();
        let (mut taken, mut lost, mut other) = (0, None, None);
        for bus in 0..self.routes.buses {
            match self.members.send_on(bus, frame) {
                Ok(()) => taken += 1,
                Err(e) if e.is_link_error() || matches!(e, BusError::BusOff) => {
                    lost.get_or_insert(e);
                }
                Err(e) => {
                    other.get_or_insert(e);
                }
            }
        }
        let result = match (other, lost) {
            (Some(e), _) => Err(e),
            (None, Some(e)) if taken == 0 => Err(e),
            _ => Ok(()),
        };
        if frame.id() == CanId::Standard(0x080) && self.routes.buses > 1 {
            let width = self.members.now().saturating_duration_since(first);
            self.skew.syncs += 1;
            self.skew.worst = self.skew.worst.max(width);
            if width > self.max_skew {
                self.skew.late += 1;
            }
        }
        result
    }
}

impl<M: Members> Bus for BusSet<M> {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        match self.routes.route(frame) {
            Some(bus) => self.members.send_on(bus, frame),
            None => self.broadcast(frame),
        }
    }

    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Received>, BusError> {
        Ok(self.members.recv_any(timeout)?.map(|(bus, r)| {
            self.last_rx = Some(bus);
            r
        }))
    }

    fn poll_event(&mut self) -> Option<BusEvent> {
        let (bus, ev) = self.members.poll_event()?;
        self.last_event = bus.filter(|_| self.routes.bus_count() > 1);
        Some(ev)
    }

    fn now(&self) -> Instant {
        self.members.now()
    }

    fn event_bus(&self) -> Option<u8> {
        self.last_event
    }

    fn member_iface(&self, bus: u8) -> IfaceName {
        match self.routes.bus_count() {
            1 => self.members.iface(),
            _ => self.members.iface_of(bus),
        }
    }

    fn member_of_iface(&self, iface: IfaceName) -> Option<u8> {
        match self.routes.bus_count() {
            1 => None,
            n => (0..n as u8).find(|&b| self.members.iface_of(b) == iface),
        }
    }

    fn stats(&self) -> BusStats {
        self.members.stats()
    }

    fn iface(&self) -> IfaceName {
        self.members.iface()
    }

    fn tx_bus(&self, frame: &Frame) -> Option<u8> {
        match self.routes.bus_count() {
            1 => None,
            _ => self.routes.route(frame),
        }
    }

    fn rx_bus(&self) -> Option<u8> {
        match self.routes.bus_count() {
            1 => None,
            _ => self.last_rx,
        }
    }

    fn send_on(&mut self, bus: Option<u8>, frame: &Frame) -> Result<(), BusError> {
        match bus {
            Some(b) if usize::from(b) < self.routes.bus_count() => self.members.send_on(b, frame),
            _ => self.send(frame),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::VirtualClock;
    use crate::memory::MemoryBus;

    fn routes() -> Routes {
        let mut r = Routes::new(2).unwrap();
        for (node, bus) in [(1, 0), (2, 0), (3, 1), (4, 1), (10, 1)] {
            r.assign(node, bus).unwrap();
        }
        r
    }

    fn f(id: u16, data: &[u8]) -> Frame {
        Frame::new(CanId::std(id), data).unwrap()
    }

    #[test]
    fn frames_go_to_the_bus_of_their_node_and_broadcasts_to_every_bus() {
        let r = routes();
        assert_eq!(r.route(&f(0x201, &[0; 6])), Some(0));
        assert_eq!(r.route(&f(0x604, &[0; 8])), Some(1));
        assert_eq!(r.route(&f(0x18A, &[0; 8])), Some(1));
        assert_eq!(r.route(&f(0x080, &[])), None, "SYNC");
        assert_eq!(r.route(&f(0x000, &[0x81, 0])), None, "NMT to all");
        assert_eq!(r.route(&f(0x000, &[0x01, 3])), Some(1), "NMT to node 3");
        assert_eq!(r.route(&f(0x77F, &[5])), None, "the gateway's heartbeat");
        assert_eq!(r.route(&f(0x705, &[5])), None, "a node on no bus");
        let ext = Frame::new(CanId::Extended(0x201), &[]).unwrap();
        assert_eq!(r.route(&ext), None);
        assert_eq!(Routes::single().route(&f(0x080, &[])), Some(0));
        let mut r = routes();
        assert_eq!(r.assign(3, 0), Err(RouteError::Twice { node: 3, bus: 1 }));
        assert_eq!(
            r.assign(5, 2),
            Err(RouteError::Bus {
                node: 5,
                bus: 2,
                buses: 2
            })
        );
        assert!(Routes::new(0).is_err() && Routes::new(33).is_err());
    }

    #[test]
    fn a_set_over_two_segments_routes_sends_and_receives_in_send_order() {
        let clock = VirtualClock::default();
        let hub = MemoryBus::lockstep(clock.clone());
        let gw = hub.endpoint_on_segments(0b11, vec![crate::Filter::ALL], false);
        let mut set = BusSet::new(gw, routes(), Duration::from_micros(100)).unwrap();
        let mut a = hub.endpoint_on(0);
        let mut b = hub.endpoint_on(1);
        set.send(&f(0x080, &[])).unwrap();
        set.send(&f(0x201, &[1])).unwrap();
        set.send(&f(0x203, &[3])).unwrap();
        assert_eq!(set.tx_bus(&f(0x203, &[3])), Some(1));
        let ids = |e: &mut MemoryEndpoint| {
            let mut v = Vec::new();
            while let Some(r) = e.try_recv().unwrap() {
                v.push(r.frame.id().raw());
            }
            v
        };
        assert_eq!(ids(&mut a), vec![0x080, 0x201]);
        assert_eq!(ids(&mut b), vec![0x080, 0x203]);
        assert_eq!(set.sync_skew().syncs, 1);
        assert_eq!(set.sync_skew().late, 0);
        // Received from both, in the order sent across the buses, each with its bus.
        b.send(&f(0x183, &[])).unwrap();
        a.send(&f(0x181, &[])).unwrap();
        b.send(&f(0x18A, &[])).unwrap();
        let mut got = Vec::new();
        while let Some(r) = set.try_recv().unwrap() {
            got.push((r.frame.id().raw(), set.rx_bus()));
        }
        assert_eq!(
            got,
            vec![(0x183, Some(1)), (0x181, Some(0)), (0x18A, Some(1))]
        );
        // send_on puts a frame on the bus asked, whatever its route.
        set.send_on(Some(1), &f(0x201, &[9])).unwrap();
        assert_eq!(ids(&mut b), vec![0x201]);
        assert!(ids(&mut a).is_empty());
    }

    #[test]
    fn an_event_of_one_segment_is_of_that_member_and_names_it() {
        let clock = VirtualClock::default();
        let hub = MemoryBus::lockstep(clock.clone());
        let gw = hub.endpoint_on_segments(0b11, vec![crate::Filter::ALL], false);
        let mut set = BusSet::new(gw, routes(), Duration::from_micros(100)).unwrap();
        let off = BusEvent::new(clock.now(), crate::BusEventKind::LinkDown);
        hub.inject_event_on(1, off);
        hub.inject_event(off);
        assert_eq!(set.poll_event(), Some(off));
        assert_eq!(set.event_bus(), Some(1));
        assert_eq!(set.member_iface(1).as_str(), "memory1");
        let one = IfaceName::new("memory1").unwrap();
        assert_eq!(set.member_of_iface(one), Some(1));
        assert_eq!(set.member_of_iface(IfaceName::MEMORY), None);
        // An event of the whole hub is of no one member.
        assert_eq!(set.poll_event(), Some(off));
        assert_eq!(set.event_bus(), None);
        assert_eq!(set.poll_event(), None);
        // An endpoint not on segment 1 does not get its event; a single bus names itself.
        let mut zero = hub.endpoint_on(0);
        hub.inject_event_on(1, off);
        assert_eq!(Bus::poll_event(&mut zero), None);
        assert_eq!(zero.member_iface(1), IfaceName::MEMORY);
        assert_eq!(zero.event_bus(), None);
    }

    #[test]
    fn a_sync_broadcast_wider_than_the_limit_is_counted_late() {
        let clock = VirtualClock::default();
        let hub = MemoryBus::lockstep(clock.clone())
            .with_advance(crate::memory::Advance::Fixed(Duration::from_micros(60)));
        let gw = hub.endpoint_on_segments(0b11, vec![crate::Filter::ALL], false);
        let mut set = BusSet::new(gw, routes(), Duration::from_micros(100)).unwrap();
        set.send(&f(0x080, &[])).unwrap();
        assert_eq!(set.sync_skew().worst, Duration::from_micros(120));
        assert_eq!(set.sync_skew().late, 1);
        let one = hub.endpoint_on_segments(0b1, vec![crate::Filter::ALL], false);
        assert!(BusSet::new(one, routes(), Duration::ZERO).is_err());
    }
}
