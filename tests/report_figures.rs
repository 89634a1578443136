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

/// The figure reader (also used by the unit tests in src/report/chart.rs).
#[path = "support/figure_svg.rs"]
mod figure_svg;
use figure_svg::{Figure, Plot};

/// Per figure file, per main panel top to bottom: the legend it shows.
const FILES: [(&str, &[&[&str]]); 9] = [
    ("fig04_s_chain1.svg", &[CONTROLLERS]),
    ("fig05_u_chain1.svg", &[CONTROLLERS]),
    ("fig06_dhat_chain1.svg", &[CONTROLLERS]),
    (
        "fig07_tracking_chains.svg",
        &[
            &["desired", "actual"],
            &["desired", "actual"],
            &["desired", "actual"],
        ],
    ),
    (
        "fig08_errors_chains.svg",
        &[&["chain 1", "chain 2", "chain 3"]],
    ),
    ("fig09_f4.svg", &[&["f4, chain 4"]]),
    ("fig10_circle_yz.svg", &[&["desired", "actual"]]),
    ("fig11_beta.svg", &[&["desired", "actual"]]),
    (
        "fig12_errors_yz_beta.svg",
        &[
            &["Y: actual − desired"],
            &["Z: actual − desired"],
            &["β: actual − desired"],
        ],
    ),
];

/// The comparison run first (drawn underneath), then the run.
const CONTROLLERS: &[&str] = &["conventional SMC (smc)", "bio-inspired SMC (bio)"];
const BIO: &str = "bio-inspired SMC (bio)";
const SMC: &str = "conventional SMC (smc)";

/// How far (px) a drawn point may sit from where its value belongs: within a pixel.
/// plotters floors every coordinate to a whole pixel, and the axis is fitted (least squares)
/// through tick labels floored the same way; a 1.5 s run measures at most 0.73 px, a 1 %
/// error in the data drawn is 1.7 px in Fig. 4.
const TOL_PX: f64 = 1.0;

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

/// Seconds from motion start (the first chain or pose record) of each `topic` record.
fn mcap_time(path: &Path, topic: &str) -> Vec<f64> {
    let first = |t: &str| mcap_field(path, t, "t_us").first().copied();
    let t0 = ["/chain/1", "/pose/desired", "/pose/actual"]
        .iter()
        .filter_map(|t| first(t))
        .fold(f64::INFINITY, f64::min);
    mcap_field(path, topic, "t_us")
        .iter()
        .map(|t| (t - t0) / 1e6)
        .collect()
}

fn min_max(v: &[f64]) -> (f64, f64) {
    v.iter()
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        })
}

/// Parses one figure and checks what every figure has: its title, one main plot per panel
/// with the expected legend, each legend colour drawn in its plot, and every curve inside
/// the range its axis labels span.
fn check_figure(path: &Path, legends: &[&[&str]]) -> Figure {
    let text = std::fs::read_to_string(path).unwrap();
    let fig = Figure::parse(&text);
    let name = path.file_name().unwrap().to_string_lossy().into_owned();
    let fig_no: u32 = name[3..5].parse().unwrap();
    assert!(
        fig.texts()
            .iter()
            .any(|t| t.starts_with(&format!("Fig. {fig_no} "))),
        "{name}: no title in {:?}",
        fig.texts()
    );
    let mains = fig.main_plots();
    assert_eq!(mains.len(), legends.len(), "{name}: panels");
    for (p, want) in mains.iter().zip(legends) {
        let got: Vec<&str> = p.legend.iter().map(|(l, _)| l.as_str()).collect();
        assert_eq!(&got, want, "{name}: legend");
        for (label, color) in &p.legend {
            assert!(!p.points(color).is_empty(), "{name}: {label} not drawn");
        }
        for q in std::iter::once(*p).chain(fig.inset_of(p)) {
            for l in &q.lines {
                for &(_, y) in &l.points {
                    assert!(
                        y >= q.top - 1.0 && y <= q.bottom + 1.0,
                        "{name}: a point outside its plot"
                    );
                }
            }
            assert!(q.y.n >= 2 && q.x.n >= 2, "{name}: axes without ticks");
        }
    }
    fig
}

