//! What is wrong with an upload, and how it is said: the list problems are collected in
//! (capped at [`MAX_PROBLEMS`], in line order), the checks every format shares (a whole
//! file's text, a unit, and the rate rule [`rate_rule`] with the place [`RateAt`] a
//! problem names) and how a message quotes a bad value.

use crate::limits::above_ceiling;
use crate::validate::{BadLines, LineProblem, number};

/// The longest unit accepted, in characters.
pub const MAX_UNIT_CHARS: usize = 16;
/// How many problems an answer lists before it only counts the rest, so that a garbage
/// upload does not produce an answer larger than itself.
pub const MAX_PROBLEMS: usize = 1000;

/// How much of a bad value a message quotes.
const SHOWN_CHARS: usize = 40;

/// The text of an upload, after the checks that apply to a whole file of either kind.
pub(super) fn upload_text(bytes: &[u8]) -> Result<&str, BadLines> {
    // Spreadsheets often start a UTF-8 export with a byte-order mark; it is not data.
    let bytes = bytes
        .strip_prefix(b"\xEF\xBB\xBF".as_slice())
        .unwrap_or(bytes);
    let text = std::str::from_utf8(bytes).map_err(|error| {
        let line = 1 + bytes
            .iter()
            .take(error.valid_up_to())
            .filter(|&&b| b == b'\n')
            .count();
        BadLines::whole_file(format!(
            "not UTF-8 text (the first bad byte is on line {line}); save the file as UTF-8 text"
        ))
    })?;
    if text.contains('\0') {
        return Err(BadLines::whole_file(
            "contains NUL bytes: a binary file or UTF-16 text; save the file as UTF-8 text",
        ));
    }
    if text.trim().is_empty() {
        return Err(BadLines::whole_file("the file is empty"));
    }
    Ok(text)
}

/// A bad value as a message quotes it: lossily decoded, and cut short when long.
pub(super) fn shown(raw: &[u8]) -> String {
    let text = String::from_utf8_lossy(raw);
    if text.chars().count() <= SHOWN_CHARS {
        text.into_owned()
    } else {
        let mut cut: String = text.chars().take(SHOWN_CHARS).collect();
        cut.push('…');
        cut
    }
}

/// Why a rate cannot be used under a ceiling: the one rate rule every format's reader
/// keeps, with its wording (a finite number, not negative, at most the ceiling).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum RateProblem {
    /// Infinite or not a number.
    #[error("must be a finite number, found {}", number(*.0))]
    NotFinite(f64),
    /// Below 0.
    #[error("must not be negative, found {}", number(*.0))]
    Negative(f64),
    /// Above the ceiling the caller chose (see [`crate::prescription`]).
    #[error("must be at most {} per ha, found {}", number(*max_rate), number(*rate))]
    AboveCeiling {
        /// The rate given.
        rate: f64,
        /// The ceiling.
        max_rate: f64,
    },
}

/// The rate rule: `rate` as a prescription keeps it (`-0` as 0, so that it never prints
/// as `-0`), or why it cannot be used under the ceiling `max_rate`.
pub fn rate_rule(rate: f64, max_rate: f64) -> Result<f64, RateProblem> {
    if !rate.is_finite() {
        Err(RateProblem::NotFinite(rate))
    } else if rate < 0.0 {
        Err(RateProblem::Negative(rate))
    } else if above_ceiling(rate, max_rate) {
        Err(RateProblem::AboveCeiling { rate, max_rate })
    } else {
        Ok(if rate == 0.0 { 0.0 } else { rate })
    }
}

/// Where an upload gave a rate, which decides how a problem with it names the place.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RateAt {
    /// The default rate: the query's `default_rate`, or a JSON upload's on its line.
    Default {
        /// The line of a JSON upload's key; `None` for the query's.
        line: Option<u64>,
    },
    /// A listed cell's rate: a CSV line's `rate` column, or `cells[i].rate` of a JSON
    /// upload or a list in code.
    Cell {
        /// The column or path.
        field: String,
        /// The line, when there is a file.
        line: Option<u64>,
    },
    /// A GeoJSON feature's `properties.rate`, by its place in the upload from 0.
    Feature(usize),
    /// A Shapefile record, by its number in the file from 1, and the rate's attribute.
    Record {
        /// The record's number, from 1.
        record: usize,
        /// The attribute the rates are read from.
        attribute: String,
    },
    /// A TaskData element: a treatment zone (`TSK[TSK1]/TZN[2]`), a grid cell
    /// (`TSK[TSK1]/GRD row 0 column 3`).
    Element(String),
}

