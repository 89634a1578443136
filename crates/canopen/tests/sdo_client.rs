//! The SDO client against frame sequences written from CiA 301 (7.2.4.3): each test plays the
//! server's frames and checks the client's requests byte for byte.

mod sdo_harness;

use canopen::sdo::{
    ClientConfig, ClientEvent, RequestError, RequestId, RequestOptions, SdoClient, SdoError,
};
use canopen::{AbortCode, CanId, Duration, Frame, Instant};
use sdo_harness::*;

const CAP: usize = 256;

struct Dut<const Q: usize = 4> {
    client: SdoClient<CAP, Q>,
    now: Instant,
}

impl<const Q: usize> Dut<Q> {
    fn new() -> Self {
        Self::with_config(ClientConfig::default())
    }

    fn with_config(config: ClientConfig) -> Self {
        Dut {
            client: SdoClient::new(node(), config),
            now: Instant::ZERO,
        }
    }

    /// Feed one server frame; return every frame the client sends in answer.
    fn recv(&mut self, bytes: [u8; 8]) -> Vec<[u8; 8]> {
        assert!(self.client.handle_frame(self.now, &tx(bytes)));
        self.drain()
    }

    fn drain(&mut self) -> Vec<[u8; 8]> {
        let mut out = Vec::new();
        while let Some(f) = self.client.poll_transmit() {
            assert_eq!(f.id(), CanId::std(0x605));
            out.push(f.data().try_into().unwrap());
        }
        out
    }

    fn events(&mut self) -> Vec<ClientEvent<CAP>> {
        std::iter::from_fn(|| self.client.poll_event()).collect()
    }

    fn timeout(&mut self, at: Instant) -> Vec<[u8; 8]> {
        self.now = at;
        self.client.handle_timeout(at);
        self.drain()
    }
}

fn uploaded(id: RequestId, index: u16, sub: u8, data: &[u8]) -> ClientEvent<CAP> {
    ClientEvent::Uploaded {
        id,
        index,
        sub,
        data: heapless::Vec::from_slice(data).unwrap(),
    }
}

fn failed(id: RequestId, error: SdoError) -> ClientEvent<CAP> {
    ClientEvent::Failed { id, error }
}

fn protocol(index: u16, sub: u8, code: AbortCode) -> SdoError {
    SdoError::Protocol {
        node: node(),
        index,
        sub,
        code,
    }
}

#[test]
fn expedited_upload() {
    let mut d = Dut::<4>::new();
    let id = d.client.upload(d.now, 0x6041, 0).unwrap();
    assert_eq!(d.drain(), vec![[0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0]]);
    assert_eq!(d.client.poll_timeout(), Some(ms(500)));
    assert!(
        d.recv([0x4B, 0x41, 0x60, 0x00, 0x37, 0x02, 0xEE, 0xEE])
            .is_empty()
    );
    assert_eq!(d.events(), vec![uploaded(id, 0x6041, 0, &[0x37, 0x02])]);
    assert!(d.client.is_idle());
    assert_eq!(d.client.poll_timeout(), None);
    // Size not indicated (e=1, s=0): all four bytes.
    let id = d.client.upload(d.now, 0x1017, 0).unwrap();
    d.drain();
    d.recv([0x42, 0x17, 0x10, 0x00, 0xE8, 0x03, 0, 0]);
    assert_eq!(
        d.events(),
        vec![uploaded(id, 0x1017, 0, &[0xE8, 0x03, 0, 0])]
    );
}

