//! The campaign as the paper's Table 1 (point; desired y, z, beta; SMC y', z', beta';
//! bio-inspired y, z, beta), with the errors, the maxima, the spread over the repetitions and
//! the paper's own values side by side: Markdown (`table.md`) and CSV (`table.csv`).
//!
//! Controllers appear in the paper's order (SMC, then bio-inspired), then any others.

use std::fmt::Write;

use super::paper::{PAPER_STATED_MAX_BETA_DEG, PAPER_STATED_MAX_YZ_MM, PaperRow};
use super::stats::{Maxima, PoseMm};
use super::{CampaignResult, ControllerResult};

/// The paper's column order first.
const ORDER: [&str; 4] = ["smc", "bio", "paper", "pd"];
/// The controllers the paper has values for.
const PAPER_CONTROLLERS: [&str; 2] = ["smc", "bio"];

fn label(name: &str) -> &'static str {
    match name {
        "smc" => "SMC",
        "bio" => "bio-inspired SMC",
        "paper" => "law as printed",
        "pd" => "PD",
        _ => "?",
    }
}

fn ordered(r: &CampaignResult) -> Vec<&ControllerResult> {
    let mut c: Vec<&ControllerResult> = r.controllers.iter().collect();
    c.sort_by_key(|c| ORDER.iter().position(|n| *n == c.controller));
    c
}

fn paper_row<'a>(r: &'a CampaignResult, point: &str) -> Option<&'a PaperRow> {
    r.paper.row(point)
}

fn pose_cells(p: Option<PoseMm>, mm: usize, deg: usize) -> String {
    match p {
        Some(p) => format!(
            " {:.mm$} | {:.mm$} | {:.deg$} |",
            p.y_mm, p.z_mm, p.beta_deg
        ),
        None => " - | - | - |".to_string(),
    }
}

fn max_cells(m: Option<&Maxima>) -> String {
    match m {
        Some(m) => format!(" **{:.4}** | **{:.5}** |", m.yz_mm, m.beta_deg),
        None => " - | - |".to_string(),
    }
}

