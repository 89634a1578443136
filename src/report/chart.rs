//! Line charts as SVG: one or more panels stacked over a shared x axis, each with nice ticks,
//! a y label with its unit, a legend and optionally a zoomed inset beside it; or one
//! equal-aspect XY panel (the YZ circle, Fig. 10).
//!
//! The SVG carries what a test needs to check it: every panel's plot area is a
//! `<g class="plot">` with its data range (`data-x-lo` .. `data-y-hi`) and its pixel box
//! (`data-left`, `data-top`, `data-width`, `data-height`); every series is a
//! `<path class="series">` with `data-series` (its key), `data-n` (samples drawn),
//! `data-y-min` and `data-y-max` (the finite data it draws).

use std::path::Path;

use super::decimate::{self, Px};
use super::series::union;
pub use super::series::{Inset, LineStyle, Panel, Series};
use super::svg::{Svg, Val};
use super::ticks::{AxisRange, format_tick};

/// Line colours, in the order figures use them (colour-blind safe "tableau" set).
pub const PALETTE: [&str; 6] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b",
];

const FONT: f64 = 12.0;
/// Estimated advance of one character at [`FONT`] px (sans-serif averages about 0.55 em;
/// 0.6 leaves room).
const CHAR_W: f64 = FONT * 0.6;
const TITLE_H: f64 = 34.0;
const NOTE_H: f64 = 16.0;
const LEGEND_H: f64 = 24.0;
const PANEL_GAP: f64 = 34.0;
const BOTTOM: f64 = 50.0;
const RIGHT: f64 = 18.0;
const TICK: f64 = 5.0;
const INSET_W: f64 = 200.0;

/// Whether x and y share one scale (px per data unit).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Aspect {
    #[default]
    Free,
    /// Same px per unit on both axes: a circle stays a circle.
    Equal,
}

/// A linear map from data to pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scale {
    /// Data value at pixel `p0`.
    pub d0: f64,
    /// Data value at pixel `p1`.
    pub d1: f64,
    pub p0: f64,
    pub p1: f64,
}

impl Scale {
    /// The pixel coordinate of `v` (not clamped).
    pub fn px(&self, v: f64) -> f64 {
        self.p0 + (v - self.d0) / (self.d1 - self.d0) * (self.p1 - self.p0)
    }
}

/// A figure: a title, panels stacked over one x axis.
#[derive(Debug, Clone)]
pub struct Chart {
    /// Document id, also the prefix of every element id.
    pub id: String,
    pub title: String,
    /// A smaller line under the title (data source, run), if any.
    pub note: Option<String>,
    /// Quantity and unit of the x axis.
    pub x_label: String,
    pub panels: Vec<Panel>,
    /// Width of the whole figure (px).
    pub width: f64,
    pub aspect: Aspect,
    /// Fixed x range; `None`: fit the data of every panel.
    pub x_range: Option<(f64, f64)>,
}

/// The layout of one panel, computed before drawing.
#[derive(Debug, Clone, Copy)]
struct Frame {
    left: f64,
    top: f64,
    width: f64,
    height: f64,
    x: AxisRange,
    y: AxisRange,
}

impl Frame {
    fn sx(&self) -> Scale {
        Scale {
            d0: self.x.lo,
            d1: self.x.hi,
            p0: self.left,
            p1: self.left + self.width,
        }
    }

    fn sy(&self) -> Scale {
        Scale {
            d0: self.y.lo,
            d1: self.y.hi,
            p0: self.top + self.height,
            p1: self.top,
        }
    }
}

fn text_w(s: &str) -> f64 {
    s.chars().count() as f64 * CHAR_W
}

fn tick_label_w(r: &AxisRange) -> f64 {
    r.ticks()
        .iter()
        .map(|&v| text_w(&format_tick(v, r.step)))
        .fold(0.0, f64::max)
}

impl Chart {
    /// An empty free-aspect chart 820 px wide.
    pub fn new(
        id: impl Into<String>,
        title: impl Into<String>,
        x_label: impl Into<String>,
    ) -> Chart {
        Chart {
            id: id.into(),
            title: title.into(),
            note: None,
            x_label: x_label.into(),
            panels: Vec::new(),
            width: 820.0,
            aspect: Aspect::Free,
            x_range: None,
        }
    }

