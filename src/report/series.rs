//! What a chart draws: curves ([`Series`]) grouped in plot areas ([`Panel`]) that share a y
//! axis, with an optional zoomed [`Inset`]; [`super::chart`] lays them out and writes the SVG.

use plotters::style::RGBColor;

use super::chart::PALETTE;

/// How a series is stroked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LineStyle {
    #[default]
    Solid,
    Dashed,
    Dotted,
}

/// One curve: samples `(x[i], y[i])`; non-finite values leave a gap.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub color: RGBColor,
    pub style: LineStyle,
    /// Stroke width (px).
    pub width: f64,
}

impl Series {
    /// A solid series in the first palette colour.
    pub fn new(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Series {
        Series {
            label: label.into(),
            x,
            y,
            color: PALETTE[0],
            style: LineStyle::Solid,
            width: 1.2,
        }
    }

    pub fn color(mut self, color: RGBColor) -> Series {
        self.color = color;
        self
    }

    pub fn style(mut self, style: LineStyle) -> Series {
        self.style = style;
        self
    }

    pub fn width(mut self, width: f64) -> Series {
        self.width = width;
        self
    }

    pub(super) fn points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.x.iter().copied().zip(self.y.iter().copied())
    }

    /// Range of the finite y values whose x is in `[lo, hi]`.
    pub fn y_range_in(&self, lo: f64, hi: f64) -> Option<(f64, f64)> {
        range(
            self.points()
                .filter(|&(x, y)| x >= lo && x <= hi && y.is_finite())
                .map(|p| p.1),
        )
    }

    /// Range of the finite y values.
    pub fn y_range(&self) -> Option<(f64, f64)> {
        range(self.y.iter().copied())
    }

    /// Range of the finite x values.
    pub fn x_range(&self) -> Option<(f64, f64)> {
        range(self.x.iter().copied())
    }
}

pub(super) fn range(v: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    v.filter(|v| v.is_finite()).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((a, b)) => Some((a.min(v), b.max(v))),
    })
}

pub(super) fn union(a: Option<(f64, f64)>, b: Option<(f64, f64)>) -> Option<(f64, f64)> {
    match (a, b) {
        (Some((a0, a1)), Some((b0, b1))) => Some((a0.min(b0), a1.max(b1))),
        (a, None) => a,
        (None, b) => b,
    }
}

/// A magnified view of `[x_lo, x_hi]` of a panel, drawn beside it; its y range fits the data
/// in that window. The window is marked on the panel by a dashed box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inset {
    pub x_lo: f64,
    pub x_hi: f64,
}

/// One plot area: its series share the y axis.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Quantity and unit, e.g. "s (rad/s²)".
    pub y_label: String,
    pub series: Vec<Series>,
    pub inset: Option<Inset>,
    /// Fixed y range; `None`: fit the data.
    pub y_range: Option<(f64, f64)>,
    /// Height of the plot area (px).
    pub height: f64,
}

impl Panel {
    pub fn new(y_label: impl Into<String>) -> Panel {
        Panel {
            y_label: y_label.into(),
            series: Vec::new(),
            inset: None,
            y_range: None,
            height: 300.0,
        }
    }

    pub fn with(mut self, s: Series) -> Panel {
        self.series.push(s);
        self
    }

    pub fn inset(mut self, x_lo: f64, x_hi: f64) -> Panel {
        self.inset = Some(Inset { x_lo, x_hi });
        self
    }

    pub fn height(mut self, h: f64) -> Panel {
        self.height = h;
        self
    }

    pub(super) fn data_y(&self) -> Option<(f64, f64)> {
        self.series.iter().fold(None, |a, s| union(a, s.y_range()))
    }
}
