//! `/cycle`: the timing of one control cycle (`hilgate.Cycle`).

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::{Payload, boolean, integer, t_us};

/// The `/cycle` message: the timing of one control cycle, as the shell measured it.
///
/// Not the gateway's own per-cycle record (`gateway::CycleRecord`, the inputs and outputs of
/// the control law); the run sink derives this from it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct CycleTiming {
    /// Time of the cycle's SYNC (us, run time base).
    pub t_us: u64,
    /// Cycle number, from 0.
    pub cycle: u64,
    /// Actual wake-up minus scheduled wake-up (ns); negative if early. 0 in lockstep runs.
    pub wake_latency_ns: i64,
    /// Wake-up to commands ready: read, observe, control, distribute (ns).
    pub compute_ns: u64,
    /// SYNC written to the socket to the last RPDO written (ns).
    pub sync_to_tx_ns: u64,
    /// The cycle missed its deadline.
    pub overrun: bool,
    /// Records the real-time queue has dropped since the start (it was full), cumulative.
    /// [`crate::LogProducer::push`] fills this in: whatever the caller put here is replaced.
    pub queue_dropped: u64,
}

impl Payload for CycleTiming {
    const SCHEMA_NAME: &'static str = "hilgate.Cycle";
    const TITLE: &'static str = "Timing of one control cycle";

    fn properties() -> Value {
        json!({
            "t_us": t_us(),
            "cycle": integer("cycle number, from 0", 0, u64::MAX),
            "wake_latency_ns": integer(
                "actual minus scheduled wake-up [ns], negative if early",
                i64::MIN,
                i64::MAX as u64,
            ),
            "compute_ns": integer("wake-up to commands ready [ns]", 0, u64::MAX),
            "sync_to_tx_ns": integer("SYNC sent to last RPDO sent [ns]", 0, u64::MAX),
            "overrun": boolean("the cycle missed its deadline"),
            "queue_dropped": integer(
                "records dropped by the full real-time log queue since the start, cumulative",
                0,
                u64::MAX,
            ),
        })
    }

    fn required() -> &'static [&'static str] {
        &[
            "t_us",
            "cycle",
            "wake_latency_ns",
            "compute_ns",
            "sync_to_tx_ns",
            "overrun",
            "queue_dropped",
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serialises_and_matches_its_schema() {
        let r = CycleTiming {
            t_us: 2000,
            cycle: 1,
            wake_latency_ns: -1500,
            compute_ns: 40_000,
            sync_to_tx_ns: 90_000,
            overrun: false,
            queue_dropped: 0,
        };
        assert_eq!(serde_json::to_value(r).unwrap()["wake_latency_ns"], -1500);
        crate::record::test_util::assert_matches_schema(&r);
        let json = serde_json::to_vec(&r).unwrap();
        assert_eq!(serde_json::from_slice::<CycleTiming>(&json).unwrap(), r);
    }
}
