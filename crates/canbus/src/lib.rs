//! CAN bus shells for the sans-IO CANopen core: SocketCAN, in-memory, fault injection, candump logs.
//!
//! Everything here moves the core's [`Frame`](canopen::Frame) with a stamp on the core's
//! [`Instant`](canopen::Instant) clock, behind one trait, [`Bus`]:
//!
//! | shell | for |
//! | --- | --- |
//! | [`SocketCanBus`] | the gateway's real-time thread on Linux SocketCAN (blocking, no allocation) |
//! | [`TokioCanBus`] | the tokio side (async methods) |
//! | [`MemoryBus`] / [`MemoryEndpoint`] | simulation: vcan-like broadcast between endpoints, lockstep on a [`VirtualClock`] or paced in threads on a [`MonotonicClock`] |
//! | [`FaultBus`] | seeded fault injection around any bus: drop, delay, duplicate, corrupt, reorder, bus-off windows |
//! | [`ReplayBus`] | plays a candump log back, optionally asserting the frames sent against it |
//! | [`Recorder`] | tees the frames of any bus into a candump log |
//! | [`BusSet`] | several buses as one: each frame to its node's bus, broadcasts to all ([`Routes`]); over a [`MemoryEndpoint`] on several segments or a [`SocketCanSet`] |
//!
//! Kernel-style acceptance [`Filter`]s are shared by the SocketCAN and in-memory shells; bus
//! state (error passive, bus-off, restarted, link down/up) comes out as [`BusEvent`]s from
//! [`Bus::poll_event`]. The [`candump`] module reads and writes `candump -L` logs.

pub mod bus;
pub mod busset;
pub mod candump;
pub mod clock;
pub mod event;
pub mod fault;
pub mod filter;
pub mod kernel;
pub mod memory;
pub mod record;
pub mod replay;

pub use bus::{Bus, BusError, BusStats, IfaceName, Received};
pub use busset::{BusSet, Members, RouteError, Routes, SocketCanSet, SyncSkew, addressed_node};
pub use clock::{Clock, MonotonicClock, VirtualClock};
pub use event::{BusEvent, BusEventKind, BusState, ErrorCounters, ErrorFrame};
pub use fault::{FaultBus, FaultConfig, FaultSpec, FaultStats};
pub use filter::Filter;
pub use kernel::{ReopenPolicy, SocketCanBus, SocketCanConfig, TokioCanBus, TxCapacity, TxRetry};
pub use memory::{Advance, MAX_SEGMENTS, MemoryBus, MemoryEndpoint};
pub use record::Recorder;
pub use replay::{ReplayBus, ReplayConfig};

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_send<T: Send>() {}
    fn assert_send_sync<T: Send + Sync>() {}

    #[test]
    fn shells_can_move_to_their_threads() {
        // The RT thread owns its SocketCAN bus; simulator threads own memory endpoints.
        assert_send::<SocketCanBus>();
        assert_send::<TokioCanBus>();
        assert_send::<MemoryEndpoint>();
        assert_send_sync::<MemoryBus>();
        assert_send::<FaultBus<MemoryEndpoint>>();
        assert_send::<ReplayBus>();
        assert_send::<Recorder<MemoryEndpoint, Vec<u8>>>();
        assert_send::<Box<dyn Bus + Send>>();
        let hub = MemoryBus::lockstep(VirtualClock::default());
        let mut boxed: Box<dyn Bus + Send> = Box::new(hub.endpoint());
        assert_eq!(boxed.try_recv().unwrap(), None);
    }
}
