//! Every message of a run.mcap validates against its channel's JSON Schema (draft 2020-12),
//! with a real validator (`boon`), not the crate's own reading code: a short lockstep
//! run of the `hilgate` binary (and its comparison run), and the edge-case sample log of
//! crates/runlog/tests/sample.rs (null for NaN, a cut UTF-8 text, an error event, an extended
//! RTR frame). Every schema is itself valid against the draft 2020-12 meta-schema, and a
//! message that breaks its schema is caught.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use boon::{Compiler, Draft, SchemaIndex, Schemas};
use serde_json::{Value, json};

mod support;
use support::hilgate;

#[path = "../crates/runlog/tests/common/mod.rs"]
mod runlog_common;

const DRAFT_2020_12: &str = "https://json-schema.org/draft/2020-12/schema";

/// The compiled schemas of one file.
struct Validator {
    schemas: Schemas,
    compiler: Compiler,
}

/// A channel's schema, compiled, with its name.
struct Schema {
    name: String,
    index: SchemaIndex,
}

impl Validator {
    fn new() -> Validator {
        let mut compiler = Compiler::new();
        compiler.set_default_draft(Draft::V2020_12);
        Validator {
            schemas: Schemas::new(),
            compiler,
        }
    }

    /// Compiles a schema of the file: it must say draft 2020-12 and be valid against its
    /// meta-schema (boon checks that when it compiles).
    fn compile(&mut self, name: &str, encoding: &str, data: &[u8]) -> Schema {
        assert_eq!(encoding, "jsonschema", "{name}: schema encoding");
        let doc: Value = serde_json::from_slice(data)
            .unwrap_or_else(|e| panic!("{name}: the schema is not JSON: {e}"));
        assert_eq!(doc["$schema"], DRAFT_2020_12, "{name}: $schema");
        let url = format!("urn:hilgate:{name}");
        self.compiler.add_resource(&url, doc).unwrap();
        let index = self
            .compiler
            .compile(&url, &mut self.schemas)
            .unwrap_or_else(|e| panic!("{name}: not a valid draft 2020-12 schema: {e:#}"));
        Schema {
            name: name.to_string(),
            index,
        }
    }

    /// Why `msg` breaks `schema`, if it does.
    fn check(&self, schema: &Schema, msg: &Value) -> Option<String> {
        self.schemas
            .validate(msg, schema.index)
            .err()
            .map(|e| format!("{e}"))
    }
}

/// Validates every message of `path` against its channel's schema; returns the messages per
/// topic. Panics with the first few failures (topic, sequence, where in the message, why).
fn validate_file(path: &Path) -> BTreeMap<String, u64> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut v = Validator::new();
    let mut schemas: BTreeMap<u16, Schema> = BTreeMap::new();
    let mut counts = BTreeMap::new();
    let mut failures = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(m.channel.message_encoding, "json", "{}", m.channel.topic);
        let s = m
            .channel
            .schema
            .as_ref()
            .unwrap_or_else(|| panic!("{}: no schema", m.channel.topic));
        let schema = schemas
            .entry(s.id)
            .or_insert_with(|| v.compile(&s.name, &s.encoding, &s.data));
        let msg: Value = serde_json::from_slice(&m.data)
            .unwrap_or_else(|e| panic!("{} #{}: not JSON: {e}", m.channel.topic, m.sequence));
        if let Some(e) = v.check(schema, &msg) {
            failures.push(format!(
                "{} #{} ({}): {e}; message {msg}",
                m.channel.topic, m.sequence, schema.name
            ));
        }
        *counts.entry(m.channel.topic.clone()).or_insert(0u64) += 1;
    }
    assert!(
        failures.is_empty(),
        "{}: {} messages do not validate against their schemas; the first:\n{}",
        path.display(),
        failures.len(),
        failures[..failures.len().min(8)].join("\n")
    );
    counts
}

