//! The SDO server against frame sequences written from CiA 301 (7.2.4.3): each test feeds the
//! client's frames and checks the server's answers byte for byte.

mod sdo_harness;

use canopen::sdo::{AbortOrigin, SdoServer, ServerConfig, ServerEvent};
use canopen::{AbortCode, CanId, Duration, Frame, Instant};
use sdo_harness::*;

const CAP: usize = 256;

struct Dut {
    server: SdoServer<CAP>,
    od: MapOd,
    now: Instant,
}

impl Dut {
    fn new(od: MapOd) -> Dut {
        Dut::with_config(od, ServerConfig::default())
    }

    fn with_config(od: MapOd, config: ServerConfig) -> Dut {
        Dut {
            server: SdoServer::new(node(), config),
            od,
            now: Instant::ZERO,
        }
    }

    /// Feed one client frame; return every frame the server sends in answer.
    fn send(&mut self, bytes: [u8; 8]) -> Vec<[u8; 8]> {
        assert!(self.server.handle_frame(self.now, &rx(bytes), &mut self.od));
        self.drain()
    }

    fn drain(&mut self) -> Vec<[u8; 8]> {
        let mut out = Vec::new();
        while let Some(f) = self.server.poll_transmit() {
            assert_eq!(f.id(), CanId::std(0x585));
            out.push(f.data().try_into().unwrap());
        }
        out
    }

    fn events(&mut self) -> Vec<ServerEvent> {
        std::iter::from_fn(|| self.server.poll_event()).collect()
    }
}

fn od() -> MapOd {
    MapOd::default()
        .with(0x6040, 0, Access::Rw, &[0, 0])
        .with(0x6041, 0, Access::Ro, &[0x37, 0x02])
        .with(0x6060, 0, Access::Rw, &[1])
        .with(0x1018, 1, Access::Ro, &0x0000_1234u32.to_le_bytes())
        .with(0x1008, 0, Access::Ro, b"hilgate virtual d")
        .with(0x2000, 1, Access::Rw, &[])
        .with(0x2001, 0, Access::Wo, &[0; 4])
        .with(0x2002, 0, Access::Rw, &[1, 2, 3])
}

#[test]
fn expedited_download() {
    let mut d = Dut::new(od());
    // 0x2B: ccs=1, n=2, e=1, s=1 -> two bytes.
    let out = d.send([0x2B, 0x40, 0x60, 0x00, 0x0F, 0x00, 0xAA, 0xBB]);
    assert_eq!(out, vec![[0x60, 0x40, 0x60, 0x00, 0, 0, 0, 0]]);
    assert_eq!(d.od.value(0x6040, 0), &[0x0F, 0x00]);
    assert_eq!(
        d.events(),
        vec![ServerEvent::Downloaded {
            index: 0x6040,
            sub: 0,
            len: 2
        }]
    );
    assert!(d.server.is_idle());
    assert_eq!(d.server.poll_timeout(), None);
    // 0x2F: one byte.
    assert_eq!(
        d.send([0x2F, 0x60, 0x60, 0x00, 0x08, 0, 0, 0]),
        vec![[0x60, 0x60, 0x60, 0, 0, 0, 0, 0]]
    );
    assert_eq!(d.od.value(0x6060, 0), &[0x08]);
    // 0x22: e=1, s=0: four bytes, size not indicated.
    assert_eq!(
        d.send([0x22, 0x00, 0x20, 0x01, 1, 2, 3, 4]),
        vec![[0x60, 0x00, 0x20, 0x01, 0, 0, 0, 0]]
    );
    assert_eq!(d.od.value(0x2000, 1), &[1, 2, 3, 4]);
}

