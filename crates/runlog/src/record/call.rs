//! `/gateway/calls`: the gateway's inputs other than frames (`hilgate.GatewayCall`).
//!
//! Together with the received frames on `/can/frames`, these are every call a shell made on
//! the sans-IO gateway, with the exact `now` it passed: `hilgate replay` makes the same calls
//! in the same order and checks that the gateway sends the same frames.

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::{Payload, integer, one_of, t_us};

/// A call on the gateway other than a received frame: the harnesses trace it
/// ([`crate::TraceItem::Call`]), the log carries it on `/gateway/calls` (`"timeout"`,
/// `"stop"`, or `{"bus": {...}}`), replay makes it again.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Call {
    /// `Gateway::handle_timeout(now)`.
    Timeout,
    /// `Gateway::request_stop(now)` (SIGINT/SIGTERM).
    Stop,
    /// `Gateway::handle_bus_event(now, iface, bus, event)`: a bus-state event of the bus.
    Bus(BusCall),
}

/// A bus-state event as the gateway got it: the interface and what the bus reported, enough
/// to rebuild the event (`canbus::BusEvent`) on replay.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct BusCall {
    /// The interface (`vcan0`, `can0`; `memory` for the in-memory bus).
    pub iface: IfaceLabel,
    /// With several `[[canopen.bus]]`: the bus the event is of (its index there); absent: the
    /// only bus, or the event could not be put on one (then it is taken as of every bus).
    /// Written only when set, so one-bus logs are unchanged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bus: Option<u8>,
    /// What happened.
    pub event: BusCallEvent,
}

/// What a [`BusCall`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BusCallEvent {
    /// A SocketCAN error frame (or the one equivalent to a simulated state change): its
    /// `CAN_ERR_*` class bits and data bytes (`linux/can/error.h`).
    ErrorFrame { class: u32, data: [u8; 8] },
    /// The interface was lost (`ENETDOWN`, `ENODEV`).
    LinkDown,
    /// The interface is back.
    LinkUp,
}

/// An interface name of at most 15 bytes, inline (no heap; JSON: a string).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct IfaceLabel {
    len: u8,
    buf: [u8; 15],
}

impl IfaceLabel {
    /// `name` cut to 15 bytes at a character boundary.
    pub fn new(name: &str) -> Self {
        let mut n = name.len().min(15);
        while !name.is_char_boundary(n) {
            n -= 1;
        }
        let mut buf = [0u8; 15];
        buf[..n].copy_from_slice(&name.as_bytes()[..n]);
        IfaceLabel { len: n as u8, buf }
    }

    pub fn as_str(&self) -> &str {
        // Whole characters only are copied in.
        core::str::from_utf8(&self.buf[..usize::from(self.len)]).unwrap_or("")
    }
}

impl core::fmt::Debug for IfaceLabel {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        core::fmt::Debug::fmt(self.as_str(), f)
    }
}

impl Serialize for IfaceLabel {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for IfaceLabel {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        Ok(IfaceLabel::new(&s))
    }
}

/// One call on the gateway, in the order the shell made it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct CallRecord {
    /// The `now` passed to the call (us, run time base).
    pub t_us: u64,
    /// Which call.
    pub call: Call,
    /// `/can/frames` records (both directions) logged before this call: where the call falls
    /// among the frames, whatever order a reader gives the two topics.
    pub frames_before: u64,
}

impl Payload for CallRecord {
    const SCHEMA_NAME: &'static str = "hilgate.GatewayCall";
    const TITLE: &'static str =
        "A call on the gateway other than a received frame: handle_timeout or request_stop";

    fn properties() -> Value {
        json!({
            "t_us": t_us(),
            "call": {
                "description": "timeout: handle_timeout(now); stop: request_stop(now); \
                    {\"bus\": {iface, bus, event}}: handle_bus_event(now, iface, bus, event), \
                    bus the index of the [[canopen.bus]] the event is of (absent: the only bus, \
                    or every bus), event one of {\"error_frame\": {class, data}}, \
                    \"link_down\", \"link_up\"",
                "oneOf": [
                    one_of("a call without arguments", &["timeout", "stop"]),
                    {
                        "type": "object",
                        "properties": { "bus": {
                            "type": "object",
                            "properties": {
                                "iface": { "type": "string", "maxLength": 15 },
                                "bus": integer(
                                    "the index of the [[canopen.bus]] the event is of",
                                    0,
                                    31,
                                ),
                                "event": {},
                            },
                            "required": ["iface", "event"],
                        } },
                        "required": ["bus"],
                    },
                ],
            },
            "frames_before": integer(
                "/can/frames records (both directions) logged before this call",
                0,
                u64::MAX,
            ),
        })
    }

    fn required() -> &'static [&'static str] {
        &["t_us", "call", "frames_before"]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serialises_and_matches_its_schema() {
        let r = CallRecord {
            t_us: 4000,
            call: Call::Timeout,
            frames_before: 17,
        };
        assert_eq!(
            serde_json::to_string(&r).unwrap(),
            r#"{"t_us":4000,"call":"timeout","frames_before":17}"#
        );
        crate::record::test_util::assert_matches_schema(&r);
    }

    #[test]
    fn a_bus_call_serialises_and_reads_back() {
        let r = CallRecord {
            t_us: 5,
            call: Call::Bus(BusCall {
                iface: IfaceLabel::new("vcan0"),
                bus: None,
                event: BusCallEvent::ErrorFrame {
                    class: 0x40,
                    data: [0; 8],
                },
            }),
            frames_before: 3,
        };
        let json = serde_json::to_string(&r).unwrap();
        assert_eq!(
            json,
            r#"{"t_us":5,"call":{"bus":{"iface":"vcan0","event":{"error_frame":{"class":64,"data":[0,0,0,0,0,0,0,0]}}}},"frames_before":3}"#
        );
        crate::record::test_util::assert_matches_schema(&r);
        assert_eq!(serde_json::from_str::<CallRecord>(&json).unwrap(), r);
        let down = CallRecord {
            call: Call::Bus(BusCall {
                iface: IfaceLabel::new("can1"),
                bus: Some(1),
                event: BusCallEvent::LinkDown,
            }),
            ..r
        };
        let json = serde_json::to_string(&down).unwrap();
        assert!(
            json.contains(r#"{"iface":"can1","bus":1,"event":"link_down"}"#),
            "{json}"
        );
        crate::record::test_util::assert_matches_schema(&down);
        assert_eq!(serde_json::from_str::<CallRecord>(&json).unwrap(), down);
    }

    #[test]
    fn reads_back_what_it_wrote() {
        for call in [Call::Timeout, Call::Stop] {
            let r = CallRecord {
                t_us: 123_456,
                call,
                frames_before: 9,
            };
            let json = serde_json::to_vec(&r).unwrap();
            assert_eq!(serde_json::from_slice::<CallRecord>(&json).unwrap(), r);
        }
    }

    #[test]
    fn an_unknown_call_does_not_read() {
        let e =
            serde_json::from_str::<CallRecord>(r#"{"t_us":1,"call":"reset","frames_before":0}"#)
                .unwrap_err();
        assert!(e.to_string().contains("unknown variant `reset`"), "{e}");
    }
}