#[test]
fn expedited_download() {
    let mut d = Dut::<4>::new();
    let id = d.client.download(d.now, 0x6040, 0, &[0x0F, 0x00]).unwrap();
    assert_eq!(d.drain(), vec![[0x2B, 0x40, 0x60, 0x00, 0x0F, 0x00, 0, 0]]);
    assert!(d.recv([0x60, 0x40, 0x60, 0x00, 0, 0, 0, 0]).is_empty());
    assert_eq!(
        d.events(),
        vec![ClientEvent::Downloaded {
            id,
            index: 0x6040,
            sub: 0
        }]
    );
    // 4 bytes: 0x23; 1 byte: 0x2F; 3 bytes: 0x27.
    d.client.download(d.now, 0x1017, 0, &[1, 2, 3, 4]).unwrap();
    assert_eq!(d.drain(), vec![[0x23, 0x17, 0x10, 0x00, 1, 2, 3, 4]]);
    d.recv([0x60, 0x17, 0x10, 0x00, 0, 0, 0, 0]);
    d.client.download(d.now, 0x6060, 0, &[8]).unwrap();
    assert_eq!(d.drain(), vec![[0x2F, 0x60, 0x60, 0x00, 8, 0, 0, 0]]);
    d.recv([0x60, 0x60, 0x60, 0x00, 0, 0, 0, 0]);
    d.client.download(d.now, 0x2000, 1, &[1, 2, 3]).unwrap();
    assert_eq!(d.drain(), vec![[0x27, 0x00, 0x20, 0x01, 1, 2, 3, 0]]);
}

#[test]
fn segmented_upload() {
    let mut d = Dut::<4>::new();
    let value = pattern(10, 1);
    let id = d.client.upload(d.now, 0x1008, 0).unwrap();
    d.drain();
    // Segmented, size 10 -> upload segment request t=0 (0x60).
    assert_eq!(
        d.recv(mux(0x41, 0x1008, 0, 10u32.to_le_bytes())),
        vec![[0x60, 0, 0, 0, 0, 0, 0, 0]]
    );
    assert_eq!(
        d.recv(seg(false, &value[..7], false)),
        vec![[0x70, 0, 0, 0, 0, 0, 0, 0]]
    );
    assert!(d.recv(seg(true, &value[7..], true)).is_empty());
    assert_eq!(d.events(), vec![uploaded(id, 0x1008, 0, &value)]);
}

#[test]
fn segmented_download() {
    let mut d = Dut::<4>::new();
    let value = pattern(10, 2);
    let id = d.client.download(d.now, 0x2000, 1, &value).unwrap();
    assert_eq!(d.drain(), vec![mux(0x21, 0x2000, 1, 10u32.to_le_bytes())]);
    assert_eq!(
        d.recv(mux(0x60, 0x2000, 1, [0; 4])),
        vec![seg(false, &value[..7], false)]
    );
    assert_eq!(
        d.recv([0x20, 0, 0, 0, 0, 0, 0, 0]),
        vec![seg(true, &value[7..], true)]
    );
    assert!(d.recv([0x30, 0, 0, 0, 0, 0, 0, 0]).is_empty());
    assert_eq!(
        d.events(),
        vec![ClientEvent::Downloaded {
            id,
            index: 0x2000,
            sub: 1
        }]
    );
    // An empty value goes segmented: size 0, one empty last segment (0x0F).
    d.client.download(d.now, 0x2000, 1, &[]).unwrap();
    assert_eq!(d.drain(), vec![mux(0x21, 0x2000, 1, [0; 4])]);
    assert_eq!(
        d.recv(mux(0x60, 0x2000, 1, [0; 4])),
        vec![[0x0F, 0, 0, 0, 0, 0, 0, 0]]
    );
}

#[test]
fn block_download() {
    let mut d = Dut::<4>::new();
    let value = pattern(20, 3);
    let id = d
        .client
        .download_with(d.now, 0x2000, 1, &value, RequestOptions::block())
        .unwrap();
    // 0xC6: cc=1, s=1.
    assert_eq!(d.drain(), vec![mux(0xC6, 0x2000, 1, 20u32.to_le_bytes())]);
    assert_eq!(
        d.recv(mux(0xA4, 0x2000, 1, [127, 0, 0, 0])),
        vec![
            block_seg(1, false, &value[..7]),
            block_seg(2, false, &value[7..14]),
            block_seg(3, true, &value[14..])
        ]
    );
    let crc = ref_crc(&value).to_le_bytes();
    // n = 1 -> 0xC5.
    assert_eq!(
        d.recv([0xA2, 3, 127, 0, 0, 0, 0, 0]),
        vec![[0xC5, crc[0], crc[1], 0, 0, 0, 0, 0]]
    );
    assert!(d.recv([0xA1, 0, 0, 0, 0, 0, 0, 0]).is_empty());
    assert_eq!(
        d.events(),
        vec![ClientEvent::Downloaded {
            id,
            index: 0x2000,
            sub: 1
        }]
    );
}

