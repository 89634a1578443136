//! The paper's Figs. 4-12 (section 4, simulation results) for any run, one SVG file each.
//!
//! | file | paper | what |
//! |---|---|---|
//! | `fig04_s_chain1.svg` | Fig. 4 | sliding variable s of chain 1, with the other controller's run, zoomed inset |
//! | `fig05_u_chain1.svg` | Fig. 5 | control input u of chain 1, idem |
//! | `fig06_dhat_chain1.svg` | Fig. 6 | disturbance estimate dhat of chain 1, idem |
//! | `fig07_tracking_chains.svg` | Fig. 7 | desired and actual slider displacement of chains 1-3 |
//! | `fig08_errors_chains.svg` | Fig. 8 | following errors of chains 1-3 |
//! | `fig09_f4.svg` | Fig. 9 | force f4 of the redundant chain (eq. 12) |
//! | `fig10_circle_yz.svg` | Fig. 10 | desired and actual path in the YZ plane, equal aspect |
//! | `fig11_beta.svg` | Fig. 11 | desired and actual beta |
//! | `fig12_errors_yz_beta.svg` | Fig. 12 | tracking errors in Y, Z and beta |
//!
//! Time is from motion start (the first chain record). Slider displacements are the motor
//! angles through the screw (eq. 9: z = p theta / (2 pi)), with the pitch from the log's
//! configuration (in rad if the log has none). Pose errors are aligned as in the run summary:
//! the pose reached at cycle k minus the reference of cycle k-1, which is the one that applied
//! (`crate::run::summary`); so the largest |error| in Fig. 12 is the summary's `max_abs`.

use std::path::{Path, PathBuf};

use plotters::style::RGBColor;

use super::ReportError;
use super::chart::{Chart, LineStyle, PALETTE, Panel, Series};
use super::read::{PoseSeries, RunData, read_run};

/// One figure file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FigureSpec {
    /// File name in the output folder.
    pub file: &'static str,
    /// The paper's figure number.
    pub paper_fig: u8,
    /// What it shows.
    pub what: &'static str,
}

/// Every figure [`write_run_figures`] writes, in order.
pub const FIGURES: [FigureSpec; 9] = [
    FigureSpec {
        file: "fig04_s_chain1.svg",
        paper_fig: 4,
        what: "sliding variable s, chain 1",
    },
    FigureSpec {
        file: "fig05_u_chain1.svg",
        paper_fig: 5,
        what: "control input u, chain 1",
    },
    FigureSpec {
        file: "fig06_dhat_chain1.svg",
        paper_fig: 6,
        what: "disturbance estimate dhat, chain 1",
    },
    FigureSpec {
        file: "fig07_tracking_chains.svg",
        paper_fig: 7,
        what: "slider tracking, chains 1-3",
    },
    FigureSpec {
        file: "fig08_errors_chains.svg",
        paper_fig: 8,
        what: "following errors, chains 1-3",
    },
    FigureSpec {
        file: "fig09_f4.svg",
        paper_fig: 9,
        what: "force f4 of the redundant chain",
    },
    FigureSpec {
        file: "fig10_circle_yz.svg",
        paper_fig: 10,
        what: "path in the YZ plane",
    },
    FigureSpec {
        file: "fig11_beta.svg",
        paper_fig: 11,
        what: "orientation beta",
    },
    FigureSpec {
        file: "fig12_errors_yz_beta.svg",
        paper_fig: 12,
        what: "errors in Y, Z and beta",
    },
];

const TIME: &str = "time from motion start (s)";
const DESIRED: RGBColor = RGBColor(0x22, 0x22, 0x22);

/// The controller's name as the paper calls it.
fn display(controller: &str) -> String {
    match controller {
        "bio" => "bio-inspired SMC (bio)".into(),
        "smc" => "conventional SMC (smc)".into(),
        "paper" => "paper's printed law (paper)".into(),
        "pd" => "PD (pd)".into(),
        other => other.into(),
    }
}

fn note(run: &RunData, compare: Option<&RunData>) -> String {
    let mut n = format!("run: {}", run.controller);
    if let Some(t) = &run.trajectory {
        n += &format!(", trajectory {t}");
    }
    if let Some(s) = &run.seed {
        n += &format!(", seed {s}");
    }
    if let Some(c) = compare {
        n += &format!("; compared with {}", c.controller);
    }
    let file = run
        .path
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    let parent = run
        .path
        .parent()
        .and_then(|p| p.file_name())
        .map(|f| f.to_string_lossy().into_owned());
    match parent {
        Some(p) => n + &format!(" ({p}/{file})"),
        None => n + &format!(" ({file})"),
    }
}

/// The inset window of Figs. 4-6: 0.5 s (at most a fifth of the run) from 45 % of the run,
/// well inside the steady part of a full run.
fn inset_window(run: &RunData) -> (f64, f64) {
    let end = run.chains[0].t_s.last().copied().unwrap_or(1.0).max(1e-3);
    let w = 0.5f64.min(end * 0.2);
    let lo = end * 0.45;
    (lo, lo + w)
}