    pub fn panel(mut self, p: Panel) -> Chart {
        self.panels.push(p);
        self
    }

    pub fn note(mut self, note: impl Into<String>) -> Chart {
        self.note = Some(note.into());
        self
    }

    pub fn equal_aspect(mut self) -> Chart {
        self.aspect = Aspect::Equal;
        self
    }

    fn data_x(&self) -> Option<(f64, f64)> {
        self.panels
            .iter()
            .flat_map(|p| p.series.iter())
            .fold(None, |a, s| union(a, s.x_range()))
    }

    fn top(&self) -> f64 {
        TITLE_H + if self.note.is_some() { NOTE_H } else { 0.0 }
    }

    /// Total height (px).
    pub fn height(&self) -> f64 {
        let panels: f64 = self.panels.iter().map(|p| LEGEND_H + p.height).sum();
        self.top() + panels + PANEL_GAP * (self.panels.len().saturating_sub(1)) as f64 + BOTTOM
    }

    /// Where each panel goes and what it spans; the inset frames beside them.
    fn layout(&self) -> (Vec<Frame>, Vec<Option<Frame>>) {
        let y_target = |h: f64| ((h / 50.0).round() as usize).max(3);
        let mut ys: Vec<AxisRange> = self
            .panels
            .iter()
            .map(|p| {
                let (lo, hi) = p.y_range.or_else(|| p.data_y()).unwrap_or((0.0, 1.0));
                AxisRange::nice(lo, hi, y_target(p.height))
            })
            .collect();
        // Insets: the window's x, the y of the data in it.
        let insets: Vec<Option<(AxisRange, AxisRange)>> = self
            .panels
            .iter()
            .map(|p| {
                p.inset.map(|w| {
                    let y = p
                        .series
                        .iter()
                        .fold(None, |a, s| union(a, s.y_range_in(w.x_lo, w.x_hi)))
                        .unwrap_or((0.0, 1.0));
                    let span = (y.1 - y.0).max(f64::EPSILON);
                    (
                        AxisRange::exact(w.x_lo, w.x_hi, 3),
                        AxisRange::nice(y.0 - 0.05 * span, y.1 + 0.05 * span, 4),
                    )
                })
            })
            .collect();
        let inset_space = insets
            .iter()
            .flatten()
            .map(|(_, y)| 22.0 + tick_label_w(y) + TICK + INSET_W)
            .fold(0.0, f64::max);
        let label_w = |ys: &[AxisRange]| ys.iter().map(tick_label_w).fold(0.0, f64::max);
        let mut left = 12.0 + FONT + 12.0 + label_w(&ys) + TICK + 4.0;
        let main_w = |left: f64| (self.width - left - RIGHT - inset_space).max(100.0);
        let mut x = {
            let (lo, hi) = self.x_range.or_else(|| self.data_x()).unwrap_or((0.0, 1.0));
            AxisRange::nice(lo, hi, ((main_w(left) / 90.0).round() as usize).max(3))
        };
        if self.aspect == Aspect::Equal {
            // One scale for both axes: pad the data by 5 %, fit the larger span, centre both.
            let (x0, x1) = self.x_range.or_else(|| self.data_x()).unwrap_or((0.0, 1.0));
            let (y0, y1) = self
                .panels
                .iter()
                .fold(None, |a, p| union(a, p.y_range.or_else(|| p.data_y())))
                .unwrap_or((0.0, 1.0));
            let h = self.panels.first().map_or(300.0, |p| p.height);
            let pad = 0.05 * (x1 - x0).max(y1 - y0).max(f64::EPSILON);
            let (xs, yspan) = (x1 - x0 + 2.0 * pad, y1 - y0 + 2.0 * pad);
            let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
            // The y tick labels set the left margin, which sets the width: widen the margin
            // until the labels fit (a pass or two); the ranges are always those of `left`.
            for pass in 0..3 {
                let w = main_w(left);
                let k = (w / xs).min(h / yspan);
                let (hx, hy) = (w / k / 2.0, h / k / 2.0);
                let yr = AxisRange::exact(cy - hy, cy + hy, y_target(h));
                ys = vec![yr; self.panels.len()];
                x = AxisRange::exact(cx - hx, cx + hx, ((w / 90.0).round() as usize).max(3));
                let new_left = 12.0 + FONT + 12.0 + label_w(&ys) + TICK + 4.0;
                if new_left <= left || pass == 2 {
                    break;
                }
                left = new_left;
            }
        }
        let width = main_w(left);
        let mut top = self.top();
        let mut frames = Vec::new();
        let mut inset_frames = Vec::new();
        for ((p, y), inset) in self.panels.iter().zip(ys).zip(insets) {
            let f = Frame {
                left,
                top: top + LEGEND_H,
                width,
                height: p.height,
                x,
                y,
            };
            inset_frames.push(inset.map(|(ix, iy)| Frame {
                left: left + width + 22.0 + tick_label_w(&iy) + TICK,
                top: f.top,
                width: INSET_W,
                height: p.height,
                x: ix,
                y: iy,
            }));
            frames.push(f);
            top += LEGEND_H + p.height + PANEL_GAP;
        }
        (frames, inset_frames)
    }

