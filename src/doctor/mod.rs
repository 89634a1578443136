//! `hilgate doctor`: is this machine and its CAN interfaces ready for the gateway?
//!
//! Facts are gathered once each (an interface: [`iface::gather`]; the host:
//! [`machine::gather`]), and every check is a pure function of them, so the tests feed
//! a CAN card's answers (`tests/fixtures/doctor/`: composed in iproute2's layout, not captured
//! from a card). Each check is pass, warn, fail
//! or skip with what was found and the exact command that fixes it ([`report`]); `--probe`
//! adds the configured nodes and their identity ([`probe`]). docs/deploy.md walks through
//! a bring-up with it.

pub mod iface;
pub mod machine;
pub mod probe;
pub mod report;

pub use iface::{BusSpec, InterfaceFacts, LinkFacts, TxTimestamps};
pub use machine::MachineFacts;
pub use report::{Check, Report, Status};

/// The checks of every bus (`facts` in the order of `specs`) and of the machine.
#[must_use]
pub fn checks(
    specs: &[BusSpec],
    facts: &[InterfaceFacts],
    machine: &MachineFacts,
    rt: &hilgate_config::RealtimeConfig,
    allow_vcan: bool,
) -> Report {
    let mut checks = Vec::new();
    for (spec, f) in specs.iter().zip(facts) {
        checks.extend(iface::check(spec, f, allow_vcan));
    }
    checks.extend(machine::check(rt, machine));
    Report { checks }
}
