//! The report's account of the field's slip: the profile the job learned along the row,
//! drawn as a small SVG beside the calibration's single coefficient, and how far the
//! anchors moved the record after the fact. Computed here so the template only lays it
//! out, and drawn by the server so the report needs no script for it.

use crate::i18n::{t, t1, t2, ta, tn};
use std::fmt::Write as _;
use wheelgrid_core::as_applied::Moved;
use wheelgrid_core::job::{MIN_SEGMENT_M, SlipProfile};

/// The slip on a report, ready to lay out.
pub(super) struct SlipView {
    /// The profile drawn, when the job has learned one.
    pub svg: Option<String>,
    /// What the drawing shows, or why there is none.
    pub words: String,
    /// How far the record moved when it was placed after the fact, or why it was not.
    pub moved: String,
}

/// What a field offers a pass to anchor at: its reference marks and its row length.
pub(super) struct Anchors {
    pub marks: usize,
    pub row_length_m: Option<f64>,
}

impl Anchors {
    /// The anchors in words, for a sentence saying none was met ("a marker press at
    /// one of its 3 reference marks or a pass end within ..."); `None` without any.
    fn words(&self) -> Option<String> {
        let marks = match self.marks {
            0 => None,
            1 => Some(t("srv-anchor-mark")),
            n => Some(tn("srv-anchor-marks", n as f64)),
        };
        let row = self
            .row_length_m
            .map(|row| t1("srv-anchor-row", "row", format!("{row:.1}")));
        match (marks, row) {
            (None, None) => None,
            (Some(a), None) | (None, Some(a)) => Some(a),
            (Some(a), Some(b)) => Some(t2("srv-anchor-either", "a", a, "b", b)),
        }
    }
}

/// The coefficient the job was started with, drawn flat across the profile for
/// comparison: `u` (a fraction), its name on the plot ("calibration") and in a sentence
/// ("the calibration's coefficient").
pub(super) struct Reference {
    pub u: f64,
    pub name: &'static str,
    pub words: String,
}

impl SlipView {
    pub(super) fn of(
        profile: Option<&SlipProfile>,
        reference: &Reference,
        moved: Option<Moved>,
        anchors: &Anchors,
    ) -> SlipView {
        let known: Vec<f64> = profile
            .map(|p| p.slip.iter().flatten().copied().collect())
            .unwrap_or_default();
        let (svg, words) = match profile {
            Some(p) if !known.is_empty() => {
                let lo = known.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = known.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let key = if known.len() < p.slip.len() {
                    "srv-slip-learned-gaps"
                } else {
                    "srv-slip-learned"
                };
                let words = ta(
                    key,
                    &[
                        ("passes", &passes_words(&p.passes)),
                        ("bin", &metres(p.bin_m)),
                        ("low", &percent(lo)),
                        ("high", &percent(hi)),
                        ("pass", &super::views::pass_number(p.pass)),
                        ("reference", &reference.words),
                        ("u", &percent(reference.u)),
                    ],
                );
                (Some(profile_svg(p, reference)), words)
            }
            _ => {
                let key = if anchors.words().is_none() {
                    "srv-slip-none-neither"
                } else {
                    "srv-slip-none"
                };
                let words = t1(key, "segment", number(MIN_SEGMENT_M, 0));
                (None, words)
            }
        };
        let moved = match moved {
            Some(m) => ta(
                "srv-placed",
                &[
                    ("stays", &tn("srv-stays", m.stays as f64)),
                    ("mean", &number(m.mean_m, 2)),
                    ("max", &number(m.max_m, 2)),
                ],
            ),
            None => match anchors.words() {
                None => t("srv-placed-none-field"),
                Some(offered) => t1("srv-placed-none", "offered", offered),
            },
        };
        SlipView { svg, words, moved }
    }
}

