//! Checking an upload's cells one by one against the field's grid: each index inside the
//! field, each rate usable under the ceiling, no cell given twice and no more cells than
//! the field has. Every format's reader feeds its cells to the one [`Builder`], which
//! makes the [`Prescription`] only when no problem was found.

use super::Prescription;
use super::problems::{Problems, RateAt, rate_rule, unit_problem};
use crate::grid::FieldGrid;
use crate::units::CellIndex;
use crate::validate::BadLines;

/// The unit of a JSON upload that names none.
pub const DEFAULT_UNIT: &str = "kg/ha";

/// What the cells came from, which decides how a problem names a cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Source {
    /// A CSV file: a problem names the column, on the line.
    Csv,
    /// A JSON file: a problem names the path, `cells[3].rate`, on the element's line.
    Json,
    /// A list in code: a problem names the path, with no line.
    List,
}

/// Where one listed cell came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Origin {
    /// Its place in the list, from 0.
    pub(super) index: usize,
    /// Its line in the file, when there is a file.
    pub(super) line: Option<u64>,
}

impl Source {
    /// How a problem names field `name` of the cell from `at`.
    fn field(self, at: Origin, name: &str) -> String {
        match self {
            Source::Csv => name.to_string(),
            Source::Json | Source::List => format!("cells[{}].{name}", at.index),
        }
    }

    /// How a message points back at the cell from `at`.
    fn place(self, at: Origin) -> String {
        match (self, at.line) {
            (Source::Csv, Some(line)) => format!("on line {line}"),
            (Source::Csv, None) => format!("in cell line {}", at.index + 1),
            (_, Some(line)) => format!("at cells[{}] on line {line}", at.index),
            (_, None) => format!("at cells[{}]", at.index),
        }
    }
}

/// Checks cells one by one against the grid, collecting every problem, and makes the
/// prescription only when there were none.
pub(super) struct Builder<'g> {
    grid: &'g FieldGrid,
    source: Source,
    /// The highest rate accepted.
    max_rate: f64,
    unit: String,
    default_rate: f64,
    /// The rate given for each cell, in [`FieldGrid::cell_offset`] order.
    rates: Vec<Option<f64>>,
    /// Where each cell given so far was first given, to point a repeat back at it.
    ///
    /// Its place in the list plus 1 (0 for a cell not given yet), in
    /// [`FieldGrid::cell_offset`] order: dense rather than a map, since a large upload
    /// gives most cells and a map costs tens of nanoseconds a cell.
    first_seen: Vec<u32>,
    /// The line of each listed cell by its place in the list, where there is one, to
    /// point a repeat back at it.
    lines: Vec<Option<u64>>,
    /// How many cells were listed, good or bad.
    listed: usize,
    pub(super) problems: Problems,
}

impl<'g> Builder<'g> {
    pub(super) fn new(grid: &'g FieldGrid, source: Source, max_rate: f64) -> Self {
        Builder {
            grid,
            source,
            max_rate,
            unit: DEFAULT_UNIT.to_string(),
            default_rate: 0.0,
            rates: vec![None; grid.cell_count()],
            first_seen: vec![0; grid.cell_count()],
            lines: Vec::new(),
            listed: 0,
            problems: Problems::default(),
        }
    }

    pub(super) fn cell_problem(&mut self, at: Origin, name: &str, message: String) {
        let field = self.source.field(at, name);
        self.problems.add(at.line, Some(field), message);
    }

    pub(super) fn set_unit(&mut self, line: Option<u64>, unit: &str) {
        if let Some(message) = unit_problem(unit) {
            self.problems.add(line, Some("unit".to_string()), message);
        }
        self.unit = unit.to_string();
    }

    pub(super) fn set_default_rate(&mut self, line: Option<u64>, rate: f64) {
        match rate_rule(rate, self.max_rate) {
            Ok(rate) => self.default_rate = rate,
            Err(problem) => self
                .problems
                .push(RateAt::Default { line }.problem(problem)),
        }
    }

    /// Counts one more listed cell; false, with a problem, once the list is longer than
    /// the field has cells, since such a list must repeat or stray and reading on would
    /// only cost time.
    pub(super) fn admit(&mut self, at: Origin) -> bool {
        if self.listed < self.grid.cell_count() {
            self.listed += 1;
            return true;
        }
        let message = format!(
            "more cells than the field has: it has {} ({} along by {} across); stopped reading here",
            self.grid.cell_count(),
            self.grid.cells_along(),
            self.grid.cells_across()
        );
        self.problems.add(at.line, None, message);
        false
    }

