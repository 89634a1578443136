//! A minimal SVG text writer: elements with escaped attributes and text, numbers rounded to
//! what a screen can show.

use std::fmt::Write;

/// SVG text under construction.
#[derive(Debug, Default)]
pub(crate) struct Svg {
    out: String,
    depth: usize,
}

/// An attribute value.
pub(crate) enum Val<'a> {
    Str(&'a str),
    /// A pixel coordinate or length: one decimal.
    Px(f64),
    /// A data value: shortest text that reads back as the same f64.
    Num(f64),
}

impl Svg {
    /// Starts a document `width` x `height` px, white background.
    pub(crate) fn new(width: f64, height: f64, id: &str) -> Svg {
        let mut s = Svg::default();
        let _ = writeln!(
            s.out,
            "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n\
             <svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" id=\"{}\" \
             width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" \
             font-family=\"DejaVu Sans, Arial, Helvetica, sans-serif\" font-size=\"12\">",
            escape(id),
            w = px(width),
            h = px(height),
        );
        s.depth = 1;
        s.empty(
            "rect",
            &[
                ("width", Val::Px(width)),
                ("height", Val::Px(height)),
                ("fill", Val::Str("white")),
            ],
        );
        s
    }

    fn indent(&mut self) {
        for _ in 0..self.depth {
            self.out.push(' ');
        }
    }

    fn attrs(&mut self, attrs: &[(&str, Val<'_>)]) {
        for (k, v) in attrs {
            let _ = match v {
                Val::Str(s) => write!(self.out, " {k}=\"{}\"", escape(s)),
                Val::Px(x) => write!(self.out, " {k}=\"{}\"", px(*x)),
                Val::Num(x) => write!(self.out, " {k}=\"{}\"", num(*x)),
            };
        }
    }

    /// `<tag attrs>`; close it with [`Svg::close`].
    pub(crate) fn open(&mut self, tag: &str, attrs: &[(&str, Val<'_>)]) {
        self.indent();
        let _ = write!(self.out, "<{tag}");
        self.attrs(attrs);
        self.out.push_str(">\n");
        self.depth += 1;
    }

    /// `</tag>`.
    pub(crate) fn close(&mut self, tag: &str) {
        self.depth = self.depth.saturating_sub(1);
        self.indent();
        let _ = writeln!(self.out, "</{tag}>");
    }

    /// `<tag attrs/>`.
    pub(crate) fn empty(&mut self, tag: &str, attrs: &[(&str, Val<'_>)]) {
        self.indent();
        let _ = write!(self.out, "<{tag}");
        self.attrs(attrs);
        self.out.push_str("/>\n");
    }

    /// `<text attrs>content</text>`.
    pub(crate) fn text(&mut self, attrs: &[(&str, Val<'_>)], content: &str) {
        self.indent();
        self.out.push_str("<text");
        self.attrs(attrs);
        let _ = writeln!(self.out, ">{}</text>", escape(content));
    }

    /// Closes the document.
    pub(crate) fn finish(mut self) -> String {
        self.out.push_str("</svg>\n");
        self.out
    }
}

/// A pixel value with one decimal, no trailing ".0".
pub(crate) fn px(x: f64) -> String {
    let r = (x * 10.0).round() / 10.0;
    if r == r.trunc() {
        format!("{}", r as i64)
    } else {
        format!("{r:.1}")
    }
}

/// A data value as the shortest text that parses back to it; `NaN` for non-finite values.
pub(crate) fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        "NaN".to_string()
    }
}

/// XML-escapes text and attribute values.
pub(crate) fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_and_escapes() {
        assert_eq!(px(12.0), "12");
        assert_eq!(px(12.345), "12.3");
        assert_eq!(px(-0.04), "0");
        assert_eq!(num(0.1), "0.1");
        assert_eq!(num(f64::NAN), "NaN");
        assert_eq!(escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }
}
