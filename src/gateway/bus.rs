//! Bus states and link faults: what the gateway does with a [`BusEvent`] of its bus.
//!
//! - **Bus-off** or **link down**: the bus is lost. Every drive on it becomes unreachable
//!   (`DriveIo::reachable`) and is sent nothing more; it is left to its heartbeat consumer
//!   (the drives quick-stop when the master's heartbeat stops: 0x1016 with the
//!   abort-connection reaction 0x6007). With one bus that is every drive, so no quick stop
//!   can be sent. The drives still reachable (on the other `[[canopen.bus]]`) are
//!   quick-stopped at once over their bus. A warning says which were reached and which were
//!   not, and the run ends with [`GatewayFault::BusLost`] naming the interface and the
//!   state; with nothing left to wait for it ends at once. Before the cycle runs (boot,
//!   configuration, NMT start) nothing is enabled: the start-up is abandoned with the same
//!   fault.
//! - **Error-warning, error-passive, error-active again**: a warning; the run goes on.
//! - **Overflow**: a warning (frames were lost; the missed-TPDO limit judges the damage).
//! - **Bus errors** (protocol, lost arbitration, TX timeout, transceiver): counted; a warning
//!   at most once a second with the count since the last one, so a flood cannot fill the
//!   event queue. Nothing allocates.
//! - **Restarted, link up**: a warning that the run is not resumed. Motion never resumes by
//!   itself: the run has ended (or is ending) with the fault.
//!
//! Which drives a lost bus takes with it is `is_on`: the drives configured on the bus the event
//! is of (`bus`, the index the shell's bus set gives, [`canbus::Bus::event_bus`]), or every
//! drive for an event of no one bus (one bus, or a shell that cannot tell).

use canbus::{BusEvent, BusEventKind, BusState, ErrorCounters, IfaceName, addressed_node};
use canopen::cia402::ShutdownKind;
use canopen::{Duration, Instant};

use super::fault::{BusLoss, ChainSet, GatewayFault};
use super::{CycleLaw, Gateway, Outcome, Phase, Warning};

/// At most one bus-error warning per this interval.
const BUS_ERROR_WARNING_INTERVAL: Duration = Duration::from_secs(1);

/// Plain bus errors since the last warning about them.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct BusErrorWindow {
    /// When the next warning may go out (`None`: at once).
    next_warning: Option<Instant>,
    pending: u64,
    classes: u32,
    counters: Option<ErrorCounters>,
}

impl<L: CycleLaw> Gateway<L> {
    /// The reaction to one bus event (see the module docs).
    pub(super) fn on_bus_event(
        &mut self,
        now: Instant,
        iface: IfaceName,
        bus: Option<u8>,
        event: &BusEvent,
    ) {
        self.stats.bus_events += 1;
        if self.phase == Phase::Done {
            return;
        }
        match event.kind {
            BusEventKind::State(BusState::BusOff) => {
                self.lose_bus(now, iface, bus, BusLoss::BusOff)
            }
            BusEventKind::LinkDown => self.lose_bus(now, iface, bus, BusLoss::LinkDown),
            BusEventKind::State(state) => self.warn(
                now,
                Warning::BusState {
                    iface,
                    state,
                    counters: event.counters,
                },
            ),
            BusEventKind::Overflow { rx, tx } => {
                self.warn(now, Warning::BusOverflow { iface, rx, tx })
            }
            BusEventKind::BusError { classes } => {
                self.stats.bus_errors += 1;
                let w = &mut self.bus_errors;
                w.pending += 1;
                w.classes |= classes;
                w.counters = event.counters.or(w.counters);
                if w.next_warning.is_none_or(|t| now >= t) {
                    let warning = Warning::BusErrors {
                        iface,
                        count: w.pending,
                        classes: w.classes,
                        counters: w.counters,
                    };
                    *w = BusErrorWindow {
                        next_warning: Some(now + BUS_ERROR_WARNING_INTERVAL),
                        ..BusErrorWindow::default()
                    };
                    self.warn(now, warning);
                }
            }
            BusEventKind::Restarted => self.warn(now, Warning::BusRecovered { iface, link: false }),
            BusEventKind::LinkUp => self.warn(now, Warning::BusRecovered { iface, link: true }),
            // A kind added to canbus later: not a reason to stop, but worth a line.
            _ => self.warn(
                now,
                Warning::BusErrors {
                    iface,
                    count: 1,
                    classes: event.error_frame.map_or(0, |f| f.class()),
                    counters: event.counters,
                },
            ),
        }
    }

    /// Whether drive `d` is on the bus an event of `bus` is of: every drive for `None` (one
    /// bus, or an event of no one bus).
    fn is_on(d: &super::cycle::DriveIo, bus: Option<u8>) -> bool {
        bus.is_none_or(|b| d.bus == b)
    }

    /// Bus-off or link down of `bus` (`None`: of every bus): the drives on it unreachable,
    /// the rest quick-stopped, the run ends with the fault.
    fn lose_bus(&mut self, now: Instant, iface: IfaceName, bus: Option<u8>, loss: BusLoss) {
        let mut left = ChainSet::default();
        let mut nodes = 0u128;
        for d in self.drives.iter_mut().filter(|d| Self::is_on(d, bus)) {
            d.reachable = false;
            nodes |= 1 << d.node.get();
            if !d.lost {
                left.insert(d.chain);
            }
        }
        // What is queued for them already (this cycle's RPDOs) cannot reach them either. (The
        // gateway's own heartbeat has the master's node ID, no drive's.)
        for _ in 0..self.tx.len() {
            if let Some(f) = self.tx.pop_front()
                && addressed_node(&f).is_none_or(|n| nodes & (1 << n) == 0)
            {
                let _ = self.tx.push_back(f);
            }
        }
        let in_cycle = matches!(
            self.phase,
            Phase::Enable | Phase::Run | Phase::Ramp | Phase::SafeStop
        );
        let mut reached = ChainSet::default();
        if in_cycle {
            for d in self.drives.iter().filter(|d| !d.gone()) {
                reached.insert(d.chain);
            }
        }
        self.warn(
            now,
            Warning::BusLost {
                iface,
                loss,
                reached,
                left,
            },
        );
        let fault = GatewayFault::BusLost {
            iface,
            loss,
            reached,
            left,
        };
        if self.phase == Phase::SafeStop {
            // Already stopping (another fault first): keep it, stop waiting for these drives.
            if !matches!(self.outcome, Some(Outcome::Faulted(_))) {
                self.outcome = Some(Outcome::Faulted(fault.clone()));
            }
        } else if in_cycle {
            self.safe_stop(
                now,
                ShutdownKind::QuickStop,
                Outcome::Faulted(fault.clone()),
            );
        } else {
            self.fault(now, fault.clone());
        }
        // (Cloning a `BusLost` copies its fields: no allocation.)
        if self.phase == Phase::SafeStop && self.drives.iter().all(|d| d.gone()) {
            // Nothing reachable to wait for: the run ends now.
            let outcome = self.outcome.take().unwrap_or(Outcome::Faulted(fault));
            self.finish(now, outcome);
        }
    }
}
