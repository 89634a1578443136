//! The typed read side: a log reads back through the types that wrote it.

mod common;

use std::io::Cursor;

use canopen::{CanId, Frame};
use common::{cut, cycle_records, tempdir, write_log};
use runlog::{
    Direction, FrameRecord, FrameRecordError, LogConfig, ReadError, Record, RecordKind,
    RecordReader,
};

/// What a log of `cycles` cycles holds, in push order, as the writer wrote it (the cycle
/// record's `queue_dropped` is set by the producer: nothing was dropped).
fn pushed(cycles: u64) -> Vec<Record> {
    (0..cycles)
        .flat_map(cycle_records)
        .map(|r| match r {
            Record::Cycle(c) => Record::Cycle(runlog::CycleTiming {
                queue_dropped: 0,
                ..c
            }),
            r => r,
        })
        .collect()
}

#[test]
fn every_record_reads_back_equal_to_the_one_pushed_in_push_order() {
    let dir = tempdir();
    let path = dir.path().join("typed.mcap");
    let config = LogConfig {
        chunk_size: 16 << 10,
        ..LogConfig::default()
    };
    write_log(&path, 120, &config);
    let want = pushed(120);
    let mut reader = RecordReader::open(&path).unwrap();
    let mut got = Vec::new();
    while let Some(m) = reader.next_record().unwrap() {
        assert_eq!(m.log_time_ns, m.record.t_us() * 1000);
        got.push(m.record);
    }
    assert_eq!(got.len(), want.len());
    let mut exact = 0;
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        if g == w {
            exact += 1;
        } else {
            // Only a float can differ, and by one ulp at most (serde_json's default parser
            // on a 17-digit number); frames, calls, cycles and events are exact.
            let (g, w) = match (g, w) {
                (Record::Chain(g), Record::Chain(w)) => {
                    (serde_json::to_value(g), serde_json::to_value(w))
                }
                (Record::Pose(g), Record::Pose(w)) => {
                    (serde_json::to_value(g), serde_json::to_value(w))
                }
                _ => panic!("record {i}: {g:?} != {w:?}"),
            };
            same_but_an_ulp(&g.unwrap(), &w.unwrap(), &format!("record {i}"));
        }
    }
    assert!(
        exact > want.len() * 3 / 4,
        "{exact} of {} exact",
        want.len()
    );
    let contents = reader.finish();
    assert!(contents.truncated.is_none());
    assert!(contents.metadata(runlog::META_RUN_STATS).is_some());
    // Every event twice (`/events` and `/log`), the copy skipped.
    let events = want
        .iter()
        .filter(|r| matches!(r, Record::Event(_)))
        .count() as u64;
    assert_eq!(contents.messages, want.len() as u64 + events);
}

/// `a` and `b` are the same JSON but for floats one ulp apart.
fn same_but_an_ulp(a: &serde_json::Value, b: &serde_json::Value, at: &str) {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(x.len(), y.len(), "{at}");
            for (k, v) in x {
                same_but_an_ulp(v, &y[k], &format!("{at}.{k}"));
            }
        }
        (Value::Number(x), Value::Number(y)) if x.is_f64() || y.is_f64() => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(x.to_bits().abs_diff(y.to_bits()) <= 1, "{at}: {x} vs {y}");
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

#[test]
fn a_record_with_short_numbers_reads_back_bit_for_bit() {
    let dir = tempdir();
    let path = dir.path().join("short.mcap");
    let (mut p, logger) = runlog::RunLogger::create(&path, &common::metadata()).unwrap();
    let chain = common::chain_record(2000, 2, 0.125);
    let pose = runlog::PoseRecord {
        t_us: 2000,
        which: runlog::PoseSource::Actual,
        y_mm: 29.987654321,
        z_mm: -30.5,
        beta_deg: f64::NAN,
    };
    assert!(p.push(Record::Chain(chain)));
    assert!(p.push(Record::Pose(pose)));
    drop(p);
    logger.finish().unwrap();
    let got: Vec<Record> = RecordReader::open(&path)
        .unwrap()
        .map(|m| m.unwrap().record)
        .collect();
    assert_eq!(got[0], Record::Chain(chain));
    let Record::Pose(back) = got[1] else {
        panic!("{got:?}")
    };
    assert_eq!((back.y_mm, back.z_mm), (29.987654321, -30.5));
    assert!(back.beta_deg.is_nan(), "null reads back as NaN");
}

