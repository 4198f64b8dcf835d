//! A small, dependency-free SVG line-plot writer.
//!
//! ```
//! use sailtow::plot::{LinePlot, Series};
//! let mut p = LinePlot::new("deflection", "t [day]", "|Δr| [km]");
//! p.add(Series::new("six sails", vec![(0.0, 0.0), (1.0, 2.0), (2.0, 8.0)]));
//! let svg = p.render();
//! assert!(svg.starts_with("<svg") && svg.contains("six sails"));
//! ```

use std::fmt::Write;

const PALETTE: [&str; 8] = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];

/// One line of a plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Points (x, y); non-finite points are skipped.
    pub points: Vec<(f64, f64)>,
    /// Dashed line.
    pub dashed: bool,
    /// Draw a circle at each point instead of a line.
    pub markers: bool,
}

impl Series {
    /// A solid series.
    #[must_use]
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self { label: label.into(), points, dashed: false, markers: false }
    }

    /// The same series, drawn as markers.
    #[must_use]
    pub fn markers(mut self) -> Self {
        self.markers = true;
        self
    }

    /// The same series, dashed.
    #[must_use]
    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }
}

/// A line plot with axes, ticks, labels and a legend.
#[derive(Debug, Clone, PartialEq)]
pub struct LinePlot {
    title: String,
    x_label: String,
    y_label: String,
    series: Vec<Series>,
    /// Width and height [px].
    pub size_px: (f64, f64),
    /// Logarithmic x axis (positive x only).
    pub log_x: bool,
    /// Same scale on both axes.
    pub equal_aspect: bool,
    /// Custom x tick labels for a log axis: (x, label).
    pub x_ticks: Vec<(f64, String)>,
}

