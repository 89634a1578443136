//! Dump an EDS as this crate reads it, as JSON on stdout: every object and sub-object of the
//! dictionary built for a node (index, sub-index, names, data type, access type, default
//! value with `$NODEID` resolved, PDO mappable, limits), and the dummy usage.
//! `tests/python/check_eds_differential.py` compares it with python-canopen's `import_od`.
//!
//!     cargo run -p hilgate-canopen --example eds_dump -- config/drive.eds 1

use std::fmt::Write as _;
use std::process::ExitCode;

use canopen::NodeId;
use canopen::eds::Eds;
use canopen::od::{DataType, ObjectDictionary, SubObjectRef, Value};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [path, node] = args.as_slice() else {
        eprintln!("usage: eds_dump FILE.eds NODE_ID");
        return ExitCode::from(2);
    };
    let node = match node.parse::<u8>().ok().and_then(NodeId::new) {
        Some(n) => n,
        None => {
            eprintln!("{node:?} is not a node ID (1..=127)");
            return ExitCode::from(2);
        }
    };
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{path}: {e}");
            return ExitCode::from(2);
        }
    };
    let dump = Eds::parse(&text)
        .map_err(|e| e.to_string())
        .and_then(|eds| {
            let od = ObjectDictionary::from_eds(&eds, node).map_err(|e| e.to_string())?;
            Ok(to_json(&eds, &od))
        });
    match dump {
        Ok(json) => {
            println!("{json}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{path}: {e}");
            ExitCode::FAILURE
        }
    }
}

fn to_json(eds: &Eds, od: &ObjectDictionary) -> String {
    let mut out = String::from("{\"dummies\": [");
    let dummies: Vec<String> = (1..=7)
        .filter(|&c| od.dummy_supported(c))
        .map(|c| c.to_string())
        .collect();
    out.push_str(&dummies.join(", "));
    out.push_str("], \"objects\": [\n");
    let mut first = true;
    for obj in od.objects() {
        for sub in obj.subs() {
            if !first {
                out.push_str(",\n");
            }
            first = false;
            // Whether the file gives a DefaultValue (the dictionary starts from 0 without one).
            let declared = eds
                .object(obj.index())
                .and_then(|o| o.subs.iter().find(|s| s.sub == sub.sub()))
                .is_some_and(|s| s.default_value.is_some());
            let _ = write!(
                out,
                "  {{\"index\": {}, \"sub\": {}, \"object_name\": {}, \"name\": {}, \"object_type\": {}, \
                 \"data_type\": {}, \"access\": {}, \"default\": {}, \"pdo_mappable\": {}, \
                 \"low\": {}, \"high\": {}}}",
                obj.index(),
                sub.sub(),
                string(obj.name()),
                string(sub.name()),
                match obj.kind() {
                    canopen::od::ObjectKind::Var => 7,
                    canopen::od::ObjectKind::Array => 8,
                    canopen::od::ObjectKind::Record => 9,
                },
                sub.data_type().code(),
                string(sub.access().as_str()),
                if declared {
                    default(&sub)
                } else {
                    "null".to_owned()
                },
                sub.pdo_mappable(),
                sub.low_limit().map_or("null".to_owned(), number),
                sub.high_limit().map_or("null".to_owned(), number),
            );
        }
    }
    out.push_str("\n]}");
    out
}

fn default(sub: &SubObjectRef<'_>) -> String {
    if let Some(v) = sub.default_value() {
        return number(v);
    }
    match sub.data_type() {
        DataType::VisibleString | DataType::UnicodeString => {
            string(&String::from_utf8_lossy(sub.bytes()))
        }
        _ => {
            let hex: String = sub.bytes().iter().map(|b| format!("{b:02x}")).collect();
            format!("{{\"hex\": \"{hex}\"}}")
        }
    }
}

/// Integers as integers, reals as the f64 of their value (shortest round-trip form).
fn number(v: Value) -> String {
    match v {
        Value::Bool(b) => u8::from(b).to_string(),
        Value::F32(x) => format!("{:?}", f64::from(x)),
        Value::F64(x) => format!("{x:?}"),
        other => other
            .as_i64()
            .map(|i| i.to_string())
            .or_else(|| other.as_u64().map(|u| u.to_string()))
            .unwrap_or_else(|| "null".to_owned()),
    }
}

fn string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if u32::from(c) < 0x20 => {
                let _ = write!(out, "\\u{:04x}", u32::from(c));
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}