impl RateAt {
    /// A problem with the rate given here.
    pub fn problem(self, problem: RateProblem) -> LineProblem {
        let (line, field) = match self {
            RateAt::Default { line } => (line, "default_rate".to_string()),
            RateAt::Cell { field, line } => (line, field),
            RateAt::Feature(i) => (None, format!("features[{i}].properties.rate")),
            RateAt::Record { record, attribute } => (None, format!("record {record}, {attribute}")),
            RateAt::Element(path) => (None, path),
        };
        LineProblem {
            line,
            field: Some(field),
            message: problem.to_string(),
            choices: Vec::new(),
        }
    }
}

/// Why a unit cannot be used, if it cannot.
pub(super) fn unit_problem(unit: &str) -> Option<String> {
    let chars = unit.chars().count();
    let product = unit
        .rsplit_once('/')
        .filter(|(_, area)| crate::units::RateUnit::is_area(area))
        .map_or("", |(product, _)| product);
    if unit.is_empty() {
        Some("must not be empty; use a unit per hectare or acre such as kg/ha or lb/ac".to_string())
    } else if chars > MAX_UNIT_CHARS {
        Some(format!(
            "must be at most {MAX_UNIT_CHARS} characters, found {chars}"
        ))
    } else if let Some(hidden) = crate::validate::hidden_char(unit) {
        Some(crate::validate::hidden_char_problem(hidden))
    } else if product.is_empty() || product.trim() != product {
        Some(format!(
            "must be a unit per hectare or acre such as kg/ha, L/ha, lb/ac or gal/ac, found `{}`",
            shown(unit.as_bytes())
        ))
    } else {
        None
    }
}

/// The problems of one upload: the first [`MAX_PROBLEMS`] kept, the rest only counted.
#[derive(Debug, Default)]
pub(super) struct Problems {
    kept: Vec<LineProblem>,
    more: usize,
}

impl Problems {
    pub(super) fn add(&mut self, line: Option<u64>, field: Option<String>, message: String) {
        self.push(LineProblem {
            line,
            field,
            message,
            choices: Vec::new(),
        });
    }

    pub(super) fn push(&mut self, problem: LineProblem) {
        if self.kept.len() < MAX_PROBLEMS {
            self.kept.push(problem);
        } else {
            self.more += 1;
        }
    }

    pub(super) fn is_empty(&self) -> bool {
        self.kept.is_empty()
    }

    /// Whether [`MAX_PROBLEMS`] are kept, so that a reader may stop looking for more.
    pub(super) fn is_full(&self) -> bool {
        self.kept.len() >= MAX_PROBLEMS
    }