#[test]
fn expedited_upload() {
    let mut d = Dut::new(od());
    // 1, 2, 3 and 4 bytes: 0x4F, 0x4B, 0x47, 0x43.
    assert_eq!(
        d.send([0x40, 0x60, 0x60, 0x00, 0, 0, 0, 0]),
        vec![[0x4F, 0x60, 0x60, 0x00, 1, 0, 0, 0]]
    );
    assert_eq!(
        d.send([0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0]),
        vec![[0x4B, 0x41, 0x60, 0x00, 0x37, 0x02, 0, 0]]
    );
    assert_eq!(
        d.send([0x40, 0x02, 0x20, 0x00, 0, 0, 0, 0]),
        vec![[0x47, 0x02, 0x20, 0x00, 1, 2, 3, 0]]
    );
    assert_eq!(
        d.send([0x40, 0x18, 0x10, 0x01, 0, 0, 0, 0]),
        vec![[0x43, 0x18, 0x10, 0x01, 0x34, 0x12, 0, 0]]
    );
    assert_eq!(d.events().len(), 4);
}

#[test]
fn segmented_download() {
    let mut d = Dut::new(od());
    let value = pattern(10, 3);
    // Initiate, e=0, s=1, size 10.
    assert_eq!(
        d.send(mux(0x21, 0x2000, 1, 10u32.to_le_bytes())),
        vec![mux(0x60, 0x2000, 1, [0; 4])]
    );
    assert_eq!(
        d.server.poll_timeout(),
        Some(Instant::ZERO + Duration::from_millis(1000))
    );
    // Segment t=0, seven bytes: 0x00 -> response 0x20.
    assert_eq!(
        d.send(seg(false, &value[..7], false)),
        vec![[0x20, 0, 0, 0, 0, 0, 0, 0]]
    );
    assert_eq!(d.od.writes, 0, "nothing is written before the last segment");
    // Segment t=1, three bytes, last: 0x19 -> response 0x30.
    assert_eq!(seg(true, &value[7..], true)[0], 0x19);
    assert_eq!(
        d.send(seg(true, &value[7..], true)),
        vec![[0x30, 0, 0, 0, 0, 0, 0, 0]]
    );
    assert_eq!(d.od.value(0x2000, 1), &value[..]);
    assert_eq!(
        d.events(),
        vec![ServerEvent::Downloaded {
            index: 0x2000,
            sub: 1,
            len: 10
        }]
    );
    assert!(d.server.is_idle());
}

#[test]
fn segmented_download_without_size_and_empty() {
    let mut d = Dut::new(od());
    // e=0, s=0: no size.
    assert_eq!(
        d.send(mux(0x20, 0x2000, 1, [0; 4])),
        vec![mux(0x60, 0x2000, 1, [0; 4])]
    );
    assert_eq!(
        d.send(seg(false, &[9, 9], true)),
        vec![[0x20, 0, 0, 0, 0, 0, 0, 0]]
    );
    assert_eq!(d.od.value(0x2000, 1), &[9, 9]);
    // Size 0: one empty last segment (n=7, c=1: 0x0F).
    assert_eq!(
        d.send(mux(0x21, 0x2000, 1, [0; 4])),
        vec![mux(0x60, 0x2000, 1, [0; 4])]
    );
    assert_eq!(
        d.send([0x0F, 0, 0, 0, 0, 0, 0, 0]),
        vec![[0x20, 0, 0, 0, 0, 0, 0, 0]]
    );
    assert_eq!(d.od.value(0x2000, 1), &[] as &[u8]);
}

#[test]
fn segmented_upload() {
    let mut d = Dut::new(od());
    let value = b"hilgate virtual d"; // 17 bytes: 7 + 7 + 3
    assert_eq!(
        d.send([0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0]),
        vec![mux(0x41, 0x1008, 0, 17u32.to_le_bytes())]
    );
    assert_eq!(
        d.send([0x60, 0, 0, 0, 0, 0, 0, 0]),
        vec![seg(false, &value[..7], false)]
    );
    assert_eq!(
        d.send([0x70, 0, 0, 0, 0, 0, 0, 0]),
        vec![seg(true, &value[7..14], false)]
    );
    let last = d.send([0x60, 0, 0, 0, 0, 0, 0, 0]);
    // t=0, n=4, c=1 -> 0x09.
    assert_eq!(last, vec![[0x09, b'l', b' ', b'd', 0, 0, 0, 0]]);
    assert_eq!(
        d.events(),
        vec![ServerEvent::Uploaded {
            index: 0x1008,
            sub: 0,
            len: 17
        }]
    );
    assert!(d.server.is_idle());
}

