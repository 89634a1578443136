//! The figures of a real run (docs/plots.md): `hilgate run` writes Figs. 4-12 with a
//! comparison run, each file is well-formed SVG with the expected series, and the data a
//! figure draws is the data in the MCAP log; `hilgate plot` on a log; bad input.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod support;
use support::hilgate;

fn out_dir(name: &str) -> PathBuf {
    support::scratch("report", name)
}

const FILES: [(&str, &[&str]); 9] = [
    ("fig04_s_chain1.svg", &["smc", "bio"]),
    ("fig05_u_chain1.svg", &["smc", "bio"]),
    ("fig06_dhat_chain1.svg", &["smc", "bio"]),
    (
        "fig07_tracking_chains.svg",
        &[
            "desired1", "actual1", "desired2", "actual2", "desired3", "actual3",
        ],
    ),
    ("fig08_errors_chains.svg", &["chain1", "chain2", "chain3"]),
    ("fig09_f4.svg", &["f4"]),
    ("fig10_circle_yz.svg", &["desired", "actual"]),
    ("fig11_beta.svg", &["desired", "actual"]),
    ("fig12_errors_yz_beta.svg", &["ey", "ez", "ebeta"]),
];

/// Every value of `field` on `topic`, in file order (`null` as NaN), read with the mcap
/// crate directly (not with the code under test).
fn mcap_field(path: &Path, topic: &str, field: &str) -> Vec<f64> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == topic)
        .map(|m| {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            v[field].as_f64().unwrap_or(f64::NAN)
        })
        .collect()
}

fn min_max(v: &[f64]) -> (f64, f64) {
    v.iter()
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        })
}

fn num(n: roxmltree::Node<'_, '_>, k: &str) -> f64 {
    n.attribute(k)
        .unwrap_or_else(|| panic!("{k} missing"))
        .parse()
        .unwrap()
}

/// Per series id: its data-y-min/max, and the pixel rows its path reaches against the rows
/// its plot's scale gives those values.
#[derive(Debug)]
struct Drawn {
    y_min: f64,
    y_max: f64,
    n: f64,
}

fn check_svg(path: &Path, keys: &[&str]) -> BTreeMap<String, Drawn> {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text)
        .unwrap_or_else(|e| panic!("{} is not well-formed: {e}", path.display()));
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    let fig = path.file_name().unwrap().to_string_lossy()[3..5].to_string();
    let fig_no: u32 = fig.parse().unwrap();
    let texts: Vec<&str> = doc
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| n.text())
        .collect();
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with(&format!("Fig. {fig_no} "))),
        "{}: no title in {texts:?}",
        path.display()
    );
    // Pixels are written with one decimal; the XY plot (Fig. 10) is simplified within
    // 0.25 px, time series keep every extreme.
    let tol = if fig_no == 10 { 0.25 + 0.06 } else { 0.06 };
    let mut out = BTreeMap::new();
    let mut main_keys: Vec<&str> = Vec::new();
    for plot in doc
        .descendants()
        .filter(|n| n.attribute("class").is_some_and(|c| c.starts_with("plot")))
    {
        let (y_lo, y_hi) = (num(plot, "data-y-lo"), num(plot, "data-y-hi"));
        let (top, h) = (num(plot, "data-top"), num(plot, "data-height"));
        let row = |v: f64| top + h - (v - y_lo) / (y_hi - y_lo) * h;
        let series: Vec<_> = plot
            .descendants()
            .filter(|n| n.attribute("class") == Some("series"))
            .collect();
        for s in &series {
            let (lo, hi) = (num(*s, "data-y-min"), num(*s, "data-y-max"));
            assert!(
                lo >= y_lo && hi <= y_hi,
                "{}: data outside its axis",
                path.display()
            );
            let nums: Vec<f64> = s
                .attribute("d")
                .unwrap()
                .split(['M', 'L', ' '])
                .filter(|t| !t.is_empty())
                .map(|t| t.parse().unwrap())
                .collect();
            let rows: Vec<f64> = nums.chunks(2).map(|c| c[1]).collect();
            let top_row = rows.iter().copied().fold(f64::INFINITY, f64::min);
            let low_row = rows.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            assert!(
                (top_row - row(hi)).abs() <= tol,
                "{}: max drawn at {top_row}, not {}",
                path.display(),
                row(hi)
            );
            assert!(
                (low_row - row(lo)).abs() <= tol,
                "{}: min drawn at {low_row}",
                path.display()
            );
            out.insert(
                s.attribute("id").unwrap().to_string(),
                Drawn {
                    y_min: lo,
                    y_max: hi,
                    n: num(*s, "data-n"),
                },
            );
        }
        if plot.attribute("class") == Some("plot") {
            main_keys.extend(series.iter().filter_map(|s| s.attribute("data-series")));
        }
    }
    for k in keys {
        assert!(
            main_keys.contains(k),
            "{}: series {k} not in {main_keys:?}",
            path.display()
        );
    }
    // Legends name every series of the main plots.
    assert!(
        doc.descendants()
            .any(|n| n.attribute("class") == Some("legend-entry"))
    );
    out
}

