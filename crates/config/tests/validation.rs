//! The embedded default loads; bad configurations give errors that name the key.

use hilgate_config::{ConfigError, DEFAULT_TOML, from_toml_str, load_default};

fn with(replace: &str, by: &str) -> String {
    assert!(
        DEFAULT_TOML.contains(replace),
        "default.toml has no `{replace}`"
    );
    DEFAULT_TOML.replacen(replace, by, 1)
}

fn issues(text: &str) -> Vec<String> {
    match from_toml_str(text, "test.toml") {
        Err(ConfigError::Invalid { issues, .. }) => issues.iter().map(|i| i.to_string()).collect(),
        other => panic!("expected validation issues, got {other:?}"),
    }
}

#[test]
fn default_config_is_valid() {
    let c = load_default().expect("the embedded default must be valid");
    assert_eq!(c.canopen.drive.len(), 4);
    assert_eq!(c.drive(4).unwrap().node_id, 4);
    assert_eq!(c.controller.c2, 5.0);
    assert_eq!(c.geometry_si().pitch, 0.004);
}

#[test]
fn unknown_key_is_named_with_its_line() {
    let text = with("pitch_mm = 4.0", "pitch_mm = 4.0\npich_mm = 4.0");
    let err = from_toml_str(&text, "test.toml").unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, ConfigError::Parse { .. }));
    assert!(msg.contains("pich_mm"), "{msg}");
    assert!(msg.contains("unknown field"), "{msg}");
    assert!(msg.contains("line "), "{msg}");
}

#[test]
fn negative_length_names_the_key_and_range() {
    let found = issues(&with("L2_mm = 300.0", "L2_mm = -300.0"));
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(found[0].starts_with("geometry.L2_mm: -300 mm must be a length greater than 0"));
}

#[test]
fn leg_too_short_for_its_offset() {
    let found = issues(&with("L3_mm = 300.0", "L3_mm = 120.0"));
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].contains("geometry.L3_mm: leg 3 is too short for its offset"),
        "{found:?}"
    );
    assert!(found[0].contains("150 mm"), "{found:?}");
}

#[test]
fn a_boot_timeout_within_one_heartbeat_period_is_refused() {
    let text = with(
        "heartbeat_producer_ms = 100",
        "heartbeat_producer_ms = 5000",
    )
    .replacen(
        "heartbeat_consumer_timeout_ms = 300",
        "heartbeat_consumer_timeout_ms = 15000",
        1,
    );
    let found = issues(&text);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].starts_with(
            "canopen.boot_timeout_ms: 5000 ms must be longer than canopen.heartbeat_producer_ms \
             = 5000 ms"
        ),
        "{found:?}"
    );
    let ok = with(
        "heartbeat_producer_ms = 100",
        "heartbeat_producer_ms = 4999",
    )
    .replacen(
        "heartbeat_consumer_timeout_ms = 300",
        "heartbeat_consumer_timeout_ms = 15000",
        1,
    );
    from_toml_str(&ok, "test.toml").expect("4999 ms < 5000 ms");
}

#[test]
fn every_issue_is_reported_at_once() {
    let text = with("cycle_us = 2000", "cycle_us = 10")
        .replacen("node_id = 2", "node_id = 1", 1)
        .replacen("mode = \"cst\"", "mode = \"csv\"", 1)
        .replacen("k_pre = 11.0", "k_pre = 0.0", 1);
    let found = issues(&text);
    let keys: Vec<&str> = found.iter().map(|s| s.split(':').next().unwrap()).collect();
    for key in [
        "canopen.cycle_us",
        "canopen.drive[1].node_id",
        "canopen.drive[3].mode",
        "motor.k_pre",
    ] {
        assert!(keys.contains(&key), "missing {key} in {found:?}");
    }
}

#[test]
fn wrong_type_is_a_parse_error() {
    let err = from_toml_str(&with("seed = 1", "seed = \"one\""), "t.toml").unwrap_err();
    assert!(err.to_string().contains("seed"), "{err}");
}