#[test]
fn frame_records_read_back_as_the_frames_logged() {
    let dir = tempdir();
    let path = dir.path().join("frames.mcap");
    write_log(&path, 30, &LogConfig::default());
    let reader = RecordReader::open(&path)
        .unwrap()
        .only(&[RecordKind::Frame]);
    let mut n = 0;
    for (m, w) in reader.zip(pushed(30).iter().filter_map(|r| match r {
        Record::Frame(f) => Some(*f),
        _ => None,
    })) {
        let Record::Frame(f) = m.unwrap().record else {
            panic!("only frames were asked for")
        };
        let frame = Frame::try_from(&f).unwrap();
        assert_eq!(
            frame,
            Frame::new(CanId::std(w.id as u16), w.payload()).unwrap()
        );
        let t = f.traced().unwrap();
        assert_eq!((t.at.as_micros(), t.dir), (w.t_us, w.dir));
        n += 1;
    }
    assert_eq!(n, 30 * 10);
}

#[test]
fn only_the_kinds_asked_for_are_read_and_a_cut_file_says_where_it_stops() {
    let dir = tempdir();
    let path = dir.path().join("chains.mcap");
    let config = LogConfig {
        chunk_size: 16 << 10,
        ..LogConfig::default()
    };
    write_log(&path, 200, &config);
    let kinds = |path: &std::path::Path| {
        let mut reader = RecordReader::open(path)
            .unwrap()
            .only(&[RecordKind::Chain, RecordKind::Call]);
        let mut seen = Vec::new();
        for m in reader.by_ref() {
            seen.push(m.unwrap().record.kind());
        }
        (seen, reader.finish())
    };
    let (seen, contents) = kinds(&path);
    assert!(
        seen.iter()
            .all(|k| matches!(k, RecordKind::Chain | RecordKind::Call))
    );
    assert_eq!(seen.len(), 200 * 5);
    assert!(contents.truncated.is_none());
    let cut_path = dir.path().join("cut.mcap");
    cut(
        &path,
        &cut_path,
        std::fs::metadata(&path).unwrap().len() / 2,
    );
    let (cut_seen, contents) = kinds(&cut_path);
    assert!(!cut_seen.is_empty() && cut_seen.len() < seen.len());
    assert_eq!(cut_seen[..], seen[..cut_seen.len()]);
    assert!(contents.truncated.is_some());
}

/// A file with one `/can/frames` channel holding `messages`.
fn frames_file(path: &std::path::Path, messages: &[&str]) {
    let mut buf = Cursor::new(Vec::new());
    {
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .create(&mut buf)
            .unwrap();
        let schema = w
            .add_schema("hilgate.CanFrame", "jsonschema", b"{}")
            .unwrap();
        let ch = w
            .add_channel(schema, "/can/frames", "json", &Default::default())
            .unwrap();
        for (i, m) in messages.iter().enumerate() {
            let header = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: i as u32,
                log_time: 1000 * i as u64,
                publish_time: 1000 * i as u64,
            };
            w.write_to_known_channel(&header, m.as_bytes()).unwrap();
        }
        w.finish().unwrap();
    }
    std::fs::write(path, buf.into_inner()).unwrap();
}

#[test]
fn a_malformed_record_is_a_typed_error_naming_topic_and_message() {
    let dir = tempdir();
    let path = dir.path().join("bad.mcap");
    frames_file(
        &path,
        &[
            r#"{"t_us":0,"dir":"tx","id":128,"extended":false,"rtr":false,"len":0,"data":[]}"#,
            r#"{"t_us":1,"dir":"rx","id":385,"extended":false,"rtr":false,"len":3,"data":[1]}"#,
        ],
    );
    let mut reader = RecordReader::open(&path).unwrap();
    let first = reader.next_record().unwrap().unwrap().record;
    let Record::Frame(f) = first else {
        panic!("{first:?}")
    };
    assert_eq!((f.dir, f.id), (Direction::Tx, 0x80));
    let err = reader.next_record().unwrap_err();
    let ReadError::Decode {
        ref topic,
        schema,
        message,
        ..
    } = err
    else {
        panic!("{err:?}")
    };
    assert_eq!(
        (topic.as_str(), schema, message),
        ("/can/frames", "hilgate.CanFrame", 2)
    );
    let text = err.to_string();
    assert!(text.contains("len 3 with 1 data bytes"), "{text}");
    assert!(text.contains("docs/mcap.md"), "{text}");
    // The reader stops at the error.
    assert!(reader.next_record().unwrap().is_none());
}

#[test]
fn a_frame_record_with_an_identifier_too_wide_is_no_frame() {
    let dir = tempdir();
    let path = dir.path().join("wide.mcap");
    frames_file(
        &path,
        &[r#"{"t_us":5,"dir":"rx","id":4096,"extended":false,"rtr":false,"len":1,"data":[7]}"#],
    );
    let m = RecordReader::open(&path).unwrap().next().unwrap().unwrap();
    let Record::Frame(f) = m.record else {
        panic!("{m:?}")
    };
    let r: FrameRecord = f;
    assert_eq!(
        Frame::try_from(&r),
        Err(FrameRecordError::Identifier {
            id: 0x1000,
            extended: false
        })
    );
}
