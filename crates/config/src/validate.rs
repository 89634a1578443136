//! Range and consistency checks. Every check names its key and the allowed range, and all
//! problems are collected, so one `hilgate config check` shows every error at once.

use crate::error::Issue;
use crate::schema::{Config, DriveMode};

/// Collects issues with their key paths (shared by the section checks of this crate).
pub(crate) struct Checker {
    pub(crate) issues: Vec<Issue>,
}

impl Checker {
    pub(crate) fn push(&mut self, key: impl Into<String>, message: impl Into<String>) {
        self.issues.push(Issue {
            key: key.into(),
            message: message.into(),
        });
    }

    /// `min <= v <= max` and finite.
    pub(crate) fn range(&mut self, key: &str, v: f64, min: f64, max: f64) {
        if !v.is_finite() || v < min || v > max {
            self.push(
                key,
                format!("{v} is outside the allowed range {min} ..= {max}"),
            );
        }
    }

    /// `0 < v <= max` and finite.
    pub(crate) fn positive(&mut self, key: &str, v: f64, max: f64) {
        if !v.is_finite() || v <= 0.0 || v > max {
            self.push(key, format!("{v} must be greater than 0 and at most {max}"));
        }
    }

    pub(crate) fn int_range(&mut self, key: &str, v: u64, min: u64, max: u64) {
        if v < min || v > max {
            self.push(
                key,
                format!("{v} is outside the allowed range {min} ..= {max}"),
            );
        }
    }
}

/// Every issue found in `config`; empty when it is valid.
pub(crate) fn check(config: &Config) -> Vec<Issue> {
    let mut c = Checker { issues: Vec::new() };
    geometry(&mut c, config);
    masses(&mut c, config);
    motor(&mut c, config);
    controller(&mut c, config);
    canopen(&mut c, config);
    simulation(&mut c, config);
    crate::faults::check_faults(config, &mut c.issues);
    safety(&mut c, config);
    crate::realtime::check_realtime(&mut c, &config.realtime);
    crate::trajectory::check_trajectory(config, &mut c.issues);
    c.issues
}

fn geometry(c: &mut Checker, config: &Config) {
    let g = &config.geometry;
    let lengths = [
        ("geometry.R_mm", g.R_mm),
        ("geometry.r_mm", g.r_mm),
        ("geometry.R3_mm", g.R3_mm),
        ("geometry.r3_mm", g.r3_mm),
        ("geometry.L1_mm", g.L1_mm),
        ("geometry.L2_mm", g.L2_mm),
        ("geometry.L3_mm", g.L3_mm),
    ];
    let mut lengths_ok = true;
    for (key, v) in lengths {
        if !v.is_finite() || v <= 0.0 || v > 5000.0 {
            c.push(
                key,
                format!("{v} mm must be a length greater than 0 and at most 5000 mm"),
            );
            lengths_ok = false;
        }
    }
    c.range("geometry.pitch_mm", g.pitch_mm, 0.5, 50.0);
    if !(g.screw_efficiency > 0.0 && g.screw_efficiency <= 1.0) {
        c.push(
            "geometry.screw_efficiency",
            format!(
                "{} must be greater than 0 and at most 1",
                g.screw_efficiency
            ),
        );
    }
    if !lengths_ok {
        return;
    }
    // Each leg must reach from its slider to its platform joint with the platform at the
    // zero pose: the horizontal offset must be shorter than the leg (eq. 7's square root).
    let legs = [
        (
            "geometry.L1_mm",
            g.L1_mm,
            "R_mm - r_mm",
            (g.R_mm - g.r_mm).abs(),
            1,
        ),
        (
            "geometry.L2_mm",
            g.L2_mm,
            "R_mm - r_mm",
            (g.R_mm - g.r_mm).abs(),
            2,
        ),
        (
            "geometry.L3_mm",
            g.L3_mm,
            "R3_mm - r3_mm",
            (g.R3_mm - g.r3_mm).abs(),
            3,
        ),
    ];
    for (key, leg, what, offset, chain) in legs {
        if leg <= offset {
            c.push(
                key,
                format!(
                    "leg {chain} is too short for its offset: {leg} mm must exceed \
                     |{what}| = {offset} mm, the horizontal distance from slider {chain} to its \
                     platform joint at the zero pose; lengthen the leg or change the offsets"
                ),
            );
        }
    }
    c.range("geometry.home_y_mm", g.home_y_mm, -1000.0, 1000.0);
    c.range("geometry.home_z_mm", g.home_z_mm, -1000.0, 1000.0);
    c.range("geometry.home_beta_deg", g.home_beta_deg, -90.0, 90.0);
    if c.issues.is_empty()
        && let Err(e) = config.geometry_si().inverse_kinematics(&config.home_pose())
    {
        c.push(
            "geometry.home_y_mm",
            format!("the home pose is outside the workspace: {e}"),
        );
    }
    // What the ranges above do not catch (e.g. R = r: legs 1 and 2 parallel, singular).
    if c.issues.is_empty()
        && let Err(e) = config.geometry_si().validate()
    {
        c.push("geometry", format!("{e}; change the offsets in [geometry]"));
    }
}