#[test]
fn download_toggle_error_aborts() {
    let mut d = Dut::new(od());
    d.send(mux(0x21, 0x2000, 1, 14u32.to_le_bytes()));
    assert_eq!(
        d.send(seg(false, &[1; 7], false)),
        vec![[0x20, 0, 0, 0, 0, 0, 0, 0]]
    );
    // Toggle not alternated: t=0 again.
    assert_eq!(
        d.send(seg(false, &[2; 7], true)),
        vec![abort(0x2000, 1, AbortCode::ToggleBit)]
    );
    assert_eq!(d.od.writes, 0);
    assert_eq!(
        d.events(),
        vec![ServerEvent::Aborted {
            index: 0x2000,
            sub: 1,
            code: AbortCode::ToggleBit,
            origin: AbortOrigin::Local
        }]
    );
    assert!(d.server.is_idle());
    // The first segment of a transfer must have t=0.
    d.send(mux(0x21, 0x2000, 1, 3u32.to_le_bytes()));
    assert_eq!(
        d.send(seg(true, &[1, 2, 3], true)),
        vec![abort(0x2000, 1, AbortCode::ToggleBit)]
    );
}

#[test]
fn upload_toggle_error_aborts() {
    let mut d = Dut::new(od());
    d.send([0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0]);
    assert_eq!(
        d.send([0x70, 0, 0, 0, 0, 0, 0, 0]),
        vec![abort(0x1008, 0, AbortCode::ToggleBit)]
    );
    assert!(d.server.is_idle());
}

#[test]
fn unknown_and_unexpected_commands_abort() {
    let mut d = Dut::new(od());
    // ccs=7 does not exist.
    assert_eq!(
        d.send(mux(0xE0, 0x1008, 0, [0; 4])),
        vec![abort(0x1008, 0, AbortCode::InvalidCommand)]
    );
    // A segment with no transfer in progress.
    assert_eq!(
        d.send([0x60, 0, 0, 0, 0, 0, 0, 0]),
        vec![abort(0, 0, AbortCode::InvalidCommand)]
    );
    assert_eq!(
        d.send(seg(false, &[1], true)),
        vec![abort(0, 0, AbortCode::InvalidCommand)]
    );
    // An upload segment request during a segmented download.
    d.send(mux(0x21, 0x2000, 1, 10u32.to_le_bytes()));
    assert_eq!(
        d.send([0x60, 0, 0, 0, 0, 0, 0, 0]),
        vec![abort(0x2000, 1, AbortCode::InvalidCommand)]
    );
    // A start block upload with no block upload.
    assert_eq!(
        d.send([0xA3, 0, 0, 0, 0, 0, 0, 0]),
        vec![abort(0, 0, AbortCode::InvalidCommand)]
    );
    // An abort with nothing in progress is not answered.
    assert_eq!(
        d.send(abort(0x2000, 1, AbortCode::General)),
        Vec::<[u8; 8]>::new()
    );
}

#[test]
fn object_dictionary_refusals_abort() {
    let mut d = Dut::new(od());
    assert_eq!(
        d.send([0x40, 0x34, 0x12, 0x00, 0, 0, 0, 0]),
        vec![abort(0x1234, 0, AbortCode::NoObject)]
    );
    assert_eq!(
        d.send([0x40, 0x01, 0x20, 0x00, 0, 0, 0, 0]),
        vec![abort(0x2001, 0, AbortCode::WriteOnly)]
    );
    assert_eq!(
        d.send([0x2B, 0x41, 0x60, 0x00, 1, 2, 0, 0]),
        vec![abort(0x6041, 0, AbortCode::ReadOnly)]
    );
    // Segmented download to a read-only object: refused when the value is complete.
    d.send(mux(0x21, 0x6041, 0, 5u32.to_le_bytes()));
    assert_eq!(
        d.send(seg(false, &[1; 5], true)),
        vec![abort(0x6041, 0, AbortCode::ReadOnly)]
    );
    // Block download likewise, at the end.
    assert_eq!(
        d.send(mux(0xC6, 0x6041, 0, 5u32.to_le_bytes())),
        vec![mux(0xA4, 0x6041, 0, [127, 0, 0, 0])]
    );
    assert_eq!(
        d.send(block_seg(1, true, &[1; 5])),
        vec![[0xA2, 1, 127, 0, 0, 0, 0, 0]]
    );
    let crc = ref_crc(&[1; 5]).to_le_bytes();
    assert_eq!(
        d.send([0xC1 | (2 << 2), crc[0], crc[1], 0, 0, 0, 0, 0]),
        vec![abort(0x6041, 0, AbortCode::ReadOnly)]
    );
    assert_eq!(d.od.value(0x6041, 0), &[0x37, 0x02]);
}