    /// Checks one listed cell. A `None` is a value already reported as unreadable.
    pub(super) fn add(&mut self, at: Origin, m: Option<u64>, n: Option<u64>, rate: Option<f64>) {
        let along = self.grid.cells_along();
        let across = self.grid.cells_across();
        let m = m.and_then(|m| self.index(at, "m", m, along, "along"));
        let n = n.and_then(|n| self.index(at, "n", n, across, "across"));
        let rate = rate.and_then(|rate| self.rate(at, rate));
        let (Some(m), Some(n)) = (m, n) else {
            return;
        };
        let cell = CellIndex { m, n };
        let Some(offset) = self.grid.cell_offset(cell) else {
            return;
        };
        let first = match self.first_seen[offset] {
            0 => None,
            place => {
                let index = place as usize - 1;
                let line = self.lines.get(index).copied().flatten();
                Some(Origin { index, line })
            }
        };
        if let Some(first) = first {
            let field = match self.source {
                Source::Csv => None,
                Source::Json | Source::List => Some(format!("cells[{}]", at.index)),
            };
            let message = format!(
                "cell {cell} is repeated: it was first given {}",
                self.source.place(first)
            );
            self.problems.add(at.line, field, message);
            return;
        }
        // The list is never longer than the field has cells (see `admit`), so its places
        // fit a `u32`.
        self.first_seen[offset] = u32::try_from(at.index + 1).unwrap_or(u32::MAX);
        if at.line.is_some() {
            if self.lines.len() <= at.index {
                self.lines.resize(at.index + 1, None);
            }
            self.lines[at.index] = at.line;
        }
        if let Some(rate) = rate {
            self.rates[offset] = Some(rate);
        }
    }

    /// A cell index, if it is inside the field.
    fn index(&mut self, at: Origin, name: &str, value: u64, max: u32, side: &str) -> Option<u32> {
        if value == 0 {
            self.cell_problem(at, name, "cells are counted from 1, found 0".to_string());
            return None;
        }
        if value > u64::from(max) {
            let message = format!(
                "{value} is outside the field, which is {max} cells {side} ({name} from 1 to {max})"
            );
            self.cell_problem(at, name, message);
            return None;
        }
        u32::try_from(value).ok()
    }

    fn rate(&mut self, at: Origin, rate: f64) -> Option<f64> {
        rate_rule(rate, self.max_rate)
            .map_err(|problem| {
                let field = self.source.field(at, "rate");
                let line = at.line;
                self.problems
                    .push(RateAt::Cell { field, line }.problem(problem));
            })
            .ok()
    }