#[test]
fn block_download_repeats_from_the_acknowledged_sequence() {
    let mut d = Dut::<4>::new();
    let value = pattern(20, 3);
    d.client
        .download_with(d.now, 0x2000, 1, &value, RequestOptions::block())
        .unwrap();
    d.drain();
    // Server without CRC (sc=0), block size 2.
    assert_eq!(
        d.recv(mux(0xA0, 0x2000, 1, [2, 0, 0, 0])),
        vec![
            block_seg(1, false, &value[..7]),
            block_seg(2, false, &value[7..14])
        ]
    );
    // Only segment 1 arrived: repeat segment 2 as seqno 1, then the last as seqno 2.
    assert_eq!(
        d.recv([0xA2, 1, 2, 0, 0, 0, 0, 0]),
        vec![
            block_seg(1, false, &value[7..14]),
            block_seg(2, true, &value[14..])
        ]
    );
    // No CRC negotiated: field 0.
    assert_eq!(
        d.recv([0xA2, 2, 2, 0, 0, 0, 0, 0]),
        vec![[0xC5, 0, 0, 0, 0, 0, 0, 0]]
    );
}

#[test]
fn block_upload() {
    let mut d = Dut::<4>::new();
    let value = pattern(20, 5);
    let id = d
        .client
        .upload_with(d.now, 0x1008, 0, RequestOptions::block())
        .unwrap();
    // 0xA4: cc=1, blksize 127, pst 0.
    assert_eq!(d.drain(), vec![[0xA4, 0x08, 0x10, 0x00, 127, 0, 0, 0]]);
    assert_eq!(
        d.recv(mux(0xC6, 0x1008, 0, 20u32.to_le_bytes())),
        vec![[0xA3, 0, 0, 0, 0, 0, 0, 0]]
    );
    assert!(d.recv(block_seg(1, false, &value[..7])).is_empty());
    assert!(d.recv(block_seg(2, false, &value[7..14])).is_empty());
    assert_eq!(
        d.recv(block_seg(3, true, &value[14..])),
        vec![[0xA2, 3, 127, 0, 0, 0, 0, 0]]
    );
    let crc = ref_crc(&value).to_le_bytes();
    assert_eq!(
        d.recv([0xC5, crc[0], crc[1], 0, 0, 0, 0, 0]),
        vec![[0xA1, 0, 0, 0, 0, 0, 0, 0]]
    );
    assert_eq!(d.events(), vec![uploaded(id, 0x1008, 0, &value)]);
}

