//! Line charts as SVG through the `plotters` crate (its SVG backend, no font backend): one or
//! more panels stacked over a shared x axis, each with nice ticks, a y label with its unit, a
//! legend and optionally a zoomed inset beside it; or one equal-aspect XY panel (the YZ
//! circle, Fig. 10).
//!
//! What is ours and what is plotters': the layout (where each plot area goes, computed here
//! so that stacked panels line up and an equal-aspect panel keeps one scale), the axis
//! ranges and tick values ([`super::ticks`], given to plotters as its key points), the tick
//! labels' text, the legends' placement and the decimation ([`super::decimate`]) are ours;
//! plotters draws the grid, the axes, the tick marks and labels, the axis descriptions, the
//! curves, the legends' line samples and all text. With no font backend, plotters writes
//! `<text>` elements and leaves the glyphs to the viewer; its own text size estimate (0.7 em
//! per byte, so 2-3 em for one `θ` or `−`) only sizes plotters' legend box and right-hand
//! axis labels, which are not used: the layout estimates label widths itself (0.6 em per
//! character), and
//! every label is anchored (`text-anchor` start, middle or end), so the viewer's font sets
//! where it ends, not the estimate.
//!
//! Pixel coordinates are integers (plotters' backend coordinates): a value lands on the
//! pixel row or column plotters' linear map floors it to, within one pixel of its exact
//! place.

use std::path::Path;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::ReportError;
use super::decimate;
use super::series::union;
pub use super::series::{Inset, LineStyle, Panel, Series};
use super::ticks::{AxisRange, format_tick};

/// Line colours, in the order figures use them (colour-blind safe "tableau" set).
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
];

/// Axes, tick marks, plot frames and the inset's window box.
pub const AXIS: RGBColor = RGBColor(0x33, 0x33, 0x33);
/// Grid lines at the ticks.
const GRID: RGBColor = RGBColor(0xe3, 0xe3, 0xe3);
/// The grid line at zero, darker than the others.
pub const ZERO: RGBColor = RGBColor(0xaa, 0xaa, 0xaa);
const NOTE: RGBColor = RGBColor(0x55, 0x55, 0x55);
/// The viewer picks the first of these it has.
const FONT_FAMILY: &str = "DejaVu Sans, Arial, Helvetica, sans-serif";

const FONT: f64 = 12.0;
const TITLE_FONT: f64 = 16.0;
/// Estimated advance of one character at [`FONT`] px (sans-serif averages about 0.55 em;
/// 0.6 leaves room).
const CHAR_W: f64 = FONT * 0.6;
/// Left edge of the y labels; the title and the note start there too.
const MARGIN: f64 = 12.0;
const TITLE_H: f64 = 34.0;
const NOTE_H: f64 = 16.0;
const LEGEND_H: f64 = 24.0;
const PANEL_GAP: f64 = 34.0;
const BOTTOM: f64 = 50.0;
const RIGHT: f64 = 18.0;
const TICK: f64 = 5.0;
const INSET_W: f64 = 200.0;
/// Height below a plot area for the tick labels (and, under the last panel, the x label).
const X_LABELS_H: f64 = 44.0;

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
    /// Short name of the figure (e.g. `fig04`), named in errors.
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

/// The layout of one panel, computed before drawing; whole pixels.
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

/// A text style of `px` pixels in the SVG (plotters writes `font-size` as its size / 1.24).
fn font(px: f64) -> TextStyle<'static> {
    font_in(px, FontStyle::Normal)
}

fn font_in(px: f64, style: FontStyle) -> TextStyle<'static> {
    FontDesc::new(FontFamily::Name(FONT_FAMILY), backend_size(px), style).color(&BLACK)
}

/// The plotters font size that the SVG backend writes as `px` (it writes size / 1.24). The
/// sizes used (11, 12, 16) come back exact, so the file says `16`, not `15.000000000000002`
/// (which 15 would give): the unit tests check it.
fn backend_size(px: f64) -> f64 {
    px * 1.24
}