    /// The prescription, or every problem found.
    pub(super) fn finish(self) -> Result<Prescription, BadLines> {
        if !self.problems.is_empty() {
            return Err(self.problems.into_bad_lines());
        }
        let default_rate = self.default_rate;
        Ok(Prescription {
            grid: self.grid.clone(),
            unit: self.unit,
            default_rate,
            given: self.rates.iter().map(Option::is_some).collect(),
            rates: self
                .rates
                .iter()
                .map(|rate| rate.unwrap_or(default_rate))
                .collect(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{MAX, cell, grid};
    use super::super::{parse_csv, parse_json};
    use super::*;

    #[test]
    fn a_list_longer_than_the_field_stops_being_read() {
        // A 1-cell field and a large garbage JSON list: one problem, at the second element.
        let g = grid(1, 1);
        let mut json = String::from("{\"cells\":[\n");
        for _ in 0..10_000 {
            json.push_str("{\"m\":1,\"n\":1,\"rate\":1},\n");
        }
        json.push_str("{\"m\":1,\"n\":1,\"rate\":1}]}");
        let BadLines(problems) = parse_json(&g, json.as_bytes(), MAX).expect_err("bad");
        assert_eq!(problems.len(), 1, "{problems:#?}");
        assert_eq!(problems[0].line, Some(3));
        assert!(
            problems[0]
                .message
                .contains("more cells than the field has")
        );
    }

    #[test]
    fn units_and_rates_are_normalised_and_checked() {
        let g = grid(3, 2);
        for good in [
            "kg/ha",
            "L/ha",
            "seeds/ha",
            "kg N/ha",
            "1234567890123/ha",
            "lb/ac",
            "gal/ac",
        ] {
            let p =
                Prescription::uniform(&g, good, 1.0, MAX).unwrap_or_else(|e| panic!("{good}: {e}"));
            let product = good.trim_end_matches("/ha").trim_end_matches("/ac");
            assert_eq!(p.product_unit(), product);
        }
        for bad in [
            "kg/HA",
            " kg/ha",
            "kg/ha ",
            "ha",
            "kg",
            "12345678901234/ha",
            "lb/acre",
            "/ac",
        ] {
            assert!(
                Prescription::uniform(&g, bad, 1.0, MAX).is_err(),
                "{bad:?} accepted"
            );
        }
        let p = parse_csv(&g, b"m,n,rate\n1,1,-0\n", "kg/ha", -0.0, MAX).expect("good");
        assert!(p.rate(cell(1, 1)).is_some_and(|r| r.is_sign_positive()));
        assert!(p.default_rate().is_sign_positive());
    }

    #[test]
    fn rates_above_the_ceiling_are_refused_where_they_are_given() {
        let g = grid(3, 2);
        /// The line, field and message of one problem.
        type Seen<'a> = (Option<u64>, &'a str, &'a str);
        let json = b"{\"default_rate\":7e3,\n\"cells\":[{\"m\":1,\"n\":1,\"rate\":10},\n\
                     {\"m\":1,\"n\":2,\"rate\":1e308}]}";
        // `(what, result, expected problems)`.
        let cases: Vec<(&str, Result<Prescription, BadLines>, Vec<Seen>)> = vec![
            (
                "a CSV line",
                parse_csv(
                    &g,
                    b"m,n,rate\n1,1,5000\n1,2,5000.5\n2,1,1e308\n",
                    "kg/ha",
                    0.0,
                    MAX,
                ),
                vec![
                    (Some(3), "rate", "must be at most 5000 per ha, found 5000.5"),
                    (Some(4), "rate", "must be at most 5000 per ha, found 1e308"),
                ],
            ),
            (
                "the default rate of a CSV",
                parse_csv(&g, b"m,n,rate\n1,1,1\n", "kg/ha", 6000.0, MAX),
                vec![(
                    None,
                    "default_rate",
                    "must be at most 5000 per ha, found 6000",
                )],
            ),
            (
                "a JSON cell and the default rate",
                parse_json(&g, json, MAX),
                vec![
                    (
                        Some(1),
                        "default_rate",
                        "must be at most 5000 per ha, found 7000",
                    ),
                    (
                        Some(3),
                        "cells[1].rate",
                        "must be at most 5000 per ha, found 1e308",
                    ),
                ],
            ),
            (
                "a list in code",
                Prescription::from_cells(&g, "kg/ha", 0.0, [(cell(2, 2), 5001.0)], MAX),
                vec![(
                    None,
                    "cells[0].rate",
                    "must be at most 5000 per ha, found 5001",
                )],
            ),
            (
                "a uniform rate under a lower ceiling",
                Prescription::uniform(&g, "L/ha", 300.0, 250.0),
                vec![(
                    None,
                    "default_rate",
                    "must be at most 250 per ha, found 300",
                )],
            ),
            (
                "any rate under a ceiling that is not a number",
                Prescription::uniform(&g, "kg/ha", 0.0, f64::NAN),
                vec![(None, "default_rate", "must be at most NaN per ha, found 0")],
            ),
        ];
        for (what, result, expected) in cases {
            let problems = result.expect_err(what).0;
            let got: Vec<Seen> = problems
                .iter()
                .map(|p| (p.line, p.field.as_deref().unwrap_or(""), p.message.as_str()))
                .collect();
            assert_eq!(got, expected, "{what}");
        }
        // At the ceiling, and with no ceiling at all, the same rates are good.
        let p =
            parse_csv(&g, b"m,n,rate\n1,1,5000\n", "kg/ha", 5000.0, MAX).expect("at the ceiling");
        assert_eq!(p.rate(cell(1, 1)), Some(5000.0));
        let p = parse_json(
            &g,
            br#"{"default_rate":1e308,"cells":[{"m":1,"n":1,"rate":1e300}]}"#,
            f64::INFINITY,
        )
        .expect("no ceiling");
        assert_eq!(
            (p.rate(cell(1, 1)), p.rate(cell(2, 2))),
            (Some(1e300), Some(1e308))
        );
    }
}