#[test]
fn block_upload_acknowledges_the_last_segment_in_sequence() {
    let config = ClientConfig {
        block_size: 3,
        ..Default::default()
    };
    let mut d = Dut::<4>::with_config(config);
    let value = pattern(30, 5); // 5 segments, the last with 2 bytes
    let s = |k: usize| &value[k * 7..(k * 7 + 7).min(30)];
    d.client
        .upload_with(d.now, 0x1008, 0, RequestOptions::block())
        .unwrap();
    assert_eq!(d.drain(), vec![[0xA4, 0x08, 0x10, 0x00, 3, 0, 0, 0]]);
    // Server without CRC (sc=0), size 30.
    d.recv(mux(0xC2, 0x1008, 0, 30u32.to_le_bytes()));
    // Segment 2 lost: 3 ends the block, ackseq 1.
    d.recv(block_seg(1, false, s(0)));
    assert_eq!(
        d.recv(block_seg(3, false, s(2))),
        vec![[0xA2, 1, 3, 0, 0, 0, 0, 0]]
    );
    d.recv(block_seg(1, false, s(1)));
    d.recv(block_seg(2, false, s(2)));
    assert_eq!(
        d.recv(block_seg(3, false, s(3))),
        vec![[0xA2, 3, 3, 0, 0, 0, 0, 0]]
    );
    assert_eq!(
        d.recv(block_seg(1, true, s(4))),
        vec![[0xA2, 1, 3, 0, 0, 0, 0, 0]]
    );
    // n = 5; no CRC negotiated, so the field is not checked.
    assert_eq!(
        d.recv([0xC1 | (5 << 2), 0, 0, 0, 0, 0, 0, 0]),
        vec![[0xA1, 0, 0, 0, 0, 0, 0, 0]]
    );
    let events = d.events();
    assert!(matches!(&events[..], [ClientEvent::Uploaded { data, .. }] if data[..] == value[..]));
}

#[test]
fn block_upload_protocol_switch() {
    let config = ClientConfig {
        protocol_switch_threshold: 4,
        ..Default::default()
    };
    let mut d = Dut::<4>::with_config(config);
    let id = d
        .client
        .upload_with(d.now, 0x6041, 0, RequestOptions::block())
        .unwrap();
    assert_eq!(d.drain(), vec![[0xA4, 0x41, 0x60, 0x00, 127, 4, 0, 0]]);
    // The server answers with a plain expedited upload response.
    assert!(
        d.recv([0x4B, 0x41, 0x60, 0x00, 0x37, 0x02, 0, 0])
            .is_empty()
    );
    assert_eq!(d.events(), vec![uploaded(id, 0x6041, 0, &[0x37, 0x02])]);
}

#[test]
fn server_abort_fails_the_request() {
    let mut d = Dut::<4>::new();
    let id = d.client.upload(d.now, 0x1234, 0).unwrap();
    d.drain();
    // No abort is sent back.
    assert!(d.recv(abort(0x1234, 0, AbortCode::NoObject)).is_empty());
    assert_eq!(
        d.events(),
        vec![failed(
            id,
            SdoError::RemoteAbort {
                node: node(),
                index: 0x1234,
                sub: 0,
                code: AbortCode::NoObject
            }
        )]
    );
    // Mid-transfer, in a block upload sub-block.
    let id = d
        .client
        .upload_with(d.now, 0x1008, 0, RequestOptions::block())
        .unwrap();
    d.drain();
    d.recv(mux(0xC6, 0x1008, 0, 20u32.to_le_bytes()));
    d.recv(block_seg(1, false, &[0; 7]));
    d.recv(abort(0x1008, 0, AbortCode::General));
    assert_eq!(
        d.events(),
        vec![failed(
            id,
            SdoError::RemoteAbort {
                node: node(),
                index: 0x1008,
                sub: 0,
                code: AbortCode::General
            }
        )]
    );
    assert!(d.client.is_idle());
}

#[test]
fn toggle_error_aborts() {
    let mut d = Dut::<4>::new();
    let id = d.client.upload(d.now, 0x1008, 0).unwrap();
    d.drain();
    d.recv(mux(0x41, 0x1008, 0, 14u32.to_le_bytes()));
    // The first segment with t=1.
    assert_eq!(
        d.recv(seg(true, &[1; 7], false)),
        vec![abort(0x1008, 0, AbortCode::ToggleBit)]
    );
    assert_eq!(
        d.events(),
        vec![failed(id, protocol(0x1008, 0, AbortCode::ToggleBit))]
    );
    // Download: the second response repeats t=0.
    let id = d.client.download(d.now, 0x2000, 1, &[5; 20]).unwrap();
    d.drain();
    d.recv(mux(0x60, 0x2000, 1, [0; 4]));
    d.recv([0x20, 0, 0, 0, 0, 0, 0, 0]);
    assert_eq!(
        d.recv([0x20, 0, 0, 0, 0, 0, 0, 0]),
        vec![abort(0x2000, 1, AbortCode::ToggleBit)]
    );
    assert_eq!(
        d.events(),
        vec![failed(id, protocol(0x2000, 1, AbortCode::ToggleBit))]
    );
}

