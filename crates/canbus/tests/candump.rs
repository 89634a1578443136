//! candump `-L` logs: golden lines as can-utils prints them, round trips, errors.

use canbus::candump::{
    Direction, LogEntry, LogError, LogFrame, LogReader, LogWriter, ParseError, parse_frame,
    parse_line, parse_log,
};
use canbus::event::{CAN_ERR_CNT, CAN_ERR_CRTL};
use canbus::{BusEventKind, BusState, ErrorFrame};
use canopen::{CanId, Frame, Instant};

/// Lines exactly as `candump -L` (and `candump -L -x` for the direction marks) prints them.
const GOLDEN: &str = "\
(1436509052.249713) vcan0 123#DEADBEEF
(1436509052.249800) vcan0 000#8105
(1436509052.250001) vcan0 12345678#00
(1436509052.250002) vcan0 1FFFFFFF#0102030405060708
(1436509052.250100) vcan0 701#R
(1436509052.250200) vcan0 701#R1
(1436509052.250250) vcan0 0000ABCD#R8
(1436509052.250300) vcan0 080#
(1436509052.250400) vcan0 20000204#0030000000008805
(1436509052.250500) vcan0 181#0102 T
(1436509052.250600) vcan0 581#4B41600027060000 R
(0000000001.000500) can1 7FF#FF
";

fn std_frame(id: u16, data: &[u8]) -> LogFrame {
    LogFrame::Frame(Frame::new(CanId::std(id), data).unwrap())
}

#[test]
fn golden_lines_parse_to_the_right_frames() {
    let log = parse_log(GOLDEN).unwrap();
    assert_eq!(log.len(), 12);
    assert_eq!(
        log[0],
        LogEntry {
            at: Instant::from_micros(1_436_509_052_249_713),
            iface: "vcan0".into(),
            frame: std_frame(0x123, &[0xDE, 0xAD, 0xBE, 0xEF]),
            direction: None,
        }
    );
    assert_eq!(log[1].frame, std_frame(0x000, &[0x81, 0x05]));
    assert_eq!(
        log[2].frame,
        LogFrame::Frame(Frame::from_array(CanId::Extended(0x1234_5678), [0]))
    );
    assert_eq!(
        log[3].frame,
        LogFrame::Frame(Frame::from_array(
            CanId::Extended(0x1FFF_FFFF),
            [1, 2, 3, 4, 5, 6, 7, 8]
        ))
    );
    assert_eq!(
        log[4].frame,
        LogFrame::Frame(Frame::remote(CanId::std(0x701), 0))
    );
    assert_eq!(
        log[5].frame,
        LogFrame::Frame(Frame::remote(CanId::std(0x701), 1))
    );
    assert_eq!(
        log[6].frame,
        LogFrame::Frame(Frame::remote(CanId::Extended(0xABCD), 8))
    );
    assert_eq!(log[7].frame, std_frame(0x080, &[]));
    let LogFrame::Error(ef) = log[8].frame else {
        panic!("{:?}", log[8])
    };
    assert_eq!(
        ef,
        ErrorFrame::new(CAN_ERR_CRTL | CAN_ERR_CNT, [0, 0x30, 0, 0, 0, 0, 0x88, 5])
    );
    assert_eq!(ef.kind(), BusEventKind::State(BusState::ErrorPassive));
    assert_eq!(log[9].direction, Some(Direction::Tx));
    assert_eq!(log[10].direction, Some(Direction::Rx));
    assert_eq!(log[11].at, Instant::from_micros(1_000_500));
    assert_eq!(log[11].iface, "can1");
}

#[test]
fn golden_lines_round_trip_byte_for_byte() {
    let log = parse_log(GOLDEN).unwrap();
    let mut w = LogWriter::new(Vec::new());
    for e in &log {
        w.write_entry(e).unwrap();
    }
    assert_eq!(String::from_utf8(w.into_inner()).unwrap(), GOLDEN);
    // The allocation-free writer gives the same line.
    let mut w = LogWriter::new(Vec::new());
    let e = &log[0];
    w.write(e.at, &e.iface, &e.frame, e.direction).unwrap();
    assert_eq!(w.into_inner(), b"(1436509052.249713) vcan0 123#DEADBEEF\n");
}

