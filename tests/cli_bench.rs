//! `hilgate bench logging`: bad arguments are a one-line error with exit status 2 (the
//! measurement itself prints figures and asserts nothing; docs/mcap.md, "Cost").

use std::process::Command;

fn bench(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hilgate"))
        .args(["bench", "logging"])
        .args(args)
        .output()
        .expect("run hilgate")
}

#[test]
fn zero_rounds_or_a_bad_duration_is_bad_input() {
    for (args, says) in [
        (&["--rounds", "0"][..], "--rounds 0"),
        (&["--duration-s", "0"][..], "--duration-s 0"),
        (&["--duration-s", "nan"][..], "--duration-s NaN"),
    ] {
        let o = bench(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: one line: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}