#[test]
fn values_larger_than_the_buffer_abort_out_of_memory() {
    let mut d = Dut::new(od().with(0x3000, 0, Access::Rw, &[7; CAP + 1]));
    let too_big = (CAP as u32 + 1).to_le_bytes();
    assert_eq!(
        d.send(mux(0x21, 0x2000, 1, too_big)),
        vec![abort(0x2000, 1, AbortCode::OutOfMemory)]
    );
    assert_eq!(
        d.send(mux(0xC6, 0x2000, 1, too_big)),
        vec![abort(0x2000, 1, AbortCode::OutOfMemory)]
    );
    // The object dictionary refuses an upload that does not fit.
    assert_eq!(
        d.send([0x40, 0x00, 0x30, 0x00, 0, 0, 0, 0]),
        vec![abort(0x3000, 0, AbortCode::OutOfMemory)]
    );
    // Without a size: the segment that overflows is refused.
    d.send(mux(0x20, 0x2000, 1, [0; 4]));
    let mut toggle = false;
    for _ in 0..CAP / 7 {
        assert_eq!(
            d.send(seg(toggle, &[1; 7], false)),
            vec![[0x20 | if toggle { 0x10 } else { 0 }, 0, 0, 0, 0, 0, 0, 0]]
        );
        toggle = !toggle;
    }
    assert_eq!(
        d.send(seg(toggle, &[1; 7], false)),
        vec![abort(0x2000, 1, AbortCode::OutOfMemory)]
    );
}

#[test]
fn length_not_matching_the_indicated_size_aborts() {
    let mut d = Dut::new(od());
    d.send(mux(0x21, 0x2000, 1, 8u32.to_le_bytes()));
    d.send(seg(false, &[1; 7], false));
    assert_eq!(
        d.send(seg(true, &[1; 7], true)),
        vec![abort(0x2000, 1, AbortCode::LengthTooHigh)]
    );
    d.send(mux(0x21, 0x2000, 1, 8u32.to_le_bytes()));
    assert_eq!(
        d.send(seg(false, &[1; 3], true)),
        vec![abort(0x2000, 1, AbortCode::LengthTooLow)]
    );
}

#[test]
fn stalled_transfer_times_out() {
    let mut d = Dut::new(od());
    d.now = ms(10);
    d.send(mux(0x21, 0x2000, 1, 10u32.to_le_bytes()));
    assert_eq!(d.server.poll_timeout(), Some(ms(1010)));
    d.now = ms(500);
    d.send(seg(false, &[1; 7], false));
    assert_eq!(
        d.server.poll_timeout(),
        Some(ms(1500)),
        "each frame re-arms the timeout"
    );
    d.server.handle_timeout(ms(1499));
    assert!(d.drain().is_empty());
    d.server.handle_timeout(ms(1500));
    assert_eq!(d.drain(), vec![abort(0x2000, 1, AbortCode::Timeout)]);
    assert_eq!(
        d.events(),
        vec![ServerEvent::Aborted {
            index: 0x2000,
            sub: 1,
            code: AbortCode::Timeout,
            origin: AbortOrigin::Local
        }]
    );
    assert_eq!(d.server.poll_timeout(), None);
    assert_eq!(d.od.writes, 0);
}

