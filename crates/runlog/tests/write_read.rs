//! A log with every record kind, read back with the mcap crate: topics, schemas, counts,
//! decoded values, metadata.

mod common;

use std::collections::BTreeSet;

use common::*;
use runlog::{
    ChainRecord, EventText, Level, LogConfig, PoseRecord, PoseSource, Record, RunLogger, TOPICS,
};
use serde_json::{Value, json};

/// A minimal JSON Schema check for what our schemas use: type (with "null"), enum,
/// minimum/maximum, required, nested properties, array items, maxItems/maxLength.
fn validate(schema: &Value, v: &Value, at: &str) {
    if let Some(t) = schema.get("type") {
        let types: Vec<&str> = match t {
            Value::String(s) => vec![s.as_str()],
            Value::Array(a) => a.iter().map(|x| x.as_str().unwrap()).collect(),
            _ => panic!("{at}: bad type {t}"),
        };
        let ok = types.iter().any(|t| match *t {
            "null" => v.is_null(),
            "boolean" => v.is_boolean(),
            "integer" => v.is_i64() || v.is_u64(),
            "number" => v.is_number(),
            "string" => v.is_string(),
            "array" => v.is_array(),
            "object" => v.is_object(),
            other => panic!("{at}: unknown type {other}"),
        });
        assert!(ok, "{at}: {v} is not {types:?}");
    }
    if let Some(e) = schema.get("enum") {
        assert!(e.as_array().unwrap().contains(v), "{at}: {v} not in {e}");
    }
    if let (Some(min), Some(x)) = (schema.get("minimum").and_then(Value::as_f64), v.as_f64()) {
        assert!(x >= min, "{at}: {x} < {min}");
    }
    if let (Some(max), Some(x)) = (schema.get("maximum").and_then(Value::as_f64), v.as_f64()) {
        assert!(x <= max, "{at}: {x} > {max}");
    }
    if let (Some(n), Some(s)) = (schema.get("maxLength").and_then(Value::as_u64), v.as_str()) {
        assert!(s.chars().count() as u64 <= n, "{at}: string too long");
    }
    if let Some(obj) = v.as_object() {
        for r in schema
            .get("required")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            assert!(obj.contains_key(r.as_str().unwrap()), "{at}: missing {r}");
        }
        if let Some(props) = schema.get("properties").and_then(Value::as_object) {
            for (k, sub) in props {
                if let Some(x) = obj.get(k) {
                    validate(sub, x, &format!("{at}.{k}"));
                }
            }
        }
    }
    if let (Some(items), Some(arr)) = (schema.get("items"), v.as_array()) {
        if let Some(n) = schema.get("maxItems").and_then(Value::as_u64) {
            assert!(arr.len() as u64 <= n, "{at}: too many items");
        }
        for (i, x) in arr.iter().enumerate() {
            validate(items, x, &format!("{at}[{i}]"));
        }
    }
}

