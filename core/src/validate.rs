//! Validation problems that name the field they are about.
//!
//! Every constructor that checks outside input collects all its problems before it
//! answers, so an operator fixing a form or an upload sees every mistake at once, not the
//! first one. The server turns a [`Invalid`] into a 422 whose `details` list each problem,
//! or a 409 when every problem is a conflict with what is stored (a name in use).

use std::fmt;

/// One thing wrong with one named field of an input.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Problem {
    /// The field, as the user named it (`cell_length_m`, `sensors[1].pulses_per_rev`).
    pub field: String,
    /// What is wrong with it, in words for the user.
    pub message: String,
    /// Whether the value is good but taken: another stored row has it (HTTP's 409).
    #[serde(skip)]
    pub conflict: bool,
}

/// Every problem found in one input; never empty.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error, serde::Serialize)]
#[serde(transparent)]
pub struct Invalid(pub Vec<Problem>);

impl fmt::Display for Invalid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, p) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str("; ")?;
            }
            write!(f, "{}: {}", p.field, p.message)?;
        }
        Ok(())
    }
}

/// Collects problems while an input is checked, then answers once.
#[derive(Debug, Default)]
pub struct Checker {
    problems: Vec<Problem>,
}

impl Checker {
    /// An empty checker.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records a problem with `field`.
    pub fn problem(&mut self, field: impl Into<String>, message: impl Into<String>) {
        self.problems.push(Problem {
            field: field.into(),
            message: message.into(),
            conflict: false,
        });
    }

    /// Records that `field`'s value is good but taken by another stored row.
    pub fn conflict(&mut self, field: impl Into<String>, message: impl Into<String>) {
        self.problems.push(Problem {
            field: field.into(),
            message: message.into(),
            conflict: true,
        });
    }

    /// Checks that `value` is finite and strictly positive.
    pub fn positive(&mut self, field: &str, value: f64) {
        if !value.is_finite() {
            self.problem(
                field,
                format!("must be a finite number, got {}", number(value)),
            );
        } else if value <= 0.0 {
            self.problem(
                field,
                format!("must be greater than 0, got {}", number(value)),
            );
        }
    }

    /// Checks that `value` is finite and within `min..=max`.
    pub fn within(&mut self, field: &str, value: f64, min: f64, max: f64) {
        self.within_unit(field, value, min, max, "");
    }

    /// Checks that `value` is finite and within `min..=max`, saying the range and the value
    /// in `unit` (`m`); an empty unit says bare numbers.
    pub fn within_unit(&mut self, field: &str, value: f64, min: f64, max: f64, unit: &str) {
        let with_unit = |x: f64| {
            if unit.is_empty() {
                number(x)
            } else {
                format!("{} {unit}", number(x))
            }
        };
        if !value.is_finite() {
            self.problem(
                field,
                format!("must be a finite number, got {}", number(value)),
            );
        } else if value < min || value > max {
            self.problem(
                field,
                format!(
                    "must be between {} and {}, got {}",
                    with_unit(min),
                    with_unit(max),
                    with_unit(value)
                ),
            );
        }
    }

    /// Answers `value` when no problem was recorded, else every problem.
    pub fn finish<T>(self, value: T) -> Result<T, Invalid> {
        if self.problems.is_empty() {
            Ok(value)
        } else {
            Err(Invalid(self.problems))
        }
    }
}

/// The first character of `text` that a name or unit must not hold, if any: a control
/// character (which XML cannot carry, so a TaskData export of it would not be
/// well-formed), or one that turns the direction of the text around it (U+061C, U+200E,
/// U+200F, U+202A to U+202E, U+2066 to U+2069), which makes a name read as another.
pub fn hidden_char(text: &str) -> Option<char> {
    text.chars().find(|&c| {
        c.is_control()
            || matches!(c, '\u{061C}' | '\u{200E}' | '\u{200F}' | '\u{202A}'..='\u{202E}' | '\u{2066}'..='\u{2069}')
    })
}