#[test]
fn wrong_and_unknown_commands_abort() {
    let mut d = Dut::<4>::new();
    let id = d.client.upload(d.now, 0x1008, 0).unwrap();
    d.drain();
    // A download response to an upload.
    assert_eq!(
        d.recv(mux(0x60, 0x1008, 0, [0; 4])),
        vec![abort(0x1008, 0, AbortCode::InvalidCommand)]
    );
    assert_eq!(
        d.events(),
        vec![failed(id, protocol(0x1008, 0, AbortCode::InvalidCommand))]
    );
    // scs = 7.
    let id = d.client.download(d.now, 0x2000, 1, &[1]).unwrap();
    d.drain();
    assert_eq!(
        d.recv(mux(0xE0, 0x2000, 1, [0; 4])),
        vec![abort(0x2000, 1, AbortCode::InvalidCommand)]
    );
    assert_eq!(
        d.events(),
        vec![failed(id, protocol(0x2000, 1, AbortCode::InvalidCommand))]
    );
    // Nothing running: frames are consumed and ignored.
    assert!(d.recv([0x60, 0, 0, 0, 0, 0, 0, 0]).is_empty());
    assert!(d.events().is_empty());
}

#[test]
fn block_crc_error_aborts() {
    let mut d = Dut::<4>::new();
    let value = pattern(10, 7);
    let id = d
        .client
        .upload_with(d.now, 0x1008, 0, RequestOptions::block())
        .unwrap();
    d.drain();
    d.recv(mux(0xC6, 0x1008, 0, 10u32.to_le_bytes()));
    d.recv(block_seg(1, false, &value[..7]));
    d.recv(block_seg(2, true, &value[7..]));
    let bad = (ref_crc(&value) ^ 0x8000).to_le_bytes();
    assert_eq!(
        d.recv([0xC1 | (4 << 2), bad[0], bad[1], 0, 0, 0, 0, 0]),
        vec![abort(0x1008, 0, AbortCode::CrcError)]
    );
    assert_eq!(
        d.events(),
        vec![failed(id, protocol(0x1008, 0, AbortCode::CrcError))]
    );
}

#[test]
fn block_sequence_and_size_errors_abort() {
    let mut d = Dut::<4>::new();
    // Block upload: sequence number 0.
    let id = d
        .client
        .upload_with(d.now, 0x1008, 0, RequestOptions::block())
        .unwrap();
    d.drain();
    d.recv(mux(0xC6, 0x1008, 0, 10u32.to_le_bytes()));
    assert_eq!(
        d.recv([0x00, 1, 2, 3, 4, 5, 6, 7]),
        vec![abort(0x1008, 0, AbortCode::InvalidSequence)]
    );
    assert_eq!(
        d.events(),
        vec![failed(id, protocol(0x1008, 0, AbortCode::InvalidSequence))]
    );
    // Block download: ackseq beyond what was sent.
    let id = d
        .client
        .download_with(d.now, 0x2000, 1, &[1; 10], RequestOptions::block())
        .unwrap();
    d.drain();
    assert_eq!(d.recv(mux(0xA4, 0x2000, 1, [127, 0, 0, 0])).len(), 2);
    assert_eq!(
        d.recv([0xA2, 3, 127, 0, 0, 0, 0, 0]),
        vec![abort(0x2000, 1, AbortCode::InvalidSequence)]
    );
    assert_eq!(
        d.events(),
        vec![failed(id, protocol(0x2000, 1, AbortCode::InvalidSequence))]
    );
    // Block download: block size 0 in the initiate response.
    let id = d
        .client
        .download_with(d.now, 0x2000, 1, &[1; 10], RequestOptions::block())
        .unwrap();
    d.drain();
    assert_eq!(
        d.recv(mux(0xA4, 0x2000, 1, [0, 0, 0, 0])),
        vec![abort(0x2000, 1, AbortCode::InvalidBlockSize)]
    );
    assert_eq!(
        d.events(),
        vec![failed(id, protocol(0x2000, 1, AbortCode::InvalidBlockSize))]
    );
}

