//! Reads a figure SVG as plotters wrote it (src/report/chart.rs) back into plot areas, axes
//! and curves, knowing only what any reader of the picture knows: a plot area is a frame
//! (`<rect>`, no fill, stroke #333333), its y axis is the numbers right-aligned to its left,
//! its x axis the numbers centred under it, a curve is the `<polyline>`s of one colour inside
//! it, and the legend above it pairs each label with a line sample of the curve's colour.
//! Used by tests/report_figures.rs and by the unit tests in src/report/chart.rs.

#![allow(dead_code)] // each user reads its own subset

/// Colours that are not curves: axes, tick marks, frames and the zoom box; grid; zero line.
const NOT_CURVES: [&str; 3] = ["#333333", "#E3E3E3", "#AAAAAA"];

/// One `<text>`: its content (trimmed), anchor point, `text-anchor`, rotated or not.
#[derive(Debug, Clone)]
pub(crate) struct Label {
    pub(crate) text: String,
    pub(crate) x: f64,
    pub(crate) y: f64,
    pub(crate) anchor: String,
    pub(crate) rotated: bool,
}

/// One `<polyline>`.
#[derive(Debug, Clone)]
pub(crate) struct Line {
    pub(crate) color: String,
    pub(crate) points: Vec<(f64, f64)>,
}

/// A linear axis fitted through its tick labels: pixel = a + b value.
#[derive(Debug, Clone, Copy)]
pub(crate) struct AxisFit {
    pub(crate) a: f64,
    pub(crate) b: f64,
    /// The smallest and largest tick value.
    pub(crate) lo: f64,
    pub(crate) hi: f64,
    pub(crate) n: usize,
}

impl AxisFit {
    /// Least squares through (value, pixel) of the tick labels.
    fn fit(ticks: &[(f64, f64)]) -> Option<AxisFit> {
        if ticks.len() < 2 {
            return None;
        }
        let n = ticks.len() as f64;
        let mv = ticks.iter().map(|t| t.0).sum::<f64>() / n;
        let mp = ticks.iter().map(|t| t.1).sum::<f64>() / n;
        let cov: f64 = ticks.iter().map(|t| (t.0 - mv) * (t.1 - mp)).sum();
        let var: f64 = ticks.iter().map(|t| (t.0 - mv) * (t.0 - mv)).sum();
        let b = cov / var;
        Some(AxisFit {
            a: mp - b * mv,
            b,
            lo: ticks.iter().map(|t| t.0).fold(f64::INFINITY, f64::min),
            hi: ticks.iter().map(|t| t.0).fold(f64::NEG_INFINITY, f64::max),
            n: ticks.len(),
        })
    }

    /// The pixel of `v`.
    pub(crate) fn px(&self, v: f64) -> f64 {
        self.a + self.b * v
    }

    /// The value at pixel `p`.
    pub(crate) fn value(&self, p: f64) -> f64 {
        (p - self.a) / self.b
    }
}

/// One plot area: its frame, its axes and the curves inside it, by colour.
#[derive(Debug, Clone)]
pub(crate) struct Plot {
    pub(crate) left: f64,
    pub(crate) top: f64,
    pub(crate) right: f64,
    pub(crate) bottom: f64,
    pub(crate) x: AxisFit,
    pub(crate) y: AxisFit,
    /// The y tick labels, top to bottom.
    pub(crate) y_labels: Vec<String>,
    /// Curves and the zoom box's dashes (colour #333333) inside the frame.
    pub(crate) lines: Vec<Line>,
    /// Beside another plot of the same top (a zoomed inset).
    pub(crate) inset: bool,
    /// The legend above it (a main plot): (label, colour of its line sample), left to right.
    pub(crate) legend: Vec<(String, String)>,
}

impl Plot {
    /// Every point of the `color` curve in this plot, in drawing order.
    pub(crate) fn points(&self, color: &str) -> Vec<(f64, f64)> {
        self.lines
            .iter()
            .filter(|l| l.color == color)
            .flat_map(|l| l.points.iter().copied())
            .collect()
    }

    /// The values (x, y) of the `color` curve's points, through the fitted axes.
    pub(crate) fn values(&self, color: &str) -> Vec<(f64, f64)> {
        self.points(color)
            .into_iter()
            .map(|(x, y)| (self.x.value(x), self.y.value(y)))
            .collect()
    }

    /// The colour of the curve this plot's legend calls `label`.
    pub(crate) fn color_of(&self, label: &str) -> &str {
        self.legend
            .iter()
            .find(|(l, _)| l == label)
            .map(|(_, c)| c.as_str())
            .unwrap_or_else(|| panic!("no legend entry {label:?} in {:?}", self.legend))
    }

    /// The highest and the lowest pixel row the `color` curve reaches, as values.
    pub(crate) fn drawn_y_range(&self, color: &str) -> Option<(f64, f64)> {
        let rows: Vec<f64> = self.points(color).iter().map(|p| p.1).collect();
        let top = rows.iter().copied().fold(f64::INFINITY, f64::min);
        let low = rows.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (!rows.is_empty()).then(|| (self.y.value(low), self.y.value(top)))
    }
}

/// A figure read back.
#[derive(Debug, Clone)]
pub(crate) struct Figure {
    pub(crate) width: f64,
    pub(crate) height: f64,
    pub(crate) labels: Vec<Label>,
    /// Plot areas in drawing order (a panel, then its inset, then the next panel).
    pub(crate) plots: Vec<Plot>,
}

fn num(n: &roxmltree::Node<'_, '_>, k: &str) -> f64 {
    n.attribute(k)
        .unwrap_or_else(|| panic!("<{}> has no {k}", n.tag_name().name()))
        .parse()
        .unwrap_or_else(|e| panic!("{k}: {e}"))
}

