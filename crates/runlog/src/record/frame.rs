//! `/can/frames`: every CAN frame, both directions (`hilgate.CanFrame`).

use serde::ser::{Serialize, SerializeStruct, Serializer};
use serde_json::{Value, json};

use super::{Payload, boolean, integer, one_of, t_us};

/// Which way a frame went, seen from the gateway.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Received from the bus.
    Rx,
    /// Sent to the bus (handed to the socket).
    Tx,
}

/// A classical CAN frame (`/can/frames`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FrameRecord {
    /// Time the frame was received, or handed to the socket (us, run time base).
    pub t_us: u64,
    /// Received or sent.
    pub dir: Direction,
    /// The identifier without flags: 11 bits (standard) or 29 bits (extended).
    pub id: u32,
    /// 29-bit extended identifier.
    pub extended: bool,
    /// Remote transmission request (no data; `len` is the requested length).
    pub rtr: bool,
    /// Data length code, 0..=8.
    pub len: u8,
    /// The payload, zero past `len`. JSON carries only the first `len` bytes (none for RTR).
    pub data: [u8; 8],
}

impl FrameRecord {
    /// The record of a protocol-core frame at `now`.
    pub fn from_frame(now: canopen::Instant, dir: Direction, frame: &canopen::Frame) -> Self {
        let id = frame.id();
        FrameRecord {
            t_us: now.as_micros(),
            dir,
            id: id.raw(),
            extended: id.is_extended(),
            rtr: frame.is_remote(),
            len: frame.dlc(),
            data: frame.padded(),
        }
    }

    /// The data bytes as JSON carries them: `len` bytes (at most 8), none for RTR.
    pub fn payload(&self) -> &[u8] {
        if self.rtr {
            &[]
        } else {
            &self.data[..usize::from(self.len.min(8))]
        }
    }
}

impl Serialize for FrameRecord {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut st = s.serialize_struct("FrameRecord", 7)?;
        st.serialize_field("t_us", &self.t_us)?;
        st.serialize_field("dir", &self.dir)?;
        st.serialize_field("id", &self.id)?;
        st.serialize_field("extended", &self.extended)?;
        st.serialize_field("rtr", &self.rtr)?;
        st.serialize_field("len", &self.len)?;
        st.serialize_field("data", self.payload())?;
        st.end()
    }
}

impl Payload for FrameRecord {
    const SCHEMA_NAME: &'static str = "hilgate.CanFrame";
    const TITLE: &'static str = "A classical CAN frame received (rx) or sent (tx) by the gateway";

    fn properties() -> Value {
        json!({
            "t_us": t_us(),
            "dir": one_of("rx: received from the bus; tx: handed to the socket", &["rx", "tx"]),
            "id": integer("identifier without flags (11 or 29 bits)", 0, 0x1FFF_FFFF),
            "extended": boolean("29-bit extended identifier"),
            "rtr": boolean("remote transmission request (no data)"),
            "len": integer("data length code (for RTR: requested length)", 0, 8),
            "data": {
                "type": "array",
                "items": { "type": "integer", "minimum": 0, "maximum": 255 },
                "maxItems": 8,
                "description": "data bytes, `len` of them (none for RTR)",
            },
        })
    }

    fn required() -> &'static [&'static str] {
        &["t_us", "dir", "id", "extended", "rtr", "len", "data"]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use canopen::{CanId, Frame, Instant};

    #[test]
    fn serialises_only_the_used_bytes_and_matches_its_schema() {
        let f = Frame::new(CanId::std(0x181), &[1, 2, 3]).unwrap();
        let r = FrameRecord::from_frame(Instant::from_micros(2000), Direction::Rx, &f);
        assert_eq!(
            serde_json::to_string(&r).unwrap(),
            r#"{"t_us":2000,"dir":"rx","id":385,"extended":false,"rtr":false,"len":3,"data":[1,2,3]}"#
        );
        crate::record::test_util::assert_matches_schema(&r);
        let rtr = FrameRecord::from_frame(
            Instant::ZERO,
            Direction::Tx,
            &Frame::remote(CanId::Extended(0x1234_5678), 4),
        );
        let v = serde_json::to_value(rtr).unwrap();
        assert_eq!(v["data"], json!([]));
        assert_eq!(v["len"], 4);
        assert_eq!(v["extended"], true);
    }
}