fn masses(c: &mut Checker, config: &Config) {
    let m = &config.masses;
    c.positive("masses.platform_kg", m.platform_kg, 1e4);
    c.positive(
        "masses.platform_inertia_kg_m2",
        m.platform_inertia_kg_m2,
        1e4,
    );
    c.positive("masses.leg_kg", m.leg_kg, 1e4);
    c.positive("masses.slider_kg", m.slider_kg, 1e4);
    c.positive("masses.slider4_kg", m.slider4_kg, 1e4);
    c.positive("masses.carriage_kg", m.carriage_kg, 1e4);
    c.range("masses.gravity_m_s2", m.gravity_m_s2, 0.0, 20.0);
}

fn motor(c: &mut Checker, config: &Config) {
    motor_section(c, "motor", &config.motor);
    let inc = config.motor.encoder_increments_per_rev;
    c.int_range("motor.encoder_increments_per_rev", inc.into(), 16, 1 << 24);
    let sim = config.simulation.drive.encoder_increments_per_rev;
    if sim != inc {
        c.push(
            "simulation.drive.encoder_increments_per_rev",
            format!(
                "{sim} differs from motor.encoder_increments_per_rev = {inc}: the emulated drives \
                 must count in the units the gateway reads; set both to the same value"
            ),
        );
    }
    if let Some(m4) = &config.motor4 {
        motor_section(c, "motor4", m4);
        if m4.encoder_increments_per_rev != config.motor.encoder_increments_per_rev {
            c.push(
                "motor4.encoder_increments_per_rev",
                "must equal motor.encoder_increments_per_rev (one resolution for every drive)",
            );
        }
    }
}

fn motor_section(c: &mut Checker, name: &str, m: &crate::schema::MotorConfig) {
    let key = |k: &str| format!("{name}.{k}");
    c.positive(&key("k_pre"), m.k_pre, 1e6);
    c.positive(&key("k_v"), m.k_v, 1e6);
    c.positive(&key("k_a"), m.k_a, 1e6);
    c.range(&key("k_i"), m.k_i, 0.0, 1e6);
    c.positive(&key("k_tp_nm_per_a"), m.k_tp_nm_per_a, 1e3);
    c.positive(&key("r_p_ohm"), m.r_p_ohm, 1e4);
    c.positive(&key("l_p_h"), m.l_p_h, 10.0);
    c.positive(&key("j_kg_m2"), m.j_kg_m2, 1e3);
    c.int_range(
        &key("rated_torque_mnm"),
        m.rated_torque_mnm.into(),
        1,
        10_000_000,
    );
    c.range(
        &key("current_loop_bandwidth_rad_s"),
        m.current_loop_bandwidth_rad_s,
        10.0,
        1e5,
    );
}