#[test]
fn every_record_kind_round_trips_through_the_mcap_crate() {
    let dir = tempdir();
    let path = dir.path().join("run.mcap");
    let cycles = 120;
    let (mut p, logger) =
        RunLogger::create_with(&path, &metadata(), &LogConfig::default()).unwrap();
    let mut pushed = 0;
    for k in 0..cycles {
        for r in cycle_records(k) {
            assert!(push_wait(&mut p, r));
            pushed += 1;
        }
    }
    // A chain number outside 1..=4 is not written, and counted.
    assert!(p.push(Record::Chain(chain_record(0, 5, 0.0))));
    // A warning with text that must be cut at a character boundary.
    let long = format!("{}é-tail", "x".repeat(119));
    assert!(p.push(Record::event(999_000, Level::Warn, 7, &long)));
    pushed += 1;
    let stats = logger.finish().unwrap();
    assert_eq!(stats.records, pushed);
    assert_eq!(stats.invalid, 1);
    assert_eq!(stats.dropped, 0);
    let events = cycles.div_ceil(50) + 1;
    assert_eq!(stats.messages, pushed + events, "events are written twice");
    assert_eq!(stats.bytes, std::fs::metadata(&path).unwrap().len());
    assert_eq!(stats.t_us_range, Some((0, 999_000)));

    // Schemas and channels, from the summary.
    let summary = summary(&path);
    let declared: BTreeSet<(&str, &str)> = summary
        .channels
        .values()
        .map(|c| (c.topic.as_str(), c.schema.as_ref().unwrap().name.as_str()))
        .collect();
    let contract: BTreeSet<(&str, &str)> =
        TOPICS.iter().map(|t| (t.topic, t.schema_name)).collect();
    assert_eq!(declared, contract);
    for c in summary.channels.values() {
        assert_eq!(c.message_encoding, "json");
        let s = c.schema.as_ref().unwrap();
        assert_eq!(s.encoding, "jsonschema");
        let schema: Value = serde_json::from_slice(&s.data).expect("schema is JSON");
        assert_eq!(
            schema["$schema"],
            "https://json-schema.org/draft/2020-12/schema"
        );
        assert_eq!(schema["type"], "object");
        assert_eq!(schema["title"], s.name);
        let props = schema["properties"].as_object().unwrap();
        for r in schema["required"].as_array().unwrap() {
            assert!(props.contains_key(r.as_str().unwrap()), "{}: {r}", s.name);
        }
        assert_eq!(runlog::schema(&s.name).unwrap(), schema);
    }
    let st = summary.stats.as_ref().unwrap();
    assert_eq!(st.message_count, stats.messages);
    assert_eq!(u64::from(st.chunk_count), stats.chunks);

    // Every message: counts per topic, JSON valid against its schema, times.
    let msgs = read_messages(&path);
    let c = counts(&msgs);
    assert_eq!(c["/can/frames"], 10 * cycles);
    for t in [
        "/pose/desired",
        "/pose/actual",
        "/pose/measured",
        "/chain/1",
        "/chain/4",
        "/cycle",
    ] {
        assert_eq!(c[t], cycles, "{t}");
    }
    assert_eq!(c["/events"], events);
    assert_eq!(c["/log"], events);
    for m in &msgs {
        let schema: Value = serde_json::from_slice(
            &summary
                .schemas
                .values()
                .find(|s| s.name == m.schema_name)
                .unwrap()
                .data,
        )
        .unwrap();
        validate(&schema, &m.json, &m.topic);
        assert_eq!(m.publish_time, m.log_time);
        if let Some(t) = m.json.get("t_us") {
            assert_eq!(m.log_time, t.as_u64().unwrap() * 1000, "{}", m.topic);
        }
    }
    // Per-topic sequence numbers count from 0.
    let seqs: Vec<u32> = msgs
        .iter()
        .filter(|m| m.topic == "/chain/2")
        .map(|m| m.sequence)
        .collect();
    assert_eq!(seqs, (0..cycles as u32).collect::<Vec<_>>());

    // Decoded values.
    let at = |topic: &str, t_us: u64| {
        msgs.iter()
            .find(|m| m.topic == topic && m.log_time == t_us * 1000)
            .unwrap()
            .json
            .clone()
    };
    let tpdo = msgs
        .iter()
        .find(|m| m.topic == "/can/frames" && m.json["id"] == 0x183 && m.log_time == 4_000_000)
        .unwrap();
    assert_eq!(
        tpdo.json,
        json!({"t_us": 4000, "dir": "rx", "id": 0x183, "extended": false, "rtr": false, "len": 8,
               "data": [0x37, 0x16, 1, 2, 3, 4, 5, 6]})
    );
    let sync = msgs
        .iter()
        .find(|m| m.topic == "/can/frames" && m.json["id"] == 0x80)
        .unwrap();
    assert_eq!(
        (
            sync.json["len"].clone(),
            sync.json["data"].clone(),
            sync.json["dir"].clone()
        ),
        (json!(0), json!([]), json!("tx"))
    );
    let Record::Pose(want) = cycle_records(3)[11] else {
        panic!()
    };
    let got: PoseRecordJson = serde_json::from_value(at("/pose/actual", 6000)).unwrap();
    assert_eq!(want.which, PoseSource::Actual);
    assert_eq!(got.which, "actual");
    for (a, b) in [
        (got.y_mm, want.y_mm),
        (got.z_mm, want.z_mm),
        (got.beta_deg, want.beta_deg),
    ] {
        assert!(close(a, b), "{a} vs {b}");
    }
    let chain4 = at("/chain/4", 10_000);
    let want: ChainRecord = chain_record(10_000, 4, 5.0 * 1e-3);
    assert_json_close(&chain4, &serde_json::to_value(want).unwrap());
    assert_eq!(chain4["mode"], "cst");
    assert_eq!(at("/chain/1", 10_000)["mode"], "csv");
    assert_eq!(at("/chain/3", 10_000)["target"], 3000);
    let cycle = at("/cycle", 194_000);
    assert_eq!(cycle["cycle"], 97);
    assert_eq!(cycle["overrun"], true);
    assert_eq!(
        cycle["queue_dropped"], 0,
        "push replaces the caller's value"
    );
    assert_eq!(cycle["wake_latency_ns"], -3000 + 6000);
    let ev = at("/events", 100_000);
    assert_eq!(
        ev,
        json!({"t_us": 100_000, "level": "info", "code": 100, "text": "cycle 50 reached", "truncated": false})
    );
    let log = at("/log", 100_000);
    assert_eq!(
        log,
        json!({"timestamp": {"sec": 0, "nsec": 100_000_000}, "level": 2, "message": "[100] cycle 50 reached",
               "name": "hilgate", "file": "", "line": 0})
    );
    let warn = at("/events", 999_000);
    assert_eq!(warn["text"], "x".repeat(119));
    assert_eq!(warn["truncated"], true);
    assert_eq!(warn["level"], "warn");
    assert_eq!(at("/log", 999_000)["level"], 3);
    assert_eq!(EventText::new(&long).as_str(), "x".repeat(119));

    // Metadata: config, run, run_stats.
    let bytes = std::fs::read(&path).unwrap();
    let names: Vec<&str> = summary
        .metadata_indexes
        .iter()
        .map(|m| m.name.as_str())
        .collect();
    assert_eq!(names, ["config", "run", "run_stats"]);
    let meta = |i: usize| {
        mcap::read::metadata(&bytes, &summary.metadata_indexes[i])
            .unwrap()
            .metadata
    };
    assert_eq!(meta(0)["toml"], CONFIG_TOML);
    let run = meta(1);
    assert_eq!(run["controller"], "asmc");
    assert_eq!(run["seed"], "7");
    assert_eq!(run["git_describe"], "v0.1.0-3-gabcdef0");
    assert_eq!(run["time_base"], "sync");
    assert_eq!(run["mode"], "lockstep");
    assert_eq!(run["hilgate_version"], env!("CARGO_PKG_VERSION"));
    let rs = meta(2);
    assert_eq!(rs["records"], pushed.to_string());
    assert_eq!(rs["queue_dropped"], "0");
    assert_eq!(rs["invalid"], "1");
}

