//! Line plots as SVG, drawn by the server so no page does pixel arithmetic of its own.
//!
//! One function, [`line_plot`]: series of points, optional horizontal reference lines
//! (a tolerance), axis labels, and "nice" ticks. The output is a self-contained SVG
//! document with a `<title>` and `<desc>` for screen readers.

use std::fmt::Write as _;

/// One line of a plot.
#[derive(Debug, Clone)]
pub(crate) struct Series {
    /// Its name in the legend.
    pub name: String,
    /// Its colour (CSS).
    pub colour: &'static str,
    /// Its points, in x order.
    pub points: Vec<(f64, f64)>,
}

/// A horizontal reference line.
#[derive(Debug, Clone)]
pub(crate) struct Level {
    /// Where.
    pub y: f64,
    /// Its label.
    pub label: String,
}

/// The colours series take in order.
pub(crate) const COLOURS: [&str; 4] = ["#1f6fb2", "#c4572a", "#2e8b57", "#7a4fa0"];

const W: f64 = 640.0;
/// The most grid lines a plot draws along an axis.
const MAX_TICKS: u32 = 50;
const H: f64 = 320.0;
const LEFT: f64 = 64.0;
const RIGHT: f64 = 16.0;
const TOP: f64 = 16.0;
const BOTTOM: f64 = 48.0;

/// Round tick spacing of about `span / 5`.
fn tick_step(span: f64) -> f64 {
    nice_step(span, 5.0)
}

/// A round spacing (1, 2 or 5 times a power of ten) of about `span / ticks`.
pub(crate) fn nice_step(span: f64, ticks: f64) -> f64 {
    if !(span.is_finite() && span > 0.0) {
        return 1.0;
    }
    let raw = span / ticks;
    let magnitude = 10f64.powf(raw.log10().floor());
    let nice = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .find(|&f| raw / magnitude <= f)
        .unwrap_or(10.0);
    nice * magnitude
}

/// `text` safe inside an SVG or HTML element or attribute.
pub(crate) fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn label(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10().floor()) as usize
    };
    format!("{v:.decimals$}")
}

/// An SVG line plot of `series` with reference `levels`.
pub(crate) fn line_plot(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    levels: &[Level],
) -> String {
    let frame = Frame::of(series, levels);
    let mut svg = String::new();
    open(&mut svg, title, series);
    frame.grid(&mut svg);
    axis_labels(&mut svg, x_label, y_label);
    for level in levels {
        frame.level(&mut svg, level);
    }
    for (i, s) in series.iter().enumerate() {
        frame.series(&mut svg, i, s);
    }
    svg.push_str("</svg>");
    svg
}

/// What the plot's area spans, and its ticks: from 0 (or below, for a negative value)
/// to past the largest value, with a tenth of headroom above.
struct Frame {
    x_min: f64,
    x_hi: f64,
    x_step: f64,
    y_lo: f64,
    y_hi: f64,
    y_step: f64,
}

impl Frame {
    /// The frame around every finite point of `series` and every level.
    fn of(series: &[Series], levels: &[Level]) -> Frame {
        let xs = series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0))
            .filter(|x| x.is_finite());
        let ys = series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1))
            .chain(levels.iter().map(|l| l.y))
            .filter(|y| y.is_finite());
        let (x_min, x_max) = xs.fold((0.0f64, f64::MIN), |(lo, hi), x| (lo.min(x), hi.max(x)));
        let (y_min, y_max) = ys.fold((0.0f64, f64::MIN), |(lo, hi), y| (lo.min(y), hi.max(y)));
        let x_max = if x_max > x_min { x_max } else { x_min + 1.0 };
        let y_max = if y_max > y_min {
            y_max * 1.1
        } else {
            y_min + 1.0
        };
        let x_step = tick_step(x_max - x_min);
        let y_step = tick_step(y_max - y_min);
        Frame {
            x_min,
            x_hi: (x_max / x_step).ceil() * x_step,
            x_step,
            y_lo: (y_min / y_step).floor() * y_step,
            y_hi: (y_max / y_step).ceil() * y_step,
            y_step,
        }
    }

    /// The SVG x of `x`.
    fn px(&self, x: f64) -> f64 {
        LEFT + (x - self.x_min) / (self.x_hi - self.x_min) * (W - LEFT - RIGHT)
    }

    /// The SVG y of `y`.
    fn py(&self, y: f64) -> f64 {
        H - BOTTOM - (y - self.y_lo) / (self.y_hi - self.y_lo) * (H - TOP - BOTTOM)
    }

    /// The grid lines and their tick labels, each way.
    fn grid(&self, svg: &mut String) {
        let (x_step, y_step) = (self.x_step, self.y_step);
        // At most MAX_TICKS lines each way, whatever the numbers: a step lost in the
        // rounding of a huge value must not loop for ever.
        let x_first = (self.x_min / x_step).ceil() * x_step;
        for x in (0..=MAX_TICKS)
            .map(|i| x_first + f64::from(i) * x_step)
            .take_while(|x| *x <= self.x_hi + x_step * 1e-9)
        {
            let _ = write!(
                svg,
                r##"<line x1="{0:.1}" y1="{TOP}" x2="{0:.1}" y2="{1:.1}" stroke="#eee"/><text x="{0:.1}" y="{2:.1}" text-anchor="middle">{3}</text>"##,
                self.px(x),
                H - BOTTOM,
                H - BOTTOM + 16.0,
                label(x, x_step)
            );
        }
        for y in (0..=MAX_TICKS)
            .map(|i| self.y_lo + f64::from(i) * y_step)
            .take_while(|y| *y <= self.y_hi + y_step * 1e-9)
        {
            let _ = write!(
                svg,
                r##"<line x1="{LEFT}" y1="{0:.1}" x2="{1:.1}" y2="{0:.1}" stroke="#eee"/><text x="{2:.1}" y="{3:.1}" text-anchor="end">{4}</text>"##,
                self.py(y),
                W - RIGHT,
                LEFT - 6.0,
                self.py(y) + 4.0,
                label(y, y_step)
            );
        }
    }

    /// A reference line, dashed, labelled at its right end.
    fn level(&self, svg: &mut String, level: &Level) {
        let _ = write!(
            svg,
            r##"<line x1="{LEFT}" y1="{0:.1}" x2="{1:.1}" y2="{0:.1}" stroke="#b00" stroke-dasharray="6 4"/><text x="{2:.1}" y="{3:.1}" text-anchor="end" fill="#b00">{4}</text>"##,
            self.py(level.y),
            W - RIGHT,
            W - RIGHT - 4.0,
            self.py(level.y) - 4.0,
            escape(&level.label)
        );
    }

    /// The `i`th series: its line, its points, and its entry in the legend.
    fn series(&self, svg: &mut String, i: usize, s: &Series) {
        let points: Vec<String> = s
            .points
            .iter()
            .map(|&(x, y)| format!("{:.1},{:.1}", self.px(x), self.py(y)))
            .collect();
        let _ = write!(
            svg,
            r#"<polyline fill="none" stroke="{0}" stroke-width="2" points="{1}"/>"#,
            s.colour,
            points.join(" ")
        );
        for &(x, y) in &s.points {
            let _ = write!(
                svg,
                r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{}"/>"#,
                self.px(x),
                self.py(y),
                s.colour
            );
        }
        let _ = write!(
            svg,
            r#"<rect x="{0:.1}" y="{1:.1}" width="12" height="4" fill="{2}"/><text x="{3:.1}" y="{4:.1}">{5}</text>"#,
            LEFT + 10.0,
            TOP + 10.0 + 16.0 * i as f64,
            s.colour,
            LEFT + 28.0,
            TOP + 15.0 + 16.0 * i as f64,
            escape(&s.name)
        );
    }
}

