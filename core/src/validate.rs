//! Validation problems that name the field they are about.
//!
//! Every constructor that checks outside input collects all its problems before it
//! answers, so an operator fixing a form or an upload sees every mistake at once, not the
//! first one. The server turns a [`Invalid`] into a 422 whose `details` list each problem.

use std::fmt;

/// One thing wrong with one named field of an input.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Problem {
    /// The field, as the user named it (`cell_length_m`, `sensors[1].pulses_per_rev`).
    pub field: String,
    /// What is wrong with it, in words for the user.
    pub message: String,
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
        });
    }

    /// Checks that `value` is finite and strictly positive.
    pub fn positive(&mut self, field: &str, value: f64) {
        if !value.is_finite() {
            self.problem(field, format!("must be a finite number, got {value}"));
        } else if value <= 0.0 {
            self.problem(field, format!("must be greater than 0, got {value}"));
        }
    }

    /// Checks that `value` is finite and within `min..=max`.
    pub fn within(&mut self, field: &str, value: f64, min: f64, max: f64) {
        if !value.is_finite() {
            self.problem(field, format!("must be a finite number, got {value}"));
        } else if value < min || value > max {
            self.problem(
                field,
                format!("must be between {min} and {max}, got {value}"),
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
        }])
    }
}