/// `passes` (ascending, counted from 0) as people count them: "pass 4", "passes 1–6" or
/// "passes 1, 3 and 4".
fn passes_words(indices: &[u32]) -> String {
    let passes: Vec<u32> = indices
        .iter()
        .copied()
        .map(super::views::pass_number)
        .collect();
    match passes.as_slice() {
        [] => t("srv-no-pass"),
        [one] => t1("srv-pass", "pass", one),
        [first, .., last] if passes.windows(2).all(|w| w[1] == w[0] + 1) => {
            t2("srv-passes-run", "first", first, "last", last)
        }
        [init @ .., last] => t2(
            "srv-passes-and",
            "passes",
            init.iter()
                .map(u32::to_string)
                .collect::<Vec<_>>()
                .join(&t("srv-list-separator")),
            "last",
            last,
        ),
    }
}

/// A length in metres as a person writes it: "10", or "12.5" where it is not whole.
fn metres(v: f64) -> String {
    if v.fract() == 0.0 {
        number(v, 0)
    } else {
        number(v, 1)
    }
}

fn number(v: f64, decimals: usize) -> String {
    format!("{v:.decimals$}")
}

/// A slip `u` (a fraction) as a percent: "3.80 %".
fn percent(u: f64) -> String {
    format!("{:.2} %", u * 100.0)
}

const W: f64 = 360.0;
const H: f64 = 150.0;
const LEFT: f64 = 44.0;
const RIGHT: f64 = 10.0;
const TOP: f64 = 10.0;
const BOTTOM: f64 = 34.0;
const PROFILE: &str = "#1f6fb2";
const REFERENCE: &str = "#b00";

/// A round tick spacing of about `span / 4`.
fn tick_step(span: f64) -> f64 {
    crate::plot::nice_step(span, 4.0)
}

/// The profile as an inline SVG: the slip in percent (y) in each bin along the row from
/// the start edge (x, metres), a step a bin and a gap where it is unknown, with the
/// reference coefficient as a dashed flat line.
fn profile_svg(p: &SlipProfile, reference: &Reference) -> String {
    let frame = Frame::of(p, reference);
    let mut svg = String::new();
    let _ = write!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" id="slip-plot" class="slip-plot" viewBox="0 0 {W} {H}" role="img" aria-labelledby="slip-plot-title" font-family="sans-serif" font-size="10"><title id="slip-plot-title">The slip learned along the row, in percent, against metres from the start edge</title><desc>{}; {} {:.2} %</desc>"#,
        crate::plot::escape(&description(p, frame.row)),
        crate::plot::escape(&reference.words),
        reference.u * 100.0
    );
    frame.grid(&mut svg);
    // The reference: one figure for the whole row.
    let y = frame.py(reference.u * 100.0);
    let _ = write!(
        svg,
        r#"<line class="reference" x1="{LEFT}" y1="{y:.1}" x2="{0:.1}" y2="{y:.1}" stroke="{REFERENCE}" stroke-dasharray="5 3"/><text x="{0:.1}" y="{1:.1}" text-anchor="end" fill="{REFERENCE}">{2} {3:.2} %</text>"#,
        W - RIGHT - 2.0,
        y - 3.0,
        crate::plot::escape(reference.name),
        reference.u * 100.0
    );
    let _ = write!(
        svg,
        r#"<path class="profile" d="{}" fill="none" stroke="{PROFILE}" stroke-width="2"/></svg>"#,
        frame.steps(p)
    );
    svg
}