/// The curve `label` of `plot` reaches exactly the rows of `want` (min, max), to the pixel.
fn assert_range(what: &str, plot: &Plot, label: &str, want: (f64, f64)) {
    let (lo, hi) = plot
        .drawn_y_range(plot.color_of(label))
        .unwrap_or_else(|| panic!("{what}: {label} not drawn"));
    for (got, want) in [(lo, want.0), (hi, want.1)] {
        assert!(
            (plot.y.px(got) - plot.y.px(want)).abs() <= TOL_PX,
            "{what}: {label} drawn to {got}, logged {want} ({} px apart)",
            (plot.y.px(got) - plot.y.px(want)).abs()
        );
    }
}

/// The curve `label` of `plot` starts at time `t0` and ends at `t1`, to the pixel.
fn assert_span(what: &str, plot: &Plot, label: &str, t0: f64, t1: f64) {
    let v = plot.values(plot.color_of(label));
    let (first, last) = (v[0].0, v[v.len() - 1].0);
    assert!(
        (plot.x.px(first) - plot.x.px(t0)).abs() <= TOL_PX
            && (plot.x.px(last) - plot.x.px(t1)).abs() <= TOL_PX,
        "{what}: {label} drawn over {first}..{last} s, logged {t0}..{t1} s"
    );
}