    /// The chart as an SVG document.
    pub fn to_svg(&self) -> String {
        let (frames, insets) = self.layout();
        let mut svg = Svg::new(self.width, self.height(), &self.id);
        svg.text(
            &[
                ("x", Val::Px(12.0)),
                ("y", Val::Px(22.0)),
                ("font-size", Val::Str("15")),
                ("font-weight", Val::Str("bold")),
                ("class", Val::Str("title")),
            ],
            &self.title,
        );
        if let Some(n) = &self.note {
            svg.text(
                &[
                    ("x", Val::Px(12.0)),
                    ("y", Val::Px(TITLE_H + 6.0)),
                    ("font-size", Val::Str("11")),
                    ("fill", Val::Str("#555")),
                    ("class", Val::Str("note")),
                ],
                n,
            );
        }
        for (i, ((p, f), inset)) in self.panels.iter().zip(&frames).zip(&insets).enumerate() {
            let pid = format!("{}-p{}", self.id, i + 1);
            self.draw_frame(&mut svg, &pid, "plot", f, &p.y_label, &p.series, None);
            legend(&mut svg, &p.series, f);
            if let Some(inf) = inset {
                // The window on the main plot, as a dashed box.
                let (sx, sy) = (f.sx(), f.sy());
                let (x0, x1) = (sx.px(inf.x.lo), sx.px(inf.x.hi));
                let (y0, y1) = (sy.px(inf.y.hi), sy.px(inf.y.lo));
                svg.empty(
                    "rect",
                    &[
                        ("class", Val::Str("zoom-window")),
                        ("x", Val::Px(x0)),
                        ("y", Val::Px(y0.max(f.top))),
                        ("width", Val::Px((x1 - x0).max(1.0))),
                        (
                            "height",
                            Val::Px((y1.min(f.top + f.height) - y0.max(f.top)).max(1.0)),
                        ),
                        ("fill", Val::Str("none")),
                        ("stroke", Val::Str("#333")),
                        ("stroke-dasharray", Val::Str("3 2")),
                    ],
                );
                svg.text(
                    &[
                        ("x", Val::Px(inf.left)),
                        ("y", Val::Px(inf.top - 8.0)),
                        ("class", Val::Str("inset-label")),
                    ],
                    "zoom of the dashed box",
                );
                let iid = format!("{pid}-zoom");
                self.draw_frame(
                    &mut svg,
                    &iid,
                    "plot inset",
                    inf,
                    "",
                    &p.series,
                    Some((inf.x.lo, inf.x.hi)),
                );
            }
        }
        if let Some(f) = frames.last() {
            svg.text(
                &[
                    ("x", Val::Px(f.left + f.width / 2.0)),
                    ("y", Val::Px(f.top + f.height + 40.0)),
                    ("text-anchor", Val::Str("middle")),
                    ("class", Val::Str("x-label")),
                ],
                &self.x_label,
            );
        }
        svg.finish()
    }