#[test]
fn formatting_follows_candump() {
    // Standard ids: three uppercase hex digits; extended: eight; seconds zero-padded to ten.
    let e = LogEntry {
        at: Instant::from_micros(42),
        iface: "vcan0".into(),
        frame: std_frame(0x0A, &[0xab, 0x01]),
        direction: None,
    };
    assert_eq!(e.to_string(), "(0000000000.000042) vcan0 00A#AB01");
    let ext = LogFrame::Frame(Frame::from_array(CanId::Extended(0x1A), []));
    assert_eq!(ext.to_string(), "0000001A#");
    assert_eq!(
        LogFrame::Error(ErrorFrame::restarted()).to_string(),
        "20000100#0000000000000000"
    );
}

#[test]
fn lenient_input_is_accepted() {
    // candump right-aligns interface names; separators, lowercase, 'r' and len8_dlc occur in
    // hand-written or converted logs.
    let e = parse_line("(1.5)   can0 1a2#de.ad.be.ef").unwrap().unwrap();
    assert_eq!(e.at, Instant::from_micros(1_500_000));
    assert_eq!(e.frame, std_frame(0x1A2, &[0xDE, 0xAD, 0xBE, 0xEF]));
    assert_eq!(
        parse_frame("123#r3").unwrap(),
        LogFrame::Frame(Frame::remote(CanId::std(0x123), 3))
    );
    assert_eq!(
        parse_frame("123#1122334455667788_9").unwrap(),
        std_frame(0x123, &[0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88])
    );
    assert_eq!(parse_line("").unwrap(), None);
    assert_eq!(
        parse_line("DROPCOUNT: dropped 3 CAN frames on 'can0' socket (total drops 3)").unwrap(),
        None
    );
    assert_eq!(
        parse_line("(1.123456789) can0 001#").unwrap().unwrap().at,
        Instant::from_micros(1_123_456)
    );
}

#[test]
fn malformed_lines_are_rejected_with_the_reason() {
    let bad = [
        ("1436509052.249713 vcan0 123#00", ParseError::Timestamp),
        ("(1436509052.2x) vcan0 123#00", ParseError::Timestamp),
        ("(1.0)", ParseError::Interface),
        ("(1.0) vcan0", ParseError::MissingFrame),
        ("(1.0) vcan0 12300", ParseError::NoDelimiter),
        ("(1.0) vcan0 12#00", ParseError::Id),
        ("(1.0) vcan0 800#00", ParseError::Id),
        ("(1.0) vcan0 4FFFFFFF#00", ParseError::Id),
        ("(1.0) vcan0 123#0", ParseError::Data),
        ("(1.0) vcan0 123#GG", ParseError::Data),
        ("(1.0) vcan0 123#000102030405060708", ParseError::Data),
        ("(1.0) vcan0 123#R9", ParseError::RemoteDlc),
        ("(1.0) vcan0 123##1AABB", ParseError::CanFd),
        ("(1.0) vcan0 123#00 X", ParseError::Trailing("X".into())),
    ];
    for (line, want) in bad {
        assert_eq!(parse_line(line), Err(want.clone()), "{line}");
    }
}

#[test]
fn reader_reports_line_numbers() {
    let text = "(1.000000) vcan0 123#00\n\n(1.000001) vcan0 12#00\n";
    let mut r = LogReader::new(text.as_bytes());
    assert!(r.next().unwrap().is_ok());
    let err = r.next().unwrap().unwrap_err();
    assert_eq!(err.line(), 3, "blank line 2 is skipped but counted");
    assert!(matches!(
        err,
        LogError::Parse {
            line: 3,
            kind: ParseError::Id
        }
    ));
    assert_eq!(
        err.to_string(),
        "candump log line 3: id must be 3 (standard) or 8 (extended/error) hex digits"
    );
    assert!(r.next().is_none());
}