#[test]
fn default_bus_load_is_within_budget_and_counted_worst_case() {
    let c = load_default().unwrap();
    let load = hilgate_config::BusLoad::of(&c);
    // SYNC 55 + 3 x 115 (6-byte RPDO) + 95 (4-byte RPDO) + 8 x 115 (6-byte TPDOs)
    // + vision (135 + 125) / 10 + 6 heartbeats x 65 bits x 2/100.
    let expected =
        55.0 + 3.0 * 115.0 + 95.0 + 8.0 * 115.0 + (135.0 + 125.0) / 10.0 + 6.0 * 65.0 * 0.02;
    assert!((load.bits_per_cycle - expected).abs() < 1e-9, "{load:?}");
    assert!((load.load_pct - expected / 2000.0 * 100.0).abs() < 1e-9);
    assert!(load.load_pct < c.canopen.bus_load_budget_pct);
}

#[test]
fn a_cycle_the_bus_cannot_carry_is_refused() {
    let found = issues(&with("cycle_us = 2000", "cycle_us = 1000"));
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].starts_with("canopen.bus_load_budget_pct: the cyclic traffic needs 14"),
        "{found:?}"
    );
}

#[test]
fn bad_mapping_entries_name_the_key() {
    let err = from_toml_str(&with("\"0x60FF:0x00:32\"", "\"0x60FF:0x00\""), "t.toml").unwrap_err();
    assert!(err.to_string().contains("INDEX:SUB:BITS"), "{err}");
    let found = issues(&with(
        "map = [\"0x6040:0x00:16\", \"0x60FF:0x00:32\"]",
        "map = [\"0x6040:0x00:16\", \"0x60FF:0x00:32\", \"0x6064:0x00:32\"]",
    ));
    assert!(
        found
            .iter()
            .any(|f| f.starts_with("canopen.pdo.csv.rpdo[0].map")),
        "{found:?}"
    );
}

#[test]
fn observer_settings_are_range_checked_and_default_when_absent() {
    let found = issues(&with(
        "observer_disturbance_density = 1e8",
        "observer_disturbance_density = -1.0",
    ));
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].starts_with("controller.observer_disturbance_density: -1"),
        "{found:?}"
    );
    let found = issues(&with(
        "observer_position_noise_rad = 1.4e-5",
        "observer_position_noise_rad = 0.0",
    ));
    assert!(
        found[0].starts_with("controller.observer_position_noise_rad: 0 must be greater than 0"),
        "{found:?}"
    );
    // A configuration written before these keys existed still loads, with the defaults.
    let old: String = DEFAULT_TOML
        .lines()
        .filter(|l| {
            ![
                "hold_compensation",
                "disturbance_feedforward",
                "f4_preload_n",
                "observer_",
            ]
            .iter()
            .any(|k| l.starts_with(k))
        })
        .collect::<Vec<_>>()
        .join("\n");
    let c = from_toml_str(&old, "old.toml").expect("loads without the new keys");
    assert!(c.controller.hold_compensation && c.controller.disturbance_feedforward);
    assert_eq!(c.controller.f4_preload_n, 0.0);
    assert_eq!(c.controller.observer_disturbance_density, 1e8);
}

/// The default configuration on two 1 Mbit/s buses (interfaces vcan0, vcan1): drives 1 and 2
/// on `a`, drives 3 and 4 and the vision node on `b`.
fn two_buses(text: &str) -> String {
    let buses = "[[canopen.bus]]\nname = \"a\"\ninterface = \"vcan0\"\nbitrate_bps = 1000000\n\n\
                 [[canopen.bus]]\nname = \"b\"\ninterface = \"vcan1\"\nbitrate_bps = 1000000\n\n\
                 [[canopen.drive]]\nchain = 1\n";
    let mut t = text.replacen("\n[[canopen.drive]]\nchain = 1\n", &format!("\n{buses}"), 1);
    for (n, bus) in [(1, "a"), (2, "a"), (3, "b"), (4, "b")] {
        let line = format!("chain = {n}\nnode_id = {n}\n");
        assert!(t.contains(&line), "default.toml has no `{line}`");
        t = t.replacen(&line, &format!("{line}bus = \"{bus}\"\n"), 1);
    }
    t.replacen(
        "[canopen.vision]\nnode_id = 10\n",
        "[canopen.vision]\nnode_id = 10\nbus = \"b\"\n",
        1,
    )
}