/// `table.md`.
#[must_use]
pub fn markdown(r: &CampaignResult) -> String {
    let cs = ordered(r);
    let s = &r.settings;
    let mut o = String::new();
    let _ = writeln!(o, "# Table 1 campaign\n");
    let _ = writeln!(
        o,
        "{} counter-clockwise repetitions of the Table 1 path (P1 .. P13) per controller, \
         in-process hil-sim in lockstep; a {} s dwell at each point, of which the first {} s \
         are skipped; the vision node at {} Hz, {} ms latency, noise std {} mm (y), {} mm (z), \
         {} deg (beta); seed {}, {} us cycle. \"hilgate\": this campaign, the mean over the \
         repetitions of the per-dwell means of the vision measurements. \"paper\": the paper's \
         Table 1, print errors corrected (data/paper-table1.csv). y, z in mm, beta in deg.\n",
        s.reps,
        s.dwell_s,
        s.settle_s,
        s.vision_rate_hz,
        s.vision_latency_ms,
        s.vision_noise_std.y_mm,
        s.vision_noise_std.z_mm,
        s.vision_noise_std.beta_deg,
        s.seed,
        s.cycle_us
    );
    let header = |o: &mut String, names: &[&str]| {
        let _ = write!(o, "| point | y_d | z_d | beta_d |");
        for n in names {
            let p = if *n == "smc" { "'" } else { "" };
            let l = label(n);
            let _ = write!(o, " {l} y{p} | {l} z{p} | {l} beta{p} |");
        }
        let _ = write!(o, "\n|---|---|---|---|");
        for _ in names {
            let _ = write!(o, "---|---|---|");
        }
        o.push('\n');
    };
    let names: Vec<&str> = cs.iter().map(|c| c.controller.as_str()).collect();
    let _ = writeln!(o, "## hilgate: measured (mean over the repetitions)\n");
    header(&mut o, &names);
    let npoints = cs.first().map_or(0, |c| c.points.len());
    for i in 0..npoints {
        let d = cs[0].points[i].desired;
        let _ = write!(
            o,
            "| {} |{}",
            cs[0].points[i].point,
            pose_cells(Some(d), 2, 0)
        );
        for c in &cs {
            o += &pose_cells(Some(c.points[i].measured), 4, 5);
        }
        o.push('\n');
    }
    let _ = writeln!(o, "\n## paper: Table 1 (print errors corrected)\n");
    header(&mut o, &PAPER_CONTROLLERS);
    for row in &r.paper.rows {
        let _ = write!(
            o,
            "| {} |{}",
            row.point,
            pose_cells(Some(row.desired), 2, 0)
        );
        for n in PAPER_CONTROLLERS {
            o += &pose_cells(row.of(n), 2, 3);
        }
        o.push('\n');
    }
    let _ = writeln!(
        o,
        "\n## Errors (measured minus desired): e_YZ = hypot(e_y, e_z) in mm, e_beta in deg\n"
    );
    let _ = write!(o, "| point |");
    for n in &names {
        let l = label(n);
        let _ = write!(o, " hilgate {l} e_YZ | hilgate {l} e_beta |");
    }
    for n in PAPER_CONTROLLERS {
        let l = label(n);
        let _ = write!(o, " paper {l} e_YZ | paper {l} e_beta |");
    }
    let _ = write!(o, "\n|---|");
    for _ in 0..names.len() + PAPER_CONTROLLERS.len() {
        let _ = write!(o, "---|---|");
    }
    o.push('\n');
    for i in 0..npoints {
        let name = &cs[0].points[i].point;
        let _ = write!(o, "| {name} |");
        for c in &cs {
            let e = c.points[i].error;
            let _ = write!(o, " {:.4} | {:.5} |", e.yz_mm, e.beta_deg);
        }
        for n in PAPER_CONTROLLERS {
            match paper_row(r, name).and_then(|p| p.error(n)) {
                Some(e) => {
                    let _ = write!(o, " {:.2} | {:.3} |", e.yz_mm, e.beta_deg);
                }
                None => o += " - | - |",
            }
        }
        o.push('\n');
    }
    let _ = write!(o, "| **max** |");
    for c in &cs {
        o += &max_cells(Some(&c.max));
    }
    for n in PAPER_CONTROLLERS {
        o += &max_cells(r.paper.maxima(n).as_ref());
    }
    let _ = writeln!(
        o,
        "\n\nmax e_beta is max |e_beta|. The paper's text states maxima of {PAPER_STATED_MAX_YZ_MM} mm \
         (YZ) and {PAPER_STATED_MAX_BETA_DEG} deg (beta) for the bio-inspired SMC.\n"
    );
    for c in &cs {
        let truth = match &c.actual_max {
            Some(a) => format!(
                "; from the simulator's true pose (no vision noise): {:.4} mm, {:.5} deg",
                a.yz_mm, a.beta_deg
            ),
            None => "; no true pose (over a bus: the vision node's measurements only)".to_string(),
        };
        let _ = writeln!(
            o,
            "- {}: max e_YZ {:.4} mm at {}, max |e_beta| {:.5} deg at {} (max |e_y| {:.4} mm, \
             max |e_z| {:.4} mm){truth}; {:.1} s simulated in {:.1} s.",
            label(&c.controller),
            c.max.yz_mm,
            c.max.yz_point,
            c.max.beta_deg,
            c.max.beta_point,
            c.max.y_mm,
            c.max.z_mm,
            c.motion_s,
            c.wall_s
        );
    }
    let _ = writeln!(
        o,
        "\n## Spread over the repetitions (standard deviation of the dwell means)\n"
    );
    let _ = write!(o, "| point |");
    for n in &names {
        let l = label(n);
        let _ = write!(o, " {l} y | {l} z | {l} beta |");
    }
    let _ = write!(o, " samples per point |\n|---|");
    for _ in &names {
        let _ = write!(o, "---|---|---|");
    }
    o += "---|\n";
    for i in 0..npoints {
        let _ = write!(o, "| {} |", cs[0].points[i].point);
        for c in &cs {
            o += &pose_cells(Some(c.points[i].spread), 4, 5);
        }
        let counts: Vec<String> = cs.iter().map(|c| c.points[i].samples.to_string()).collect();
        let _ = writeln!(o, " {} |", counts.join(" / "));
    }
    let _ = writeln!(o, "\n## Corrections of the paper's printed table\n");
    for row in r.paper.rows.iter().filter(|p| !p.correction.is_empty()) {
        let _ = writeln!(o, "- {}: {}", row.point, row.correction);
    }
    let _ = writeln!(
        o,
        "- P10's bio z 20.09 is read 30.09 (not 29.09): the only reading that keeps the \
         paper's stated 1.2 mm YZ maximum (docs/campaign.md)."
    );
    o
}