/// The document's start: its title, a description listing every point for screen
/// readers, and the plot area's box.
fn open(svg: &mut String, title: &str, series: &[Series]) {
    let description: Vec<String> = series
        .iter()
        .map(|s| {
            let pts: Vec<String> = s
                .points
                .iter()
                .map(|(x, y)| format!("{x:.1}: {y:.4}"))
                .collect();
            format!("{}: {}", s.name, pts.join(", "))
        })
        .collect();
    let _ = write!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {W} {H}" role="img" font-family="sans-serif" font-size="12"><title>{}</title><desc>{}</desc>"#,
        escape(title),
        escape(&description.join("; "))
    );
    let _ = write!(
        svg,
        r##"<rect x="{LEFT}" y="{TOP}" width="{}" height="{}" fill="#fff" stroke="#bbb"/>"##,
        W - LEFT - RIGHT,
        H - TOP - BOTTOM
    );
}

/// The axes' labels, x below the plot and y turned along its left side.
fn axis_labels(svg: &mut String, x_label: &str, y_label: &str) {
    let _ = write!(
        svg,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text><text transform="translate(14 {:.1}) rotate(-90)" text-anchor="middle">{}</text>"#,
        LEFT + (W - LEFT - RIGHT) / 2.0,
        H - 8.0,
        escape(x_label),
        TOP + (H - TOP - BOTTOM) / 2.0,
        escape(y_label)
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_and_endless_numbers_draw_a_bounded_plot_at_once() {
        let s = Series {
            name: "encoder".into(),
            colour: COLOURS[0],
            points: vec![(25.0, 0.1), (1e308, 1.7e308), (f64::INFINITY, f64::NAN)],
        };
        let level = Level {
            y: 0.99 * 1.7e308,
            label: "allowed".into(),
        };
        let svg = line_plot("t", "x", "y", &[s], &[level]);
        assert!(svg.ends_with("</svg>"));
        assert!(
            svg.matches("<line").count() <= 2 * (MAX_TICKS as usize + 1) + 1,
            "{}",
            svg.len()
        );
    }

    #[test]
    fn ticks_are_round_numbers() {
        for (span, step) in [(150.0, 50.0), (0.05, 0.01), (7.0, 2.0), (1000.0, 200.0)] {
            assert!(
                (tick_step(span) - step).abs() < 1e-12,
                "{span}: {}",
                tick_step(span)
            );
        }
    }

    #[test]
    fn a_plot_has_its_series_levels_and_a_text_alternative() {
        let s = Series {
            name: "encoder".into(),
            colour: COLOURS[0],
            points: vec![(25.0, 0.13), (50.0, 0.02), (75.0, 0.29)],
        };
        let svg = line_plot(
            "Remaining error",
            "distance (m)",
            "error (m)",
            &[s],
            &[Level {
                y: 2.4,
                label: "6 % of 40 m".into(),
            }],
        );
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
        assert_eq!(svg.matches("<circle").count(), 3);
        assert!(svg.contains("stroke-dasharray") && svg.contains("6 % of 40 m"));
        assert!(svg.contains("<desc>encoder: 25.0: 0.1300"));
    }
}
