//! `/can/frames`: every CAN frame, both directions (`hilgate.CanFrame`).

use canopen::{CanId, Direction, Frame};
use serde::Deserialize;
use serde::ser::{Serialize, SerializeStruct, Serializer};
use serde_json::{Value, json};

use super::{Payload, boolean, integer, one_of, t_us};
use crate::trace::{NotSent, TracedFrame};

/// The name of a direction in `hilgate.CanFrame` messages.
pub(crate) const fn direction_name(dir: Direction) -> &'static str {
    match dir {
        Direction::Rx => "rx",
        Direction::Tx => "tx",
    }
}

/// Why a `/can/frames` record is not a CAN frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum FrameRecordError {
    /// `data` holds more than 8 bytes.
    #[error("{len} data bytes: a classical CAN frame carries at most 8")]
    DataTooLong {
        /// Bytes in `data`.
        len: usize,
    },
    /// A data frame whose `len` is not the number of `data` bytes.
    #[error("len {len} with {data} data bytes: a data frame carries exactly `len` bytes")]
    LengthMismatch {
        /// The record's `len`.
        len: u8,
        /// Bytes in `data`.
        data: usize,
    },
    /// A remote frame asking for more than 8 bytes.
    #[error("a remote frame with len {len}: the data length code of classical CAN is 0..=8")]
    RemoteLength {
        /// The record's `len`.
        len: u8,
    },
    /// The identifier does not fit its format.
    #[error(
        "identifier 0x{id:X} does not fit a {} identifier (at most 0x{:X})",
        if *extended { "29-bit extended" } else { "11-bit standard" },
        if *extended { 0x1FFF_FFFF } else { 0x7FF }
    )]
    Identifier {
        /// The record's `id`.
        id: u32,
        /// The record's `extended`.
        extended: bool,
    },
}

/// A classical CAN frame (`/can/frames`).
///
/// Reading back, a record whose `data` does not match its `len` does not decode; one whose
/// identifier does not fit turns into no [`Frame`] ([`FrameRecordError`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize)]
#[serde(try_from = "FrameJson")]
pub struct FrameRecord {
    /// Time the frame was received, or handed to the socket (us, run time base).
    pub t_us: u64,
    /// Received or sent (`"rx"`, `"tx"`).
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
    /// The bus (index in `[[canopen.bus]]`) with several buses; absent: every bus of the run
    /// (the only one, or all for a frame the gateway sent to all). Written only when set, so
    /// one-bus logs are as before.
    pub bus: Option<u8>,
    /// A TX frame the bus refused: JSON `"sent": false` and `"errno"` (absent when the bus
    /// gave none). Both fields are absent for a frame that was sent (every log before them).
    pub not_sent: Option<NotSent>,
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
            not_sent: None,
            bus: None,
        }
    }

    /// This record on bus `bus` (`None`: every bus of the run).
    #[must_use]
    pub fn on_bus(mut self, bus: Option<u8>) -> Self {
        self.bus = bus;
        self
    }

    /// The record of a traced frame (a not-sent one included, with its bus).
    pub fn from_traced(f: &TracedFrame) -> Self {
        FrameRecord {
            not_sent: f.not_sent,
            bus: f.bus,
            ..FrameRecord::from_frame(f.at, f.dir, &f.frame)
        }
    }

    /// The frame this record logged, with its time and direction.
    pub fn traced(&self) -> Result<TracedFrame, FrameRecordError> {
        Ok(TracedFrame {
            at: canopen::Instant::from_micros(self.t_us),
            dir: self.dir,
            frame: Frame::try_from(self)?,
            bus: self.bus,
            not_sent: self.not_sent,
        })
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
        let mut st = s.serialize_struct("FrameRecord", 7 + usize::from(self.bus.is_some()))?;
        st.serialize_field("t_us", &self.t_us)?;
        st.serialize_field("dir", direction_name(self.dir))?;
        st.serialize_field("id", &self.id)?;
        st.serialize_field("extended", &self.extended)?;
        st.serialize_field("rtr", &self.rtr)?;
        st.serialize_field("len", &self.len)?;
        st.serialize_field("data", self.payload())?;
        if let Some(bus) = self.bus {
            st.serialize_field("bus", &bus)?;
        }
        if let Some(n) = self.not_sent {
            st.serialize_field("sent", &false)?;
            if let Some(errno) = n.errno {
                st.serialize_field("errno", &errno)?;
            }
        }
        st.end()
    }
}

/// A frame record back into the frame it logged.
impl TryFrom<&FrameRecord> for Frame {
    type Error = FrameRecordError;