fn controller(c: &mut Checker, config: &Config) {
    let k = &config.controller;
    for (key, v) in [
        ("controller.c1", k.c1),
        ("controller.c2", k.c2),
        ("controller.k1", k.k1),
        ("controller.k2", k.k2),
        ("controller.h", k.h),
    ] {
        c.positive(key, v, 1e6);
    }
    c.range("controller.beta", k.beta, 0.0, 1e6);
    c.range("controller.gamma", k.gamma, 0.0, 1e9);
    c.range("controller.shunting_a", k.shunting_a, 0.0, 1e6);
    c.positive("controller.shunting_b", k.shunting_b, 1e6);
    c.positive("controller.shunting_d", k.shunting_d, 1e6);
    c.range("controller.pd_kp_per_s", k.pd_kp_per_s, 0.0, 1e6);
    c.range("controller.pd_kd", k.pd_kd, 0.0, 1e3);
    c.range("controller.f4_preload_n", k.f4_preload_n, -1e4, 1e4);
    c.positive(
        "controller.observer_position_noise_rad",
        k.observer_position_noise_rad,
        1.0,
    );
    c.positive(
        "controller.observer_velocity_noise_rad_s",
        k.observer_velocity_noise_rad_s,
        1e3,
    );
    c.range(
        "controller.observer_jerk_density",
        k.observer_jerk_density,
        0.0,
        1e12,
    );
    if k.vision_calibration_s != 0.0 {
        c.range(
            "controller.vision_calibration_s",
            k.vision_calibration_s,
            0.5,
            600.0,
        );
    }
    c.positive(
        "controller.vision_calibration_max_mm",
        k.vision_calibration_max_mm,
        100.0,
    );
    c.range(
        "controller.vision_calibration_max_invalid_fraction",
        k.vision_calibration_max_invalid_fraction,
        0.0,
        1.0,
    );
    c.range(
        "controller.observer_disturbance_density",
        k.observer_disturbance_density,
        0.0,
        1e16,
    );
}

const BITRATES: [u32; 9] = [
    10_000, 20_000, 50_000, 100_000, 125_000, 250_000, 500_000, 800_000, 1_000_000,
];