#[test]
fn block_transfer_stalled_in_a_sub_block_times_out() {
    let mut d = Dut::with_config(
        od(),
        ServerConfig {
            timeout: Duration::from_millis(100),
            ..Default::default()
        },
    );
    d.send(mux(0xC6, 0x2000, 1, 20u32.to_le_bytes()));
    d.send(block_seg(1, false, &[1; 7]));
    d.server.handle_timeout(ms(100));
    assert_eq!(d.drain(), vec![abort(0x2000, 1, AbortCode::Timeout)]);
    // Block upload waiting for the client's acknowledge.
    d.now = ms(200);
    d.send([0xA4, 0x08, 0x10, 0x00, 127, 0, 0, 0]);
    assert_eq!(d.send([0xA3, 0, 0, 0, 0, 0, 0, 0]).len(), 3);
    d.server.handle_timeout(ms(300));
    assert_eq!(d.drain(), vec![abort(0x1008, 0, AbortCode::Timeout)]);
}

#[test]
fn client_abort_ends_the_transfer() {
    let mut d = Dut::new(od());
    d.send(mux(0x21, 0x2000, 1, 10u32.to_le_bytes()));
    assert!(d.send(abort(0x2000, 1, AbortCode::General)).is_empty());
    assert_eq!(
        d.events(),
        vec![ServerEvent::Aborted {
            index: 0x2000,
            sub: 1,
            code: AbortCode::General,
            origin: AbortOrigin::Remote
        }]
    );
    assert!(d.server.is_idle());
    // Also inside a block-download sub-block, where 0x80 cannot be a segment.
    d.send(mux(0xC6, 0x2000, 1, 20u32.to_le_bytes()));
    d.send(block_seg(1, false, &[1; 7]));
    assert!(d.send(abort(0x2000, 1, AbortCode::Timeout)).is_empty());
    assert!(d.server.is_idle());
    assert_eq!(d.od.writes, 0);
}

#[test]
fn block_download() {
    let mut d = Dut::new(od());
    let value = pattern(20, 9);
    // ccs=6, cc=1, s=1, cs=0 -> 0xC6; response scs=5, sc=1 -> 0xA4 with blksize 127.
    assert_eq!(
        d.send(mux(0xC6, 0x2000, 1, 20u32.to_le_bytes())),
        vec![mux(0xA4, 0x2000, 1, [127, 0, 0, 0])]
    );
    assert!(d.send(block_seg(1, false, &value[..7])).is_empty());
    assert!(d.send(block_seg(2, false, &value[7..14])).is_empty());
    // Last segment: c=1, seqno 3 -> ack (0xA2, ackseq 3, blksize 127).
    assert_eq!(
        d.send(block_seg(3, true, &value[14..])),
        vec![[0xA2, 3, 127, 0, 0, 0, 0, 0]]
    );
    // End: n = 1 unused byte -> 0xC1 | 1 << 2 = 0xC5, CRC LE.
    let crc = ref_crc(&value).to_le_bytes();
    assert_eq!(
        d.send([0xC5, crc[0], crc[1], 0, 0, 0, 0, 0]),
        vec![[0xA1, 0, 0, 0, 0, 0, 0, 0]]
    );
    assert_eq!(d.od.value(0x2000, 1), &value[..]);
    assert_eq!(
        d.events(),
        vec![ServerEvent::Downloaded {
            index: 0x2000,
            sub: 1,
            len: 20
        }]
    );
    assert!(d.server.is_idle());
}