fn num(o: &mut String, v: f64) {
    let _ = write!(o, ",{v}");
}

fn nums(o: &mut String, p: Option<PoseMm>) {
    match p {
        Some(p) => {
            num(o, p.y_mm);
            num(o, p.z_mm);
            num(o, p.beta_deg);
        }
        None => o.push_str(",,,"),
    }
}

/// `table.csv`: one row per point, then a `max` row (the error columns: max e_YZ, max |e_y|,
/// max |e_z|, max |e_beta|).
#[must_use]
pub fn csv(r: &CampaignResult) -> String {
    let cs = ordered(r);
    let mut o = String::from("point,yd_mm,zd_mm,betad_deg");
    for c in &cs {
        let n = &c.controller;
        for k in [
            "y_mm",
            "z_mm",
            "beta_deg",
            "err_y_mm",
            "err_z_mm",
            "err_yz_mm",
            "err_beta_deg",
            "std_y_mm",
            "std_z_mm",
            "std_beta_deg",
            "samples",
        ] {
            let _ = write!(o, ",{n}_{k}");
        }
    }
    for n in PAPER_CONTROLLERS {
        for k in ["y_mm", "z_mm", "beta_deg", "err_yz_mm", "err_beta_deg"] {
            let _ = write!(o, ",paper_{n}_{k}");
        }
    }
    o.push('\n');
    let npoints = cs.first().map_or(0, |c| c.points.len());
    for i in 0..npoints {
        let name = &cs[0].points[i].point;
        o += name;
        nums(&mut o, Some(cs[0].points[i].desired));
        for c in &cs {
            let p = &c.points[i];
            nums(&mut o, Some(p.measured));
            for v in [p.error.y_mm, p.error.z_mm, p.error.yz_mm, p.error.beta_deg] {
                num(&mut o, v);
            }
            nums(&mut o, Some(p.spread));
            let _ = write!(o, ",{}", p.samples);
        }
        for n in PAPER_CONTROLLERS {
            let row = paper_row(r, name);
            nums(&mut o, row.and_then(|p| p.of(n)));
            match row.and_then(|p| p.error(n)) {
                Some(e) => {
                    num(&mut o, e.yz_mm);
                    num(&mut o, e.beta_deg);
                }
                None => o.push_str(",,"),
            }
        }
        o.push('\n');
    }
    o += "max,,,";
    for c in &cs {
        let m = &c.max;
        o += ",,,";
        for v in [m.y_mm, m.z_mm, m.yz_mm, m.beta_deg] {
            num(&mut o, v);
        }
        o += ",,,,";
    }
    for n in PAPER_CONTROLLERS {
        o += ",,,";
        match r.paper.maxima(n) {
            Some(m) => {
                num(&mut o, m.yz_mm);
                num(&mut o, m.beta_deg);
            }
            None => o.push_str(",,"),
        }
    }
    o.push('\n');
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::paper::PaperTable;
    use crate::campaign::stats::{PointResult, PoseError};
    use crate::campaign::{CampaignResult, Settings};

    fn pose(y: f64, z: f64, b: f64) -> PoseMm {
        PoseMm {
            y_mm: y,
            z_mm: z,
            beta_deg: b,
        }
    }

    fn controller(name: &str, offset_mm: f64) -> ControllerResult {
        let paper = PaperTable::embedded().unwrap();
        let points: Vec<PointResult> = paper
            .rows
            .iter()
            .map(|r| {
                let m = pose(r.desired.y_mm + offset_mm, r.desired.z_mm, 0.001);
                PointResult {
                    point: r.point.clone(),
                    desired: r.desired,
                    measured: m,
                    error: PoseError::between(&m, &r.desired),
                    spread: pose(0.01, 0.02, 0.003),
                    actual: Some(m),
                    actual_error: Some(PoseError::between(&m, &r.desired)),
                    samples: 70,
                    dwells: Vec::new(),
                }
            })
            .collect();
        let max = Maxima::of(points.iter().map(|p| (p.point.as_str(), p.error))).unwrap();
        ControllerResult {
            controller: name.to_string(),
            points,
            actual_max: Some(max.clone()),
            max,
            paper_max: paper.maxima(name),
            outcome: "completed".to_string(),
            motion_s: 1.0,
            wall_s: 1.0,
            run_folder: String::new(),
        }
    }

    fn result(names: &[(&str, f64)]) -> CampaignResult {
        CampaignResult {
            settings: Settings {
                reps: 2,
                dwell_s: 1.0,
                settle_s: 0.3,
                vision_rate_hz: 100.0,
                vision_latency_ms: 10.0,
                vision_noise_std: pose(0.05, 0.05, 0.01),
                cycle_us: 2000,
                seed: 1,
                mcap: false,
            },
            controllers: names.iter().map(|(n, o)| controller(n, *o)).collect(),
            paper: PaperTable::embedded().unwrap(),
            paper_stated_max_yz_mm: 1.2,
            paper_stated_max_beta_deg: 0.78,
            wall_s: 1.0,
            folder: String::new(),
        }
    }

    #[test]
    fn smc_comes_first_as_in_the_paper_whatever_the_order_asked() {
        let r = result(&[("bio", 0.01), ("smc", 0.02)]);
        let md = markdown(&r);
        let head = md.lines().find(|l| l.starts_with("| point | y_d")).unwrap();
        assert!(head.find("SMC y'").unwrap() < head.find("bio-inspired SMC y").unwrap());
        let row = md.lines().find(|l| l.starts_with("| P1 | 30.00")).unwrap();
        // SMC (offset 0.02) before bio (0.01).
        assert!(
            row.contains("| 30.0200 | -30.0000 | 0.00100 | 30.0100 |"),
            "{row}"
        );
        let csv = csv(&r);
        assert!(csv.starts_with("point,yd_mm,zd_mm,betad_deg,smc_y_mm"));
        assert!(csv.contains(",bio_y_mm,") && csv.contains(",paper_bio_err_beta_deg"));
    }

    #[test]
    fn every_csv_row_has_every_column_and_the_max_row_the_maxima() {
        for names in [&[("pd", 0.03)][..], &[("smc", 0.02), ("bio", 0.01)][..]] {
            let r = result(names);
            let text = csv(&r);
            let lines: Vec<&str> = text.lines().collect();
            assert_eq!(lines.len(), 15);
            let header: Vec<&str> = lines[0].split(',').collect();
            assert_eq!(header.len(), 4 + 11 * names.len() + 10);
            for l in &lines {
                assert_eq!(l.split(',').count(), header.len(), "{l}");
            }
            let max: Vec<&str> = lines[14].split(',').collect();
            let first = &r.controllers[0];
            let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
            let n = &first.controller;
            let yz: f64 = max[col(&format!("{n}_err_yz_mm"))].parse().unwrap();
            assert_eq!(yz, first.max.yz_mm);
            let pb: f64 = max[col("paper_bio_err_beta_deg")].parse().unwrap();
            assert_eq!(pb, 0.78);
            assert_eq!(max[col(&format!("{n}_y_mm"))], "");
        }
    }

    #[test]
    fn a_controller_the_paper_lacks_gets_its_columns_with_the_papers_beside() {
        let md = markdown(&result(&[("pd", 0.03)]));
        let max = md.lines().find(|l| l.starts_with("| **max** |")).unwrap();
        assert!(max.contains("**0.0300**"), "{max}");
        assert!(max.contains("**1.2261**"), "{max}");
        assert!(md.contains("- PD: max e_YZ 0.0300 mm"));
    }
}
