//! Diagnostics from the command line (src/diag.rs, docs/diagnostics.md): `RUST_LOG`, `-v`,
//! `-q` and `--log-format json` on a real run of the binary, and the run's diagnostics in its
//! MCAP log.

use std::process::{Command, Output};

use runlog::{Record, RecordKind, RecordReader};
use serde_json::Value;

mod support;
use support::scratch;

/// `hilgate run` in process (lockstep unless `flags` say), 0.2 s of motion, no figures.
fn run(name: &str, env: &[(&str, &str)], flags: &[&str]) -> (Output, std::path::PathBuf) {
    let out = scratch("diagnostics", name);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_hilgate"));
    cmd.env_remove("RUST_LOG").envs(env.iter().copied());
    cmd.args(["run", "--duration-s", "0.2", "--no-plots", "--out"])
        .arg(&out)
        .args(["--name", "r"])
        .args(flags);
    let o = cmd.output().expect("run hilgate");
    (o, out.join("r"))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn rust_log_debug_shows_the_start_up_as_structured_events() {
    let (o, _) = run("debug", &[("RUST_LOG", "debug")], &[]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    for line in [
        "hilgate: info: phase changed t_us=",
        "phase=Boot",
        "hilgate: info: node seen t_us=",
        "hilgate: info: node configured t_us=",
        "hilgate: info: drive enabled t_us=",
        "chain=4",
        "hilgate: info: run completed",
    ] {
        assert!(err.contains(line), "no `{line}` in:\n{err}");
    }
    // Every line is one event of the text format.
    for l in err.lines() {
        assert!(l.starts_with("hilgate: "), "{l}");
    }
}

#[test]
fn log_format_json_prints_one_object_per_line_with_the_fields() {
    let (o, _) = run("json", &[], &["-v", "--log-format", "json"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    let events: Vec<Value> = err
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect();
    assert!(!events.is_empty(), "-v shows the start-up");
    for e in &events {
        assert!(e["level"].is_string() && e["message"].is_string(), "{e}");
        assert!(e["timestamp"].is_string(), "{e}");
    }
    let seen: Vec<&Value> = events
        .iter()
        .filter(|e| e["message"] == "node seen")
        .collect();
    assert!(
        seen.len() >= 5,
        "four drives and the vision node: {events:?}"
    );
    for e in &seen {
        assert_eq!(e["level"], "INFO", "{e}");
        assert_eq!(e["target"], "hilgate::events", "{e}");
        assert!(
            e["node"].as_u64().is_some_and(|n| (1..=127).contains(&n)),
            "{e}"
        );
        assert_eq!(e["code"], 2, "{e}");
        assert!(e["t_us"].is_u64(), "{e}");
    }
}

#[test]
fn default_and_quiet_show_no_start_up_and_flags_win_over_rust_log() {
    let (o, _) = run("default", &[], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("info:"), "{}", stderr(&o));
    let (o, _) = run("quiet", &[("RUST_LOG", "debug")], &["-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(stderr(&o), "", "-q: errors only");
}

#[test]
fn a_bad_rust_log_is_bad_input_that_names_it() {
    let (o, folder) = run("bad", &[("RUST_LOG", "hilgate=loud")], &[]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("RUST_LOG `hilgate=loud`"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(!folder.exists(), "no run was made");
}

#[test]
fn a_paced_runs_diagnostics_land_in_its_log_once() {
    // A refused CPU pin is a diagnostic of the run (not a gateway event): on stderr and in
    // run.mcap /events (and so /log); the gateway's own events are in the log once.
    let (o, folder) = run("paced", &[], &["--realtime", "--rt-cpu", "1000"]);
    let err = stderr(&o);
    // A paced run on a loaded test machine may fault (missed TPDOs): what is checked here is
    // where its diagnostics go, so completed (0) and faulted (1) both do.
    assert!(matches!(o.status.code(), Some(0 | 1)), "{err}");
    assert!(
        err.contains("hilgate: warning: pinning to CPU 1000 refused"),
        "{err}"
    );
    assert!(err.contains("errno=EINVAL"), "{err}");
    let mut refused = 0;
    let mut ended = 0;
    for m in RecordReader::open(folder.join("run.mcap"))
        .expect("run.mcap")
        .only(&[RecordKind::Event])
    {
        let Record::Event(e) = m.expect("a record").record else {
            continue;
        };
        let text = e.text.as_str();
        if text.starts_with("pinning to CPU 1000 refused") {
            refused += 1;
            assert_eq!(e.level, runlog::Level::Warn, "{text}");
            assert!(text.contains("errno=EINVAL"), "{text}");
            assert!(text.contains("thread=hilgate-rt"), "{text}");
        }
        if e.code == 20 {
            ended += 1;
        }
    }
    assert_eq!(refused, 1, "the refusal is in the log once");
    assert_eq!(
        ended, 1,
        "the gateway's events (its end) are not logged twice"
    );
}