/// The figure files docs/plots.md lists in its table.
fn documented_figures() -> Vec<String> {
    let doc =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/plots.md")).unwrap();
    doc.lines()
        .filter_map(|l| l.strip_prefix("| `fig"))
        .filter_map(|l| l.split_once('`'))
        .map(|(f, _)| format!("fig{f}"))
        .collect()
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
    // Every figure the docs list, and only those.
    let documented = documented_figures();
    assert_eq!(
        documented,
        FILES.iter().map(|(f, _)| f.to_string()).collect::<Vec<_>>(),
        "docs/plots.md lists other figures"
    );
    let mut figs = BTreeMap::new();
    for (file, legends) in FILES {
        let p = folder.join(file);
        assert!(p.is_file(), "{file} missing");
        figs.insert(&file[..5], check_figure(&p, legends));
    }
    let svgs = std::fs::read_dir(&folder)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "svg")
        })
        .count();
    assert_eq!(svgs, FILES.len(), "other SVG files in the run folder");

    // Fig. 4: s of chain 1, both runs, exactly the logged range over the logged time.
    let t = mcap_time(&log, "/chain/1");
    let t_other = mcap_time(&other, "/chain/1");
    let s_bio = mcap_field(&log, "/chain/1", "s");
    let s_smc = mcap_field(&other, "/chain/1", "s");
    assert_ne!(s_bio, s_smc, "the comparison run is another controller");
    let p4 = figs["fig04"].main_plots()[0];
    assert_range("fig04", p4, BIO, min_max(&s_bio));
    assert_range("fig04", p4, SMC, min_max(&s_smc));
    assert_span("fig04", p4, BIO, t[0], t[t.len() - 1]);
    assert_span("fig04", p4, SMC, t_other[0], t_other[t_other.len() - 1]);
    // Its inset: a window of the run, the y range of the data in that window.
    let zoom = figs["fig04"].inset_of(p4).expect("Fig. 4 has an inset");
    let zoom_bio = zoom.values(p4.color_of(BIO));
    let (w0, w1) = (zoom_bio[0].0, zoom_bio[zoom_bio.len() - 1].0);
    assert!(
        zoom_bio.len() > 10 && w1 - w0 < t[t.len() - 1] / 3.0,
        "{w0}..{w1}"
    );
    let in_window: Vec<f64> = t
        .iter()
        .zip(&s_bio)
        .filter(|(t, _)| **t >= w0 && **t <= w1)
        .map(|(_, s)| *s)
        .collect();
    let (lo, hi) = zoom.drawn_y_range(p4.color_of(BIO)).unwrap();
    let (wlo, whi) = min_max(&in_window);
    // The window's ends are known to a pixel of the inset's x axis (a few samples).
    let slack = (zoom.x.value(zoom.left + TOL_PX) - zoom.x.value(zoom.left)).abs();
    let near: Vec<f64> = t
        .iter()
        .zip(&s_bio)
        .filter(|(t, _)| **t >= w0 - slack && **t <= w1 + slack)
        .map(|(_, s)| *s)
        .collect();
    let (nlo, nhi) = min_max(&near);
    assert!(
        zoom.y.px(lo) <= zoom.y.px(wlo) + TOL_PX
            && zoom.y.px(lo) >= zoom.y.px(nlo) - TOL_PX
            && zoom.y.px(hi) >= zoom.y.px(whi) - TOL_PX
            && zoom.y.px(hi) <= zoom.y.px(nhi) + TOL_PX,
        "inset drawn {lo}..{hi}, logged {wlo}..{whi} in the window"
    );
    // Fig. 5 and 6: u and dhat.
    let p5 = figs["fig05"].main_plots()[0];
    assert_range(
        "fig05",
        p5,
        BIO,
        min_max(&mcap_field(&log, "/chain/1", "u")),
    );
    let p6 = figs["fig06"].main_plots()[0];
    assert_range(
        "fig06",
        p6,
        SMC,
        min_max(&mcap_field(&other, "/chain/1", "dhat")),
    );
    // Fig. 8: chain 2's following error, in mm through the screw pitch (eq. 9).
    let config: toml::Table =
        toml::from_str(&std::fs::read_to_string(folder.join("config.toml")).unwrap()).unwrap();
    let pitch = config["geometry"]["pitch_mm"].as_float().unwrap();
    let (lo, hi) = min_max(&mcap_field(&log, "/chain/2", "following_error_rad"));
    let k = pitch / std::f64::consts::TAU;
    let p8 = figs["fig08"].main_plots()[0];
    assert_range("fig08", p8, "chain 2", (lo * k, hi * k));
    // Fig. 9: f4 is chain 4's force.
    let p9 = figs["fig09"].main_plots()[0];
    assert_range(
        "fig09",
        p9,
        "f4, chain 4",
        min_max(&mcap_field(&log, "/chain/4", "force_n")),
    );
    let t4 = mcap_time(&log, "/chain/4");
    assert_span("fig09", p9, "f4, chain 4", t4[0], t4[t4.len() - 1]);
    // Fig. 10: the actual path in Y and Z, one scale on both axes.
    let p10 = figs["fig10"].main_plots()[0];
    assert_range(
        "fig10",
        p10,
        "actual",
        min_max(&mcap_field(&log, "/pose/actual", "z_mm")),
    );
    let ys: Vec<f64> = p10
        .values(p10.color_of("actual"))
        .iter()
        .map(|v| v.0)
        .collect();
    let (ylo, yhi) = min_max(&mcap_field(&log, "/pose/actual", "y_mm"));
    let (dlo, dhi) = min_max(&ys);
    assert!(
        (p10.x.px(dlo) - p10.x.px(ylo)).abs() <= TOL_PX
            && (p10.x.px(dhi) - p10.x.px(yhi)).abs() <= TOL_PX,
        "fig10: Y drawn {dlo}..{dhi}, logged {ylo}..{yhi}"
    );
    assert!(
        (p10.x.b + p10.y.b).abs() <= 0.01 * p10.x.b,
        "fig10: px per mm {} in Y, {} in Z",
        p10.x.b,
        -p10.y.b
    );
    // Fig. 12: the largest |error| is the summary's.
    let p12 = figs["fig12"].main_plots();
    for ((plot, axis), label) in p12.iter().zip(["y", "z", "beta"]).zip(FILES[8].1) {
        let (lo, hi) = plot.drawn_y_range(plot.color_of(label[0])).unwrap();
        let want = summary[axis]["max_abs"].as_f64().unwrap();
        let (got, row) = if lo.abs() > hi.abs() {
            (lo, -want)
        } else {
            (hi, want)
        };
        assert!(
            (plot.y.px(got) - plot.y.px(row)).abs() <= TOL_PX,
            "{axis}: drawn {got}, summary max_abs {want}"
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
        let fig = check_figure(&folder.join("fig04_s_chain1.svg"), &[&["PD (pd)"]]);
        let main = fig.main_plots()[0];
        let inset = fig.inset_of(main).expect("an inset");
        let pd = main.color_of("PD (pd)");
        fn curves(p: &Plot) -> Vec<&str> {
            let mut c: Vec<&str> = p
                .lines
                .iter()
                .map(|l| l.color.as_str())
                .filter(|c| *c != "#333333")
                .collect();
            c.dedup();
            c
        }
        assert_eq!(curves(main), vec![pd], "one run in the main plot");
        assert_eq!(curves(inset), vec![pd], "one run in the inset");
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