#[test]
fn block_download_repeats_after_a_lost_segment() {
    let config = ServerConfig {
        block_size: 4,
        ..Default::default()
    };
    let mut d = Dut::with_config(od(), config);
    let value = pattern(50, 1); // 8 segments, the last with 1 byte
    let s = |k: usize| &value[k * 7..(k * 7 + 7).min(50)];
    assert_eq!(
        d.send(mux(0xC2, 0x2000, 1, 50u32.to_le_bytes())),
        vec![mux(0xA4, 0x2000, 1, [4, 0, 0, 0])]
    );
    // Sub-block 1: segment 3 is lost; 4 (out of sequence) ends the block: ackseq 2.
    d.send(block_seg(1, false, s(0)));
    d.send(block_seg(2, false, s(1)));
    assert_eq!(
        d.send(block_seg(4, false, s(3))),
        vec![[0xA2, 2, 4, 0, 0, 0, 0, 0]]
    );
    // Sub-block 2 restarts at segment 3, numbered from 1.
    for (seq, k) in (1..=4).zip(2..6) {
        let out = d.send(block_seg(seq, false, s(k)));
        assert_eq!(out.is_empty(), seq < 4);
    }
    // Sub-block 3: segments 7 and 8 (last).
    assert!(d.send(block_seg(1, false, s(6))).is_empty());
    assert_eq!(
        d.send(block_seg(2, true, s(7))),
        vec![[0xA2, 2, 4, 0, 0, 0, 0, 0]]
    );
    // cc=0 in the initiate: no CRC check (the CRC field is ignored). n = 6.
    assert_eq!(
        d.send([0xC1 | (6 << 2), 0xDE, 0xAD, 0, 0, 0, 0, 0]),
        vec![[0xA1, 0, 0, 0, 0, 0, 0, 0]]
    );
    assert_eq!(d.od.value(0x2000, 1), &value[..]);
}

#[test]
fn block_download_crc_error_aborts() {
    let mut d = Dut::new(od());
    let value = pattern(10, 2);
    d.send(mux(0xC6, 0x2000, 1, 10u32.to_le_bytes()));
    d.send(block_seg(1, false, &value[..7]));
    assert_eq!(
        d.send(block_seg(2, true, &value[7..])),
        vec![[0xA2, 2, 127, 0, 0, 0, 0, 0]]
    );
    let bad = (ref_crc(&value) ^ 1).to_le_bytes();
    assert_eq!(
        d.send([0xC1 | (4 << 2), bad[0], bad[1], 0, 0, 0, 0, 0]),
        vec![abort(0x2000, 1, AbortCode::CrcError)]
    );
    assert_eq!(d.od.writes, 0);
}

#[test]
fn block_download_invalid_sequence_numbers_abort() {
    let mut d = Dut::with_config(
        od(),
        ServerConfig {
            block_size: 10,
            ..Default::default()
        },
    );
    d.send(mux(0xC6, 0x2000, 1, 20u32.to_le_bytes()));
    // Sequence number 0 never exists.
    assert_eq!(
        d.send([0x00, 1, 2, 3, 4, 5, 6, 7]),
        vec![abort(0x2000, 1, AbortCode::InvalidSequence)]
    );
    d.send(mux(0xC6, 0x2000, 1, 20u32.to_le_bytes()));
    // Above the block size the server asked for.
    assert_eq!(
        d.send(block_seg(11, false, &[0; 7])),
        vec![abort(0x2000, 1, AbortCode::InvalidSequence)]
    );
}

#[test]
fn block_upload() {
    let mut d = Dut::new(od().with(0x2003, 0, Access::Ro, &pattern(20, 4)));
    let value = pattern(20, 4);
    // ccs=5, cc=1, cs=0 -> 0xA4, blksize 127, pst 0. Response scs=6, sc=1, s=1 -> 0xC6, size.
    assert_eq!(
        d.send([0xA4, 0x03, 0x20, 0x00, 127, 0, 0, 0]),
        vec![mux(0xC6, 0x2003, 0, 20u32.to_le_bytes())]
    );
    // Start (0xA3): the whole sub-block comes out.
    assert_eq!(
        d.send([0xA3, 0, 0, 0, 0, 0, 0, 0]),
        vec![
            block_seg(1, false, &value[..7]),
            block_seg(2, false, &value[7..14]),
            block_seg(3, true, &value[14..])
        ]
    );
    // Ack all three: end request, n = 1 (0xC5), CRC.
    let crc = ref_crc(&value).to_le_bytes();
    assert_eq!(
        d.send([0xA2, 3, 127, 0, 0, 0, 0, 0]),
        vec![[0xC5, crc[0], crc[1], 0, 0, 0, 0, 0]]
    );
    assert!(d.events().is_empty());
    // End response (0xA1).
    assert!(d.send([0xA1, 0, 0, 0, 0, 0, 0, 0]).is_empty());
    assert_eq!(
        d.events(),
        vec![ServerEvent::Uploaded {
            index: 0x2003,
            sub: 0,
            len: 20
        }]
    );
    assert!(d.server.is_idle());
}