#[test]
fn without_buses_the_network_is_one_bus_and_the_config_prints_as_before() {
    let c = load_default().unwrap();
    assert_eq!(c.canopen.bus_count(), 1);
    assert!(c.canopen.node_buses().iter().all(|&(_, b)| b == 0));
    let text = toml::to_string(&c).unwrap();
    assert!(!text.contains("bus ="), "no bus key printed: {text}");
    assert!(!text.contains("max_sync_skew_us"), "{text}");
    assert_eq!(
        hilgate_config::BusLoad::per_bus(&c),
        vec![hilgate_config::BusLoad::of(&c)]
    );
}

#[test]
fn a_1_ms_cycle_refused_on_one_bus_is_accepted_on_two_with_the_drives_split() {
    let one = with("cycle_us = 2000", "cycle_us = 1000");
    let found = issues(&one);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].contains("needs 144.5 % of the bus at"),
        "{found:?}"
    );
    assert!(found[0].contains("split the drives"), "{found:?}");

    let c = from_toml_str(&two_buses(&one), "two.toml").expect("two buses carry 1 ms");
    assert_eq!(c.canopen.bus_count(), 2);
    assert_eq!(c.canopen.bus[0].interface(), "vcan0");
    assert_eq!(
        c.canopen.node_buses(),
        vec![(1, 0), (2, 0), (3, 1), (4, 1), (10, 1)]
    );
    let loads = hilgate_config::BusLoad::per_bus(&c);
    // a: SYNC + 2 drives x (RPDO1, TPDO1, TPDO2: 115 bits each) + 3 heartbeats (2 drives,
    // the gateway) x 65 bits x 1/100.
    let a = 55.0 + 2.0 * 3.0 * 115.0 + 3.0 * 65.0 * 0.01;
    // b: SYNC + drive 3 (3 x 115) + drive 4 (95 + 2 x 115) + vision (135 + 125) / 10 + 4
    // heartbeats.
    let b = 55.0 + 3.0 * 115.0 + 95.0 + 2.0 * 115.0 + 26.0 + 4.0 * 65.0 * 0.01;
    assert!((loads[0].bits_per_cycle - a).abs() < 1e-9, "{:?}", loads[0]);
    assert!((loads[1].bits_per_cycle - b).abs() < 1e-9, "{:?}", loads[1]);
    assert!(loads.iter().all(|l| l.load_pct < 80.0), "{loads:?}");
    // The whole network's worst case is the two buses' less one SYNC and one heartbeat of
    // the gateway, which go on both.
    let whole = hilgate_config::BusLoad::of(&c).bits_per_cycle;
    assert!((a + b - 55.0 - 65.0 * 0.01 - whole).abs() < 1e-9, "{whole}");

    // One of the two at 500 kbit/s is refused, and the message names that bus.
    let slow_b = two_buses(&one).replacen(
        "name = \"b\"\ninterface = \"vcan1\"\nbitrate_bps = 1000000",
        "name = \"b\"\ninterface = \"vcan1\"\nbitrate_bps = 500000",
        1,
    );
    let found = issues(&slow_b);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(found[0].contains("of the bus `b`"), "{found:?}");
    assert!(
        found[0].contains("canopen.bus[1].bitrate_bps = 500000"),
        "{found:?}"
    );
}

