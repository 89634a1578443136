//! Issue 15: the online identification of the rotor inertia and the `biosat` variant, against
//! `bio` and `smc`, on the paper's circle with d(t), the default perturbations, lockstep over
//! the in-memory bus; errors of the simulator's true pose over the steady part. 2 ms on one
//! bus (the default) over seeds 1-6, and 1 ms on two buses. docs/control.md sections 4a, 10d
//! and 10f have the figures (`cargo test --test control_variants -- --nocapture` prints them)
//! and what limits them.

mod support;

use std::process::Command;

use hilgate_config::DEFAULT_TOML;
use serde_json::Value;

/// `text` at a 1 ms cycle on two 1 Mbit/s buses `a` (drives 1, 2) and `b` (drives 3, 4 and
/// the vision node), as tests/two_buses.rs sets them up.
fn two_buses_1ms(text: &str) -> String {
    support::two_buses(&text.replacen("cycle_us = 2000", "cycle_us = 1000", 1), "b")
}

/// A completed lockstep run of the whole circle; its summary.
fn run(controller: &str, config: &str, seed: u64, name: &str) -> Value {
    let dir = std::env::temp_dir().join(format!("hilgate-var-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("config.toml");
    std::fs::write(&cfg, config).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_hilgate"))
        .args(["run", "--controller", controller, "--json", "--no-mcap"])
        .args(["--seed", &seed.to_string()])
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(&dir)
        .args(["--name", "run"])
        .output()
        .expect("run hilgate");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut s: Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    assert_eq!(s["outcome"], "completed", "{name}: {s}");
    assert_eq!(s["trajectory"], "circle");
    s.as_object_mut().unwrap().remove("run_folder");
    let _ = std::fs::remove_dir_all(&dir);
    s
}

/// The steady maxima: y, z (mm), beta (deg).
fn maxima(s: &Value) -> [f64; 3] {
    ["y", "z", "beta"].map(|a| s[a]["steady_max_abs"].as_f64().unwrap())
}

fn chatter(s: &Value) -> [f64; 3] {
    [0, 1, 2].map(|i| s["chains"][i]["chattering_index"].as_f64().unwrap())
}

/// hil-sim's true rotor inertia of chains 1-3 for `config` (its perturbation of the nominal
/// motor).
fn true_inertia(config: &str) -> f64 {
    let c = hilgate_config::from_toml_str(config, "test").expect("config");
    hil_sim::plant::Perturbation::from_config(&c.simulation.perturbation)
        .actual_motor(&c.motor_params())
        .j
}

fn identified(s: &Value) -> [f64; 3] {
    let ids = s["identification"]
        .as_array()
        .expect("identification in the summary");
    assert_eq!(ids.len(), 3);
    [0, 1, 2].map(|i| {
        assert_eq!(ids[i]["in_use"], true, "{s}");
        ids[i]["inertia_kg_m2"].as_f64().unwrap()
    })
}

const ID: (&str, &str) = ("identification", "true");

/// A variant of the table: name, controller, `[controller]` keys changed.
type Variant = (
    &'static str,
    &'static str,
    &'static [(&'static str, &'static str)],
);

const VARIANTS: [Variant; 6] = [
    ("smc", "smc", &[]),
    ("bio", "bio", &[]),
    ("biosat", "biosat", &[]),
    ("smc+id", "smc", &[ID]),
    ("bio+id", "bio", &[ID]),
    ("biosat+id", "biosat", &[ID]),
];

/// Runs every variant on `base` for each seed, in two threads; `[seed][variant]`.
fn table(base: &str, seeds: &[u64], tag: &str) -> Vec<Vec<Value>> {
    let jobs: Vec<(u64, usize)> = seeds
        .iter()
        .flat_map(|&s| (0..VARIANTS.len()).map(move |v| (s, v)))
        .collect();
    let results = std::sync::Mutex::new(vec![Value::Null; jobs.len()]);
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| {
                loop {
                    let j = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let Some(&(seed, v)) = jobs.get(j) else { break };
                    let (name, ctl, extra) = VARIANTS[v];
                    let s = run(
                        ctl,
                        &support::with_keys(base, extra),
                        seed,
                        &format!("{tag}-{name}-{seed}"),
                    );
                    results.lock().unwrap()[j] = s;
                }
            });
        }
    });
    let flat = results.into_inner().unwrap();
    println!("\n{tag}: steady maxima and chattering index (per s), chains 1/2/3");
    println!("| seed | law | y max (um) | z max (um) | beta max (deg) | chattering 1 / 2 / 3 |");
    println!("|---|---|---|---|---|---|");
    let mut out = Vec::new();
    for (k, &seed) in seeds.iter().enumerate() {
        let row: Vec<Value> = flat[k * VARIANTS.len()..(k + 1) * VARIANTS.len()].to_vec();
        for (v, s) in row.iter().enumerate() {
            let [y, z, b] = maxima(s);
            let c = chatter(s);
            println!(
                "| {seed} | {} | {:.2} | {:.2} | {:.5} | {:.1} / {:.1} / {:.1} |",
                VARIANTS[v].0,
                y * 1e3,
                z * 1e3,
                b,
                c[0],
                c[1],
                c[2]
            );
        }
        out.push(row);
    }
    out
}