#[test]
fn length_and_capacity_errors_abort() {
    let mut d = Dut::<4>::new();
    // More data than the indicated size.
    let id = d.client.upload(d.now, 0x1008, 0).unwrap();
    d.drain();
    d.recv(mux(0x41, 0x1008, 0, 10u32.to_le_bytes()));
    d.recv(seg(false, &[1; 7], false));
    assert_eq!(
        d.recv(seg(true, &[1; 7], true)),
        vec![abort(0x1008, 0, AbortCode::LengthTooHigh)]
    );
    assert_eq!(
        d.events(),
        vec![failed(id, protocol(0x1008, 0, AbortCode::LengthTooHigh))]
    );
    // A size above the client's buffer.
    let id = d.client.upload(d.now, 0x1008, 0).unwrap();
    d.drain();
    let big = (CAP as u32 + 1).to_le_bytes();
    assert_eq!(
        d.recv(mux(0x41, 0x1008, 0, big)),
        vec![abort(0x1008, 0, AbortCode::OutOfMemory)]
    );
    assert_eq!(
        d.events(),
        vec![failed(id, protocol(0x1008, 0, AbortCode::OutOfMemory))]
    );
    // A download that does not fit is refused at once.
    assert_eq!(
        d.client.download(d.now, 0x2000, 1, &[0; CAP + 1]),
        Err(RequestError::TooLarge {
            len: CAP + 1,
            capacity: CAP
        })
    );
}

#[test]
fn timeout_aborts_and_retries_then_fails() {
    let mut d = Dut::<4>::new();
    let id = d.client.upload(d.now, 0x1008, 0).unwrap();
    let initiate = [0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0];
    assert_eq!(d.drain(), vec![initiate]);
    assert!(d.timeout(ms(499)).is_empty());
    // Attempt 1 times out: abort 0x05040000, then the initiate again.
    assert_eq!(
        d.timeout(ms(500)),
        vec![abort(0x1008, 0, AbortCode::Timeout), initiate]
    );
    assert_eq!(d.client.poll_timeout(), Some(ms(1000)));
    assert_eq!(
        d.timeout(ms(1000)),
        vec![abort(0x1008, 0, AbortCode::Timeout), initiate]
    );
    assert!(d.events().is_empty());
    // Attempt 3 is the last (retries = 2).
    assert_eq!(
        d.timeout(ms(1500)),
        vec![abort(0x1008, 0, AbortCode::Timeout)]
    );
    assert_eq!(
        d.events(),
        vec![failed(
            id,
            SdoError::Timeout {
                node: node(),
                index: 0x1008,
                sub: 0,
                attempts: 3
            }
        )]
    );
    assert_eq!(d.client.poll_timeout(), None);
}

#[test]
fn retry_restarts_a_segmented_transfer_and_succeeds() {
    let mut d = Dut::<4>::new();
    let value = pattern(10, 8);
    let id = d.client.download(d.now, 0x2000, 1, &value).unwrap();
    let initiate = mux(0x21, 0x2000, 1, 10u32.to_le_bytes());
    d.drain();
    d.now = ms(100);
    d.recv(mux(0x60, 0x2000, 1, [0; 4]));
    // The segment's response is lost: timeout 500 ms after the segment.
    assert_eq!(d.client.poll_timeout(), Some(ms(600)));
    assert_eq!(
        d.timeout(ms(600)),
        vec![abort(0x2000, 1, AbortCode::Timeout), initiate]
    );
    // Attempt 2 from the start.
    assert_eq!(
        d.recv(mux(0x60, 0x2000, 1, [0; 4])),
        vec![seg(false, &value[..7], false)]
    );
    assert_eq!(
        d.recv([0x20, 0, 0, 0, 0, 0, 0, 0]),
        vec![seg(true, &value[7..], true)]
    );
    d.recv([0x30, 0, 0, 0, 0, 0, 0, 0]);
    assert_eq!(
        d.events(),
        vec![ClientEvent::Downloaded {
            id,
            index: 0x2000,
            sub: 1
        }]
    );
}