fn scratch(name: &str) -> PathBuf {
    let d = support::scratch("mcap-schemas", name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn every_message_of_a_lockstep_run_validates_against_its_schema() {
    let out = scratch("run");
    let o = hilgate(&[
        "run",
        "--duration-s",
        "0.4",
        "--json",
        "--out",
        out.to_str().unwrap(),
        "--name",
        "bio",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let run = out.join("bio");
    let mut logs = vec![run.join("run.mcap")];
    logs.extend(
        std::fs::read_dir(&run)
            .unwrap()
            .filter_map(|e| e.ok().map(|e| e.path().join("run.mcap")))
            .filter(|p| p.exists()),
    );
    assert!(logs.len() >= 2, "the run and its comparison run: {logs:?}");
    for log in &logs {
        let counts = validate_file(log);
        for topic in [
            "/can/frames",
            "/pose/desired",
            "/pose/actual",
            "/pose/measured",
        ]
        .into_iter()
        .chain(["/chain/1", "/chain/4", "/cycle", "/events", "/log"])
        .chain(["/gateway/calls", "/tf", "/scene"])
        {
            assert!(
                counts.get(topic).copied().unwrap_or(0) > 0,
                "{}: no message on {topic}: {counts:?}",
                log.display()
            );
        }
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// With `controller.identification` on (biosat), the chain records carry the identification
/// (docs/mcap.md), still validate, and the log replays identical.
#[test]
fn the_identification_of_a_run_with_it_on_validates_against_its_schema() {
    let out = scratch("identification");
    let config = out.join("config.toml");
    let text =
        hilgate_config::DEFAULT_TOML.replacen("identification = false", "identification = true", 1);
    assert_ne!(text, hilgate_config::DEFAULT_TOML);
    std::fs::write(&config, text).unwrap();
    let o = hilgate(&[
        "run",
        "--controller",
        "biosat",
        "--config",
        config.to_str().unwrap(),
        "--duration-s",
        "1.0",
        "--no-plots",
        "--json",
        "--out",
        out.to_str().unwrap(),
        "--name",
        "id",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let log = out.join("id").join("run.mcap");
    validate_file(&log);
    let bytes = std::fs::read(&log).unwrap();
    let mut with = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic.starts_with("/chain/") {
            let msg: Value = serde_json::from_slice(&m.data).unwrap();
            let e = with.entry(m.channel.topic.clone()).or_insert((0u64, 0u64));
            e.0 += 1;
            if let Some(id) = msg.get("identification") {
                e.1 += 1;
                assert!(id["j_kg_m2"].as_f64().unwrap() > 0.0, "{msg}");
            }
        }
    }
    for c in 1..=3 {
        let (n, k) = with[&format!("/chain/{c}")];
        assert!(n > 0 && k == n, "/chain/{c}: {k} of {n} records identified");
    }
    assert_eq!(with["/chain/4"].1, 0, "chain 4 is not identified");
    // The identification runs on what the log records (the drives' TPDOs): it replays bit for
    // bit.
    let r = hilgate(&["replay", "--json", log.to_str().unwrap()]);
    let v: Value = serde_json::from_slice(&r.stdout)
        .unwrap_or_else(|e| panic!("replay JSON ({e}): {}", String::from_utf8_lossy(&r.stderr)));
    assert_eq!(v["comparison"]["identical"], true, "{v}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn every_message_of_the_edge_case_sample_validates_against_its_schema() {
    let dir = scratch("sample");
    let path = dir.join("sample.mcap");
    let stats = runlog_common::write_sample(&path);
    let counts = validate_file(&path);
    assert_eq!(counts.values().sum::<u64>(), stats.messages);
    let topics: BTreeSet<&str> = counts.keys().map(String::as_str).collect();
    // The scene (/tf, /scene) is derived by the run's scene tap, which the sample writer
    // does not install: the lockstep run above validates it.
    let all: BTreeSet<&str> = runlog::TOPICS
        .iter()
        .map(|t| t.topic)
        .filter(|t| !["/tf", "/scene"].contains(t))
        .collect();
    assert_eq!(
        topics, all,
        "every topic of the contract but the scene has messages"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_message_that_breaks_its_schema_is_caught() {
    for (schema, good, bad) in [
        (
            "hilgate.CanFrame",
            json!({"t_us": 1, "dir": "tx", "id": 0x181, "extended": false, "rtr": false,
                   "len": 2, "data": [1, 2]}),
            json!({"t_us": 1, "dir": "sideways", "id": 0x181, "extended": false,
                   "rtr": false, "len": 2, "data": [1, 2]}),
        ),
        (
            "hilgate.Pose",
            json!({"t_us": 1, "which": "measured", "y_mm": null, "z_mm": 1.0, "beta_deg": 0.0}),
            json!({"t_us": 1, "which": "measured", "y_mm": "1", "z_mm": 1.0, "beta_deg": 0.0}),
        ),
        (
            "hilgate.Event",
            json!({"t_us": 1, "level": "warn", "code": 10, "text": "x", "truncated": false}),
            json!({"t_us": 1, "level": "warn", "code": 70000, "text": "x", "truncated": false}),
        ),
        (
            "foxglove.Log",
            json!({"timestamp": {"sec": 1, "nsec": 0}, "level": 2, "message": "[0] x",
                   "name": "hilgate", "file": "", "line": 0}),
            json!({"timestamp": {"sec": 1}, "level": 2, "message": "[0] x",
                   "name": "hilgate", "file": "", "line": 0}),
        ),
    ] {
        let doc = runlog::schema(schema).unwrap();
        let data = serde_json::to_vec(&doc).unwrap();
        let mut v = Validator::new();
        let s = v.compile(schema, "jsonschema", &data);
        assert_eq!(v.check(&s, &good), None, "{schema}: {good}");
        assert!(v.check(&s, &bad).is_some(), "{schema}: {bad} passed");
    }
    // A schema that is not valid draft 2020-12 does not compile.
    let bad = json!({"$schema": DRAFT_2020_12, "type": "object", "properties": {"x": {"type": 5}}});
    let mut compiler = Compiler::new();
    compiler.add_resource("urn:bad", bad).unwrap();
    assert!(compiler.compile("urn:bad", &mut Schemas::new()).is_err());
}