/// The identified inertia converges to hil-sim's true one (within 5 %, measured 0.4 %); the
/// default run (`identification = false`) is the run of the configuration without issue 15's
/// keys to the last bit, and its summary has no identification.
#[test]
fn the_identified_inertia_converges_and_off_reproduces_the_default() {
    let truth = true_inertia(DEFAULT_TOML);
    let nominal = hilgate_config::from_toml_str(DEFAULT_TOML, "default")
        .unwrap()
        .motor_params()
        .j;
    assert!(
        (truth / nominal - 1.2).abs() < 1e-12,
        "the default perturbation is J +20 %"
    );
    let on = run("bio", &support::with_keys(DEFAULT_TOML, &[ID]), 1, "id-on");
    for (i, j) in identified(&on).into_iter().enumerate() {
        assert!(
            (j - truth).abs() <= 0.05 * truth,
            "chain {}: identified {j} kg m^2, true {truth}",
            i + 1
        );
    }
    let default = run("bio", DEFAULT_TOML, 1, "id-default");
    // The configuration as it was before issue 15: none of its keys.
    let keys = ["identification", "switching_k", "switching_phi"];
    let before: String = DEFAULT_TOML
        .lines()
        .filter(|l| !keys.iter().any(|k| l.starts_with(&format!("{k} = "))))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(before.lines().count() + 3, DEFAULT_TOML.lines().count());
    let off = run("bio", &before, 1, "id-before");
    assert!(default.get("identification").is_none(), "{default}");
    assert_eq!(
        off, default,
        "identification = false is the run without the key, to the last bit"
    );
    // The identification changes the run (it is used).
    assert_ne!(maxima(&on), maxima(&default));
}