/// A refusal of `c` as [`hidden_char`] found it.
pub fn hidden_char_problem(c: char) -> String {
    format!(
        "must not hold control or text-direction characters (found U+{:04X})",
        u32::from(c)
    )
}

/// A number as a message quotes it: as Rust writes it, except that a very large or very
/// small magnitude is written with an exponent (`1.7e308`), since the plain form of such a
/// number is hundreds of digits that no one can read.
pub fn number(x: f64) -> String {
    let magnitude = x.abs();
    if x.is_finite() && x != 0.0 && !(1e-6..1e15).contains(&magnitude) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// One bad line of an uploaded file, with its 1-based line number as the user's editor
/// counts it (the header is line 1).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct LineProblem {
    /// 1-based line number; `None` for a problem with the file as a whole.
    pub line: Option<u64>,
    /// The column or JSON path the problem is in, when there is one (`rate`, `cells[3].m`).
    pub field: Option<String>,
    /// What is wrong, in words for the user.
    pub message: String,
    /// What the user may choose instead, when the problem is a choice the upload left
    /// open (a Shapefile's numeric attributes, when none is plainly the rate).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub choices: Vec<String>,
}

/// Every bad line of one upload; never empty. Nothing of the upload is kept.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error, serde::Serialize)]
#[serde(transparent)]
pub struct BadLines(pub Vec<LineProblem>);

impl fmt::Display for BadLines {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, p) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str("\n")?;
            }
            match p.line {
                Some(line) => write!(f, "line {line}: ")?,
                None => f.write_str("file: ")?,
            }
            if let Some(field) = &p.field {
                write!(f, "{field}: ")?;
            }
            f.write_str(&p.message)?;
        }
        Ok(())
    }
}

impl BadLines {
    /// A problem with the file as a whole.
    pub fn whole_file(message: impl Into<String>) -> BadLines {
        BadLines(vec![LineProblem {
            line: None,
            field: None,
            message: message.into(),
            choices: Vec::new(),
        }])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_hold_no_control_or_direction_characters() {
        assert_eq!(hidden_char("North 12 – Äcker"), None);
        assert_eq!(hidden_char("a\u{7}b"), Some('\u{7}'));
        assert_eq!(hidden_char("txt.\u{202E}exe"), Some('\u{202E}'));
        assert_eq!(hidden_char("\u{2067}x"), Some('\u{2067}'));
        assert_eq!(
            hidden_char_problem('\u{202E}'),
            "must not hold control or text-direction characters (found U+202E)"
        );
    }

    #[test]
    fn numbers_are_quoted_readably() {
        let cases = [
            (5000.0, "5000"),
            (0.5, "0.5"),
            (-3.0, "-3"),
            (0.0, "0"),
            (1e308, "1e308"),
            (1.7e308, "1.7e308"),
            (-2.5e20, "-2.5e20"),
            (1e-7, "1e-7"),
            (123_456_789_012_345.0, "123456789012345"),
            (f64::INFINITY, "inf"),
            (f64::NAN, "NaN"),
        ];
        for (x, text) in cases {
            assert_eq!(number(x), text, "{x:?}");
        }
    }

    #[test]
    fn a_range_is_said_with_its_unit_and_the_value_got() {
        let mut c = Checker::new();
        c.within_unit("cell_length_m", 1.7e308, 0.5, 1000.0, "m");
        c.within("tolerance", 2.0, 0.0, 1.0);
        c.within_unit("pole_spacing_m", f64::NAN, 1.0, 1000.0, "m");
        c.within_unit("lean_deg", 10.0, -80.0, 80.0, "degrees");
        let Err(Invalid(problems)) = c.finish(()) else {
            panic!("three problems expected");
        };
        let messages: Vec<_> = problems.iter().map(|p| p.message.as_str()).collect();
        assert_eq!(
            messages,
            [
                "must be between 0.5 m and 1000 m, got 1.7e308 m",
                "must be between 0 and 1, got 2",
                "must be a finite number, got NaN",
            ]
        );
    }
}