#[test]
fn a_run_writes_figs_4_to_12_from_its_log_and_a_comparison_run() {
    let out = out_dir("run");
    let o = hilgate(&[
        "run",
        "--duration-s",
        "1.5",
        "--json",
        "--out",
        out.to_str().unwrap(),
        "--name",
        "r",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    let folder = out.join("r");
    let log = folder.join("run.mcap");
    let other = folder.join("compare-smc").join("run.mcap");
    assert!(other.is_file(), "no comparison run");
    let mut drawn = BTreeMap::new();
    for (file, keys) in FILES {
        let p = folder.join(file);
        assert!(p.is_file(), "{file} missing");
        drawn.extend(check_svg(&p, keys));
    }
    // Fig. 4: s of chain 1, both runs, exactly the logged range; the inset draws a window.
    let s_bio = mcap_field(&log, "/chain/1", "s");
    let s_smc = mcap_field(&other, "/chain/1", "s");
    for (id, v) in [("fig04-p1-bio", &s_bio), ("fig04-p1-smc", &s_smc)] {
        let d = &drawn[id];
        assert_eq!((d.y_min, d.y_max), min_max(v), "{id}");
        assert_eq!(d.n, v.len() as f64, "{id}");
    }
    assert_ne!(s_bio, s_smc, "the comparison run is another controller");
    let zoom = &drawn["fig04-p1-zoom-bio"];
    assert!(
        zoom.n > 10.0 && zoom.n < s_bio.len() as f64 / 3.0,
        "{zoom:?}"
    );
    // Fig. 5 and 6: u and dhat.
    assert_eq!(
        (drawn["fig05-p1-bio"].y_min, drawn["fig05-p1-bio"].y_max),
        min_max(&mcap_field(&log, "/chain/1", "u"))
    );
    assert_eq!(
        (drawn["fig06-p1-smc"].y_min, drawn["fig06-p1-smc"].y_max),
        min_max(&mcap_field(&other, "/chain/1", "dhat"))
    );
    // Fig. 9: f4 is chain 4's force.
    assert_eq!(
        (drawn["fig09-p1-f4"].y_min, drawn["fig09-p1-f4"].y_max),
        min_max(&mcap_field(&log, "/chain/4", "force_n"))
    );
    // Fig. 10: the actual path's Z range.
    assert_eq!(
        (
            drawn["fig10-p1-actual"].y_min,
            drawn["fig10-p1-actual"].y_max
        ),
        min_max(&mcap_field(&log, "/pose/actual", "z_mm"))
    );
    // Fig. 12: the largest |error| is the summary's.
    for (id, axis) in [
        ("fig12-p1-ey", "y"),
        ("fig12-p2-ez", "z"),
        ("fig12-p3-ebeta", "beta"),
    ] {
        let d = &drawn[id];
        let max = d.y_min.abs().max(d.y_max.abs());
        let want = summary[axis]["max_abs"].as_f64().unwrap();
        assert!(
            (max - want).abs() <= 1e-9 * want.max(1.0),
            "{axis}: {max} vs {want}"
        );
    }
    // Small files: a 1.5 s run at 500 Hz.
    let size: u64 = FILES
        .iter()
        .map(|(f, _)| std::fs::metadata(folder.join(f)).unwrap().len())
        .sum();
    assert!(size < 1_000_000, "{size} bytes of SVG");

    // `hilgate plot` on the log, into another folder.
    let again = out.join("again");
    let o = hilgate(&[
        "plot",
        log.to_str().unwrap(),
        "--compare",
        other.to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["files"].as_array().unwrap().len(), 9);
    for (file, _) in FILES {
        assert_eq!(
            std::fs::read(again.join(file)).unwrap(),
            std::fs::read(folder.join(file)).unwrap(),
            "{file}: the same log gives the same figure"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn no_plots_and_controllers_without_a_comparison() {
    let out = out_dir("noplots");
    let o = hilgate(&[
        "run",
        "--duration-s",
        "0.5",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
        "--name",
        "n",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let entries: Vec<String> = std::fs::read_dir(out.join("n"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        !entries
            .iter()
            .any(|e| e.ends_with(".svg") || e.starts_with("compare")),
        "{entries:?}"
    );
    // PD: figures of the run alone.
    let o = hilgate(&[
        "run",
        "--controller",
        "pd",
        "--duration-s",
        "0.5",
        "--out",
        out.to_str().unwrap(),
        "--name",
        "pd",
    ]);
    let folder = out.join("pd");
    assert!(!folder.join("compare-bio").exists() && !folder.join("compare-smc").exists());
    // Written whether or not the run faults (they show why it did).
    assert!(
        o.status.code().is_some(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    {
        let text = std::fs::read_to_string(folder.join("fig04_s_chain1.svg")).unwrap();
        let doc = roxmltree::Document::parse(&text).unwrap();
        let keys: Vec<&str> = doc
            .descendants()
            .filter(|n| n.attribute("class") == Some("series"))
            .filter_map(|n| n.attribute("data-series"))
            .collect();
        assert_eq!(keys, vec!["pd", "pd"], "main plot and inset, one run");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_logs_and_folders_are_bad_input() {
    let out = out_dir("bad");
    std::fs::create_dir_all(&out).unwrap();
    let text = out.join("not.mcap");
    std::fs::write(&text, "hello").unwrap();
    let missing = out.join("missing.mcap");
    let file = out.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let under_file = file.join("figs");
    // A real log cut in half.
    let o = hilgate(&[
        "run",
        "--duration-s",
        "0.3",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
        "--name",
        "r",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let log = out.join("r").join("run.mcap");
    let bytes = std::fs::read(&log).unwrap();
    let cut = out.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let cases: [(Vec<&str>, &str); 5] = [
        (vec!["plot", missing.to_str().unwrap()], "missing.mcap"),
        (vec!["plot", text.to_str().unwrap()], "not a complete MCAP"),
        (vec!["plot", cut.to_str().unwrap()], "hilgate mcap recover"),
        (
            vec![
                "plot",
                log.to_str().unwrap(),
                "--compare",
                missing.to_str().unwrap(),
            ],
            "missing.mcap",
        ),
        (
            vec![
                "plot",
                log.to_str().unwrap(),
                "--out",
                under_file.to_str().unwrap(),
            ],
            "cannot write",
        ),
    ];
    for (args, needle) in cases {
        let o = hilgate(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let _ = std::fs::remove_dir_all(&out);
}