#[test]
fn server_timeout_abort_is_retried() {
    let mut d = Dut::<4>::new();
    let id = d.client.upload(d.now, 0x1008, 0).unwrap();
    d.drain();
    // The server gave up on an earlier transfer: retry without sending an abort.
    assert_eq!(
        d.recv(abort(0x1008, 0, AbortCode::Timeout)),
        vec![[0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0]]
    );
    d.recv([0x4F, 0x08, 0x10, 0x00, 9, 0, 0, 0]);
    assert_eq!(d.events(), vec![uploaded(id, 0x1008, 0, &[9])]);
}

#[test]
fn per_request_timeout_and_retries() {
    let mut d = Dut::<4>::new();
    let options = RequestOptions::new()
        .with_timeout(Duration::from_millis(50))
        .with_retries(0);
    let id = d.client.upload_with(d.now, 0x1008, 0, options).unwrap();
    d.drain();
    assert_eq!(d.client.poll_timeout(), Some(ms(50)));
    assert_eq!(
        d.timeout(ms(50)),
        vec![abort(0x1008, 0, AbortCode::Timeout)]
    );
    assert_eq!(
        d.events(),
        vec![failed(
            id,
            SdoError::Timeout {
                node: node(),
                index: 0x1008,
                sub: 0,
                attempts: 1
            }
        )]
    );
}

#[test]
fn requests_are_queued_one_transfer_at_a_time() {
    let mut d = Dut::<4>::new();
    let a = d.client.upload(d.now, 0x6041, 0).unwrap();
    let b = d.client.download(d.now, 0x6040, 0, &[0x06, 0]).unwrap();
    let c = d.client.upload(d.now, 0x6064, 0).unwrap();
    assert!(a != b && b != c);
    assert_eq!(d.client.outstanding(), 3);
    // Only the first goes out.
    assert_eq!(d.drain(), vec![[0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0]]);
    assert_eq!(d.client.active_request(), Some(a));
    // Its answer completes it and starts the second.
    assert_eq!(
        d.recv([0x4B, 0x41, 0x60, 0x00, 0x40, 0x02, 0, 0]),
        vec![[0x2B, 0x40, 0x60, 0x00, 0x06, 0, 0, 0]]
    );
    // A failure starts the next one too.
    assert_eq!(
        d.recv(abort(0x6040, 0, AbortCode::DeviceState)),
        vec![[0x40, 0x64, 0x60, 0x00, 0, 0, 0, 0]]
    );
    d.recv([0x43, 0x64, 0x60, 0x00, 0xD2, 0x04, 0, 0]);
    assert_eq!(
        d.events(),
        vec![
            uploaded(a, 0x6041, 0, &[0x40, 0x02]),
            failed(
                b,
                SdoError::RemoteAbort {
                    node: node(),
                    index: 0x6040,
                    sub: 0,
                    code: AbortCode::DeviceState
                }
            ),
            uploaded(c, 0x6064, 0, &[0xD2, 0x04, 0, 0]),
        ]
    );
    assert!(d.client.is_idle());
    assert_eq!(d.client.outstanding(), 0);
}

#[test]
fn a_timed_out_request_starts_the_next_one() {
    let mut d = Dut::<4>::new();
    let opts = RequestOptions::new().with_retries(0);
    let a = d.client.upload_with(d.now, 0x1000, 0, opts).unwrap();
    let _b = d.client.upload(d.now, 0x1001, 0).unwrap();
    d.drain();
    assert_eq!(
        d.timeout(ms(500)),
        vec![
            abort(0x1000, 0, AbortCode::Timeout),
            [0x40, 0x01, 0x10, 0x00, 0, 0, 0, 0]
        ]
    );
    assert_eq!(d.client.poll_timeout(), Some(ms(1000)));
    assert_eq!(d.events()[0].id(), a);
}