fn canopen(c: &mut Checker, config: &Config) {
    let co = &config.canopen;
    if !BITRATES.contains(&co.bitrate_bps) {
        c.push(
            "canopen.bitrate_bps",
            format!(
                "{} is not a CiA 301 bit rate; use one of {BITRATES:?}",
                co.bitrate_bps
            ),
        );
    }
    c.int_range("canopen.cycle_us", co.cycle_us.into(), 250, 100_000);
    c.range(
        "canopen.bus_load_budget_pct",
        co.bus_load_budget_pct,
        1.0,
        100.0,
    );
    c.int_range(
        "canopen.heartbeat_producer_ms",
        co.heartbeat_producer_ms.into(),
        1,
        65_535,
    );
    if co.heartbeat_consumer_timeout_ms <= co.heartbeat_producer_ms {
        c.push(
            "canopen.heartbeat_consumer_timeout_ms",
            format!(
                "{} ms must be longer than canopen.heartbeat_producer_ms = {} ms (usually 2-3 \
                 producer periods)",
                co.heartbeat_consumer_timeout_ms, co.heartbeat_producer_ms
            ),
        );
    }
    c.int_range(
        "canopen.boot_timeout_ms",
        co.boot_timeout_ms.into(),
        10,
        600_000,
    );
    if co.boot_timeout_ms <= u32::from(co.heartbeat_producer_ms) {
        c.push(
            "canopen.boot_timeout_ms",
            format!(
                "{} ms must be longer than canopen.heartbeat_producer_ms = {} ms: after NMT start \
                 the gateway sees each node operational in its heartbeat (raise it, or lower \
                 the producer time)",
                co.boot_timeout_ms, co.heartbeat_producer_ms
            ),
        );
    }
    c.int_range(
        "canopen.sdo_timeout_ms",
        co.sdo_timeout_ms.into(),
        1,
        60_000,
    );
    c.int_range("canopen.sdo_retries", co.sdo_retries.into(), 0, 10);
    c.int_range(
        "canopen.enable_timeout_ms",
        co.enable_timeout_ms.into(),
        1,
        60_000,
    );

    let mut seen_nodes: Vec<(u8, String)> = Vec::new();
    let mut node = |c: &mut Checker, key: String, id: u8| {
        if !(1..=127).contains(&id) {
            c.push(
                key.clone(),
                format!("{id} is not a CANopen node ID; use 1 ..= 127"),
            );
        }
        if let Some((_, other)) = seen_nodes.iter().find(|(n, _)| *n == id) {
            c.push(
                key.clone(),
                format!("node ID {id} is already used by {other}"),
            );
        }
        seen_nodes.push((id, key));
    };
    for (i, d) in co.drive.iter().enumerate() {
        let key = format!("canopen.drive[{i}]");
        node(c, format!("{key}.node_id"), d.node_id);
        crate::drive::check(
            c,
            &key,
            d,
            config.motor_of(d.chain).encoder_increments_per_rev,
        );
        if !(1..=4).contains(&d.chain) {
            c.push(
                format!("{key}.chain"),
                format!("{} is not a chain; use 1 ..= 4", d.chain),
            );
            continue;
        }
        let expected = if d.chain == 4 {
            DriveMode::Cst
        } else {
            DriveMode::Csv
        };
        if d.mode != expected {
            c.push(
                format!("{key}.mode"),
                format!(
                    "chain {} must run in {:?} (chains 1-3 set the pose in velocity mode, chain 4 \
                     is the redundant chain in torque mode, paper section 3.1)",
                    d.chain, expected
                ),
            );
        }
    }
    for chain in 1..=4u8 {
        let n = co.drive.iter().filter(|d| d.chain == chain).count();
        if n != 1 {
            c.push(
                "canopen.drive",
                format!("chain {chain} has {n} drives; each of chains 1..4 needs exactly one [[canopen.drive]]"),
            );
        }
    }
    node(c, "canopen.vision.node_id".to_string(), co.vision.node_id);
    node(c, "canopen.master_node_id".to_string(), co.master_node_id);
    buses(c, config);
    pdo_layout(c, config);
}