/// Equal up to float parsing (serde_json may be off by an ulp without `float_roundtrip`).
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
}

fn assert_json_close(a: &Value, b: &Value) {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(x.keys().collect::<Vec<_>>(), y.keys().collect::<Vec<_>>());
            for (k, v) in x {
                assert_json_close(v, &y[k]);
            }
        }
        (Value::Number(x), Value::Number(y)) if x.is_f64() || y.is_f64() => {
            assert!(
                close(x.as_f64().unwrap(), y.as_f64().unwrap()),
                "{x} vs {y}"
            );
        }
        _ => assert_eq!(a, b),
    }
}

#[derive(serde::Deserialize)]
struct PoseRecordJson {
    which: String,
    y_mm: f64,
    z_mm: f64,
    beta_deg: f64,
}

#[test]
fn non_finite_numbers_are_written_as_null() {
    let dir = tempdir();
    let path = dir.path().join("nan.mcap");
    let (mut p, logger) = RunLogger::create(&path, &metadata()).unwrap();
    p.push(Record::Pose(PoseRecord {
        t_us: 1,
        which: PoseSource::Measured,
        y_mm: f64::NAN,
        z_mm: f64::INFINITY,
        beta_deg: 1.5,
    }));
    logger.finish().unwrap();
    let msgs = read_messages(&path);
    assert_eq!(msgs.len(), 1);
    assert_eq!(
        msgs[0].json,
        json!({"t_us": 1, "which": "measured", "y_mm": null, "z_mm": null, "beta_deg": 1.5})
    );
}

#[test]
fn non_rt_senders_and_the_producer_log_into_one_file() {
    let dir = tempdir();
    let path = dir.path().join("senders.mcap");
    let (mut p, logger) = RunLogger::create(&path, &metadata()).unwrap();
    let sender = logger.sender();
    // Start-up code logs before the RT thread runs.
    assert!(sender.event(0, Level::Info, 1, "start-up"));
    assert!(p.push(Record::event(
        1,
        Level::Info,
        2,
        "producer before the RT thread"
    )));
    let threads: Vec<_> = (0..3u64)
        .map(|i| {
            let s = sender.clone();
            std::thread::spawn(move || {
                for k in 0..100 {
                    assert!(s.send(Record::event(10 + k, Level::Warn, 3 + i as u16, "worker")));
                }
            })
        })
        .collect();
    let rt = std::thread::spawn(move || {
        for k in 0..100 {
            assert!(push_wait(
                &mut p,
                Record::event(1000 + k, Level::Error, 9, "rt")
            ));
        }
        p
    });
    for t in threads {
        t.join().unwrap();
    }
    let p = rt.join().unwrap();
    let stats = logger.finish().unwrap();
    assert_eq!(stats.records, 2 + 300 + 100);
    assert!(!sender.try_send(Record::event(0, Level::Info, 0, "after finish")));
    assert!(p.is_abandoned());
    let c = counts(&read_messages(&path));
    assert_eq!(c["/events"], 402);
    assert_eq!(c["/log"], 402);
}