/// An axis for plotters: the map is plotters' linear f64 map, the key points (grid lines,
/// tick marks and labels) are exactly our ticks ([`AxisRange::ticks`]).
struct Axis {
    linear: RangedCoordf64,
    ticks: Vec<f64>,
}

impl Axis {
    fn new(r: &AxisRange) -> Axis {
        Axis {
            linear: (r.lo..r.hi).into(),
            ticks: r.ticks(),
        }
    }
}

impl Ranged for Axis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.linear.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, _hint: Hint) -> Vec<f64> {
        self.ticks.clone()
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.linear.range()
    }
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type DrawResult = Result<(), DrawingAreaErrorKind<std::io::Error>>;

fn stroke(s: &Series) -> ShapeStyle {
    ShapeStyle {
        color: s.color.to_rgba(),
        filled: false,
        stroke_width: s.width.round().max(1.0) as u32,
    }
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
        let mut left = (12.0 + FONT + 12.0 + label_w(&ys) + TICK + 4.0).ceil();
        let main_w = |left: f64| (self.width - left - RIGHT - inset_space).max(100.0).floor();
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
                let new_left = (12.0 + FONT + 12.0 + label_w(&ys) + TICK + 4.0).ceil();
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
                left: (left + width + 22.0 + tick_label_w(&iy) + TICK).round(),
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

    /// The chart as an SVG document, drawn by plotters.
    pub fn to_svg(&self) -> Result<String, ReportError> {
        let mut out = String::new();
        let drawn = {
            let size = (self.width.round() as u32, self.height().round() as u32);
            let root = SVGBackend::with_string(&mut out, size).into_drawing_area();
            self.draw(&root).and_then(|()| root.present())
        };
        drawn.map_err(|e| ReportError::Draw {
            figure: self.id.clone(),
            why: e.to_string(),
        })?;
        Ok(out)
    }

    /// Writes the SVG to `path`.
    pub fn write(&self, path: &Path) -> Result<(), ReportError> {
        let svg = self.to_svg()?;
        std::fs::write(path, svg).map_err(|source| ReportError::Write {
            path: path.to_path_buf(),
            source,
        })
    }

    fn draw(&self, root: &Area<'_>) -> DrawResult {
        let (frames, insets) = self.layout();
        root.fill(&WHITE)?;
        root.draw(&Text::new(
            self.title.clone(),
            (MARGIN as i32, 8),
            font_in(TITLE_FONT, FontStyle::Bold),
        ))?;
        if let Some(n) = &self.note {
            root.draw(&Text::new(
                n.clone(),
                (MARGIN as i32, TITLE_H as i32 - 4),
                font(11.0).color(&NOTE),
            ))?;
        }
        let last = frames.len().saturating_sub(1);
        for (i, ((p, f), inset)) in self.panels.iter().zip(&frames).zip(&insets).enumerate() {
            let x_desc = (i == last).then_some(self.x_label.as_str());
            self.draw_frame(root, MARGIN, f, &p.y_label, x_desc, &p.series, None)?;
            legend(root, &p.series, f)?;
            if let Some(inf) = inset {
                // The window on the main plot, as a dashed box.
                let sx = f.sx();
                let sy = Scale {
                    d0: f.y.lo,
                    d1: f.y.hi,
                    p0: f.top + f.height,
                    p1: f.top,
                };
                let (x0, x1) = (sx.px(inf.x.lo).floor(), sx.px(inf.x.hi).ceil());
                let y0 = sy.px(inf.y.hi).floor().max(f.top);
                let y1 = sy.px(inf.y.lo).ceil().min(f.top + f.height);
                let (x0, x1, y0, y1) = (x0 as i32, x1.max(x0 + 1.0) as i32, y0 as i32, y1 as i32);
                root.draw(&DashedPathElement::new(
                    [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)],
                    3,
                    2,
                    ShapeStyle::from(&AXIS).stroke_width(1),
                ))?;
                root.draw(&Text::new(
                    "zoom of the dashed box",
                    (inf.left as i32, inf.top as i32 - 8),
                    font(FONT).pos(text_pos(HPos::Left, VPos::Bottom)),
                ))?;
                let label_left = f.left + f.width;
                self.draw_frame(
                    root,
                    label_left,
                    inf,
                    "",
                    None,
                    &p.series,
                    Some((inf.x.lo, inf.x.hi)),
                )?;
            }
        }
        Ok(())
    }

    /// One plot area at `f`, with its tick labels (and `y_label`) in the space from
    /// `label_left` to its left edge and its x tick labels (and `x_desc`) below it.
    #[allow(clippy::too_many_arguments)]
    fn draw_frame(
        &self,
        root: &Area<'_>,
        label_left: f64,
        f: &Frame,
        y_label: &str,
        x_desc: Option<&str>,
        series: &[Series],
        window: Option<(f64, f64)>,
    ) -> DrawResult {
        let y_area = (f.left - label_left) as u32;
        let area = root.clone().shrink(
            (label_left as i32, f.top as i32),
            (f.width as u32 + y_area, f.height as u32 + X_LABELS_H as u32),
        );
        let mut chart = ChartBuilder::on(&area)
            .y_label_area_size(y_area)
            .x_label_area_size(X_LABELS_H as u32)
            .build_cartesian_2d(Axis::new(&f.x), Axis::new(&f.y))?;
        let fx = |v: &f64| format_tick(*v, f.x.step);
        let fy = |v: &f64| format_tick(*v, f.y.step);
        let mut mesh = chart.configure_mesh();
        mesh.bold_line_style(GRID)
            .light_line_style(TRANSPARENT)
            .axis_style(AXIS)
            .set_all_tick_mark_size(TICK as u32)
            .label_style(font(FONT))
            .axis_desc_style(font(FONT))
            .x_label_formatter(&fx)
            .y_label_formatter(&fy);
        if !y_label.is_empty() {
            mesh.y_desc(y_label);
        }
        if let Some(d) = x_desc {
            mesh.x_desc(d);
        }
        mesh.draw()?;
        if f.y.lo < 0.0 && f.y.hi > 0.0 {
            chart.draw_series(std::iter::once(PathElement::new(
                [(f.x.lo, 0.0), (f.x.hi, 0.0)],
                ZERO,
            )))?;
        }
        let (lo, hi) = window.unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
        let sx = f.sx();
        // px per data unit; one scale on both axes when the aspect is equal.
        let k = f.width / f.x.span();
        for s in series {
            let pts = s
                .points()
                .filter(|&(x, _)| (x >= lo && x <= hi) || !x.is_finite());
            let runs = match self.aspect {
                Aspect::Free => decimate::min_max_columns(pts, |x| sx.px(x).floor() as i64),
                Aspect::Equal => decimate::simplify_xy(pts, 0.25 / k),
            };
            let style = stroke(s);
            for run in runs {
                match s.style {
                    LineStyle::Solid => {
                        chart.draw_series(std::iter::once(PathElement::new(run, style)))?;
                    }
                    LineStyle::Dashed => {
                        chart.draw_series(DashedLineSeries::new(run, 6, 3, style))?;
                    }
                    LineStyle::Dotted => {
                        chart.draw_series(DashedLineSeries::new(run, 2, 3, style))?;
                    }
                }
            }
        }
        // The frame over the curves' ends; its left and bottom edges on plotters' axis lines,
        // which run one pixel outside the plot area.
        let (x0, y0) = chart.backend_coord(&(f.x.lo, f.y.hi));
        let (x1, y1) = chart.backend_coord(&(f.x.hi, f.y.lo));
        root.draw(&Rectangle::new(
            [(x0 - 1, y0), (x1, y1 + 1)],
            ShapeStyle::from(&AXIS).stroke_width(1),
        ))?;
        Ok(())
    }
}