    fn try_from(r: &FrameRecord) -> Result<Frame, FrameRecordError> {
        let bad_id = FrameRecordError::Identifier {
            id: r.id,
            extended: r.extended,
        };
        let id = if r.extended {
            CanId::extended(r.id)
        } else {
            u16::try_from(r.id).ok().and_then(CanId::standard)
        }
        .ok_or(bad_id)?;
        if r.rtr {
            if r.len > 8 {
                return Err(FrameRecordError::RemoteLength { len: r.len });
            }
            Ok(Frame::remote(id, r.len))
        } else {
            Frame::new(id, r.payload()).map_err(|_| FrameRecordError::DataTooLong {
                len: usize::from(r.len),
            })
        }
    }
}

impl TryFrom<FrameRecord> for Frame {
    type Error = FrameRecordError;

    fn try_from(r: FrameRecord) -> Result<Frame, FrameRecordError> {
        Frame::try_from(&r)
    }
}

/// `dir` as `hilgate.CanFrame` writes it.
#[derive(Deserialize)]
#[serde(rename_all = "lowercase")]
enum DirectionJson {
    Rx,
    Tx,
}

/// A `hilgate.CanFrame` message as JSON has it: `data` of any length, checked on the way to
/// a [`FrameRecord`].
#[derive(Deserialize)]
struct FrameJson {
    t_us: u64,
    dir: DirectionJson,
    id: u32,
    extended: bool,
    rtr: bool,
    len: u8,
    data: Vec<u8>,
    #[serde(default)]
    bus: Option<u8>,
    /// Absent: sent (every log before the field).
    #[serde(default)]
    sent: Option<bool>,
    #[serde(default)]
    errno: Option<i32>,
}

impl TryFrom<FrameJson> for FrameRecord {
    type Error = FrameRecordError;