#[test]
fn dropping_the_logger_still_writes_a_summary() {
    let dir = tempdir();
    let path = dir.path().join("dropped.mcap");
    {
        let (mut p, _logger) = RunLogger::create(&path, &metadata()).unwrap();
        for r in cycle_records(1) {
            p.push(r);
        }
    }
    let s = summary(&path);
    assert_eq!(
        s.stats.unwrap().message_count,
        cycle_records(1).len() as u64
    );
}

#[test]
fn a_bad_path_or_configuration_is_an_error_not_a_panic() {
    let dir = tempdir();
    let err = RunLogger::create(dir.path().join("no/such/dir/run.mcap"), &metadata()).unwrap_err();
    assert!(err.to_string().starts_with("cannot create"), "{err}");
    let bad = LogConfig {
        queue_capacity: 1,
        ..LogConfig::default()
    };
    let err = RunLogger::create_with(dir.path().join("x.mcap"), &metadata(), &bad).unwrap_err();
    assert!(err.to_string().contains("queue_capacity"), "{err}");
}

#[test]
fn read_messages_gives_every_message_in_file_order_and_stops_at_a_cut() {
    let dir = tempdir();
    let path = dir.path().join("order.mcap");
    let config = LogConfig {
        chunk_size: 16 << 10,
        ..LogConfig::default()
    };
    write_log(&path, 200, &config);
    let want = read_messages(&path);
    let mut got = Vec::new();
    let contents = runlog::read_messages(&path, |m| {
        got.push((
            m.topic.to_owned(),
            m.log_time_ns,
            serde_json::from_slice::<Value>(m.data).unwrap(),
        ))
    })
    .unwrap();
    assert!(contents.truncated.is_none());
    assert_eq!(contents.messages, want.len() as u64);
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        assert_eq!((&g.0, g.1, &g.2), (&w.topic, w.log_time, &w.json));
    }
    assert!(contents.metadata("config").is_some());
    assert!(contents.metadata("run_stats").is_some());
    // A cut file: a prefix of the same messages, and where it stops.
    let cut_path = dir.path().join("cut.mcap");
    let len = std::fs::metadata(&path).unwrap().len();
    cut(&path, &cut_path, len / 2);
    let mut n = 0usize;
    let contents = runlog::read_messages(&cut_path, |m| {
        assert_eq!(m.topic, want[n].topic);
        n += 1;
    })
    .unwrap();
    assert!(contents.truncated.is_some());
    assert!(n > 0 && n < want.len(), "{n} of {}", want.len());
    assert!(contents.metadata("run_stats").is_none());
}

#[test]
fn chunks_are_zstd_by_default_and_hold_the_same_messages_as_uncompressed_ones() {
    let dir = tempdir();
    let (zstd, plain) = (dir.path().join("zstd.mcap"), dir.path().join("none.mcap"));
    let small = LogConfig {
        chunk_size: 64 << 10,
        ..LogConfig::default()
    };
    assert_eq!(small.compression, runlog::Compression::Zstd);
    let z = write_log(&zstd, 300, &small);
    let n = write_log(
        &plain,
        300,
        &LogConfig {
            compression: runlog::Compression::None,
            ..small.clone()
        },
    );
    let compression_of = |path: &std::path::Path| -> BTreeSet<String> {
        summary(path)
            .chunk_indexes
            .iter()
            .map(|ci| ci.compression.clone())
            .collect()
    };
    assert_eq!(compression_of(&zstd), BTreeSet::from(["zstd".to_string()]));
    assert_eq!(compression_of(&plain), BTreeSet::from([String::new()]));
    assert!(z.chunks > 1, "{} chunks", z.chunks);
    assert!(
        z.bytes * 4 < n.bytes,
        "zstd {} bytes vs uncompressed {}",
        z.bytes,
        n.bytes
    );
    let (a, b) = (read_messages(&zstd), read_messages(&plain));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(
            (&x.topic, x.log_time, x.sequence),
            (&y.topic, y.log_time, y.sequence)
        );
        assert_eq!(x.json, y.json);
    }
    // The crate's own readers decompress too.
    let records = |path: &std::path::Path| {
        runlog::RecordReader::open(path)
            .unwrap()
            .map(|r| r.unwrap().record)
            .collect::<Vec<_>>()
    };
    let (ra, rb) = (records(&zstd), records(&plain));
    assert_eq!(ra.len() as u64, z.records);
    assert_eq!(ra.len(), rb.len());
    assert_eq!(runlog::info(&zstd).unwrap().chunk_count, z.chunks);
}
