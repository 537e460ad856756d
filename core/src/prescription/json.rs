//! Prescriptions as JSON: reading an upload
//! (`{"unit":"kg/ha","default_rate":150,"cells":[{"m":1,"n":1,"rate":180}]}`), each problem
//! on the line of the value it is about, and serialising a prescription to the same shape,
//! so that what a GET returns a PUT accepts.

use super::Prescription;
use super::builder::{Builder, Origin, Source};
use super::json_scan::{Cursor, Elements, Members, Span};
use super::problems::{shown, upload_text};
use crate::grid::FieldGrid;
use crate::validate::{BadLines, LineProblem};
use serde::Serialize;
use serde::ser::{SerializeStruct, Serializer};

/// What a JSON cell looks like, for messages.
const CELL_EXAMPLE: &str = r#"{"m":1,"n":1,"rate":180}"#;

impl Serialize for Prescription {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut file = serializer.serialize_struct("Prescription", 3)?;
        file.serialize_field("unit", &self.unit)?;
        file.serialize_field("default_rate", &self.default_rate)?;
        file.serialize_field("cells", &ExplicitCells(self))?;
        file.end()
    }
}

/// The explicit cells of a prescription as a JSON list, written without collecting them.
struct ExplicitCells<'a>(&'a Prescription);

impl Serialize for ExplicitCells<'_> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_seq(self.0.cells())
    }
}

/// Reads a JSON upload: `{"unit":"kg/ha","default_rate":150,"cells":[{"m":1,"n":1,"rate":180}]}`,
/// `unit` defaulting to `kg/ha` and `default_rate` to 0, every rate at most `max_rate`
/// (`f64::INFINITY` for no ceiling, as for a document stored under an earlier ceiling).
pub fn parse_json(grid: &FieldGrid, text: &[u8], max_rate: f64) -> Result<Prescription, BadLines> {
    let text = upload_text(text)?;
    // serde_json checks the syntax and reports where it breaks; only a file it accepts is
    // walked below, which is what lets the walk be a simple scan.
    if let Err(error) = serde_json::from_str::<serde::de::IgnoredAny>(text) {
        if looks_like_csv(text) {
            return Err(BadLines::whole_file(
                "not JSON: this looks like CSV (m,n,rate lines); send it as text/csv",
            ));
        }
        return Err(BadLines(vec![LineProblem {
            line: (error.line() > 0).then_some(error.line() as u64),
            field: None,
            message: format!("not valid JSON: {error}"),
            choices: Vec::new(),
        }]));
    }
    let bytes = text.as_bytes();
    let mut cursor = Cursor::new(bytes);
    cursor.skip_space();
    let top = cursor.skip_value();
    let Some(members) = Members::of(bytes, top) else {
        return Err(BadLines::whole_file(format!(
            r#"must be a JSON object like {{"unit":"kg/ha","default_rate":150,"cells":[{CELL_EXAMPLE}]}}, found `{}`"#,
            shown(top.raw(bytes))
        )));
    };

    let mut builder = Builder::new(grid, Source::Json, max_rate);
    let mut seen: Vec<String> = Vec::new();
    for member in members {
        let line = Some(member.line);
        let key = member.key.as_str();
        let known = matches!(key, "unit" | "default_rate" | "cells");
        if known && seen.iter().any(|k| k == key) {
            builder
                .problems
                .add(line, Some(key.to_string()), "appears twice".to_string());
            continue;
        }
        let raw = member.value.raw(bytes);
        match key {
            "unit" => match serde_json::from_slice::<String>(raw) {
                Ok(unit) => builder.set_unit(line, &unit),
                Err(_) => builder.problems.add(
                    line,
                    Some(key.to_string()),
                    format!(
                        r#"must be a string such as "kg/ha", found `{}`"#,
                        shown(raw)
                    ),
                ),
            },
            "default_rate" => match json_f64(raw) {
                Some(rate) => builder.set_default_rate(line, rate),
                None => builder.problems.add(
                    line,
                    Some(key.to_string()),
                    format!("must be a number, found `{}`", shown(raw)),
                ),
            },
            "cells" => json_cells(&mut builder, bytes, member.value),
            _ => builder.problems.add(
                line,
                Some(shown(key.as_bytes())),
                "unknown field: the fields are unit, default_rate and cells".to_string(),
            ),
        }
        if known {
            seen.push(key.to_string());
        }
    }
    if !seen.iter().any(|k| k == "cells") {
        builder.problems.add(
            None,
            Some("cells".to_string()),
            format!("is missing: list the cells as [{CELL_EXAMPLE}, ...] (the list may be empty)"),
        );
    }
    builder.finish()
}

