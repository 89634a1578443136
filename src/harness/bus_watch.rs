//! The bus's own events on their way to the gateway, one way for every shell: each traced on
//! `/gateway/calls` first (so a replay hands it over again), a lost link told once.

use canbus::{Bus, BusError, BusEvent, BusEventKind};

use super::lockstep::{Call, Observer};
use super::realtime::bus_call;
use crate::gateway::{CycleLaw, Gateway};

/// What a shell knows of its bus between passes.
#[derive(Debug, Default)]
pub(crate) struct BusWatch {
    /// The gateway was told the link is down (and not up again).
    link_down: bool,
}

impl BusWatch {
    /// Hands every queued bus event to the gateway, each traced first; whether there was one.
    pub(crate) fn drain<L: CycleLaw, B: Bus>(
        &mut self,
        gateway: &mut Gateway<L>,
        bus: &mut B,
        trace: &mut impl Observer,
    ) -> bool {
        let iface = bus.iface();
        let mut any = false;
        while let Some(ev) = bus.poll_event() {
            any = true;
            match ev.kind {
                BusEventKind::LinkDown => self.link_down = true,
                BusEventKind::LinkUp => self.link_down = false,
                _ => {}
            }
            let now = bus.now();
            trace.call(now, Call::Bus(bus_call(iface, &ev)));
            gateway.handle_bus_event(now, iface, &ev);
        }
        any
    }

    /// A link error (a refused send, a failed receive): the queued events, and a `LinkDown`
    /// if the gateway was not told yet.
    pub(crate) fn link_lost<L: CycleLaw, B: Bus>(
        &mut self,
        gateway: &mut Gateway<L>,
        bus: &mut B,
        trace: &mut impl Observer,
    ) {
        self.drain(gateway, bus, trace);
        if !self.link_down {
            self.link_down = true;
            let now = bus.now();
            let ev = BusEvent::new(now, BusEventKind::LinkDown);
            trace.call(now, Call::Bus(bus_call(bus.iface(), &ev)));
            gateway.handle_bus_event(now, bus.iface(), &ev);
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
            self.link_lost(gateway, bus, trace);
            Ok(())
        } else {
            Err(e)
        }
    }
}