    /// Writes the SVG to `path`.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        std::fs::write(path, self.to_svg())
    }

    #[allow(clippy::too_many_arguments)]
    fn draw_frame(
        &self,
        svg: &mut Svg,
        id: &str,
        class: &str,
        f: &Frame,
        y_label: &str,
        series: &[Series],
        window: Option<(f64, f64)>,
    ) {
        let (sx, sy) = (f.sx(), f.sy());
        let bottom = f.top + f.height;
        svg.open(
            "g",
            &[
                ("class", Val::Str(class)),
                ("id", Val::Str(id)),
                ("data-x-lo", Val::Num(f.x.lo)),
                ("data-x-hi", Val::Num(f.x.hi)),
                ("data-y-lo", Val::Num(f.y.lo)),
                ("data-y-hi", Val::Num(f.y.hi)),
                ("data-left", Val::Num(f.left)),
                ("data-top", Val::Num(f.top)),
                ("data-width", Val::Num(f.width)),
                ("data-height", Val::Num(f.height)),
            ],
        );
        let clip = format!("{id}-clip");
        svg.open("clipPath", &[("id", Val::Str(&clip))]);
        svg.empty(
            "rect",
            &[
                ("x", Val::Px(f.left)),
                ("y", Val::Px(f.top)),
                ("width", Val::Px(f.width)),
                ("height", Val::Px(f.height)),
            ],
        );
        svg.close("clipPath");
        // Grid, ticks and tick labels.
        svg.open(
            "g",
            &[
                ("class", Val::Str("grid")),
                ("stroke", Val::Str("#e3e3e3")),
                ("stroke-width", Val::Str("1")),
            ],
        );
        for v in f.x.ticks() {
            let x = sx.px(v);
            svg.empty(
                "line",
                &[
                    ("x1", Val::Px(x)),
                    ("y1", Val::Px(f.top)),
                    ("x2", Val::Px(x)),
                    ("y2", Val::Px(bottom)),
                ],
            );
        }
        for v in f.y.ticks() {
            let y = sy.px(v);
            let stroke = if v == 0.0 { "#aaa" } else { "#e3e3e3" };
            svg.empty(
                "line",
                &[
                    ("x1", Val::Px(f.left)),
                    ("y1", Val::Px(y)),
                    ("x2", Val::Px(f.left + f.width)),
                    ("y2", Val::Px(y)),
                    ("stroke", Val::Str(stroke)),
                ],
            );
        }
        svg.close("g");
        svg.open(
            "g",
            &[
                ("class", Val::Str("x-ticks")),
                ("text-anchor", Val::Str("middle")),
            ],
        );
        for v in f.x.ticks() {
            let x = sx.px(v);
            svg.empty(
                "line",
                &[
                    ("x1", Val::Px(x)),
                    ("y1", Val::Px(bottom)),
                    ("x2", Val::Px(x)),
                    ("y2", Val::Px(bottom + TICK)),
                    ("stroke", Val::Str("#333")),
                ],
            );
            svg.text(
                &[
                    ("x", Val::Px(x)),
                    ("y", Val::Px(bottom + TICK + FONT + 1.0)),
                ],
                &format_tick(v, f.x.step),
            );
        }
        svg.close("g");
        svg.open(
            "g",
            &[
                ("class", Val::Str("y-ticks")),
                ("text-anchor", Val::Str("end")),
            ],
        );
        for v in f.y.ticks() {
            let y = sy.px(v);
            svg.empty(
                "line",
                &[
                    ("x1", Val::Px(f.left - TICK)),
                    ("y1", Val::Px(y)),
                    ("x2", Val::Px(f.left)),
                    ("y2", Val::Px(y)),
                    ("stroke", Val::Str("#333")),
                ],
            );
            svg.text(
                &[
                    ("x", Val::Px(f.left - TICK - 3.0)),
                    ("y", Val::Px(y + FONT * 0.35)),
                ],
                &format_tick(v, f.y.step),
            );
        }
        svg.close("g");
        if !y_label.is_empty() {
            let (x, y) = (12.0 + FONT, f.top + f.height / 2.0);
            let rot = format!("rotate(-90 {} {})", super::svg::px(x), super::svg::px(y));
            svg.text(
                &[
                    ("x", Val::Px(x)),
                    ("y", Val::Px(y)),
                    ("transform", Val::Str(&rot)),
                    ("text-anchor", Val::Str("middle")),
                    ("class", Val::Str("y-label")),
                ],
                y_label,
            );
        }
        let clip_url = format!("url(#{clip})");
        svg.open(
            "g",
            &[
                ("clip-path", Val::Str(&clip_url)),
                ("fill", Val::Str("none")),
            ],
        );
        for s in series {
            self.draw_series(svg, id, s, &sx, &sy, window);
        }
        svg.close("g");
        svg.empty(
            "rect",
            &[
                ("class", Val::Str("frame")),
                ("x", Val::Px(f.left)),
                ("y", Val::Px(f.top)),
                ("width", Val::Px(f.width)),
                ("height", Val::Px(f.height)),
                ("fill", Val::Str("none")),
                ("stroke", Val::Str("#333")),
            ],
        );
        svg.close("g");
    }

    fn draw_series(
        &self,
        svg: &mut Svg,
        frame_id: &str,
        s: &Series,
        sx: &Scale,
        sy: &Scale,
        window: Option<(f64, f64)>,
    ) {
        let (lo, hi) = window.unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
        let inside = |x: f64| x >= lo && x <= hi;
        let n = s
            .points()
            .filter(|&(x, y)| inside(x) && x.is_finite() && y.is_finite())
            .count();
        let pts = s
            .points()
            .filter(|&(x, _)| inside(x) || !x.is_finite())
            .map(|(x, y)| (sx.px(x), sy.px(y)));
        let runs = match self.aspect {
            Aspect::Free => decimate::min_max_columns(pts),
            Aspect::Equal => decimate::simplify_xy(pts, 0.25),
        };
        let d = path_data(&runs);
        let (ymin, ymax) = if window.is_some() {
            s.y_range_in(lo, hi)
        } else {
            s.y_range()
        }
        .unwrap_or((f64::NAN, f64::NAN));
        let id = format!("{frame_id}-{}", s.key);
        let width = format!("{}", s.width);
        let mut attrs = vec![
            ("class", Val::Str("series")),
            ("id", Val::Str(&id)),
            ("data-series", Val::Str(&s.key)),
            ("data-label", Val::Str(&s.label)),
            ("data-n", Val::Num(n as f64)),
            ("data-y-min", Val::Num(ymin)),
            ("data-y-max", Val::Num(ymax)),
            ("stroke", Val::Str(&s.color)),
            ("stroke-width", Val::Str(&width)),
            ("stroke-linejoin", Val::Str("round")),
            ("d", Val::Str(&d)),
        ];
        match s.style {
            LineStyle::Solid => {}
            LineStyle::Dashed => attrs.push(("stroke-dasharray", Val::Str("6 3"))),
            LineStyle::Dotted => attrs.push(("stroke-dasharray", Val::Str("1.5 2.5"))),
        }
        svg.empty("path", &attrs);
    }
}