/// 2 ms on one bus, seeds 1-6: biosat with the identification against smc (the paper's
/// baseline) and against smc with the same identification. The targets (0.01 mm,
/// 0.002 deg, 30 % less chattering on every chain) are not all met: docs/control.md section
/// 10f says what limits them; this asserts what is achieved, with margins.
#[test]
fn biosat_with_identification_beats_smc_on_every_axis_and_chatters_less() {
    let rows = table(DEFAULT_TOML, &[1, 2, 3, 4, 5, 6], "2 ms, one bus");
    let [smc, bio, biosat, smc_id, _bio_id, best] = [0, 1, 2, 3, 4, 5];
    for row in &rows {
        let seed = row[smc]["seed"].clone();
        let (s, b) = (maxima(&row[smc]), maxima(&row[best]));
        // Against smc: y at least 2 um lower, z 4 um, beta 0.0002 deg (measured 3.0-4.6 um,
        // 6.9-10.6 um, 0.0004-0.0012 deg).
        assert!(
            b[0] <= s[0] - 2e-3,
            "seed {seed}: y {} vs smc {}",
            b[0],
            s[0]
        );
        assert!(
            b[1] <= s[1] - 4e-3,
            "seed {seed}: z {} vs smc {}",
            b[1],
            s[1]
        );
        assert!(
            b[2] <= s[2] - 2e-4,
            "seed {seed}: beta {} vs smc {}",
            b[2],
            s[2]
        );
        // Against smc with the identification too: y and z at or below (measured 1.5-1.8 um
        // and 0.3-1.6 um lower), beta within 5e-5 deg (measured -1e-5..+3e-5).
        let si = maxima(&row[smc_id]);
        assert!(
            b[0] <= si[0] - 1e-3,
            "seed {seed}: y {} vs smc+id {}",
            b[0],
            si[0]
        );
        assert!(b[1] <= si[1], "seed {seed}: z {} vs smc+id {}", b[1], si[1]);
        assert!(
            b[2] <= si[2] + 5e-5,
            "seed {seed}: beta {} vs smc+id {}",
            b[2],
            si[2]
        );
        // Chattering: at least 20 % below smc's on every chain (measured 25 / 23 / 57 %), 28 %
        // over the three together (measured 30-31 %).
        let (cs, cb) = (chatter(&row[smc]), chatter(&row[best]));
        for i in 0..3 {
            assert!(
                cb[i] <= 0.8 * cs[i],
                "seed {seed} chain {}: {} vs smc {}",
                i + 1,
                cb[i],
                cs[i]
            );
        }
        assert!(
            cb.iter().sum::<f64>() <= 0.72 * cs.iter().sum::<f64>(),
            "seed {seed}: {cb:?} vs smc {cs:?}"
        );
        // Without the identification biosat still tracks better than bio in y and z (1.6-2.5
        // um in y) and at or below smc in y and z.
        let (bi, bs) = (maxima(&row[bio]), maxima(&row[biosat]));
        assert!(
            bs[0] <= bi[0] - 1e-3,
            "seed {seed}: y {} vs bio {}",
            bs[0],
            bi[0]
        );
        assert!(bs[1] <= bi[1], "seed {seed}: z {} vs bio {}", bs[1], bi[1]);
        assert!(
            bs[0] <= s[0] && bs[1] <= s[1],
            "seed {seed}: {bs:?} vs smc {s:?}"
        );
        // What is reached (the issue asks 0.010 mm and 0.002 deg): y <= 0.015 mm, z <= 0.014
        // mm, beta <= 0.0035 deg on every seed.
        assert!(
            b[0] <= 0.015 && b[1] <= 0.014 && b[2] <= 0.0035,
            "seed {seed}: {b:?}"
        );
    }
}

/// 1 ms on two buses, seed 1: the identification converges as at 2 ms and biosat with it
/// stays below smc on every axis with less than half its chattering on every chain.
#[test]
fn at_1_ms_on_two_buses_biosat_with_identification_beats_smc() {
    let base = two_buses_1ms(DEFAULT_TOML);
    let truth = true_inertia(&base);
    let rows = table(&base, &[1], "1 ms, two buses");
    let row = &rows[0];
    assert!(row.iter().all(|s| s["cycle_us"] == 1000));
    for (i, j) in identified(&row[5]).into_iter().enumerate() {
        assert!(
            (j - truth).abs() <= 0.05 * truth,
            "chain {}: identified {j}, true {truth}",
            i + 1
        );
    }
    let (s, b) = (maxima(&row[0]), maxima(&row[5]));
    for a in 0..3 {
        assert!(b[a] <= s[a], "axis {a}: biosat+id {} vs smc {}", b[a], s[a]);
    }
    let (cs, cb) = (chatter(&row[0]), chatter(&row[5]));
    for i in 0..3 {
        assert!(
            cb[i] <= 0.5 * cs[i],
            "chain {}: {} vs {}",
            i + 1,
            cb[i],
            cs[i]
        );
    }
}