#[test]
fn block_upload_repeats_unacknowledged_segments() {
    let value = pattern(40, 6); // 6 segments, the last with 5 bytes
    let mut d = Dut::new(od().with(0x2003, 0, Access::Ro, &value));
    let s = |k: usize| &value[k * 7..(k * 7 + 7).min(40)];
    // No CRC (cc=0), blksize 4.
    d.send([0xA0, 0x03, 0x20, 0x00, 4, 0, 0, 0]);
    let block = d.send([0xA3, 0, 0, 0, 0, 0, 0, 0]);
    assert_eq!(
        block,
        (0..4)
            .map(|k| block_seg(k as u8 + 1, false, s(k)))
            .collect::<Vec<_>>()
    );
    // The client got 1 and 2 only; next block size 3: segments 3, 4, 5.
    let block = d.send([0xA2, 2, 3, 0, 0, 0, 0, 0]);
    assert_eq!(
        block,
        (2..5)
            .map(|k| block_seg(k as u8 - 1, false, s(k)))
            .collect::<Vec<_>>()
    );
    let block = d.send([0xA2, 3, 3, 0, 0, 0, 0, 0]);
    assert_eq!(block, vec![block_seg(1, true, s(5))]);
    // Without CRC the field is 0; n = 2.
    assert_eq!(
        d.send([0xA2, 1, 3, 0, 0, 0, 0, 0]),
        vec![[0xC1 | (2 << 2), 0, 0, 0, 0, 0, 0, 0]]
    );
    d.send([0xA1, 0, 0, 0, 0, 0, 0, 0]);
    assert_eq!(
        d.events(),
        vec![ServerEvent::Uploaded {
            index: 0x2003,
            sub: 0,
            len: 40
        }]
    );
}

#[test]
fn block_upload_bad_acknowledge_and_block_size_abort() {
    let mut d = Dut::new(od().with(0x2003, 0, Access::Ro, &pattern(40, 6)));
    // Block size 0 and 128 are invalid.
    assert_eq!(
        d.send([0xA4, 0x03, 0x20, 0x00, 0, 0, 0, 0]),
        vec![abort(0x2003, 0, AbortCode::InvalidBlockSize)]
    );
    assert_eq!(
        d.send([0xA4, 0x03, 0x20, 0x00, 128, 0, 0, 0]),
        vec![abort(0x2003, 0, AbortCode::InvalidBlockSize)]
    );
    // Acknowledging more segments than were sent.
    d.send([0xA4, 0x03, 0x20, 0x00, 2, 0, 0, 0]);
    assert_eq!(d.send([0xA3, 0, 0, 0, 0, 0, 0, 0]).len(), 2);
    assert_eq!(
        d.send([0xA2, 3, 2, 0, 0, 0, 0, 0]),
        vec![abort(0x2003, 0, AbortCode::InvalidSequence)]
    );
    // A next block size of 0.
    d.send([0xA4, 0x03, 0x20, 0x00, 2, 0, 0, 0]);
    d.send([0xA3, 0, 0, 0, 0, 0, 0, 0]);
    assert_eq!(
        d.send([0xA2, 2, 0, 0, 0, 0, 0, 0]),
        vec![abort(0x2003, 0, AbortCode::InvalidBlockSize)]
    );
}

#[test]
fn block_upload_switches_protocol_below_the_threshold() {
    let mut d = Dut::new(od());
    // pst = 4: a 2-byte value comes back expedited.
    assert_eq!(
        d.send([0xA4, 0x41, 0x60, 0x00, 127, 4, 0, 0]),
        vec![[0x4B, 0x41, 0x60, 0x00, 0x37, 0x02, 0, 0]]
    );
    assert!(d.server.is_idle());
    // pst = 20: a 17-byte value comes back segmented.
    assert_eq!(
        d.send([0xA4, 0x08, 0x10, 0x00, 127, 20, 0, 0]),
        vec![mux(0x41, 0x1008, 0, 17u32.to_le_bytes())]
    );
    assert_eq!(
        d.send([0x60, 0, 0, 0, 0, 0, 0, 0]),
        vec![seg(false, b"hilgate", false)]
    );
}