/// Reads the `cells` list of a JSON upload into the builder.
fn json_cells(builder: &mut Builder, bytes: &[u8], cells: Span) {
    let Some(elements) = Elements::of(bytes, cells) else {
        builder.problems.add(
            Some(cells.line),
            Some("cells".to_string()),
            format!(
                "must be a list like [{CELL_EXAMPLE}], found `{}`",
                shown(cells.raw(bytes))
            ),
        );
        return;
    };
    for (index, element) in elements.enumerate() {
        let at = Origin {
            index,
            line: Some(element.line),
        };
        if !builder.admit(at) {
            break;
        }
        let Some(members) = Members::of(bytes, element) else {
            builder.problems.add(
                at.line,
                Some(format!("cells[{index}]")),
                format!(
                    "must be an object like {CELL_EXAMPLE}, found `{}`",
                    shown(element.raw(bytes))
                ),
            );
            continue;
        };
        // The outer `Option` says whether the key was there, the inner whether its value
        // was good (a bad one is reported where it is read).
        let (mut m, mut n, mut rate) = (None, None, None);
        for member in members {
            let raw = member.value.raw(bytes);
            match member.key.as_str() {
                "m" if m.is_none() => m = Some(json_whole(builder, at, "m", raw)),
                "n" if n.is_none() => n = Some(json_whole(builder, at, "n", raw)),
                "rate" if rate.is_none() => rate = Some(json_number(builder, at, "rate", raw)),
                key @ ("m" | "n" | "rate") => {
                    builder.cell_problem(at, key, "appears twice in this cell".to_string())
                }
                key => builder.problems.add(
                    at.line,
                    Some(format!("cells[{index}].{}", shown(key.as_bytes()))),
                    "unknown field: a cell has m, n and rate".to_string(),
                ),
            }
        }
        for (name, present) in [
            ("m", m.is_some()),
            ("n", n.is_some()),
            ("rate", rate.is_some()),
        ] {
            if !present {
                builder.cell_problem(at, name, "is missing".to_string());
            }
        }
        builder.add(at, m.flatten(), n.flatten(), rate.flatten());
    }
}

/// A JSON cell index, which must be written as a whole number.
fn json_whole(builder: &mut Builder, at: Origin, name: &str, raw: &[u8]) -> Option<u64> {
    match serde_json::from_slice::<u64>(raw) {
        Ok(value) => Some(value),
        Err(_) => {
            let message = format!("must be a whole number from 1, found `{}`", shown(raw));
            builder.cell_problem(at, name, message);
            None
        }
    }
}

/// A JSON rate, which must be written as a number (not as text).
fn json_number(builder: &mut Builder, at: Origin, name: &str, raw: &[u8]) -> Option<f64> {
    let value = json_f64(raw);
    if value.is_none() {
        let message = format!("must be a number, found `{}`", shown(raw));
        builder.cell_problem(at, name, message);
    }
    value
}

/// A JSON number, read exactly; `None` for any other value.
///
/// serde_json's own float reading (without its `float_roundtrip` feature) can be one unit
/// in the last place off, and then a rate would not survive a GET and a PUT. Rust's parser
/// is correctly rounded, and JSON's number syntax is a subset of what it reads. A number too
/// large for `f64` reads as infinity, which the rate check then rejects by name.
fn json_f64(raw: &[u8]) -> Option<f64> {
    if !matches!(raw.first(), Some(b'-' | b'0'..=b'9')) {
        return None;
    }
    std::str::from_utf8(raw).ok()?.parse().ok()
}

/// Whether text that claims to be JSON, and is not, starts like CSV: a first line with
/// commas and none of JSON's colons or brackets.
fn looks_like_csv(text: &str) -> bool {
    let first = text.trim_start().lines().next().unwrap_or_default();
    first.contains(',') && !first.contains(':') && !first.starts_with(['{', '['])
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{MAX, cell, grid};
    use super::super::parse_csv;
    use super::*;

    #[test]
    fn pretty_printed_json_reports_the_line_of_each_element() {
        let g = grid(3, 2);
        let json = br#"{
  "unit": "kg/ha",
  "cells": [
    { "m": 1, "n": 1, "rate": 180 },
    {
      "m": 2,
      "n": 1,
      "rate": -3
    },
    { "m": 3, "n": "two", "rate": 1 }
  ],
  "extra": { "nested": ["]", "}", "\"{"] },
  "last": 1
}"#;
        let BadLines(problems) = parse_json(&g, json, MAX).expect_err("bad");
        let got: Vec<_> = problems
            .iter()
            .map(|p| (p.line, p.field.clone().unwrap_or_default()))
            .collect();
        assert_eq!(
            got,
            [
                (Some(5), "cells[1].rate".to_string()),
                (Some(10), "cells[2].n".to_string()),
                (Some(12), "extra".to_string()),
                (Some(13), "last".to_string()),
            ],
            "{problems:#?}"
        );
    }

    #[test]
    fn what_get_returns_put_accepts() {
        let g = grid(3, 2);
        let p = Prescription::from_cells(
            &g,
            "L/ha",
            12.5,
            [(cell(3, 1), 0.25), (cell(1, 2), 40.0)],
            MAX,
        )
        .expect("good");
        let json = serde_json::to_string(&p).expect("serialises");
        assert_eq!(
            json,
            r#"{"unit":"L/ha","default_rate":12.5,"cells":[{"m":1,"n":2,"rate":40.0},{"m":3,"n":1,"rate":0.25}]}"#
        );
        assert_eq!(parse_json(&g, json.as_bytes(), MAX), Ok(p.clone()));
        assert_eq!(p.to_csv(), "m,n,rate\n1,2,40\n3,1,0.25\n");
        assert_eq!(
            parse_csv(&g, p.to_csv().as_bytes(), "L/ha", 12.5, MAX),
            Ok(p.clone())
        );

        // A uniform prescription has no cells, and that too reads back.
        let u = Prescription::uniform(&g, "kg/ha", 150.0, MAX).expect("good");
        let json = serde_json::to_string(&u).expect("serialises");
        assert_eq!(json, r#"{"unit":"kg/ha","default_rate":150.0,"cells":[]}"#);
        assert_eq!(parse_json(&g, json.as_bytes(), MAX), Ok(u));
    }
}
