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
