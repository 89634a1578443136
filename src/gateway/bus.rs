//! Bus states and link faults: what the gateway does with a [`BusEvent`] of its bus.
//!
//! - **Bus-off** or **link down**: the bus is lost. Every drive on it becomes unreachable
//!   (`DriveIo::reachable`); with one bus that is every drive, so no quick stop can be sent
//!   and all are left to their heartbeat consumers (the drives quick-stop when the master's
//!   heartbeat stops: 0x1016 with the abort-connection reaction 0x6007). The drives still
//!   reachable (on another bus, once the shell routes several) are quick-stopped. A warning
//!   says which were reached and which were not, and the run ends with
//!   [`GatewayFault::BusLost`] naming the interface and the state; with nothing left to wait
//!   for it ends at once. Before the cycle runs (boot, configuration, NMT start) nothing is
//!   enabled: the start-up is abandoned with the same fault.
//! - **Error-warning, error-passive, error-active again**: a warning; the run goes on.
//! - **Overflow**: a warning (frames were lost; the missed-TPDO limit judges the damage).
//! - **Bus errors** (protocol, lost arbitration, TX timeout, transceiver): counted; a warning
//!   at most once a second with the count since the last one, so a flood cannot fill the
//!   event queue. Nothing allocates.
//! - **Restarted, link up**: a warning that the run is not resumed. Motion never resumes by
//!   itself: the run has ended (or is ending) with the fault.
//!
//! Which drives a lost bus takes with it is `drives_on`: today every drive, since the gateway
//! knows one bus. With several buses the shell routes each drive to its bus, and `drives_on`
//! narrows to the drives configured on `iface` (the seam for issue 11 item 9).

use canbus::{BusEvent, BusEventKind, BusState, ErrorCounters, IfaceName};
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
    pub(super) fn on_bus_event(&mut self, now: Instant, iface: IfaceName, event: &BusEvent) {
        self.stats.bus_events += 1;
        if self.phase == Phase::Done {
            return;
        }
        match event.kind {
            BusEventKind::State(BusState::BusOff) => self.lose_bus(now, iface, BusLoss::BusOff),
            BusEventKind::LinkDown => self.lose_bus(now, iface, BusLoss::LinkDown),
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

    /// The drives the bus on `iface` carries (indices into `drives`): every drive while the
    /// gateway knows one bus (the seam for several, see the module docs).
    fn drives_on(&self, _iface: IfaceName) -> impl Iterator<Item = usize> + use<L> {
        0..self.drives.len()
    }

    /// Bus-off or link down: the drives on it unreachable, the rest quick-stopped, the run
    /// ends with the fault.
    fn lose_bus(&mut self, now: Instant, iface: IfaceName, loss: BusLoss) {
        let mut left = ChainSet::default();
        for i in self.drives_on(iface) {
            let d = &mut self.drives[i];
            d.reachable = false;
            if !d.lost {
                left.insert(d.chain);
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