impl Figure {
    /// Parses `svg`; panics with the reason if it is not a figure as chart.rs draws them.
    pub(crate) fn parse(svg: &str) -> Figure {
        let doc = roxmltree::Document::parse(svg).expect("well-formed SVG");
        let root = doc.root_element();
        assert_eq!(root.tag_name().name(), "svg");
        let labels: Vec<Label> = doc
            .descendants()
            .filter(|n| n.has_tag_name("text"))
            .map(|n| Label {
                text: n.text().unwrap_or("").trim().to_string(),
                x: num(&n, "x"),
                y: num(&n, "y"),
                anchor: n.attribute("text-anchor").unwrap_or("start").to_string(),
                rotated: n.attribute("transform").is_some(),
            })
            .collect();
        let lines: Vec<Line> = doc
            .descendants()
            .filter(|n| n.has_tag_name("polyline"))
            .map(|n| Line {
                color: n.attribute("stroke").unwrap_or("").to_string(),
                points: n
                    .attribute("points")
                    .unwrap_or("")
                    .split_whitespace()
                    .map(|p| {
                        let (x, y) = p.split_once(',').expect("x,y");
                        (x.parse().unwrap(), y.parse().unwrap())
                    })
                    .collect(),
            })
            .collect();
        let frames: Vec<(f64, f64, f64, f64)> = doc
            .descendants()
            .filter(|n| {
                n.has_tag_name("rect")
                    && n.attribute("fill") == Some("none")
                    && n.attribute("stroke") == Some("#333333")
            })
            .map(|n| {
                let (x, y) = (num(&n, "x"), num(&n, "y"));
                (x, y, x + num(&n, "width"), y + num(&n, "height"))
            })
            .collect();
        let mut plots = Vec::new();
        for &(left, top, right, bottom) in &frames {
            // y ticks: right-aligned numbers left of the frame, the nearest column of them.
            let ys: Vec<&Label> = labels
                .iter()
                .filter(|l| l.anchor == "end" && !l.rotated)
                .filter(|l| l.x < left && l.x > left - 40.0)
                .filter(|l| l.y >= top - 1.0 && l.y <= bottom + 1.0)
                .filter(|l| l.text.parse::<f64>().is_ok())
                .collect();
            let xs: Vec<&Label> = labels
                .iter()
                .filter(|l| l.anchor == "middle" && !l.rotated)
                .filter(|l| l.y > bottom && l.y < bottom + 30.0)
                .filter(|l| l.x >= left - 1.0 && l.x <= right + 1.0)
                .filter(|l| l.text.parse::<f64>().is_ok())
                .collect();
            let fit = |ls: &[&Label], pick: fn(&Label) -> f64| {
                let t: Vec<(f64, f64)> = ls
                    .iter()
                    .map(|l| (l.text.parse().unwrap(), pick(l)))
                    .collect();
                AxisFit::fit(&t).unwrap_or_else(|| panic!("fewer than two ticks: {t:?}"))
            };
            let inside = |l: &Line| {
                l.points.iter().all(|&(x, y)| {
                    x >= left - 1.0 && x <= right + 1.0 && y >= top - 1.0 && y <= bottom + 1.0
                })
            };
            let mut y_sorted = ys.clone();
            y_sorted.sort_by(|a, b| a.y.total_cmp(&b.y));
            plots.push(Plot {
                left,
                top,
                right,
                bottom,
                x: fit(&xs, |l| l.x),
                y: fit(&ys, |l| l.y),
                y_labels: y_sorted.iter().map(|l| l.text.clone()).collect(),
                lines: lines
                    .iter()
                    .filter(|l| inside(l) && !NOT_CURVES[1..].contains(&l.color.as_str()))
                    .cloned()
                    .collect(),
                inset: frames.iter().any(|f| f.1 == top && f.2 < left),
                legend: Vec::new(),
            });
        }
        // Legend: a label left-anchored above a main plot, its line sample ending 5 px left
        // of it, 4 px above its baseline.
        for p in plots.iter_mut().filter(|p| !p.inset) {
            for l in labels.iter().filter(|l| {
                l.anchor == "start" && l.y < p.top && l.y > p.top - 20.0 && l.x >= p.left
            }) {
                let sample = lines.iter().find(|s| {
                    s.points
                        .iter()
                        .all(|&(x, y)| y == l.y - 4.0 && x <= l.x - 5.0 && x >= l.x - 5.0 - 23.0)
                });
                if let Some(s) = sample {
                    p.legend.push((l.text.clone(), s.color.clone()));
                }
            }
        }
        Figure {
            width: num(&root, "width"),
            height: num(&root, "height"),
            labels,
            plots,
        }
    }

    /// The texts of the figure.
    pub(crate) fn texts(&self) -> Vec<&str> {
        self.labels.iter().map(|l| l.text.as_str()).collect()
    }

    /// The colour of the curve the first legend naming `label` gives it.
    pub(crate) fn color_of(&self, label: &str) -> &str {
        self.plots
            .iter()
            .flat_map(|p| p.legend.iter())
            .find(|(l, _)| l == label)
            .map(|(_, c)| c.as_str())
            .unwrap_or_else(|| panic!("no legend entry {label:?}"))
    }

    /// The main (not inset) plot areas, top to bottom.
    pub(crate) fn main_plots(&self) -> Vec<&Plot> {
        self.plots.iter().filter(|p| !p.inset).collect()
    }

    /// The inset beside `main`, if any.
    pub(crate) fn inset_of(&self, main: &Plot) -> Option<&Plot> {
        self.plots.iter().find(|p| p.inset && p.top == main.top)
    }
}
