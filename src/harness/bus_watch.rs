//! The bus's own events on their way to the gateway, one way for every shell: each traced on
//! `/gateway/calls` first (so a replay hands it over again), a lost link told once.

use canbus::{Bus, BusError, BusEvent, BusEventKind, IfaceName};

use super::lockstep::{Call, Observer};
use super::realtime::bus_call;
use crate::gateway::{CycleLaw, Gateway};

/// What a shell knows of its bus between passes.
#[derive(Debug, Default)]
pub(crate) struct BusWatch {
    /// The buses the gateway was told the link of is down (and not up again): bit `b` for
    /// member `b` of a set, [`WHOLE`] for the only bus or an event of every bus.
    link_down: u64,
}

/// The bit of [`BusWatch::link_down`] for the whole bus (a single bus, or every member).
const WHOLE: u64 = 1 << 32;

/// The bit of member `bus` (`None`: [`WHOLE`]).
fn bit(bus: Option<u8>) -> u64 {
    bus.map_or(WHOLE, |b| 1 << (b & 31))
}

/// The interface of member `bus` of `on` (`None`: the bus's own).
fn iface_of(on: &impl Bus, bus: Option<u8>) -> IfaceName {
    bus.map_or_else(|| on.iface(), |b| on.member_iface(b))
}

/// Why the sends of one pass were refused: the first lost link wins (and names its
/// interface, when the error names one).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) enum Refused {
    #[default]
    Nothing,
    /// Refused, but not for a lost link (a full TX queue, bus-off).
    Other,
    /// A lost link: `ENETDOWN`, `ENODEV`, or its reopening given up.
    Link(Option<IfaceName>),
}

impl Refused {
    /// Adds a refusal.
    pub(crate) fn add(&mut self, e: &BusError) {
        if e.is_link_error() {
            if !matches!(self, Refused::Link(_)) {
                *self = Refused::Link(e.iface());
            }
        } else if *self == Refused::Nothing {
            *self = Refused::Other;
        }
    }
}

impl BusWatch {
    /// After a pass of sends: a lost link to the gateway ([`link_lost`](Self::link_lost)),
    /// any other refusal's events drained. Whether there was an event to hand over (for a
    /// lost link: always).
    pub(crate) fn after_sends<L: CycleLaw, B: Bus>(
        &mut self,
        refused: Refused,
        gateway: &mut Gateway<L>,
        bus: &mut B,
        trace: &mut impl Observer,
    ) -> bool {
        match refused {
            Refused::Nothing => false,
            Refused::Other => self.drain(gateway, bus, trace),
            Refused::Link(lost) => {
                self.link_lost(gateway, bus, trace, lost);
                true
            }
        }
    }

    /// Hands every queued bus event to the gateway, each traced first with its interface and
    /// member bus ([`Bus::event_bus`]); whether there was one.
    pub(crate) fn drain<L: CycleLaw, B: Bus>(
        &mut self,
        gateway: &mut Gateway<L>,
        bus: &mut B,
        trace: &mut impl Observer,
    ) -> bool {
        let mut any = false;
        while let Some(ev) = bus.poll_event() {
            any = true;
            let member = bus.event_bus();
            match ev.kind {
                BusEventKind::LinkDown => self.link_down |= bit(member),
                BusEventKind::LinkUp => self.link_down &= !bit(member),
                _ => {}
            }
            let now = bus.now();
            let iface = iface_of(bus, member);
            trace.call(now, Call::Bus(bus_call(iface, member, &ev)));
            gateway.handle_bus_event(now, iface, member, &ev);
        }
        any
    }

    /// A link error (a refused send, a failed receive) naming `lost` (the interface the
    /// error names, if it names one): the queued events, and a `LinkDown` of that member of
    /// a set (of the whole bus if it is none) if the gateway was not told yet.
    pub(crate) fn link_lost<L: CycleLaw, B: Bus>(
        &mut self,
        gateway: &mut Gateway<L>,
        bus: &mut B,
        trace: &mut impl Observer,
        lost: Option<IfaceName>,
    ) {
        self.drain(gateway, bus, trace);
        let member = lost.and_then(|i| bus.member_of_iface(i));
        if self.link_down & (bit(member) | WHOLE) == 0 {
            self.link_down |= bit(member);
            let now = bus.now();
            let ev = BusEvent::new(now, BusEventKind::LinkDown);
            let iface = iface_of(bus, member);
            trace.call(now, Call::Bus(bus_call(iface, member, &ev)));
            gateway.handle_bus_event(now, iface, member, &ev);
        }
    }

    /// A receive's error: a link error is the gateway's to react to (`Ok`, after
    /// [`link_lost`](Self::link_lost)), any other is the shell's (`Err`).
    pub(crate) fn on_recv_error<L: CycleLaw, B: Bus>(
        &mut self,
        e: BusError,
        gateway: &mut Gateway<L>,
        bus: &mut B,
        trace: &mut impl Observer,
    ) -> Result<(), BusError> {
        if e.is_link_error() {
            self.link_lost(gateway, bus, trace, e.iface());
            Ok(())
        } else {
            Err(e)
        }
    }
}