#[test]
fn bus_names_and_references_are_checked_and_name_the_key() {
    let two = two_buses(DEFAULT_TOML);
    let dup = two.replacen("name = \"b\"", "name = \"a\"", 1);
    let found = issues(&dup);
    assert!(
        found.iter().any(|f| f
            .starts_with("canopen.bus[1].name: bus name `a` is already used by canopen.bus[0]")),
        "{found:?}"
    );
    let unknown = two.replacen("node_id = 2\nbus = \"a\"", "node_id = 2\nbus = \"c\"", 1);
    let found = issues(&unknown);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].starts_with("canopen.drive[1].bus: names bus `c`, which no [[canopen.bus]] has"),
        "{found:?}"
    );
    let missing = two.replacen("node_id = 10\nbus = \"b\"\n", "node_id = 10\n", 1);
    let found = issues(&missing);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].starts_with("canopen.vision.bus: is missing"),
        "{found:?}"
    );
    let no_buses = with("node_id = 3\n", "node_id = 3\nbus = \"b\"\n");
    let found = issues(&no_buses);
    assert!(
        found[0].starts_with("canopen.drive[2].bus: names bus `b` but there is no [[canopen.bus]]"),
        "{found:?}"
    );
    // Node IDs are unique over the whole network, whatever bus each node is on.
    let same_id = two.replacen("chain = 3\nnode_id = 3\n", "chain = 3\nnode_id = 1\n", 1);
    let found = issues(&same_id);
    assert!(
        found.iter().any(|f| f.starts_with(
            "canopen.drive[2].node_id: node ID 1 is already used by canopen.drive[0].node_id"
        )),
        "{found:?}"
    );
    let bad_skew = two.replacen(
        "master_node_id = 127",
        "master_node_id = 127\nmax_sync_skew_us = 5000",
        1,
    );
    let found = issues(&bad_skew);
    assert!(
        found[0]
            .starts_with("canopen.max_sync_skew_us: 5000 is outside the allowed range 1 ..= 1000"),
        "{found:?}"
    );
    let long_iface = two.replacen(
        "interface = \"vcan1\"",
        "interface = \"a-very-long-can-name\"",
        1,
    );
    assert!(issues(&long_iface)[0].starts_with("canopen.bus[1].interface:"));
}

#[test]
fn log_compression_defaults_to_zstd_and_a_bad_value_names_the_key() {
    use hilgate_config::LogCompression;
    assert_eq!(
        load_default().unwrap().log.compression,
        LogCompression::Zstd
    );
    let c = from_toml_str(
        &with("compression = \"zstd\"", "compression = \"none\""),
        "t.toml",
    )
    .unwrap();
    assert_eq!(c.log.compression, LogCompression::None);
    // A file written before `[log]` existed loads, with zstd.
    let old = with("[log]\n", "").replace("compression = \"zstd\"\n", "");
    assert!(!old.contains("[log]"));
    let c = from_toml_str(&old, "old.toml").expect("loads without [log]");
    assert_eq!(c.log.compression, LogCompression::Zstd);
    // The default is not written back: the resolved configuration is what it was before.
    assert!(!toml::to_string(&c).unwrap().contains("[log]"));
    let err = from_toml_str(
        &with("compression = \"zstd\"", "compression = \"lz5\""),
        "t.toml",
    )
    .unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, ConfigError::Parse { .. }), "{msg}");
    assert!(msg.contains("compression") && msg.contains("lz5"), "{msg}");
    assert!(msg.contains("`zstd`") && msg.contains("`none`"), "{msg}");
    let err = from_toml_str(
        &with("compression = \"zstd\"", "compresion = \"zstd\""),
        "t.toml",
    )
    .unwrap_err();
    assert!(err.to_string().contains("compresion"), "{err}");
}

#[test]
fn slider_limits_name_the_slider_and_the_fix() {
    let found = issues(&with(
        "slider_min_mm = [150.0, 150.0, 150.0, -150.0]",
        "slider_min_mm = [150.0, 380.0, 150.0, -150.0]",
    ));
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].starts_with(
            "safety.slider_min_mm[1]: 380 mm must be below safety.slider_max_mm[1] = 370 mm (slider 2)"
        ),
        "{found:?}"
    );
    let found = issues(&with(
        "min_workspace_margin_mm = 15.0",
        "min_workspace_margin_mm = -1.0",
    ));
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(found[0].starts_with("safety.min_workspace_margin_mm: -1 is outside"));
}

/// A configuration written before the runtime limits existed (a recorded run's) still loads,
/// with the default limits.
#[test]
fn a_configuration_without_the_runtime_limits_loads_with_the_defaults() {
    let text = DEFAULT_TOML
        .lines()
        .filter(|l| {
            !l.starts_with("slider_min_mm")
                && !l.starts_with("slider_max_mm")
                && !l.starts_with("min_workspace_margin_mm = 15")
        })
        .collect::<Vec<_>>()
        .join("\n");
    let c = from_toml_str(&text, "old.toml").expect("loads");
    let d = load_default().unwrap();
    assert_eq!(c.safety, d.safety);
}