/// Mapping lengths, PDO numbers, transmission types, and the bus-load budget.
fn pdo_layout(c: &mut Checker, config: &Config) {
    let layout = &config.canopen.pdo;
    let mut shape_ok = true;
    for (set_name, set) in [
        ("csv", &layout.csv),
        ("cst", &layout.cst),
        ("vision", &layout.vision),
    ] {
        for (kind, list) in [("rpdo", &set.rpdo), ("tpdo", &set.tpdo)] {
            let mut numbers = Vec::new();
            for (i, p) in list.iter().enumerate() {
                let key = format!("canopen.pdo.{set_name}.{kind}[{i}]");
                if !(1..=4).contains(&p.number) || numbers.contains(&p.number) {
                    c.push(
                        format!("{key}.number"),
                        format!("{} must be a PDO number 1 ..= 4, used once", p.number),
                    );
                    shape_ok = false;
                }
                numbers.push(p.number);
                if !(1..=240).contains(&p.transmission) && p.transmission < 254 {
                    c.push(
                        format!("{key}.transmission"),
                        format!("{} is not a usable transmission type; use 1 ..= 240 (every n-th SYNC) or 254/255 (event)", p.transmission),
                    );
                }
                let bits: u32 = p.map.iter().map(|e| u32::from(e.bits)).sum();
                if p.map.is_empty() || bits > 64 || p.map.len() > 8 {
                    c.push(
                        format!("{key}.map"),
                        format!("{} entries of {bits} bits: a PDO maps 1 ..= 8 objects of at most 64 bits in all", p.map.len()),
                    );
                    shape_ok = false;
                }
            }
        }
    }
    let required: [(&str, &crate::pdo::PdoSet, &str, u16); 6] = [
        ("csv", &layout.csv, "rpdo", 0x60FF),
        ("csv", &layout.csv, "tpdo", 0x6064),
        ("cst", &layout.cst, "rpdo", 0x6071),
        ("cst", &layout.cst, "tpdo", 0x6064),
        ("csv", &layout.csv, "rpdo", 0x6040),
        ("cst", &layout.cst, "tpdo", 0x6041),
    ];
    for (set_name, set, kind, index) in required {
        let list = if kind == "rpdo" { &set.rpdo } else { &set.tpdo };
        if !list.iter().flat_map(|p| &p.map).any(|e| e.index == index) {
            c.push(
                format!("canopen.pdo.{set_name}.{kind}"),
                format!(
                    "the cycle needs object 0x{index:04X} in a {kind} of the {set_name} layout"
                ),
            );
        }
    }
    if shape_ok && c.issues.is_empty() {
        let co = &config.canopen;
        let budget = co.bus_load_budget_pct;
        for (i, load) in crate::pdo::BusLoad::per_bus(config).iter().enumerate() {
            if load.load_pct <= budget {
                continue;
            }
            let (bus, rate_key) = if co.bus.is_empty() {
                (String::new(), "canopen.bitrate_bps".to_string())
            } else {
                (
                    format!(" `{}`", co.bus_name(i)),
                    format!("canopen.bus[{i}].bitrate_bps"),
                )
            };
            c.push(
                "canopen.bus_load_budget_pct",
                format!(
                    "the cyclic traffic needs {:.1} % of the bus{bus} at canopen.cycle_us = {} and \
                     {rate_key} = {} (worst case {:.0} bits per cycle), above the budget \
                     of {budget} %; lengthen the cycle, raise the bit rate, map fewer objects{}",
                    load.load_pct,
                    co.cycle_us,
                    co.bus_bitrate(i),
                    load.bits_per_cycle,
                    if co.drive.len() > 1 {
                        ", or split the drives over several [[canopen.bus]]"
                    } else {
                        ""
                    }
                ),
            );
        }
    }
}

/// `[[canopen.bus]]`: names unique, interfaces valid, bit rates; every `bus = "NAME"` of a
/// drive and of the vision node names one; `max_sync_skew_us` within a cycle.
fn buses(c: &mut Checker, config: &Config) {
    let co = &config.canopen;
    let names: Vec<&str> = co.bus.iter().map(|b| b.name.as_str()).collect();
    for (i, b) in co.bus.iter().enumerate() {
        let key = format!("canopen.bus[{i}]");
        if b.name.is_empty() {
            c.push(format!("{key}.name"), "must not be empty".to_string());
        } else if names[..i].contains(&b.name.as_str()) {
            c.push(
                format!("{key}.name"),
                format!(
                    "bus name `{}` is already used by canopen.bus[{}]; each bus needs its own name",
                    b.name,
                    names.iter().position(|n| *n == b.name).unwrap_or(0)
                ),
            );
        }
        let iface = b.interface();
        if iface.is_empty() || iface.len() > 15 || iface.contains(['/', ' ']) {
            c.push(
                format!("{key}.interface"),
                format!(
                    "`{iface}` is not a network interface name (1 ..= 15 bytes, no `/` or space)"
                ),
            );
        } else if co.bus[..i].iter().any(|o| o.interface() == iface) {
            c.push(
                format!("{key}.interface"),
                format!("interface `{iface}` is already the interface of another bus"),
            );
        }
        if !BITRATES.contains(&b.bitrate_bps) {
            c.push(
                format!("{key}.bitrate_bps"),
                format!(
                    "{} is not a CiA 301 bit rate; use one of {BITRATES:?}",
                    b.bitrate_bps
                ),
            );
        }
    }
    let refers = |c: &mut Checker, key: String, bus: Option<&str>| {
        match bus {
        Some(name) if co.bus.is_empty() => c.push(
            key,
            format!("names bus `{name}` but there is no [[canopen.bus]]; add one, or remove the key"),
        ),
        Some(name) if !names.contains(&name) => c.push(
            key,
            format!(
                "names bus `{name}`, which no [[canopen.bus]] has; the buses are {names:?}"
            ),
        ),
        None if co.bus.len() > 1 => c.push(
            key,
            format!("is missing: with several [[canopen.bus]] every node names its bus, one of {names:?}"),
        ),
        _ => {}
    }
    };
    for (i, d) in co.drive.iter().enumerate() {
        refers(c, format!("canopen.drive[{i}].bus"), d.bus.as_deref());
    }
    refers(
        c,
        "canopen.vision.bus".to_string(),
        co.vision.bus.as_deref(),
    );
    if let Some(skew) = co.max_sync_skew_us {
        c.int_range(
            "canopen.max_sync_skew_us",
            skew.into(),
            1,
            u64::from(co.cycle_us / 2).max(1),
        );
    }
}

