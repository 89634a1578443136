//! `hil-sim --bus` against the configured buses: how many, and what is refused (exit 2)
//! before any socket opens.

use std::process::Command;

fn hil_sim(args: &[&str]) -> (Option<i32>, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_hil-sim"))
        .args(args)
        .output()
        .expect("run hil-sim");
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn bus_flags_that_do_not_fit_the_configured_buses_are_refused() {
    let (code, err) = hil_sim(&[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--bus IFACE is needed"), "{err}");

    let dir = std::env::temp_dir().join(format!("hil-sim-buses-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = hilgate_config::DEFAULT_TOML.replacen(
        "\n[[canopen.drive]]\nchain = 1\n",
        "\n[[canopen.bus]]\nname = \"vcan0\"\nbitrate_bps = 1000000\n\n\
         [[canopen.bus]]\nname = \"vcan1\"\nbitrate_bps = 1000000\n\n\
         [[canopen.drive]]\nchain = 1\n",
        1,
    );
    let mut text = text;
    for (n, bus) in [(1, "vcan0"), (2, "vcan0"), (3, "vcan1"), (4, "vcan1")] {
        let line = format!("chain = {n}\nnode_id = {n}\n");
        text = text.replacen(&line, &format!("{line}bus = \"{bus}\"\n"), 1);
    }
    let text = text.replacen(
        "[canopen.vision]\nnode_id = 10\n",
        "[canopen.vision]\nnode_id = 10\nbus = \"vcan1\"\n",
        1,
    );
    let file = dir.join("two.toml");
    std::fs::write(&file, text).unwrap();
    let (code, err) = hil_sim(&["--config", file.to_str().unwrap(), "--bus", "vcan0"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("--bus given 1 time(s): the configuration has 2 bus(es)"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