    fn try_from(j: FrameJson) -> Result<FrameRecord, FrameRecordError> {
        if j.data.len() > 8 {
            return Err(FrameRecordError::DataTooLong { len: j.data.len() });
        }
        // A remote frame carries no data: what `data` says is not used (none is written).
        if !j.rtr && usize::from(j.len) != j.data.len() {
            return Err(FrameRecordError::LengthMismatch {
                len: j.len,
                data: j.data.len(),
            });
        }
        let mut data = [0u8; 8];
        if !j.rtr {
            data[..j.data.len()].copy_from_slice(&j.data);
        }
        Ok(FrameRecord {
            t_us: j.t_us,
            dir: match j.dir {
                DirectionJson::Rx => Direction::Rx,
                DirectionJson::Tx => Direction::Tx,
            },
            id: j.id,
            extended: j.extended,
            rtr: j.rtr,
            len: j.len,
            data,
            bus: j.bus,
            not_sent: (j.sent == Some(false)).then_some(NotSent { errno: j.errno }),
        })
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
            "bus": integer(
                "the bus, as its index in [[canopen.bus]]; absent: every bus of the run (the \
                 only one, or all of them for a frame sent to all)",
                0,
                31,
            ),
            "sent": boolean(
                "false: a tx frame the bus refused (not on the wire); absent: sent or received"
            ),
            "errno": integer(
                "with sent = false: the OS error of the refused send (105 ENOBUFS, 100 ENETDOWN)",
                0,
                4095,
            ),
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
        // With a bus (several [[canopen.bus]]), `bus` comes last, and reads back.
        let on = r.on_bus(Some(1));
        let text = serde_json::to_string(&on).unwrap();
        assert!(text.ends_with(r#""data":[1,2,3],"bus":1}"#), "{text}");
        crate::record::test_util::assert_matches_schema(&on);
        assert_eq!(serde_json::from_str::<FrameRecord>(&text).unwrap(), on);
        assert_eq!(on.traced().unwrap().bus, Some(1));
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

    #[test]
    fn a_frame_record_reads_back_as_the_same_frame() {
        let frames = [
            Frame::new(CanId::std(0x181), &[1, 2, 3]).unwrap(),
            Frame::new(CanId::std(0x7FF), &[]).unwrap(),
            Frame::new(CanId::Extended(0x1FFF_FFFF), &[0xFF; 8]).unwrap(),
            Frame::remote(CanId::std(0x701), 0),
            Frame::remote(CanId::Extended(0x1234_5678), 4),
        ];
        for (k, f) in frames.into_iter().enumerate() {
            let dir = if k % 2 == 0 {
                Direction::Rx
            } else {
                Direction::Tx
            };
            let r = FrameRecord::from_frame(Instant::from_micros(10 * k as u64), dir, &f);
            let back: FrameRecord =
                serde_json::from_slice(&serde_json::to_vec(&r).unwrap()).unwrap();
            assert_eq!(back, r, "{f}");
            assert_eq!(Frame::try_from(&back), Ok(f));
            let t = back.traced().unwrap();
            assert_eq!(
                (t.at, t.dir, t.frame),
                (Instant::from_micros(10 * k as u64), dir, f)
            );
            assert_eq!(FrameRecord::from_traced(&t), r);
        }
    }

    #[test]
    fn a_not_sent_frame_says_so_and_a_sent_one_is_written_as_before() {
        let f = Frame::new(CanId::std(0x201), &[1, 2]).unwrap();
        let mut r = FrameRecord::from_frame(Instant::from_micros(7), Direction::Tx, &f);
        let sent = serde_json::to_string(&r).unwrap();
        assert!(!sent.contains("sent") && !sent.contains("errno"), "{sent}");
        r.not_sent = Some(NotSent { errno: Some(105) });
        let json = serde_json::to_string(&r).unwrap();
        assert_eq!(
            json,
            r#"{"t_us":7,"dir":"tx","id":513,"extended":false,"rtr":false,"len":2,"data":[1,2],"sent":false,"errno":105}"#
        );
        crate::record::test_util::assert_matches_schema(&r);
        let back: FrameRecord = serde_json::from_str(&json).unwrap();
        assert_eq!(back, r);
        assert!(!back.traced().unwrap().on_wire());
        r.not_sent = Some(NotSent { errno: None });
        let back: FrameRecord = serde_json::from_slice(&serde_json::to_vec(&r).unwrap()).unwrap();
        assert_eq!(back.not_sent, Some(NotSent { errno: None }));
        // An old record (no field) and an explicit "sent": true read as sent.
        let old: FrameRecord = serde_json::from_str(&sent).unwrap();
        assert_eq!(old.not_sent, None);
        let explicit: FrameRecord = serde_json::from_str(
            r#"{"t_us":7,"dir":"tx","id":513,"extended":false,"rtr":false,"len":2,"data":[1,2],"sent":true}"#,
        )
        .unwrap();
        assert!(explicit.traced().unwrap().on_wire());
    }

    fn read(json: &str) -> Result<FrameRecord, serde_json::Error> {
        serde_json::from_str(json)
    }

    #[test]
    fn a_malformed_frame_record_gives_the_typed_error() {
        let e = read(
            r#"{"t_us":1,"dir":"rx","id":385,"extended":false,"rtr":false,"len":3,"data":[1,2]}"#,
        )
        .unwrap_err();
        let want = FrameRecordError::LengthMismatch { len: 3, data: 2 };
        assert!(e.to_string().starts_with(&want.to_string()), "{e}");
        let e = read(r#"{"t_us":1,"dir":"rx","id":385,"extended":false,"rtr":false,"len":9,"data":[1,2,3,4,5,6,7,8,9]}"#)
            .unwrap_err();
        assert!(e.to_string().contains("9 data bytes"), "{e}");
        let e = read(
            r#"{"t_us":1,"dir":"up","id":385,"extended":false,"rtr":false,"len":0,"data":[]}"#,
        )
        .unwrap_err();
        assert!(e.to_string().contains("unknown variant `up`"), "{e}");

        let r = read(
            r#"{"t_us":1,"dir":"tx","id":2048,"extended":false,"rtr":false,"len":0,"data":[]}"#,
        )
        .unwrap();
        assert_eq!(
            Frame::try_from(&r),
            Err(FrameRecordError::Identifier {
                id: 0x800,
                extended: false
            })
        );
        assert!(
            r.traced()
                .unwrap_err()
                .to_string()
                .contains("0x800 does not fit a 11-bit")
        );
        let r = read(
            r#"{"t_us":1,"dir":"tx","id":536870912,"extended":true,"rtr":false,"len":0,"data":[]}"#,
        )
        .unwrap();
        assert_eq!(
            Frame::try_from(r),
            Err(FrameRecordError::Identifier {
                id: 0x2000_0000,
                extended: true
            })
        );
        let r = read(
            r#"{"t_us":1,"dir":"tx","id":1793,"extended":false,"rtr":true,"len":12,"data":[]}"#,
        )
        .unwrap();
        assert_eq!(
            Frame::try_from(r),
            Err(FrameRecordError::RemoteLength { len: 12 })
        );
    }
}