fn text_pos(h: HPos, v: VPos) -> Pos {
    Pos::new(h, v)
}

/// The legend above a panel, right-aligned: a line sample and the label per series.
fn legend(root: &Area<'_>, series: &[Series], f: &Frame) -> DrawResult {
    const SAMPLE: f64 = 22.0;
    const GAP: f64 = 16.0;
    let total: f64 = series
        .iter()
        .map(|s| SAMPLE + 5.0 + text_w(&s.label) + GAP)
        .sum::<f64>()
        - GAP;
    let mut x = (f.left + f.width - total).max(f.left);
    let y = (f.top - 8.0) as i32;
    for s in series {
        let style = ShapeStyle {
            stroke_width: s.width.max(1.5).round() as u32,
            ..stroke(s)
        };
        let (x0, x1) = (x as i32, (x + SAMPLE) as i32);
        match s.style {
            LineStyle::Solid => root.draw(&PathElement::new([(x0, y - 4), (x1, y - 4)], style))?,
            LineStyle::Dashed => root.draw(&DashedPathElement::new(
                [(x0, y - 4), (x1, y - 4)],
                6,
                3,
                style,
            ))?,
            LineStyle::Dotted => root.draw(&DashedPathElement::new(
                [(x0, y - 4), (x1, y - 4)],
                2,
                3,
                style,
            ))?,
        }
        root.draw(&Text::new(
            s.label.clone(),
            ((x + SAMPLE + 5.0) as i32, y),
            font(FONT).pos(text_pos(HPos::Left, VPos::Bottom)),
        ))?;
        x += SAMPLE + 5.0 + text_w(&s.label) + GAP;
    }
    Ok(())
}

