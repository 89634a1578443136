//! Shared by the integration tests that drive the `hilgate` binary.

#![allow(dead_code)] // each test binary uses its own subset

use std::path::PathBuf;
use std::process::{Command, Output};

/// Runs the `hilgate` binary of this build with `args`.
pub(crate) fn hilgate(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hilgate"))
        .args(args)
        .output()
        .expect("run hilgate")
}

/// A fresh (removed, not created) scratch path `hilgate-<suite>-<pid>-<name>` in the temp dir.
pub(crate) fn scratch(suite: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hilgate-{suite}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// `text` (a configuration like config/default.toml) on two 1 Mbit/s buses `a` (vcan0:
/// drives 1, 2) and `b` (vcan1: drives 3, 4 and the vision node on `vision_bus`).
pub(crate) fn two_buses(text: &str, vision_bus: &str) -> String {
    let buses = "[[canopen.bus]]\nname = \"a\"\ninterface = \"vcan0\"\nbitrate_bps = 1000000\n\n\
                 [[canopen.bus]]\nname = \"b\"\ninterface = \"vcan1\"\nbitrate_bps = 1000000\n\n\
                 [[canopen.drive]]\nchain = 1\n";
    let mut t = text.replacen("\n[[canopen.drive]]\nchain = 1\n", &format!("\n{buses}"), 1);
    for (n, bus) in [(1, "a"), (2, "a"), (3, "b"), (4, "b")] {
        let line = format!("chain = {n}\nnode_id = {n}\n");
        assert!(t.contains(&line), "default.toml has no `{line}`");
        t = t.replacen(&line, &format!("{line}bus = \"{bus}\"\n"), 1);
    }
    let vision = "[canopen.vision]\nnode_id = 10\n";
    assert!(t.contains(vision));
    t.replacen(vision, &format!("{vision}bus = \"{vision_bus}\"\n"), 1)
}

/// `base` with its `key = ...` lines replaced by `key = value`; every key must be there
/// (config/default.toml has them all).
pub(crate) fn with_keys(base: &str, changes: &[(&str, &str)]) -> String {
    let key_of = |l: &str| l.split('=').next().map(str::trim).unwrap_or("").to_string();
    for (k, _) in changes {
        assert!(
            base.lines().any(|l| key_of(l) == *k),
            "the configuration has no `{k} = ` line"
        );
    }
    let mut out = String::new();
    for l in base.lines() {
        match changes.iter().find(|(k, _)| key_of(l) == *k) {
            Some((k, v)) => out += &format!("{k} = {v}\n"),
            None => out += &format!("{l}\n"),
        }
    }
    out
}