#[test]
fn empty_value_by_block_transfer() {
    let mut d = Dut::new(od());
    // Download: one segment, n = 7.
    d.send(mux(0xC6, 0x2000, 1, [0; 4]));
    assert_eq!(
        d.send(block_seg(1, true, &[])),
        vec![[0xA2, 1, 127, 0, 0, 0, 0, 0]]
    );
    assert_eq!(
        d.send([0xC1 | (7 << 2), 0, 0, 0, 0, 0, 0, 0]),
        vec![[0xA1, 0, 0, 0, 0, 0, 0, 0]]
    );
    assert_eq!(d.od.value(0x2000, 1), &[] as &[u8]);
    // Upload.
    assert_eq!(
        d.send([0xA4, 0x00, 0x20, 0x01, 127, 0, 0, 0]),
        vec![mux(0xC6, 0x2000, 1, [0; 4])]
    );
    assert_eq!(
        d.send([0xA3, 0, 0, 0, 0, 0, 0, 0]),
        vec![block_seg(1, true, &[])]
    );
    assert_eq!(
        d.send([0xA2, 1, 127, 0, 0, 0, 0, 0]),
        vec![[0xC1 | (7 << 2), 0, 0, 0, 0, 0, 0, 0]]
    );
}

#[test]
fn a_new_initiate_replaces_the_transfer_in_progress() {
    let mut d = Dut::new(od());
    d.send(mux(0x21, 0x2000, 1, 10u32.to_le_bytes()));
    d.send(seg(false, &[1; 7], false));
    // The client gave up (its abort was lost) and starts again.
    assert_eq!(
        d.send(mux(0x21, 0x2000, 1, 10u32.to_le_bytes())),
        vec![mux(0x60, 0x2000, 1, [0; 4])]
    );
    d.send(seg(false, &[2; 7], false));
    d.send(seg(true, &[3; 3], true));
    assert_eq!(d.od.value(0x2000, 1), &[2, 2, 2, 2, 2, 2, 2, 3, 3, 3]);
}

#[test]
fn other_frames_are_not_consumed_and_odd_frames_are_ignored() {
    let mut d = Dut::new(od());
    let other = Frame::from_array(CanId::std(0x606), [0x40, 0x08, 0x10, 0, 0, 0, 0, 0]);
    assert!(!d.server.handle_frame(Instant::ZERO, &other, &mut d.od));
    let short = Frame::new(CanId::std(0x605), &[0x40, 0x08, 0x10, 0]).unwrap();
    assert!(d.server.handle_frame(Instant::ZERO, &short, &mut d.od));
    let rtr = Frame::remote(CanId::std(0x605), 8);
    assert!(d.server.handle_frame(Instant::ZERO, &rtr, &mut d.od));
    assert!(d.drain().is_empty());
    assert!(d.events().is_empty());
}

#[test]
fn block_acknowledges_without_progress_do_not_extend_the_timeout() {
    let mut d = Dut::new(od());
    d.send([0xA4, 0x08, 0x10, 0x00, 127, 0, 0, 0]);
    assert_eq!(d.send([0xA3, 0, 0, 0, 0, 0, 0, 0]).len(), 3);
    assert_eq!(d.server.poll_timeout(), Some(ms(1000)));
    d.now = ms(200);
    // Nothing received: the sub-block is sent again, the deadline stays.
    assert_eq!(d.send([0xA2, 0, 127, 0, 0, 0, 0, 0]).len(), 3);
    assert_eq!(d.server.poll_timeout(), Some(ms(1000)));
    // Block download: an out-of-sequence segment is no progress either.
    d.send(mux(0xC6, 0x2000, 1, 20u32.to_le_bytes()));
    assert_eq!(d.server.poll_timeout(), Some(ms(1200)));
    d.now = ms(300);
    d.send(block_seg(2, false, &[0; 7]));
    assert_eq!(d.server.poll_timeout(), Some(ms(1200)));
    d.send(block_seg(1, false, &[0; 7]));
    assert_eq!(d.server.poll_timeout(), Some(ms(1300)));
}