/// The figure reader the integration tests use too.
#[cfg(test)]
#[path = "../../tests/support/figure_svg.rs"]
mod figure_svg;

#[cfg(test)]
mod tests {
    use super::*;

    use super::figure_svg::{self, Figure};

    /// A curve colour as plotters writes it.
    fn hex(c: RGBColor) -> String {
        format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
    }

    fn sine_chart() -> Chart {
        let t: Vec<f64> = (0..5000).map(|i| i as f64 * 0.002).collect();
        let a: Vec<f64> = t.iter().map(|t| 40.0 * (3.0 * t).sin()).collect();
        let b: Vec<f64> = t.iter().map(|t| 25.0 * (3.0 * t).cos() + 5.0).collect();
        Chart::new("t", "A test & <chart>", "time (s)").panel(
            Panel::new("value (mm)")
                .with(Series::new("sine", t.clone(), a))
                .with(
                    Series::new("cosine", t, b)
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
        let svg = sine_chart().to_svg().unwrap();
        let fig = Figure::parse(&svg);
        let texts = fig.texts();
        for want in [
            "A test & <chart>",
            "time (s)",
            "value (mm)",
            "sine",
            "cosine",
            "zoom of the dashed box",
        ] {
            assert!(texts.contains(&want), "{want} not in {texts:?}");
        }
        assert_eq!(fig.plots.len(), 2);
        assert_eq!(fig.main_plots().len(), 1);
        assert!(fig.inset_of(fig.main_plots()[0]).is_some());
        assert_eq!(fig.color_of("sine"), hex(PALETTE[0]));
        assert_eq!(fig.color_of("cosine"), hex(PALETTE[1]));
        // Font sizes as given, not plotters' size / 1.24 rounding noise.
        assert!(svg.contains("font-size=\"16\"") && svg.contains("font-size=\"12\""));
        assert!(!svg.contains("0000000"), "float noise in the SVG");
        // 5000 samples, about 4 points per column at most.
        assert!(svg.len() < 120_000, "{} bytes", svg.len());
    }

    /// The axes are ours: plotters draws exactly the ticks of [`AxisRange`] with our labels.
    #[test]
    fn the_ticks_are_the_nice_ticks_with_their_labels() {
        let fig = Figure::parse(&sine_chart().to_svg().unwrap());
        let main = fig.main_plots()[0];
        let y = AxisRange::nice(-40.0, 40.0, 6);
        let want: Vec<String> = y
            .ticks()
            .iter()
            .rev()
            .map(|&v| format_tick(v, y.step))
            .collect();
        assert_eq!(main.y_labels, want);
        // The frame spans the nice range: its top and bottom rows are the end ticks'.
        assert!((main.y.px(y.hi) - main.top).abs() <= 1.0, "{main:?}");
        assert!((main.y.px(y.lo) - main.bottom).abs() <= 1.0, "{main:?}");
    }

    /// Every polyline point lies where the plot's axes (fitted through its tick labels) put
    /// the data, within the pixel plotters rounds to: the curve's lowest and highest rows are
    /// the series' min and max, its first and last columns the first and last sample.
    #[test]
    fn series_values_map_to_their_pixels() {
        let fig = Figure::parse(&sine_chart().to_svg().unwrap());
        let sine = hex(PALETTE[0]);
        let main = fig.main_plots()[0];
        let inset = fig.inset_of(main).unwrap();
        let (lo, hi) = main.drawn_y_range(&sine).unwrap();
        let px = |p: &figure_svg::Plot, v: f64| p.y.px(v);
        assert!((px(main, hi) - px(main, 40.0)).abs() <= 1.0, "{hi}");
        assert!((px(main, lo) - px(main, -40.0)).abs() <= 1.0, "{lo}");
        let pts = main.values(&sine);
        assert!((main.x.px(pts[0].0) - main.x.px(0.0)).abs() <= 1.0);
        assert!((main.x.px(pts.last().unwrap().0) - main.x.px(9.998)).abs() <= 1.0);
        // Every point of the inset is in its window, and it starts and ends there.
        let win = inset.values(&sine);
        assert!(win.len() > 10);
        assert!((inset.x.px(win[0].0) - inset.x.px(4.0)).abs() <= 1.0);
        assert!((inset.x.px(win.last().unwrap().0) - inset.x.px(4.5)).abs() <= 1.0);
        // The inset's y fits the window's data: 40 sin(3t) over t in [4, 4.5].
        let (wlo, whi) = (40.0 * (12.0f64).sin(), 40.0 * (13.5f64).sin());
        let (dlo, dhi) = inset.drawn_y_range(&sine).unwrap();
        assert!(
            (inset.y.px(dlo) - inset.y.px(wlo)).abs() <= 1.0,
            "{dlo} {wlo}"
        );
        assert!(
            (inset.y.px(dhi) - inset.y.px(whi)).abs() <= 1.0,
            "{dhi} {whi}"
        );
        // The dashed cosine: every dash point on the curve's range.
        for (_, v) in main.values(&hex(PALETTE[1])) {
            assert!((-20.5..=30.5).contains(&v), "{v}");
        }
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
                    .with(Series::new("circle", y, z)),
            )
            .equal_aspect()
            .to_svg()
            .unwrap();
        let fig = Figure::parse(&svg);
        let plot = fig.main_plots()[0];
        let (kx, ky) = (plot.x.b, -plot.y.b);
        assert!((kx - ky).abs() < 0.01 * kx, "{kx} {ky}");
        let pts = plot.points(&hex(PALETTE[0]));
        let w = pts.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max)
            - pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
        let h = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max)
            - pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        assert!((w - h).abs() <= 1.0, "a circle drawn {w} x {h} px");
        // Both ends floored to a whole pixel: the width is the exact one within 2 px.
        assert!((w - 100.0 * kx).abs() <= 2.0, "{w} vs {}", 100.0 * kx);
    }

    #[test]
    fn gaps_and_text_escapes_survive() {
        let svg = Chart::new("g", "a \"quoted\" <title>", "x")
            .panel(Panel::new("y").with(Series::new(
                "s & t",
                vec![0.0, 1.0, 2.0, 3.0],
                vec![1.0, f64::NAN, 2.0, 3.0],
            )))
            .to_svg()
            .unwrap();
        let fig = Figure::parse(&svg);
        assert!(fig.texts().contains(&"a \"quoted\" <title>"));
        let plot = fig.main_plots()[0];
        let runs: Vec<_> = plot
            .lines
            .iter()
            .filter(|l| l.color == hex(PALETTE[0]))
            .collect();
        assert_eq!(runs.len(), 2, "the NaN splits the curve: {runs:?}");
        assert_eq!(runs[0].points.len(), 1);
        assert_eq!(fig.color_of("s & t"), hex(PALETTE[0]));
    }
}