impl LinePlot {
    /// An empty plot.
    #[must_use]
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, y_label: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            size_px: (800.0, 500.0),
            log_x: false,
            equal_aspect: false,
            x_ticks: Vec::new(),
        }
    }

    /// Add a series.
    pub fn add(&mut self, s: Series) -> &mut Self {
        self.series.push(s);
        self
    }

    fn tx(&self, x: f64) -> f64 {
        if self.log_x { x.log10() } else { x }
    }

    /// The SVG document: title, y grid, x grid, axes box and labels, then
    /// each series with its legend entry.
    #[must_use]
    pub fn render(&self) -> String {
        let f = self.frame();
        let mut s = String::new();
        self.write_title(&mut s, &f);
        write_y_grid(&mut s, &f);
        self.write_x_grid(&mut s, &f);
        self.write_axes(&mut s, &f);
        for (k, ser) in self.series.iter().enumerate() {
            self.write_series(&mut s, &f, k, ser);
        }
        s.push_str("</svg>\n");
        s
    }

    /// The page, the plot area and the data range it shows (fitted to
    /// equal scales if asked, then widened to the outer y ticks).
    fn frame(&self) -> Frame {
        let (w, h) = self.size_px;
        let (ml, mr, mt, mb) = (80.0, 20.0, 40.0, 60.0);
        let (mut x0, mut x1, mut y0, mut y1) = self.data_range();
        let (pw, ph) = (w - ml - mr, h - mt - mb);
        if self.equal_aspect {
            (x0, x1, y0, y1) = equal_aspect((x0, x1, y0, y1), pw, ph);
        }
        let (yt, ystep) = ticks(y0, y1);
        let (y0, y1) = (y0.min(yt[0]), y1.max(*yt.last().unwrap_or(&y1)));
        Frame { w, h, ml, mt, pw, ph, x0, x1, y0, y1, yt, ystep }
    }

    /// (x0, x1, y0, y1) of the finite points (x through [`Self::tx`],
    /// positive x only on a log axis); the unit square if there are none, and
    /// widened where a side has no extent.
    fn data_range(&self) -> (f64, f64, f64, f64) {
        let pts = self
            .series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|(x, y)| x.is_finite() && y.is_finite() && (!self.log_x || *x > 0.0));
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for &(x, y) in pts {
            let x = self.tx(x);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        if x1 - x0 <= 0.0 {
            x0 -= 0.5;
            x1 += 0.5;
        }
        if y1 - y0 <= 0.0 {
            let d = if y0 == 0.0 { 1.0 } else { 0.1 * y0.abs() };
            y0 -= d;
            y1 += d;
        }
        (x0, x1, y0, y1)
    }

    /// Pixel x of data x.
    fn px(&self, f: &Frame, x: f64) -> f64 {
        f.ml + (self.tx(x) - f.x0) / (f.x1 - f.x0) * f.pw
    }

    /// The `<svg>` element, the white page and the title.
    fn write_title(&self, s: &mut String, f: &Frame) {
        let &Frame { w, h, .. } = f;
        let _ = write!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
        );
        let _ = write!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
        let _ = write!(
            s,
            r#"<text x="{}" y="24" text-anchor="middle" font-size="15">{}</text>"#,
            w / 2.0,
            esc(&self.title)
        );
    }

    /// The x ticks: the custom ones, else each decade on a log axis, else
    /// round ones.
    fn x_tick_labels(&self, f: &Frame) -> Vec<(f64, String)> {
        let (x0, x1) = (f.x0, f.x1);
        if !self.x_ticks.is_empty() {
            self.x_ticks.clone()
        } else if self.log_x {
            (x0.floor() as i32..=x1.ceil() as i32).map(|k| (10f64.powi(k), format!("1e{k}"))).collect()
        } else {
            let (t, st) = ticks(x0, x1);
            t.into_iter().map(|v| (v, fmt_tick(v, st))).collect()
        }
    }

    /// A vertical grid line and a label at each x tick inside the range.
    fn write_x_grid(&self, s: &mut String, f: &Frame) {
        let &Frame { mt, ph, x0, x1, .. } = f;
        for (t, label) in &self.x_tick_labels(f) {
            let tt = self.tx(*t);
            if tt < x0 - 1e-12 * (x1 - x0).abs() || tt > x1 + 1e-12 * (x1 - x0).abs() {
                continue;
            }
            let x = self.px(f, *t);
            let _ = write!(
                s,
                r##"<line x1="{x:.1}" y1="{mt}" x2="{x:.1}" y2="{:.1}" stroke="#eee"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
                mt + ph,
                mt + ph + 18.0,
                esc(label)
            );
        }
    }

    /// The plot area's box and the two axis labels.
    fn write_axes(&self, s: &mut String, f: &Frame) {
        let &Frame { h, ml, mt, pw, ph, .. } = f;
        let _ = write!(s, r#"<rect x="{ml}" y="{mt}" width="{pw}" height="{ph}" fill="none" stroke="black"/>"#);
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            ml + pw / 2.0,
            h - 15.0,
            esc(&self.x_label)
        );
        let _ = write!(
            s,
            r#"<text transform="translate(18,{:.1}) rotate(-90)" text-anchor="middle">{}</text>"#,
            mt + ph / 2.0,
            esc(&self.y_label)
        );
    }

    /// Series `k`: a path (lifting the pen over skipped points) or a circle
    /// per finite point, and its legend entry.
    fn write_series(&self, s: &mut String, f: &Frame, k: usize, ser: &Series) {
        let &Frame { ml, mt, pw, .. } = f;
        let color = PALETTE[k % PALETTE.len()];
        let mut d = String::new();
        let mut pen_up = true;
        for &(x, y) in &ser.points {
            if !(x.is_finite() && y.is_finite()) || (self.log_x && x <= 0.0) {
                pen_up = true;
                continue;
            }
            let _ = write!(d, "{}{:.2},{:.2} ", if pen_up { "M" } else { "L" }, self.px(f, x), f.py(y));
            pen_up = false;
        }
        let dash = if ser.dashed { r#" stroke-dasharray="6,4""# } else { "" };
        if ser.markers {
            for &(x, y) in ser.points.iter().filter(|(x, y)| x.is_finite() && y.is_finite()) {
                let _ = write!(
                    s,
                    r#"<circle cx="{:.2}" cy="{:.2}" r="4" fill="none" stroke="{color}" stroke-width="1.5"/>"#,
                    self.px(f, x),
                    f.py(y)
                );
            }
        } else {
            let _ = write!(s, r#"<path d="{d}" fill="none" stroke="{color}" stroke-width="1.5"{dash}/>"#);
        }
        let ly = mt + 14.0 + 16.0 * k as f64;
        let lx = ml + pw - 190.0;
        let _ = write!(
            s,
            r#"<line x1="{lx:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{color}" stroke-width="2"{dash}/><text x="{:.1}" y="{:.1}">{}</text>"#,
            lx + 20.0,
            lx + 25.0,
            ly + 4.0,
            esc(&ser.label)
        );
    }
}

/// Where a plot's area lies on the page and what data range it shows.
struct Frame {
    /// Page width and height [px].
    w: f64,
    h: f64,
    /// Left and top margins [px].
    ml: f64,
    mt: f64,
    /// Plot area width and height [px].
    pw: f64,
    ph: f64,
    /// x range (through [`LinePlot::tx`]) and y range shown.
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    /// The y ticks and their step.
    yt: Vec<f64>,
    ystep: f64,
}

impl Frame {
    /// Pixel y of data y.
    fn py(&self, y: f64) -> f64 {
        self.mt + (1.0 - (y - self.y0) / (self.y1 - self.y0)) * self.ph
    }
}

/// The range (x0, x1, y0, y1) grown on one axis, about its centre, so that
/// both axes have the same scale in a `pw` × `ph` plot area.
fn equal_aspect((mut x0, mut x1, mut y0, mut y1): (f64, f64, f64, f64), pw: f64, ph: f64) -> (f64, f64, f64, f64) {
    let sx = (x1 - x0) / pw;
    let sy = (y1 - y0) / ph;
    if sx > sy {
        let c = 0.5 * (y0 + y1);
        y0 = c - 0.5 * sx * ph;
        y1 = c + 0.5 * sx * ph;
    } else {
        let c = 0.5 * (x0 + x1);
        x0 = c - 0.5 * sy * pw;
        x1 = c + 0.5 * sy * pw;
    }
    (x0, x1, y0, y1)
}

/// A horizontal grid line and a label at each y tick.
fn write_y_grid(s: &mut String, f: &Frame) {
    let &Frame { ml, pw, ystep, .. } = f;
    for &t in &f.yt {
        let y = f.py(t);
        let _ = write!(
            s,
            r##"<line x1="{ml}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
            ml + pw,
            ml - 6.0,
            y + 4.0,
            fmt_tick(t, ystep)
        );
    }
}

/// Round tick positions covering [lo, hi]: about 6, at 1, 2 or 5 × 10^k.
fn ticks(lo: f64, hi: f64) -> (Vec<f64>, f64) {
    let span = hi - lo;
    let raw = span / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let first = (lo / step).floor() * step;
    let mut v = Vec::new();
    let mut k = 0.0;
    while first + k * step <= hi + 1e-9 * step && v.len() < 50 {
        v.push(first + k * step);
        k += 1.0;
    }
    if v.last().is_some_and(|l| *l < hi - 1e-9 * step) {
        v.push(first + k * step);
    }
    (v, step)
}

fn fmt_tick(v: f64, step: f64) -> String {
    if v.abs() < 1e-12 * step.abs().max(1e-300) {
        return "0".into();
    }
    if step.abs() >= 1e5 || step.abs() < 1e-3 {
        format!("{v:.2e}")
    } else {
        let digits = (-step.log10().floor()).max(0.0) as usize;
        format!("{v:.digits$}")
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_cover_the_range() {
        let (t, s) = ticks(0.3, 9.7);
        assert!(t[0] <= 0.3 && *t.last().unwrap() >= 9.7);
        assert_eq!(s, 2.0);
    }

    #[test]
    fn render_skips_non_finite_and_escapes() {
        let mut p = LinePlot::new("a<b", "x", "y");
        p.add(Series::new("s&t", vec![(0.0, 1.0), (1.0, f64::NAN), (2.0, 3.0)]));
        let svg = p.render();
        assert!(svg.contains("a&lt;b") && svg.contains("s&amp;t"));
        assert!(svg.matches('M').count() >= 2);
    }
}
