//! What is wrong with an upload, and how it is said: the list problems are collected in
//! (capped at [`MAX_PROBLEMS`], in line order), the checks every format shares (a whole
//! file's text, a rate, a unit) and how a message quotes a bad value.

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

/// Why a rate cannot be used under the ceiling `max_rate`, if it cannot.
pub(super) fn rate_problem(rate: f64, max_rate: f64) -> Option<String> {
    if !rate.is_finite() {
        Some(format!("must be a finite number, found {rate}"))
    } else if rate < 0.0 {
        Some(format!("must not be negative, found {}", number(rate)))
    } else if above_ceiling(rate, max_rate) {
        Some(format!(
            "must be at most {} per ha, found {}",
            number(max_rate),
            number(rate)
        ))
    } else {
        None
    }
}

/// Why a unit cannot be used, if it cannot.
pub(super) fn unit_problem(unit: &str) -> Option<String> {
    let chars = unit.chars().count();
    let product = unit.strip_suffix("/ha").unwrap_or_default();
    if unit.is_empty() {
        Some("must not be empty; use a unit per hectare such as kg/ha".to_string())
    } else if chars > MAX_UNIT_CHARS {
        Some(format!(
            "must be at most {MAX_UNIT_CHARS} characters, found {chars}"
        ))
    } else if let Some(hidden) = crate::validate::hidden_char(unit) {
        Some(crate::validate::hidden_char_problem(hidden))
    } else if product.is_empty() || product.trim() != product {
        Some(format!(
            "must be a unit per hectare such as kg/ha or L/ha, found `{}`",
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
        if self.kept.len() < MAX_PROBLEMS {
            self.kept.push(LineProblem {
                line,
                field,
                message,
            });
        } else {
            self.more += 1;
        }
    }

    pub(super) fn is_empty(&self) -> bool {
        self.kept.is_empty()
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
            });
        }
        if self.kept.is_empty() {
            // Only reached through a mistake in this module; `BadLines` is never empty.
            self.kept.push(LineProblem {
                line: None,
                field: None,
                message: "the file could not be read".to_string(),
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