/// SVG path data of the runs: `M x y L x y ...` per run.
fn path_data(runs: &[Vec<Px>]) -> String {
    use std::fmt::Write;
    let mut d = String::new();
    for run in runs {
        for (i, &(x, y)) in run.iter().enumerate() {
            let cmd = if i == 0 {
                "M"
            } else if i == 1 {
                "L"
            } else {
                " "
            };
            let _ = write!(d, "{cmd}{} {}", super::svg::px(x), super::svg::px(y));
        }
        if run.len() == 1 {
            // A lone point: a zero-length segment, which round caps would show.
            let (x, y) = run[0];
            let _ = write!(d, "L{} {}", super::svg::px(x), super::svg::px(y));
        }
    }
    d
}

/// The legend above a panel, right-aligned: a line sample and the label per series.
fn legend(svg: &mut Svg, series: &[Series], f: &Frame) {
    const SAMPLE: f64 = 22.0;
    const GAP: f64 = 16.0;
    let total: f64 = series
        .iter()
        .map(|s| SAMPLE + 5.0 + text_w(&s.label) + GAP)
        .sum::<f64>()
        - GAP;
    let mut x = (f.left + f.width - total).max(f.left);
    let y = f.top - 8.0;
    svg.open("g", &[("class", Val::Str("legend"))]);
    for s in series {
        let dash = match s.style {
            LineStyle::Solid => "none",
            LineStyle::Dashed => "6 3",
            LineStyle::Dotted => "1.5 2.5",
        };
        let w = format!("{}", s.width.max(1.5));
        svg.empty(
            "line",
            &[
                ("x1", Val::Px(x)),
                ("y1", Val::Px(y - 4.0)),
                ("x2", Val::Px(x + SAMPLE)),
                ("y2", Val::Px(y - 4.0)),
                ("stroke", Val::Str(&s.color)),
                ("stroke-width", Val::Str(&w)),
                ("stroke-dasharray", Val::Str(dash)),
            ],
        );
        svg.text(
            &[
                ("x", Val::Px(x + SAMPLE + 5.0)),
                ("y", Val::Px(y)),
                ("class", Val::Str("legend-entry")),
            ],
            &s.label,
        );
        x += SAMPLE + 5.0 + text_w(&s.label) + GAP;
    }
    svg.close("g");
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(svg: &str) -> roxmltree::Document<'_> {
        roxmltree::Document::parse(svg).expect("well-formed SVG")
    }

    fn attr(n: &roxmltree::Node<'_, '_>, k: &str) -> f64 {
        n.attribute(k)
            .unwrap_or_else(|| panic!("no {k}"))
            .parse()
            .unwrap()
    }

    fn sine_chart() -> Chart {
        let t: Vec<f64> = (0..5000).map(|i| i as f64 * 0.002).collect();
        let a: Vec<f64> = t.iter().map(|t| 40.0 * (3.0 * t).sin()).collect();
        let b: Vec<f64> = t.iter().map(|t| 25.0 * (3.0 * t).cos() + 5.0).collect();
        Chart::new("t", "A test & <chart>", "time (s)").panel(
            Panel::new("value (mm)")
                .with(Series::new("a", "sine", t.clone(), a))
                .with(
                    Series::new("b", "cosine", t, b)
                        .color(PALETTE[1])
                        .style(LineStyle::Dashed),
                )
                .inset(4.0, 4.5),
        )
    }

    #[test]
    fn a_scale_maps_the_ends_and_the_middle() {
        let s = Scale {
            d0: -1.0,
            d1: 3.0,
            p0: 400.0,
            p1: 100.0,
        };
        assert_eq!(s.px(-1.0), 400.0);
        assert_eq!(s.px(3.0), 100.0);
        assert_eq!(s.px(1.0), 250.0);
    }

    #[test]
    fn the_svg_is_well_formed_with_a_title_legend_and_labels() {
        let svg = sine_chart().to_svg();
        let d = doc(&svg);
        let root = d.root_element();
        assert_eq!(root.tag_name().name(), "svg");
        let texts: Vec<&str> = d
            .descendants()
            .filter(|n| n.has_tag_name("text"))
            .filter_map(|n| n.text())
            .collect();
        for want in [
            "A test & <chart>",
            "time (s)",
            "value (mm)",
            "sine",
            "cosine",
        ] {
            assert!(texts.contains(&want), "{want} not in {texts:?}");
        }
        let plots = d
            .descendants()
            .filter(|n| n.attribute("class") == Some("plot"))
            .count();
        let insets = d
            .descendants()
            .filter(|n| n.attribute("class") == Some("plot inset"))
            .count();
        assert_eq!((plots, insets), (1, 1));
        assert_eq!(
            d.descendants()
                .filter(|n| n.attribute("class") == Some("series"))
                .count(),
            4
        );
        // Ids are unique.
        let mut ids: Vec<&str> = d.descendants().filter_map(|n| n.attribute("id")).collect();
        let n = ids.len();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), n);
        // 5000 samples, about 4 points per column at most.
        assert!(svg.len() < 120_000, "{} bytes", svg.len());
    }

    /// Every path coordinate lies where the panel's scale puts the data: the path's lowest
    /// and highest pixel rows are the series' max and min, and the first point is sample 0.
    #[test]
    fn series_values_map_to_their_pixels() {
        let svg = sine_chart().to_svg();
        let d = doc(&svg);
        for plot in d
            .descendants()
            .filter(|n| n.attribute("class").is_some_and(|c| c.starts_with("plot")))
        {
            let sx = Scale {
                d0: attr(&plot, "data-x-lo"),
                d1: attr(&plot, "data-x-hi"),
                p0: attr(&plot, "data-left"),
                p1: attr(&plot, "data-left") + attr(&plot, "data-width"),
            };
            let sy = Scale {
                d0: attr(&plot, "data-y-lo"),
                d1: attr(&plot, "data-y-hi"),
                p0: attr(&plot, "data-top") + attr(&plot, "data-height"),
                p1: attr(&plot, "data-top"),
            };
            for path in plot
                .descendants()
                .filter(|n| n.attribute("class") == Some("series"))
            {
                let pts = parse_path(path.attribute("d").unwrap());
                let top = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
                let low = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
                assert!(
                    (top - sy.px(attr(&path, "data-y-max"))).abs() <= 0.06,
                    "{top}"
                );
                assert!(
                    (low - sy.px(attr(&path, "data-y-min"))).abs() <= 0.06,
                    "{low}"
                );
                // The first drawn point is the first sample in the window.
                let x0 = if plot.attribute("class") == Some("plot inset") {
                    4.0
                } else {
                    0.0
                };
                assert!(
                    (pts[0].0 - sx.px(x0)).abs() <= 0.06,
                    "{:?} vs {}",
                    pts[0],
                    sx.px(x0)
                );
            }
        }
        // And the data range of the sine is its amplitude.
        let sine = d
            .descendants()
            .find(|n| n.attribute("id") == Some("t-p1-a"))
            .unwrap();
        assert!((attr(&sine, "data-y-max") - 40.0).abs() < 1e-3);
        assert!((attr(&sine, "data-y-min") + 40.0).abs() < 1e-3);
        assert_eq!(attr(&sine, "data-n"), 5000.0);
    }

    #[test]
    fn an_equal_aspect_chart_has_one_scale_for_both_axes() {
        let a: Vec<f64> = (0..2000)
            .map(|i| i as f64 / 2000.0 * std::f64::consts::TAU)
            .collect();
        let y: Vec<f64> = a.iter().map(|a| 50.0 * a.cos()).collect();
        let z: Vec<f64> = a.iter().map(|a| 50.0 * a.sin()).collect();
        let svg = Chart::new("c", "circle", "Y (mm)")
            .panel(
                Panel::new("Z (mm)")
                    .height(500.0)
                    .with(Series::new("c", "circle", y, z)),
            )
            .equal_aspect()
            .to_svg();
        let d = doc(&svg);
        let plot = d
            .descendants()
            .find(|n| n.attribute("class") == Some("plot"))
            .unwrap();
        let kx = attr(&plot, "data-width") / (attr(&plot, "data-x-hi") - attr(&plot, "data-x-lo"));
        let ky = attr(&plot, "data-height") / (attr(&plot, "data-y-hi") - attr(&plot, "data-y-lo"));
        assert!((kx - ky).abs() < 1e-9 * kx, "{kx} {ky}");
        let path = d
            .descendants()
            .find(|n| n.attribute("class") == Some("series"))
            .unwrap();
        let pts = parse_path(path.attribute("d").unwrap());
        let w = pts.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max)
            - pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
        let h = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max)
            - pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        assert!((w - h).abs() < 0.5, "a circle drawn {w} x {h} px");
        assert!((w - 100.0 * kx).abs() < 0.5);
    }

    #[test]
    fn gaps_and_text_escapes_survive() {
        let svg = Chart::new("g", "a \"quoted\" <title>", "x")
            .panel(Panel::new("y").with(Series::new(
                "s",
                "s & t",
                vec![0.0, 1.0, 2.0, 3.0],
                vec![1.0, f64::NAN, 2.0, 3.0],
            )))
            .to_svg();
        let d = doc(&svg);
        let path = d
            .descendants()
            .find(|n| n.attribute("class") == Some("series"))
            .unwrap();
        assert_eq!(path.attribute("d").unwrap().matches('M').count(), 2);
        assert_eq!(path.attribute("data-label"), Some("s & t"));
    }

    /// The points of `M x y L x y x y ...` path data.
    pub(crate) fn parse_path(d: &str) -> Vec<(f64, f64)> {
        let nums: Vec<f64> = d
            .split(['M', 'L', ' '])
            .filter(|s| !s.is_empty())
            .map(|s| s.parse().unwrap())
            .collect();
        nums.chunks(2).map(|c| (c[0], c[1])).collect()
    }
}