#[test]
fn queue_full_until_events_are_polled() {
    let mut d = Dut::<2>::new();
    let a = d.client.upload(d.now, 0x1000, 0).unwrap();
    d.client.upload(d.now, 0x1001, 0).unwrap();
    assert_eq!(
        d.client.upload(d.now, 0x1002, 0),
        Err(RequestError::QueueFull {
            node: node(),
            capacity: 2
        })
    );
    d.drain();
    d.recv([0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00]);
    // The first is done, but its event is not polled yet: still full.
    assert!(d.client.upload(d.now, 0x1002, 0).is_err());
    assert_eq!(d.client.poll_event().map(|e| e.id()), Some(a));
    assert!(d.client.upload(d.now, 0x1002, 0).is_ok());
}

#[test]
fn stale_answers_are_ignored() {
    let mut d = Dut::<4>::new();
    let id = d.client.upload(d.now, 0x1008, 0).unwrap();
    d.drain();
    // An answer for another object (a previous transfer) does nothing.
    assert!(d.recv([0x4F, 0x09, 0x10, 0x00, 1, 0, 0, 0]).is_empty());
    assert!(d.events().is_empty());
    assert_eq!(d.client.active_request(), Some(id));
    // Frames on other COB-IDs are not consumed; short frames are consumed and ignored.
    assert!(!d.client.handle_frame(
        d.now,
        &Frame::from_array(CanId::std(0x586), [0x4F, 0x08, 0x10, 0, 1, 0, 0, 0])
    ));
    assert!(d.client.handle_frame(
        d.now,
        &Frame::new(CanId::std(0x585), &[0x4F, 0x08]).unwrap()
    ));
    assert!(d.drain().is_empty());
}

#[test]
fn stale_block_acknowledge_resynchronises() {
    let mut d = Dut::<4>::new();
    let id = d.client.upload(d.now, 0x1008, 0).unwrap();
    let initiate = [0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0];
    d.drain();
    d.now = ms(100);
    // A server still inside a block-download sub-block took the initiate for its last segment.
    assert_eq!(
        d.recv([0xA2, 20, 127, 0, 0, 0, 0, 0]),
        vec![abort(0x1008, 0, AbortCode::InvalidCommand), initiate]
    );
    // Same attempt, same deadline.
    assert_eq!(d.client.poll_timeout(), Some(ms(500)));
    assert!(d.events().is_empty());
    d.recv([0x4F, 0x08, 0x10, 0x00, 3, 0, 0, 0]);
    assert_eq!(d.events(), vec![uploaded(id, 0x1008, 0, &[3])]);
}

#[test]
fn block_acknowledges_without_progress_do_not_extend_the_timeout() {
    let mut d = Dut::<4>::new();
    d.client
        .download_with(d.now, 0x2000, 1, &[1; 10], RequestOptions::block())
        .unwrap();
    d.drain();
    d.now = ms(100);
    assert_eq!(d.recv(mux(0xA4, 0x2000, 1, [127, 0, 0, 0])).len(), 2);
    assert_eq!(d.client.poll_timeout(), Some(ms(600)));
    // "Nothing arrived": both segments are sent again, but the deadline stays.
    d.now = ms(300);
    assert_eq!(d.recv([0xA2, 0, 127, 0, 0, 0, 0, 0]).len(), 2);
    assert_eq!(d.client.poll_timeout(), Some(ms(600)));
    // One segment acknowledged is progress.
    d.now = ms(400);
    assert_eq!(d.recv([0xA2, 1, 127, 0, 0, 0, 0, 0]).len(), 1);
    assert_eq!(d.client.poll_timeout(), Some(ms(900)));
}