fn simulation(c: &mut Checker, config: &Config) {
    crate::simulation::check_simulation(config, c);
    let s = &config.simulation;
    c.range(
        "simulation.disturbance_amplitude",
        s.disturbance_amplitude,
        0.0,
        1e7,
    );
    c.int_range(
        "simulation.disturbance_hold_us",
        s.disturbance_hold_us.into(),
        1,
        1_000_000,
    );
    c.int_range("simulation.sub_step_us", s.sub_step_us.into(), 1, 100);
    if s.sub_step_us > 0 && !config.canopen.cycle_us.is_multiple_of(s.sub_step_us) {
        c.push(
            "simulation.sub_step_us",
            format!(
                "{} us must divide canopen.cycle_us = {} us so SYNC falls on a sub-step",
                s.sub_step_us, config.canopen.cycle_us
            ),
        );
    }
}

fn safety(c: &mut Checker, config: &Config) {
    let s = &config.safety;
    c.positive(
        "safety.max_following_error_mm",
        s.max_following_error_mm,
        1000.0,
    );
    c.positive(
        "safety.max_slider_speed_mm_s",
        s.max_slider_speed_mm_s,
        10_000.0,
    );
    c.int_range(
        "safety.max_missed_tpdo_cycles",
        s.max_missed_tpdo_cycles.into(),
        1,
        1000,
    );
    c.range("safety.stop_ramp_s", s.stop_ramp_s, 0.0, 60.0);
    c.int_range(
        "safety.safe_state_timeout_ms",
        s.safe_state_timeout_ms.into(),
        1,
        60_000,
    );
    c.positive("safety.max_start_offset_mm", s.max_start_offset_mm, 1000.0);
    for (i, (lo, hi)) in s.slider_min_mm.iter().zip(s.slider_max_mm).enumerate() {
        c.range(&format!("safety.slider_min_mm[{i}]"), *lo, -5000.0, 5000.0);
        c.range(&format!("safety.slider_max_mm[{i}]"), hi, -5000.0, 5000.0);
        if lo.is_finite() && hi.is_finite() && *lo >= hi {
            c.push(
                format!("safety.slider_min_mm[{i}]"),
                format!(
                    "{lo} mm must be below safety.slider_max_mm[{i}] = {hi} mm (slider {})",
                    i + 1
                ),
            );
        }
    }
    c.range(
        "safety.min_workspace_margin_mm",
        s.min_workspace_margin_mm,
        0.0,
        1000.0,
    );
}