/// Figs. 4-6: one quantity of chain 1, this run against the comparison run (drawn first,
/// underneath), zoomed inset.
fn chain1_compare(
    id: &str,
    title: &str,
    y_label: &str,
    run: &RunData,
    compare: Option<&RunData>,
    pick: fn(&super::read::ChainSeries) -> &Vec<f64>,
) -> Chart {
    let (lo, hi) = inset_window(run);
    let mut panel = Panel::new(y_label).height(320.0).inset(lo, hi);
    if let Some(c) = compare {
        let ch = &c.chains[0];
        panel = panel.with(
            Series::new(display(&c.controller), ch.t_s.clone(), pick(ch).clone())
                .color(PALETTE[1])
                .width(1.0),
        );
    }
    let ch = &run.chains[0];
    panel = panel.with(
        Series::new(display(&run.controller), ch.t_s.clone(), pick(ch).clone())
            .color(PALETTE[0])
            .width(1.2),
    );
    Chart::new(id, title, TIME)
        .note(note(run, compare))
        .panel(panel)
}

/// Slider displacement (mm) from a motor angle (rad), or the angle if the pitch is unknown.
fn slider(run: &RunData) -> (f64, &'static str) {
    match run.pitch_mm {
        Some(p) => (p / std::f64::consts::TAU, "mm"),
        None => (1.0, "rad"),
    }
}

fn fig07(run: &RunData) -> Chart {
    let (k, unit) = slider(run);
    let what = if unit == "mm" {
        "slider"
    } else {
        "motor angle"
    };
    let mut chart = Chart::new(
        "fig07",
        "Fig. 7  Tracking of the non-redundant chains (slider = p·θ/2π, eq. 9)",
        TIME,
    )
    .note(note(run, None));
    for (i, (c, color)) in run.chains[..3].iter().zip(PALETTE).enumerate() {
        let scale = |v: &Vec<f64>| v.iter().map(|x| x * k).collect::<Vec<f64>>();
        chart = chart.panel(
            Panel::new(format!("{what} {} ({unit})", i + 1))
                .height(190.0)
                .with(
                    Series::new("desired", c.t_s.clone(), scale(&c.theta_d_rad))
                        .color(DESIRED)
                        .style(LineStyle::Dashed)
                        .width(1.4),
                )
                .with(
                    Series::new("actual", c.t_s.clone(), scale(&c.theta_rad))
                        .color(color)
                        .width(1.2),
                ),
        );
    }
    chart
}

fn fig08(run: &RunData) -> Chart {
    let (k, unit) = slider(run);
    let mut panel = Panel::new(format!("following error θd − θ ({unit})")).height(320.0);
    for (i, (c, color)) in run.chains[..3].iter().zip(PALETTE).enumerate() {
        panel = panel.with(
            Series::new(
                format!("chain {}", i + 1),
                c.t_s.clone(),
                c.following_error_rad.iter().map(|x| x * k).collect(),
            )
            .color(color),
        );
    }
    Chart::new(
        "fig08",
        "Fig. 8  Tracking errors of the non-redundant chains",
        TIME,
    )
    .note(note(run, None))
    .panel(panel)
}

fn fig09(run: &RunData) -> Chart {
    let c = &run.chains[3];
    Chart::new(
        "fig09",
        "Fig. 9  Driving force f4 of the redundant chain (eq. 12)",
        TIME,
    )
    .note(note(run, None))
    .panel(
        Panel::new("f4 (N)")
            .height(320.0)
            .with(Series::new("f4, chain 4", c.t_s.clone(), c.force_n.clone()).color(PALETTE[2])),
    )
}

/// The pose the errors are taken of: the simulator's truth, else the vision node's.
fn reached(run: &RunData) -> (&PoseSeries, &'static str) {
    if run.actual.t_s.is_empty() {
        (&run.measured, "measured")
    } else {
        (&run.actual, "actual")
    }
}

fn fig10(run: &RunData) -> Chart {
    let (p, which) = reached(run);
    let mut c = Chart::new(
        "fig10",
        "Fig. 10  Trajectory tracking in the YZ plane",
        "Y (mm)",
    )
    .note(note(run, None))
    .panel(
        Panel::new("Z (mm)")
            .height(520.0)
            .with(
                Series::new(
                    "desired",
                    run.desired.y_mm.clone(),
                    run.desired.z_mm.clone(),
                )
                .color(DESIRED)
                .style(LineStyle::Dashed)
                .width(1.4),
            )
            .with(Series::new(which, p.y_mm.clone(), p.z_mm.clone()).color(PALETTE[0])),
    )
    .equal_aspect();
    c.width = 660.0;
    c
}