/// Each bin's slip in words, for a screen reader: "0–10 m: 3.80 %; 10–20 m: unknown".
fn description(p: &SlipProfile, row: f64) -> String {
    p.slip
        .iter()
        .enumerate()
        .map(|(i, u)| {
            let from = i as f64 * p.bin_m;
            let to = (from + p.bin_m).min(row);
            match u {
                Some(u) => format!("{from:.0}–{to:.0} m: {:.2} %", u * 100.0),
                None => format!("{from:.0}–{to:.0} m: unknown"),
            }
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// What the plot's area spans: the row along x, and y in percent from 0 (or below) to a
/// little past the largest slip or the reference, in round ticks.
struct Frame {
    row: f64,
    x_step: f64,
    y_lo: f64,
    y_hi: f64,
    y_step: f64,
}

impl Frame {
    fn of(p: &SlipProfile, reference: &Reference) -> Frame {
        let row = if p.row_length_m.is_finite() && p.row_length_m > 0.0 {
            p.row_length_m
        } else {
            p.bin_m * p.slip.len() as f64
        };
        let (lo, hi) = p
            .slip
            .iter()
            .flatten()
            .map(|u| u * 100.0)
            .chain(std::iter::once(reference.u * 100.0))
            .filter(|v| v.is_finite())
            .fold((0.0f64, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
        let y_step = tick_step(hi - lo);
        Frame {
            row,
            x_step: tick_step(row),
            y_lo: (lo / y_step).floor() * y_step,
            y_hi: ((hi * 1.1 / y_step).ceil() * y_step).max(lo + y_step),
            y_step,
        }
    }

    /// The SVG x of `x` metres from the start edge.
    fn px(&self, x: f64) -> f64 {
        LEFT + x.clamp(0.0, self.row) / self.row * (W - LEFT - RIGHT)
    }

    /// The SVG y of `y` percent.
    fn py(&self, y: f64) -> f64 {
        H - BOTTOM - (y - self.y_lo) / (self.y_hi - self.y_lo) * (H - TOP - BOTTOM)
    }

    /// The plot's box, its grid lines with their ticks' labels, and the axes' names.
    fn grid(&self, svg: &mut String) {
        let _ = write!(
            svg,
            r##"<rect x="{LEFT}" y="{TOP}" width="{}" height="{}" fill="#fff" stroke="#bbb"/>"##,
            W - LEFT - RIGHT,
            H - TOP - BOTTOM
        );
        // At most a few dozen ticks each way, whatever the numbers.
        let x_ticks = (0..=40)
            .map(|i| f64::from(i) * self.x_step)
            .take_while(|x| *x <= self.row + self.x_step * 1e-9);
        for x in x_ticks {
            let _ = write!(
                svg,
                r##"<line x1="{0:.1}" y1="{TOP}" x2="{0:.1}" y2="{1:.1}" stroke="#eee"/><text x="{0:.1}" y="{2:.1}" text-anchor="middle">{3}</text>"##,
                self.px(x),
                H - BOTTOM,
                H - BOTTOM + 12.0,
                number(x, 0)
            );
        }
        let decimals = if self.y_step >= 1.0 {
            0
        } else {
            (-self.y_step.log10().floor()) as usize
        };
        let y_ticks = (0..=40)
            .map(|i| self.y_lo + f64::from(i) * self.y_step)
            .take_while(|y| *y <= self.y_hi + self.y_step * 1e-9);
        for y in y_ticks {
            let _ = write!(
                svg,
                r##"<line x1="{LEFT}" y1="{0:.1}" x2="{1:.1}" y2="{0:.1}" stroke="#eee"/><text x="{2:.1}" y="{3:.1}" text-anchor="end">{4}</text>"##,
                self.py(y),
                W - RIGHT,
                LEFT - 4.0,
                self.py(y) + 3.0,
                number(y, decimals)
            );
        }
        let _ = write!(
            svg,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text><text transform="translate(10 {:.1}) rotate(-90)" text-anchor="middle">{}</text>"#,
            LEFT + (W - LEFT - RIGHT) / 2.0,
            H - 4.0,
            crate::plot::escape(&t("srv-plot-from-start")),
            TOP + (H - TOP - BOTTOM) / 2.0,
            crate::plot::escape(&t("srv-plot-slip")),
        );
    }

    /// The profile's path: a step a bin, lifted where a bin is unknown.
    fn steps(&self, p: &SlipProfile) -> String {
        let mut d = String::new();
        let mut open = false;
        for (i, u) in p.slip.iter().enumerate() {
            let from = i as f64 * p.bin_m;
            let to = (from + p.bin_m).min(self.row);
            match u.filter(|u| u.is_finite()) {
                Some(u) => {
                    let y = self.py(u * 100.0);
                    let _ = if open {
                        write!(d, "V{y:.1}H{:.1}", self.px(to))
                    } else {
                        write!(d, "M{:.1},{y:.1}H{:.1}", self.px(from), self.px(to))
                    };
                    open = true;
                }
                None => open = false,
            }
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn profile(slip: Vec<Option<f64>>, passes: Vec<u32>) -> SlipProfile {
        SlipProfile {
            pass: 2,
            bin_m: 10.0,
            row_length_m: 10.0 * slip.len() as f64 - 4.0,
            slip,
            passes,
        }
    }

    fn calibration() -> Reference {
        Reference {
            u: 0.038,
            name: "calibration",
            words: "the calibration's coefficient".into(),
        }
    }

    fn anchors(marks: usize, row_length_m: Option<f64>) -> Anchors {
        Anchors {
            marks,
            row_length_m,
        }
    }

    #[test]
    fn a_profile_is_drawn_a_step_a_bin_with_gaps_and_the_calibration_flat() {
        let p = profile(vec![Some(0.05), Some(0.04), None, Some(0.03)], vec![0, 1]);
        let view = SlipView::of(Some(&p), &calibration(), None, &anchors(1, Some(36.0)));
        let svg = view.svg.expect("an svg");
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
        // Two runs of known bins: two moves, the first with a rise between its steps.
        let d = svg
            .split(r#"class="profile" d=""#)
            .nth(1)
            .and_then(|s| s.split('"').next())
            .expect("the profile's path");
        assert_eq!(d.matches('M').count(), 2, "{d}");
        assert_eq!(d.matches('V').count(), 1, "{d}");
        assert!(svg.contains(r#"class="reference""#) && svg.contains("calibration 3.80 %"));
        assert!(svg.contains("20–30 m: unknown") && svg.contains("30–36 m: 3.00 %"));
        assert!(
            view.words.starts_with(
                "Learned from passes 1–2, in 10 m stretches from the start edge: 3.00 % to 5.00 %"
            ),
            "{}",
            view.words
        );
        assert!(view.words.contains("left blank"), "{}", view.words);
    }

    #[test]
    fn without_a_profile_it_says_no_pass_measured_a_segment_between_two_anchors() {
        let view = SlipView::of(None, &calibration(), None, &anchors(0, None));
        assert!(view.svg.is_none());
        assert!(
            view.words.contains(
                "no pass has yet measured a segment of at least 100 m between two anchors"
            ) && view.words.contains("this field has neither"),
            "{}",
            view.words
        );
        assert!(
            view.moved.contains("no reference marks and no row length"),
            "{}",
            view.moved
        );
        let with_marks = SlipView::of(None, &calibration(), None, &anchors(3, Some(396.0)));
        assert_eq!(
            with_marks.moved,
            "None of the record was placed after the fact: no pass met an anchor (a marker press at one of its 3 reference marks or a pass end within the pass check's tolerance of its row length, 396.0 m)."
        );
    }

    #[test]
    fn the_moved_sentence_gives_the_count_the_mean_and_the_largest() {
        let moved = Moved {
            stays: 118,
            mean_m: 0.314,
            max_m: 1.4249,
        };
        let view = SlipView::of(None, &calibration(), Some(moved), &anchors(1, None));
        assert!(
            view.moved.starts_with(
                "The record was placed after the fact: 118 stays moved by 0.31 m on average, 1.42 m at most"
            ),
            "{}",
            view.moved
        );
    }

    #[test]
    fn passes_are_counted_from_1_as_a_range_when_they_run_on_and_a_list_when_not() {
        assert_eq!(passes_words(&[4]), "pass 5");
        assert_eq!(passes_words(&[0, 1, 2]), "passes 1–3");
        assert_eq!(passes_words(&[0, 2, 3]), "passes 1, 3 and 4");
    }
}