    /// Every problem as the answer to the upload.
    pub(super) fn into_bad_lines(mut self) -> BadLines {
        // Problems are found in the order of the text, except those of the whole file or
        // of the request (no line), which can be found last, as a missing JSON `cells` is.
        // A stable sort puts those first and keeps the rest as found.
        self.kept.sort_by_key(|p| p.line);
        if self.more > 0 {
            self.kept.push(LineProblem {
                line: None,
                field: None,
                message: format!("... and {} more problems not listed", self.more),
                choices: Vec::new(),
            });
        }
        if self.kept.is_empty() {
            // Only reached through a mistake in this module; `BadLines` is never empty.
            self.kept.push(LineProblem {
                line: None,
                field: None,
                message: "the file could not be read".to_string(),
                choices: Vec::new(),
            });
        }
        BadLines(self.kept)
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{MAX, grid};
    use super::super::{parse_csv, parse_json};
    use super::*;

    /// Each problem's line and field.
    fn lines_and_fields(problems: &[LineProblem]) -> Vec<(Option<u64>, Option<&str>)> {
        problems
            .iter()
            .map(|p| (p.line, p.field.as_deref()))
            .collect()
    }

    #[test]
    fn several_errors_are_all_listed_in_line_order() {
        let g = grid(3, 2);
        let csv = b"m,n,rate\n1,1,5\nx,1,5\n1,1,6\n\n4,3,-1\n2,2\n";
        let BadLines(problems) = parse_csv(&g, csv, "kg", -2.0, MAX).expect_err("bad");
        let lines: Vec<_> = problems.iter().map(|p| p.line).collect();
        assert_eq!(
            lines,
            [
                None,
                None,
                Some(3),
                Some(4),
                Some(6),
                Some(6),
                Some(6),
                Some(7)
            ],
            "{problems:#?}"
        );
        let fields: Vec<_> = problems.iter().map(|p| p.field.as_deref()).collect();
        assert_eq!(
            fields,
            [
                Some("unit"),
                Some("default_rate"),
                Some("m"),
                None,
                Some("m"),
                Some("n"),
                Some("rate"),
                None
            ]
        );

        let json = b"{\"unit\":\"kg\",\n\"cells\":[\n{\"m\":1,\"n\":1,\"rate\":5},\n{\"m\":1,\"n\":1,\"rate\":5},\n{\"m\":1,\"n\":9,\"rate\":true}],\n\"default_rate\":-1}";
        let BadLines(problems) = parse_json(&g, json, MAX).expect_err("bad");
        let got = lines_and_fields(&problems);
        assert_eq!(
            got,
            [
                (Some(1), Some("unit")),
                (Some(4), Some("cells[1]")),
                (Some(5), Some("cells[2].rate")),
                (Some(5), Some("cells[2].n")),
                (Some(6), Some("default_rate")),
            ],
            "{problems:#?}"
        );
        let BadLines(problems) = parse_json(&g, b"{\n\"unit\":\"kg\"}", MAX).expect_err("bad");
        let got = lines_and_fields(&problems);
        assert_eq!(
            got,
            [(None, Some("cells")), (Some(2), Some("unit"))],
            "{problems:#?}"
        );
    }

    #[test]
    fn the_rate_rule_says_one_thing_wherever_the_rate_was_given() {
        let cases = [
            (f64::NAN, "must be a finite number, found NaN"),
            (f64::INFINITY, "must be a finite number, found inf"),
            (-3.0, "must not be negative, found -3"),
            (5000.5, "must be at most 5000 per ha, found 5000.5"),
        ];
        let places = [
            (RateAt::Default { line: None }, None, "default_rate"),
            (
                RateAt::Cell {
                    field: "cells[2].rate".into(),
                    line: Some(4),
                },
                Some(4),
                "cells[2].rate",
            ),
            (RateAt::Feature(1), None, "features[1].properties.rate"),
            (
                RateAt::Record {
                    record: 3,
                    attribute: "Tgt_Rate".into(),
                },
                None,
                "record 3, Tgt_Rate",
            ),
            (
                RateAt::Element("TSK[TSK1]/TZN[2]".into()),
                None,
                "TSK[TSK1]/TZN[2]",
            ),
        ];
        for (rate, message) in cases {
            let problem = rate_rule(rate, MAX).expect_err(message);
            for (at, line, field) in places.clone() {
                let got = at.problem(problem);
                assert_eq!(
                    (got.line, got.field.as_deref(), got.message.as_str()),
                    (line, Some(field), message)
                );
            }
        }
        assert_eq!(rate_rule(5000.0, MAX), Ok(5000.0));
        assert!(rate_rule(-0.0, MAX).is_ok_and(|r| r.is_sign_positive()));
    }

    #[test]
    fn problems_are_capped_with_a_count_of_the_rest() {
        let g = grid(100, 100);
        let mut csv = String::from("m,n,rate\n");
        for _ in 0..1500 {
            csv.push_str("x,1,1\n");
        }
        let BadLines(problems) = parse_csv(&g, csv.as_bytes(), "kg/ha", 0.0, MAX).expect_err("bad");
        assert_eq!(problems.len(), MAX_PROBLEMS + 1);
        assert_eq!(problems[MAX_PROBLEMS - 1].line, Some(1001));
        let last = &problems[MAX_PROBLEMS];
        assert_eq!(
            (last.line, last.message.as_str()),
            (None, "... and 500 more problems not listed")
        );
    }
}