fn fig11(run: &RunData) -> Chart {
    let (p, which) = reached(run);
    Chart::new("fig11", "Fig. 11  Tracking result in the β direction", TIME)
        .note(note(run, None))
        .panel(
            Panel::new("β (deg)")
                .height(320.0)
                .with(
                    Series::new(
                        "desired",
                        run.desired.t_s.clone(),
                        run.desired.beta_deg.clone(),
                    )
                    .color(DESIRED)
                    .style(LineStyle::Dashed)
                    .width(1.4),
                )
                .with(Series::new(which, p.t_s.clone(), p.beta_deg.clone()).color(PALETTE[0])),
        )
}

/// Pose errors: each reached pose minus the latest reference logged before it (the one that
/// applied at that SYNC). Returns t and the y, z, beta errors.
pub fn pose_errors(desired: &PoseSeries, reached: &PoseSeries) -> [Vec<f64>; 4] {
    let mut out: [Vec<f64>; 4] = Default::default();
    let mut j = 0usize; // desired[..j] are strictly before the current reached sample.
    for (i, &t) in reached.t_s.iter().enumerate() {
        while j < desired.t_s.len() && desired.t_s[j] < t {
            j += 1;
        }
        if j == 0 {
            continue;
        }
        let d = j - 1;
        out[0].push(t);
        out[1].push(reached.y_mm[i] - desired.y_mm[d]);
        out[2].push(reached.z_mm[i] - desired.z_mm[d]);
        out[3].push(reached.beta_deg[i] - desired.beta_deg[d]);
    }
    out
}

fn fig12(run: &RunData) -> Chart {
    let (p, which) = reached(run);
    let [t, ey, ez, eb] = pose_errors(&run.desired, p);
    let axis = |label: &str, name: &str, v: Vec<f64>, color: RGBColor| {
        Panel::new(label)
            .height(190.0)
            .with(Series::new(format!("{name}: {which} − desired"), t.clone(), v).color(color))
    };
    Chart::new(
        "fig12",
        "Fig. 12  Tracking errors in the Y, Z and β directions",
        TIME,
    )
    .note(note(run, None))
    .panel(axis("error Y (mm)", "Y", ey, PALETTE[0]))
    .panel(axis("error Z (mm)", "Z", ez, PALETTE[1]))
    .panel(axis("error β (deg)", "β", eb, PALETTE[2]))
}

/// Figs. 4-12 of `run` (Figs. 4-6 against `compare`, if given), with their file names.
pub fn run_figures(run: &RunData, compare: Option<&RunData>) -> Vec<(&'static str, Chart)> {
    let charts = [
        chain1_compare(
            "fig04",
            "Fig. 4  Sliding mode surface s, chain 1",
            "s (rad/s²)",
            run,
            compare,
            |c| &c.s,
        ),
        chain1_compare(
            "fig05",
            "Fig. 5  Output of the controller u, chain 1",
            "u (controller units, Kv·ω)",
            run,
            compare,
            |c| &c.u,
        ),
        chain1_compare(
            "fig06",
            "Fig. 6  Estimation of the uncertainty, chain 1",
            "dhat (rad/s³)",
            run,
            compare,
            |c| &c.dhat,
        ),
        fig07(run),
        fig08(run),
        fig09(run),
        fig10(run),
        fig11(run),
        fig12(run),
    ];
    FIGURES.iter().map(|f| f.file).zip(charts).collect()
}

/// Reads `run` (and `compare`), writes Figs. 4-12 into `out_dir` (created if missing) and
/// returns the files written, in [`FIGURES`] order.
pub fn write_run_figures(
    run: &Path,
    compare: Option<&Path>,
    out_dir: &Path,
) -> Result<Vec<PathBuf>, ReportError> {
    let data = read_run(run)?;
    let other = compare.map(read_run).transpose()?;
    std::fs::create_dir_all(out_dir).map_err(|source| ReportError::Write {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let mut written = Vec::new();
    for (file, chart) in run_figures(&data, other.as_ref()) {
        let path = out_dir.join(file);
        chart.write(&path)?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn poses(t: &[f64], y: &[f64]) -> PoseSeries {
        PoseSeries {
            t_s: t.to_vec(),
            y_mm: y.to_vec(),
            z_mm: y.iter().map(|v| -v).collect(),
            beta_deg: vec![0.0; t.len()],
        }
    }

    #[test]
    fn pose_errors_take_the_reference_of_the_previous_cycle() {
        let d = poses(&[0.0, 0.002, 0.004, 0.006], &[0.0, 1.0, 2.0, 3.0]);
        let a = poses(&[0.0, 0.002, 0.004, 0.006], &[0.5, 0.25, 1.5, 2.0]);
        let [t, ey, ez, _] = pose_errors(&d, &a);
        assert_eq!(t, vec![0.002, 0.004, 0.006]);
        assert_eq!(ey, vec![0.25, 0.5, 0.0]);
        assert_eq!(ez, vec![-0.25, -0.5, 0.0]);
        // A slower measurement (vision) takes the latest reference before it.
        let m = poses(&[0.005], &[2.5]);
        let [t, ey, _, _] = pose_errors(&d, &m);
        assert_eq!((t, ey), (vec![0.005], vec![0.5]));
    }
}
