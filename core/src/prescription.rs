//! Prescriptions: the rate to apply in every cell of a field grid.
//!
//! Agronomy software exports a prescription either as CSV (a header `m,n,rate`, then one
//! cell a line) or as JSON
//! (`{"unit":"kg/ha","default_rate":150,"cells":[{"m":1,"n":1,"rate":180}]}`). This module
//! checks such an upload against the field's [`FieldGrid`] and answers either a whole,
//! checked [`Prescription`] or every problem it found, each on the line the user's editor
//! shows. It never answers part of a prescription: the parsers return
//! `Result<Prescription, BadLines>`, so a caller that got problems has nothing it could
//! store by mistake. A cell the upload leaves out takes the default rate (0 when none).
//!
//! Decisions the contract leaves open, made here and tested here:
//!
//! - CSV header: the three columns `m`, `n` and `rate`, each exactly once, in any order,
//!   compared case-insensitively after trimming. Any other column is rejected by name, so a
//!   column the user meant to matter never disappears silently.
//! - CSV lines that are empty or hold only commas and spaces (spreadsheets write them) are
//!   skipped. They still count for line numbers, which are the editor's, header line 1.
//! - A UTF-8 byte-order mark at the start of either kind of file is ignored.
//! - `m` and `n` must be written as whole numbers (`1`, not `1.0` or `"1"`) in both formats.
//! - A rate of `-0` is stored as 0. A rate, the default rate included, must be finite, not
//!   negative and at most the ceiling `max_rate` every parser and constructor takes as its
//!   last argument: the server passes its configured ceiling (`WHEELGRID_MAX_RATE`, by
//!   default [`crate::limits::DEFAULT_MAX_RATE`] per ha) for an upload, and
//!   `f64::INFINITY`, which means no ceiling, when it reads back a document it stored
//!   under a ceiling that may since have changed. A rate above the ceiling is refused like
//!   a negative one, on its line or `cells[i]`. The ceiling is per hectare in whatever
//!   unit the prescription has: units vary too much (kg, L, seeds) for one limit per unit
//!   to be known here, so the caller chooses.
//! - A JSON upload must have `cells`, though the list may be empty: that is a uniform
//!   prescription, and it is what [`Prescription::uniform`] serialises to. A CSV upload
//!   with a header and no cells is rejected: its rows were most likely lost on export.
//! - JSON problems about `cells[i]` are reported on the line where that element starts;
//!   top-level fields on the line of their key. A key repeated within one object is
//!   rejected, since JSON readers disagree on which copy wins.
//! - `unit`: at most [`MAX_UNIT_CHARS`] characters, ending in `/ha` after a non-empty
//!   product unit without spaces at its ends (`kg/ha`, `L/ha`, `kg N/ha`).
//! - At most [`MAX_PROBLEMS`] problems are listed, then one line counts the rest; and a
//!   list of more cells than the field has stops being read at the first extra cell.

use crate::grid::FieldGrid;
use crate::limits::above_ceiling;
use crate::units::CellIndex;
use crate::validate::{BadLines, LineProblem, number};
use serde::Serialize;
use serde::ser::{SerializeStruct, Serializer};

/// The unit of a JSON upload that names none.
pub const DEFAULT_UNIT: &str = "kg/ha";
/// The longest unit accepted, in characters.
pub const MAX_UNIT_CHARS: usize = 16;
/// How many problems an answer lists before it only counts the rest, so that a garbage
/// upload does not produce an answer larger than itself.
pub const MAX_PROBLEMS: usize = 1000;

/// The columns of a CSV upload.
const CSV_COLUMNS: [&str; 3] = ["m", "n", "rate"];
/// What a JSON cell looks like, for messages.
const CELL_EXAMPLE: &str = r#"{"m":1,"n":1,"rate":180}"#;
/// How much of a bad value a message quotes.
const SHOWN_CHARS: usize = 40;

/// A checked prescription: a rate for every cell of one field grid.
///
/// Made only by [`parse_csv`], [`parse_json`], [`Prescription::from_cells`] and
/// [`Prescription::uniform`]. It keeps a copy of the grid it was checked against, so
/// [`Prescription::rate`] needs no grid. When a field's grid changes, [`Prescription::fits`]
/// says so, and the stored form must be checked again with [`parse_json`]. The rate
/// ceiling it was checked under is not kept: a job holds its own
/// ([`crate::job::JobConfig::max_rate`]) and refuses a cell above it.
///
/// It serialises to the JSON upload shape (`unit`, `default_rate`, and the cells given
/// explicitly), so what a GET returns a PUT accepts.
#[derive(Debug, Clone, PartialEq)]
pub struct Prescription {
    grid: FieldGrid,
    unit: String,
    default_rate: f64,
    /// The rate of every cell, defaults included, in [`FieldGrid::cell_offset`] order.
    rates: Vec<f64>,
    /// Whether each cell was given rather than left to the default, in the same order.
    given: Vec<bool>,
}

/// One cell given explicitly, in the shape of a JSON upload's `cells` element.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PrescribedCell {
    /// Along the rows, from 1.
    pub m: u32,
    /// Across the rows, from 1.
    pub n: u32,
    /// The rate, in the prescription's unit.
    pub rate: f64,
}

impl PrescribedCell {
    /// The cell this rate is for.
    pub fn cell(&self) -> CellIndex {
        CellIndex {
            m: self.m,
            n: self.n,
        }
    }
}

/// What a good upload answers: the figures an operator checks before driving out.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Number of cells in the field.
    pub cells: usize,
    /// Number of cells the prescription gives a rate for; the others take the default.
    pub explicit_cells: usize,
    /// Lowest rate of any cell, defaults included.
    pub min_rate: f64,
    /// Highest rate of any cell, defaults included.
    pub max_rate: f64,
    /// Mean rate over every cell of the field, defaults included.
    pub mean_rate: f64,
    /// Product needed for the whole field, in `product_unit`: the sum over cells of rate
    /// times cell area.
    pub total_product: f64,
    /// The unit of `total_product`: the part of `unit` before `/ha` (`kg`).
    pub product_unit: String,
    /// The unit of the rates (`kg/ha`).
    pub unit: String,
    /// The rate of cells the prescription leaves out.
    pub default_rate: f64,
    /// Area of the field, hectares.
    pub area_ha: f64,
}

impl Prescription {
    /// The same rate in every cell of the field, at most `max_rate`.
    ///
    /// The rate is checked as a default rate and, like the unit, named so in a problem.
    pub fn uniform(
        grid: &FieldGrid,
        unit: &str,
        rate: f64,
        max_rate: f64,
    ) -> Result<Prescription, BadLines> {
        Prescription::from_cells(grid, unit, rate, [], max_rate)
    }

    /// A prescription from a list of cells, checked as an upload would be, every rate at
    /// most `max_rate` (`f64::INFINITY` for no ceiling): a problem names its cell as
    /// `cells[i]` by its place in the list, with no line.
    pub fn from_cells(
        grid: &FieldGrid,
        unit: &str,
        default_rate: f64,
        cells: impl IntoIterator<Item = (CellIndex, f64)>,
        max_rate: f64,
    ) -> Result<Prescription, BadLines> {
        let mut builder = Builder::new(grid, Source::List, max_rate);
        builder.set_unit(None, unit);
        builder.set_default_rate(None, default_rate);
        for (index, (cell, rate)) in cells.into_iter().enumerate() {
            let at = Origin { index, line: None };
            if !builder.admit(at) {
                break;
            }
            builder.add(at, Some(cell.m.into()), Some(cell.n.into()), Some(rate));
        }
        builder.finish()
    }

    /// The grid this prescription was checked against.
    pub fn grid(&self) -> &FieldGrid {
        &self.grid
    }

    /// Whether this prescription was checked against exactly `grid`. When it was not (the
    /// field's cells were resized or renumbered), its rates may mean other places.
    pub fn fits(&self, grid: &FieldGrid) -> bool {
        self.grid == *grid
    }

    /// The unit of the rates (`kg/ha`).
    pub fn unit(&self) -> &str {
        &self.unit
    }

    /// The unit of product, the part of the unit before `/ha` (`kg`).
    pub fn product_unit(&self) -> &str {
        self.unit.strip_suffix("/ha").unwrap_or(&self.unit)
    }

    /// The rate of cells the prescription leaves out.
    pub fn default_rate(&self) -> f64 {
        self.default_rate
    }

    /// The rate to apply in `cell`; `None` when the cell is not one of the field's.
    pub fn rate(&self, cell: CellIndex) -> Option<f64> {
        let offset = self.grid.cell_offset(cell)?;
        self.rates.get(offset).copied()
    }

    /// The cells given explicitly, in [`FieldGrid::cell_offset`] order.
    pub fn cells(&self) -> impl Iterator<Item = PrescribedCell> + '_ {
        self.grid
            .cells()
            .zip(self.rates.iter().zip(&self.given))
            .filter(|(_, (_, given))| **given)
            .map(|(cell, (rate, _))| PrescribedCell {
                m: cell.m,
                n: cell.n,
                rate: *rate,
            })
    }

    /// How many cells are given explicitly.
    pub fn explicit_cells(&self) -> usize {
        self.given.iter().filter(|given| **given).count()
    }

    /// The explicit cells as CSV text that [`parse_csv`] reads back, given the same unit
    /// and default rate (CSV has no place for them).
    pub fn to_csv(&self) -> String {
        let mut text = String::from("m,n,rate\n");
        for cell in self.cells() {
            // `f64`'s Display writes the shortest text that reads back as the same number.
            text.push_str(&format!("{},{},{}\n", cell.m, cell.n, cell.rate));
        }
        text
    }

    /// The figures of the whole field: counts, lowest, highest and mean rate, and the
    /// product needed.
    pub fn summary(&self) -> Summary {
        let cells = self.rates.len();
        let sum: f64 = self.rates.iter().sum();
        let cell_area_ha = self.grid.cell_area_ha();
        Summary {
            cells,
            explicit_cells: self.explicit_cells(),
            min_rate: self.rates.iter().copied().fold(f64::INFINITY, f64::min),
            max_rate: self.rates.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            // A field has at least one cell, so this never divides by zero.
            mean_rate: sum / cells as f64,
            // Every cell has the same area, so the total is the sum of rates times it.
            total_product: sum * cell_area_ha,
            product_unit: self.product_unit().to_string(),
            unit: self.unit.clone(),
            default_rate: self.default_rate,
            area_ha: self.grid.area_ha(),
        }
    }
}

/// The compact form a prescription is stored in (`Prescription::to_stored`): every
/// cell's rate in [`FieldGrid::cell_offset`] order as runs of equal rates, `null` for
/// cells left to the default. A zone map of a million cells is a few thousand runs
/// (kilobytes) where the upload form lists every cell (megabytes); writing it holds the
/// database's write lock, which the bridges' log needs too, for that much less.
#[derive(Serialize, serde::Deserialize)]
struct Stored {
    format: String,
    unit: String,
    default_rate: f64,
    runs: Vec<(usize, Option<f64>)>,
}

/// The value of [`Stored::format`].
const STORED_FORMAT: &str = "runs";

impl Prescription {
    /// The compact stored form: runs of equal rates over every cell, in
    /// [`FieldGrid::cell_offset`] order. [`Prescription::from_stored`] reads it back.
    pub fn to_stored(&self) -> String {
        let mut runs: Vec<(usize, Option<f64>)> = Vec::new();
        for (rate, given) in self.rates.iter().zip(&self.given) {
            let this = given.then_some(*rate);
            match runs.last_mut() {
                Some((count, last)) if *last == this => *count += 1,
                _ => runs.push((1, this)),
            }
        }
        let stored = Stored {
            format: STORED_FORMAT.to_string(),
            unit: self.unit.clone(),
            default_rate: self.default_rate,
            runs,
        };
        serde_json::to_string(&stored).unwrap_or_default()
    }

    /// A stored prescription read back for `grid`: the compact form of
    /// [`Prescription::to_stored`], or the upload form (what earlier versions stored).
    /// It was checked when it was uploaded, so only its shape is checked here, with no
    /// rate ceiling (a job refuses a rate above its own as it meters).
    pub fn from_stored(grid: &FieldGrid, text: &[u8]) -> Result<Prescription, BadLines> {
        let stored: Stored = match serde_json::from_slice(text) {
            Ok(stored) => stored,
            Err(_) => return parse_json(grid, text, f64::INFINITY),
        };
        let bad = |message: String| Err(BadLines::whole_file(message));
        if stored.format != STORED_FORMAT {
            return bad(format!(
                "a stored prescription of format '{}'",
                stored.format
            ));
        }
        if let Some(message) = unit_problem(&stored.unit) {
            return bad(format!("unit: {message}"));
        }
        if !stored.default_rate.is_finite() || stored.default_rate < 0.0 {
            return bad(format!("default_rate: {}", stored.default_rate));
        }
        let cells = grid.cell_count();
        let total = stored
            .runs
            .iter()
            .fold(0usize, |sum, (count, _)| sum.saturating_add(*count));
        if total != cells {
            return bad(format!(
                "the stored runs cover {total} cells; the field has {cells}"
            ));
        }
        let mut rates = Vec::with_capacity(cells);
        let mut given = Vec::with_capacity(cells);
        for (count, rate) in stored.runs {
            if let Some(r) = rate
                && (!r.is_finite() || r < 0.0)
            {
                return bad(format!("a stored rate of {r}"));
            }
            rates.extend(std::iter::repeat_n(
                rate.unwrap_or(stored.default_rate),
                count,
            ));
            given.extend(std::iter::repeat_n(rate.is_some(), count));
        }
        Ok(Prescription {
            grid: grid.clone(),
            unit: stored.unit,
            default_rate: stored.default_rate,
            rates,
            given,
        })
    }
}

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

/// Reads a CSV upload (`text/csv`): a header `m,n,rate`, then one cell a line, every rate
/// at most `max_rate` (`f64::INFINITY` for no ceiling).
///
/// CSV has no place for the unit and the default rate, so the caller passes them (from the
/// request) and they are checked like the file, named `unit` and `default_rate`.
pub fn parse_csv(
    grid: &FieldGrid,
    text: &[u8],
    unit: &str,
    default_rate: f64,
    max_rate: f64,
) -> Result<Prescription, BadLines> {
    let text = upload_text(text)?;
    if looks_like_json(text) {
        return Err(BadLines::whole_file(
            "not CSV: this looks like JSON; send it as application/json",
        ));
    }
    let mut builder = Builder::new(grid, Source::Csv, max_rate);
    builder.set_unit(None, unit);
    builder.set_default_rate(None, default_rate);

    // The header is read as a record like any other so that its line is known, and rows
    // of the wrong length are read too so that they can be reported, not fatal.
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let mut record = csv::StringRecord::new();

    if !next_line(&mut reader, &mut record, &mut builder.problems) {
        builder.problems.add(
            None,
            None,
            "has no header line: the first line must be m,n,rate".to_string(),
        );
        return builder.finish();
    }
    let header_line = line_of(text.as_bytes(), &record);
    let columns = match csv_columns(&record) {
        Ok(columns) => columns,
        Err(messages) => {
            for message in messages {
                builder.problems.add(header_line, None, message);
            }
            return Err(builder.problems.into_bad_lines());
        }
    };

    let mut rows = 0;
    while next_line(&mut reader, &mut record, &mut builder.problems) {
        let at = Origin {
            index: rows,
            line: line_of(text.as_bytes(), &record),
        };
        rows += 1;
        if !builder.admit(at) {
            break;
        }
        if record.len() != CSV_COLUMNS.len() {
            builder
                .problems
                .add(at.line, None, wrong_columns(record.len()));
            continue;
        }
        let m = csv_whole(&mut builder, at, "m", record.get(columns.m));
        let n = csv_whole(&mut builder, at, "n", record.get(columns.n));
        let rate = csv_number(&mut builder, at, "rate", record.get(columns.rate));
        builder.add(at, m, n, rate);
    }
    if rows == 0 {
        builder.problems.add(
            None,
            None,
            "has a header but no cells: give at least one line m,n,rate".to_string(),
        );
    }
    builder.finish()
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

/// A CSV cell index.
fn csv_whole(builder: &mut Builder, at: Origin, name: &str, text: Option<&str>) -> Option<u64> {
    let text = text.unwrap_or_default();
    if text.is_empty() {
        builder.cell_problem(at, name, "is empty; give a whole number from 1".to_string());
        return None;
    }
    match text.parse::<u64>() {
        Ok(value) => Some(value),
        Err(_) => {
            let message = format!(
                "must be a whole number from 1, found `{}`",
                shown(text.as_bytes())
            );
            builder.cell_problem(at, name, message);
            None
        }
    }
}

/// A CSV rate.
fn csv_number(builder: &mut Builder, at: Origin, name: &str, text: Option<&str>) -> Option<f64> {
    let text = text.unwrap_or_default();
    if text.is_empty() {
        builder.cell_problem(at, name, "is empty; give a number".to_string());
        return None;
    }
    match text.parse::<f64>() {
        Ok(value) => Some(value),
        Err(_) => {
            let message = format!("must be a number, found `{}`", shown(text.as_bytes()));
            builder.cell_problem(at, name, message);
            None
        }
    }
}

/// Which column of a CSV upload holds each of m, n and rate.
struct Columns {
    m: usize,
    n: usize,
    rate: usize,
}

/// The columns a CSV header names, or what is wrong with it (never an empty list).
fn csv_columns(header: &csv::StringRecord) -> Result<Columns, Vec<String>> {
    let names: Vec<String> = header.iter().map(str::to_lowercase).collect();
    if names.iter().all(|name| name.parse::<f64>().is_ok()) {
        return Err(vec![format!(
            "the first line must be the header m,n,rate; found `{}`, which looks like a cell",
            shown(names.join(",").as_bytes())
        )]);
    }
    let mut messages = Vec::new();
    for (i, name) in names.iter().enumerate() {
        if name.is_empty() {
            messages.push(format!(
                "column {} has no name (a trailing comma?); the columns are m, n and rate",
                i + 1
            ));
        } else if !CSV_COLUMNS.contains(&name.as_str()) {
            messages.push(format!(
                "unknown column `{}`; the columns are m, n and rate",
                shown(name.as_bytes())
            ));
        } else if names.iter().take(i).any(|earlier| earlier == name) {
            messages.push(format!("column `{name}` appears twice"));
        }
    }
    let find = |wanted: &str| names.iter().position(|name| name == wanted);
    for wanted in CSV_COLUMNS {
        if find(wanted).is_none() {
            messages.push(format!(
                "missing column `{wanted}`; the header must be m,n,rate"
            ));
        }
    }
    match (find("m"), find("n"), find("rate")) {
        (Some(m), Some(n), Some(rate)) if messages.is_empty() => Ok(Columns { m, n, rate }),
        _ => Err(messages),
    }
}

/// The problem with a CSV line of the wrong length.
fn wrong_columns(found: usize) -> String {
    let mut message = format!("expected 3 columns (m,n,rate), found {found}");
    if found == 4 {
        // The likeliest cause of one column too many is a rate written as `180,5`.
        message.push_str("; if a rate has a decimal comma, write it with a point (180.5)");
    }
    message
}

/// Reads the next CSV line that is not blank into `record`; false at the end of the file,
/// or at a line that cannot be read (which is reported).
fn next_line(
    reader: &mut csv::Reader<&[u8]>,
    record: &mut csv::StringRecord,
    problems: &mut Problems,
) -> bool {
    loop {
        match reader.read_record(record) {
            Ok(false) => return false,
            Ok(true) if record.iter().all(str::is_empty) => continue,
            Ok(true) => return true,
            Err(error) => {
                let line = error.position().map(|p| p.line());
                problems.add(line, None, format!("cannot be read as CSV: {error}"));
                return false;
            }
        }
    }
}

/// The editor's line number of a CSV record: the line it starts on.
///
/// csv reports where it began reading a record, which is before any empty lines it
/// skipped on the way (and, after a CRLF, at its LF), so those are stepped over here.
fn line_of(text: &[u8], record: &csv::StringRecord) -> Option<u64> {
    let position = record.position()?;
    let start = usize::try_from(position.byte()).ok()?;
    let skipped = text
        .get(start..)
        .unwrap_or_default()
        .iter()
        .take_while(|&&b| b == b'\r' || b == b'\n')
        .filter(|&&b| b == b'\n')
        .count();
    Some(position.line() + skipped as u64)
}

/// The text of an upload, after the checks that apply to a whole file of either kind.
fn upload_text(bytes: &[u8]) -> Result<&str, BadLines> {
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

/// Whether text that claims to be CSV starts like JSON.
fn looks_like_json(text: &str) -> bool {
    text.trim_start().starts_with(['{', '['])
}

/// Whether text that claims to be JSON, and is not, starts like CSV: a first line with
/// commas and none of JSON's colons or brackets.
fn looks_like_csv(text: &str) -> bool {
    let first = text.trim_start().lines().next().unwrap_or_default();
    first.contains(',') && !first.contains(':') && !first.starts_with(['{', '['])
}

/// A bad value as a message quotes it: lossily decoded, and cut short when long.
fn shown(raw: &[u8]) -> String {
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
fn rate_problem(rate: f64, max_rate: f64) -> Option<String> {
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
fn unit_problem(unit: &str) -> Option<String> {
    let chars = unit.chars().count();
    let product = unit.strip_suffix("/ha").unwrap_or_default();
    if unit.is_empty() {
        Some("must not be empty; use a unit per hectare such as kg/ha".to_string())
    } else if chars > MAX_UNIT_CHARS {
        Some(format!(
            "must be at most {MAX_UNIT_CHARS} characters, found {chars}"
        ))
    } else if product.is_empty()
        || product.trim() != product
        || product.chars().any(char::is_control)
    {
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
struct Problems {
    kept: Vec<LineProblem>,
    more: usize,
}

impl Problems {
    fn add(&mut self, line: Option<u64>, field: Option<String>, message: String) {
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

    fn is_empty(&self) -> bool {
        self.kept.is_empty()
    }

    /// Every problem as the answer to the upload.
    fn into_bad_lines(mut self) -> BadLines {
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

/// What the cells came from, which decides how a problem names a cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    /// A CSV file: a problem names the column, on the line.
    Csv,
    /// A JSON file: a problem names the path, `cells[3].rate`, on the element's line.
    Json,
    /// A list in code: a problem names the path, with no line.
    List,
}

/// Where one listed cell came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Origin {
    /// Its place in the list, from 0.
    index: usize,
    /// Its line in the file, when there is a file.
    line: Option<u64>,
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
struct Builder<'g> {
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
    problems: Problems,
}

impl<'g> Builder<'g> {
    fn new(grid: &'g FieldGrid, source: Source, max_rate: f64) -> Self {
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

    fn cell_problem(&mut self, at: Origin, name: &str, message: String) {
        let field = self.source.field(at, name);
        self.problems.add(at.line, Some(field), message);
    }

    fn set_unit(&mut self, line: Option<u64>, unit: &str) {
        if let Some(message) = unit_problem(unit) {
            self.problems.add(line, Some("unit".to_string()), message);
        }
        self.unit = unit.to_string();
    }

    fn set_default_rate(&mut self, line: Option<u64>, rate: f64) {
        match rate_problem(rate, self.max_rate) {
            Some(message) => self
                .problems
                .add(line, Some("default_rate".to_string()), message),
            None => self.default_rate = without_negative_zero(rate),
        }
    }

    /// Counts one more listed cell; false, with a problem, once the list is longer than
    /// the field has cells, since such a list must repeat or stray and reading on would
    /// only cost time.
    fn admit(&mut self, at: Origin) -> bool {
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
    fn add(&mut self, at: Origin, m: Option<u64>, n: Option<u64>, rate: Option<f64>) {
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
        match rate_problem(rate, self.max_rate) {
            Some(message) => {
                self.cell_problem(at, "rate", message);
                None
            }
            None => Some(without_negative_zero(rate)),
        }
    }

    /// The prescription, or every problem found.
    fn finish(self) -> Result<Prescription, BadLines> {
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

/// `-0` as 0, so that a stored rate never prints as `-0`.
fn without_negative_zero(rate: f64) -> f64 {
    if rate == 0.0 { 0.0 } else { rate }
}

/// Where a JSON value sits in the text: its bytes, and the line it starts on.
#[derive(Debug, Clone, Copy)]
struct Span {
    start: usize,
    end: usize,
    line: u64,
}

impl Span {
    fn raw<'t>(&self, text: &'t [u8]) -> &'t [u8] {
        text.get(self.start..self.end).unwrap_or_default()
    }
}

/// A reading position in JSON text that serde_json has accepted, counting lines as it
/// goes. serde_json tells no positions of the values it reads, so this finds them; it
/// relies on the text being valid JSON only to be right, never to be safe: on any text it
/// stops without panicking.
struct Cursor<'t> {
    text: &'t [u8],
    pos: usize,
    line: u64,
}

impl<'t> Cursor<'t> {
    fn new(text: &'t [u8]) -> Self {
        Cursor {
            text,
            pos: 0,
            line: 1,
        }
    }

    /// A cursor just inside the bracket that opens `span`.
    fn inside(text: &'t [u8], span: Span) -> Self {
        Cursor {
            text,
            pos: span.start + 1,
            line: span.line,
        }
    }

    fn peek(&self) -> Option<u8> {
        self.text.get(self.pos).copied()
    }

    fn bump(&mut self) {
        if let Some(byte) = self.peek() {
            if byte == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
    }

    fn skip_space(&mut self) {
        while matches!(self.peek(), Some(b' ' | b'\t' | b'\r' | b'\n')) {
            self.bump();
        }
    }

    /// Skips a string, at its opening quote.
    fn skip_string(&mut self) {
        self.bump();
        while let Some(byte) = self.peek() {
            self.bump();
            match byte {
                b'\\' => self.bump(),
                b'"' => return,
                _ => {}
            }
        }
    }

    /// Skips one value, at its first byte, and answers where it was.
    fn skip_value(&mut self) -> Span {
        let start = self.pos;
        let line = self.line;
        match self.peek() {
            Some(b'"') => self.skip_string(),
            Some(b'{' | b'[') => {
                let mut depth = 0usize;
                while let Some(byte) = self.peek() {
                    match byte {
                        b'"' => {
                            self.skip_string();
                            continue;
                        }
                        b'{' | b'[' => depth += 1,
                        b'}' | b']' => {
                            depth = depth.saturating_sub(1);
                            if depth == 0 {
                                self.bump();
                                break;
                            }
                        }
                        _ => {}
                    }
                    self.bump();
                }
            }
            _ => {
                while let Some(byte) = self.peek() {
                    if matches!(byte, b',' | b'}' | b']' | b' ' | b'\t' | b'\r' | b'\n') {
                        break;
                    }
                    self.bump();
                }
            }
        }
        Span {
            start,
            end: self.pos,
            line,
        }
    }
}

/// One `"key": value` of a JSON object.
struct Member {
    key: String,
    /// The line of the key.
    line: u64,
    value: Span,
}

/// The members of a JSON object, in the order of the text, read one at a time so that a
/// huge object costs no memory.
struct Members<'t> {
    cursor: Cursor<'t>,
}

impl<'t> Members<'t> {
    /// The members of the value at `span`, if it is an object.
    fn of(text: &'t [u8], span: Span) -> Option<Self> {
        (text.get(span.start) == Some(&b'{')).then(|| Members {
            cursor: Cursor::inside(text, span),
        })
    }
}

impl Iterator for Members<'_> {
    type Item = Member;

    fn next(&mut self) -> Option<Member> {
        let c = &mut self.cursor;
        c.skip_space();
        if c.peek() == Some(b',') {
            c.bump();
            c.skip_space();
        }
        if c.peek() != Some(b'"') {
            return None;
        }
        let key = c.skip_value();
        let raw = key.raw(c.text);
        // The key was accepted by serde_json, so this decodes; the fallback only keeps
        // the scan total.
        let name = serde_json::from_slice::<String>(raw)
            .unwrap_or_else(|_| String::from_utf8_lossy(raw).into_owned());
        c.skip_space();
        if c.peek() != Some(b':') {
            return None;
        }
        c.bump();
        c.skip_space();
        let value = c.skip_value();
        (value.start < value.end).then_some(Member {
            key: name,
            line: key.line,
            value,
        })
    }
}

/// The elements of a JSON list, in order, read one at a time.
struct Elements<'t> {
    cursor: Cursor<'t>,
}

impl<'t> Elements<'t> {
    /// The elements of the value at `span`, if it is a list.
    fn of(text: &'t [u8], span: Span) -> Option<Self> {
        (text.get(span.start) == Some(&b'[')).then(|| Elements {
            cursor: Cursor::inside(text, span),
        })
    }
}

impl Iterator for Elements<'_> {
    type Item = Span;

    fn next(&mut self) -> Option<Span> {
        let c = &mut self.cursor;
        c.skip_space();
        if c.peek() == Some(b',') {
            c.bump();
            c.skip_space();
        }
        if matches!(c.peek(), None | Some(b']')) {
            return None;
        }
        let value = c.skip_value();
        (value.start < value.end).then_some(value)
    }
}

#[cfg(test)]
mod stored_tests {
    use super::*;
    use crate::grid::GridSpec;

    fn grid(along: u32, across: u32) -> FieldGrid {
        FieldGrid::new(GridSpec {
            cell_length_m: 10.0,
            cell_width_m: 3.6,
            lean_deg: 0.0,
            cells_along: along,
            cells_across: across,
        })
        .expect("grid")
    }

    #[test]
    fn the_stored_form_reads_back_the_same_and_a_zone_map_is_small() {
        let g = grid(1000, 1000);
        // A disc of 180 in a default of 150, as a polygon upload gives.
        let cells = g.cells().filter_map(|c| {
            let (dm, dn) = (f64::from(c.m) - 500.0, f64::from(c.n) - 500.0);
            (dm * dm + dn * dn < 400.0 * 400.0).then_some((c, 180.0))
        });
        let p = Prescription::from_cells(&g, "kg/ha", 150.0, cells, f64::INFINITY).expect("valid");
        let stored = p.to_stored();
        assert!(stored.len() < 40_000, "{} bytes", stored.len());
        let upload_form = serde_json::to_string(&p).expect("json");
        assert!(
            upload_form.len() > 10_000_000,
            "{} bytes",
            upload_form.len()
        );
        assert_eq!(
            Prescription::from_stored(&g, stored.as_bytes()).expect("reads"),
            p
        );
    }

    #[test]
    fn the_upload_form_of_earlier_versions_is_read_too() {
        let g = grid(7, 2);
        let text = br#"{"unit":"kg/ha","default_rate":90,"cells":[{"m":2,"n":1,"rate":180}]}"#;
        let p = Prescription::from_stored(&g, text).expect("reads");
        assert_eq!(p, parse_json(&g, text, f64::INFINITY).expect("parses"));
        assert_eq!(
            Prescription::from_stored(&g, p.to_stored().as_bytes()).expect("reads"),
            p
        );
    }

    #[test]
    fn a_stored_form_that_does_not_fit_the_grid_is_refused() {
        let p = Prescription::uniform(&grid(7, 2), "kg/ha", 150.0, f64::INFINITY).expect("valid");
        let err = Prescription::from_stored(&grid(7, 3), p.to_stored().as_bytes())
            .expect_err("14 cells are not 21");
        assert!(err.to_string().contains("14 cells"), "{err}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridSpec;
    use crate::limits::DEFAULT_MAX_RATE;
    use proptest::prelude::*;

    /// The ceiling of most tests: the contract's default.
    const MAX: f64 = DEFAULT_MAX_RATE;

    /// A grid of 40 m x 20 m cells, 0.08 ha each.
    fn grid(along: u32, across: u32) -> FieldGrid {
        FieldGrid::new(GridSpec {
            cell_length_m: 40.0,
            cell_width_m: 20.0,
            lean_deg: 0.0,
            cells_along: along,
            cells_across: across,
        })
        .expect("valid grid")
    }

    fn cell(m: u32, n: u32) -> CellIndex {
        CellIndex { m, n }
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
    }

    /// An upload of the bad-input catalogue.
    enum Upload {
        Csv(&'static [u8]),
        Json(&'static [u8]),
    }

    /// Checks that `input`, on a field 3 cells along by 2 across, is rejected with exactly
    /// the problems `expected`: each a line and a fragment of `field: message`.
    fn check(input: Upload, expected: &[(Option<u64>, &str)]) {
        let g = grid(3, 2);
        let (text, result) = match input {
            Upload::Csv(text) => (text, parse_csv(&g, text, "kg/ha", 0.0, MAX)),
            Upload::Json(text) => (text, parse_json(&g, text, MAX)),
        };
        let input = String::from_utf8_lossy(text);
        let problems = match result {
            Ok(p) => panic!("accepted {input:?} as {p:?}"),
            Err(BadLines(problems)) => problems,
        };
        let got: Vec<(Option<u64>, String)> = problems
            .iter()
            .map(|p| match &p.field {
                Some(field) => (p.line, format!("{field}: {}", p.message)),
                None => (p.line, p.message.clone()),
            })
            .collect();
        assert_eq!(got.len(), expected.len(), "{input:?} gave {got:#?}");
        for ((line, text), (want_line, fragment)) in got.iter().zip(expected) {
            assert_eq!(line, want_line, "{input:?} gave {got:#?}");
            assert!(
                text.contains(fragment),
                "{input:?}: {text:?} lacks {fragment:?}"
            );
        }
    }

    #[test]
    fn bad_csv_is_rejected_with_every_line_named() {
        use Upload::Csv;
        check(Csv(b""), &[(None, "empty")]);
        check(Csv(b" \n\r\n "), &[(None, "empty")]);
        check(
            Csv(b"m,n,rate\n1,1,\xff\n"),
            &[(None, "not UTF-8 text (the first bad byte is on line 2)")],
        );
        check(Csv(b"\xff\xfem\0,\0n\0"), &[(None, "not UTF-8")]);
        check(Csv(b"m\0,\0n\0,\0r\0"), &[(None, "UTF-16")]);
        check(
            Csv(br#"{"cells":[]}"#),
            &[(None, "not CSV: this looks like JSON")],
        );
        check(Csv(b"m,n,rate\n"), &[(None, "header but no cells")]);
        check(Csv(b",,\n , ,\n"), &[(None, "no header line")]);
        check(
            Csv(b"1,1,180\n2,1,90\n"),
            &[(Some(1), "must be the header m,n,rate; found `1,1,180`")],
        );
        check(
            Csv(b"m,n,rate,note\n1,1,5,x\n"),
            &[(Some(1), "unknown column `note`")],
        );
        check(Csv(b"m,n,rate,\n"), &[(Some(1), "column 4 has no name")]);
        check(Csv(b"m,n\n1,1\n"), &[(Some(1), "missing column `rate`")]);
        check(
            Csv(b"m,m,rate\n"),
            &[
                (Some(1), "column `m` appears twice"),
                (Some(1), "missing column `n`"),
            ],
        );
        check(
            Csv(b"m,n,rate\nx,1,5\n"),
            &[(Some(2), "m: must be a whole number from 1, found `x`")],
        );
        check(
            Csv(b"m,n,rate\n1.0,1,5\n"),
            &[(Some(2), "m: must be a whole number from 1, found `1.0`")],
        );
        check(Csv(b"m,n,rate\n-1,1,5\n"), &[(Some(2), "found `-1`")]);
        check(
            Csv(b"m,n,rate\n0,1,5\n"),
            &[(Some(2), "m: cells are counted from 1")],
        );
        check(Csv(b"m,n,rate\n,1,5\n"), &[(Some(2), "m: is empty")]);
        check(
            Csv(b"m,n,rate\n4,1,5\n"),
            &[(Some(2), "m: 4 is outside the field, which is 3 cells along")],
        );
        check(
            Csv(b"m,n,rate\n1,3,5\n"),
            &[(
                Some(2),
                "n: 3 is outside the field, which is 2 cells across",
            )],
        );
        check(
            Csv(b"m,n,rate\n1,99999999999999999999,5\n"),
            &[(Some(2), "n: must be a whole number")],
        );
        check(
            Csv(b"m,n,rate\n1,1,-5\n"),
            &[(Some(2), "rate: must not be negative, found -5")],
        );
        check(
            Csv(b"m,n,rate\n1,1,NaN\n"),
            &[(Some(2), "rate: must be a finite number, found NaN")],
        );
        check(
            Csv(b"m,n,rate\n1,1,inf\n"),
            &[(Some(2), "rate: must be a finite number, found inf")],
        );
        check(
            Csv(b"m,n,rate\n1,1,1e400\n"),
            &[(Some(2), "rate: must be a finite number")],
        );
        check(
            Csv(b"m,n,rate\n1,1,lots\n"),
            &[(Some(2), "rate: must be a number, found `lots`")],
        );
        check(Csv(b"m,n,rate\n1,1,\n"), &[(Some(2), "rate: is empty")]);
        check(
            Csv(b"m,n,rate\n1,1\n"),
            &[(Some(2), "expected 3 columns (m,n,rate), found 2")],
        );
        check(Csv(b"m,n,rate\n1,1,180,5\n"), &[(Some(2), "decimal comma")]);
        check(
            Csv(b"m,n,rate\n1,2,5\n2,1,5\n1,2,7\n"),
            &[(
                Some(4),
                "cell (1, 2) is repeated: it was first given on line 2",
            )],
        );
        // Blank and comma-only lines are skipped but still counted, as an editor counts.
        check(
            Csv(b"m,n,rate\n\n1,1,5\n,,\n\n9,1,5\n"),
            &[(Some(6), "m: 9 is outside")],
        );
        check(
            Csv(b"m,n,rate\r\n1,1,5\r\n1,x,5\r\n"),
            &[(Some(3), "n: must be a whole number")],
        );
        // A quoted field over two lines: the next record starts on line 4.
        check(
            Csv(b"m,n,rate\n\"a\nb\",1,5\n1,1,x\n"),
            &[(Some(2), "m: must be"), (Some(4), "rate: must be")],
        );
        check(
            Csv(b"m,n,rate\n1,1,1\n1,2,1\n2,1,1\n2,2,1\n3,1,1\n3,2,1\n1,1,1\n1,2,1\n"),
            &[(
                Some(8),
                "more cells than the field has: it has 6 (3 along by 2 across); stopped reading here",
            )],
        );
    }

    #[test]
    fn bad_json_is_rejected_with_every_path_named() {
        use Upload::Json;
        check(Json(b""), &[(None, "empty")]);
        check(Json(b"\xff{}"), &[(None, "not UTF-8")]);
        check(
            Json(b"m,n,rate\n1,1,180\n"),
            &[(None, "not JSON: this looks like CSV")],
        );
        check(
            Json(b"\"m\",\"n\",\"rate\"\n"),
            &[(None, "not JSON: this looks like CSV")],
        );
        check(
            Json(b"{\n\"cells\": [\n{\"m\":1 \"n\":1}\n]}"),
            &[(
                Some(3),
                "not valid JSON: expected `,` or `}` at line 3 column 8",
            )],
        );
        check(
            Json(b"{\"cells\":[]} x"),
            &[(Some(1), "trailing characters at line 1 column 14")],
        );
        check(
            Json(b"{\"cells\":[{\"m\":1,\"n\":1,\"rate\":1e400}]}"),
            &[(Some(1), "cells[0].rate: must be a finite number, found inf")],
        );
        check(
            Json(b"[1, 2]"),
            &[(None, "must be a JSON object like {\"unit\"")],
        );
        check(Json(b"{}"), &[(None, "cells: is missing")]);
        check(
            Json(b"{\"cells\":[],\n\"defualt_rate\":150}"),
            &[(
                Some(2),
                "defualt_rate: unknown field: the fields are unit, default_rate and cells",
            )],
        );
        check(
            Json(b"{\"unit\":\"kg\",\"cells\":[]}"),
            &[(
                Some(1),
                "unit: must be a unit per hectare such as kg/ha or L/ha, found `kg`",
            )],
        );
        check(
            Json(b"{\"unit\":\"/ha\",\"cells\":[]}"),
            &[(Some(1), "unit: must be a unit per hectare")],
        );
        check(
            Json(b"{\"unit\":\"\",\"cells\":[]}"),
            &[(Some(1), "unit: must not be empty")],
        );
        check(
            Json(b"{\"unit\":\"kilograms of urea/ha\",\"cells\":[]}"),
            &[(Some(1), "unit: must be at most 16 characters, found 20")],
        );
        check(
            Json(b"{\"unit\":5,\"cells\":[]}"),
            &[(
                Some(1),
                "unit: must be a string such as \"kg/ha\", found `5`",
            )],
        );
        check(
            Json(b"{\"default_rate\":-1,\"cells\":[]}"),
            &[(Some(1), "default_rate: must not be negative, found -1")],
        );
        check(
            Json(b"{\"default_rate\":\"150\",\"cells\":[]}"),
            &[(Some(1), "default_rate: must be a number, found `\"150\"`")],
        );
        check(
            Json(b"{\"default_rate\":null,\"cells\":[]}"),
            &[(Some(1), "default_rate: must be a number, found `null`")],
        );
        check(
            Json(b"{\"cells\":[],\"cells\":[]}"),
            &[(Some(1), "cells: appears twice")],
        );
        check(
            Json(b"{\"cells\":{\"m\":1}}"),
            &[(Some(1), "cells: must be a list like [{\"m\":1")],
        );
        check(
            Json(b"{\"cells\":[[1,1,180]]}"),
            &[(
                Some(1),
                "cells[0]: must be an object like {\"m\":1,\"n\":1,\"rate\":180}, found `[1,1,180]`",
            )],
        );
        check(
            Json(b"{\"cells\":[{\"m\":1,\"n\":1}]}"),
            &[(Some(1), "cells[0].rate: is missing")],
        );
        check(
            Json(b"{\"cells\":[{\"m\":1.5,\"n\":1,\"rate\":2}]}"),
            &[(
                Some(1),
                "cells[0].m: must be a whole number from 1, found `1.5`",
            )],
        );
        check(
            Json(b"{\"cells\":[{\"m\":\"1\",\"n\":1,\"rate\":2}]}"),
            &[(
                Some(1),
                "cells[0].m: must be a whole number from 1, found `\"1\"`",
            )],
        );
        check(
            Json(b"{\"cells\":[{\"m\":1,\"n\":1,\"rate\":\"2\"}]}"),
            &[(Some(1), "cells[0].rate: must be a number, found `\"2\"`")],
        );
        check(
            Json(b"{\"cells\":[{\"m\":1,\"n\":1,\"rat\":2}]}"),
            &[
                (Some(1), "cells[0].rat: unknown field"),
                (Some(1), "cells[0].rate: is missing"),
            ],
        );
        check(
            Json(b"{\"cells\":[{\"m\":1,\"n\":1,\"rate\":2,\"rate\":3}]}"),
            &[(Some(1), "cells[0].rate: appears twice in this cell")],
        );
        check(
            Json(b"{\"cells\":[{\"m\":0,\"n\":3,\"rate\":2}]}"),
            &[
                (Some(1), "cells[0].m: cells are counted from 1"),
                (
                    Some(1),
                    "cells[0].n: 3 is outside the field, which is 2 cells across",
                ),
            ],
        );
        check(
            Json(b"{\"cells\":[\n{\"m\":2,\"n\":1,\"rate\":2},\n{\"m\":2,\"n\":1,\"rate\":3}\n]}"),
            &[(
                Some(3),
                "cells[1]: cell (2, 1) is repeated: it was first given at cells[0] on line 2",
            )],
        );
        check(
            Json(b"{\"cells\":[{\"m\":1,\"n\":1,\"rate\":-0.5}]}"),
            &[(Some(1), "cells[0].rate: must not be negative, found -0.5")],
        );
    }

    #[test]
    fn good_csv_and_json_give_the_same_prescription() {
        let g = grid(3, 2);
        // A header in another order and case, a byte-order mark, quotes, spaces and CRLF.
        let csv = b"\xEF\xBB\xBFRate, M ,n\r\n180,1,1\r\n\"60.5\",3,2\r\n\r\n";
        let json = br#"{"unit":"kg/ha","default_rate":100,"cells":[{"m":1,"n":1,"rate":180},{"rate":60.5,"n":2,"m":3}]}"#;
        let from_csv = parse_csv(&g, csv, "kg/ha", 100.0, MAX).expect("good CSV");
        let from_json = parse_json(&g, json, MAX).expect("good JSON");
        assert_eq!(from_csv, from_json);
        assert_eq!(from_csv.rate(cell(1, 1)), Some(180.0));
        assert_eq!(from_csv.rate(cell(3, 2)), Some(60.5));
        assert_eq!(from_csv.explicit_cells(), 2);
    }

    #[test]
    fn left_out_cells_take_the_default_or_zero() {
        let g = grid(3, 2);
        let p = parse_json(
            &g,
            br#"{"default_rate":150,"cells":[{"m":2,"n":2,"rate":90}]}"#,
            MAX,
        )
        .expect("good");
        assert_eq!(p.unit(), DEFAULT_UNIT);
        assert_eq!(p.rate(cell(2, 2)), Some(90.0));
        assert_eq!(p.rate(cell(1, 1)), Some(150.0));
        assert_eq!(p.rate(cell(3, 2)), Some(150.0));
        // Outside the field there is no rate at all, not the default.
        assert_eq!(p.rate(cell(4, 1)), None);
        assert_eq!(p.rate(cell(0, 1)), None);

        let p = parse_json(&g, br#"{"cells":[{"m":2,"n":2,"rate":90}]}"#, MAX).expect("good");
        assert_eq!(p.default_rate(), 0.0);
        assert_eq!(p.rate(cell(1, 1)), Some(0.0));
        let p = parse_csv(&g, b"m,n,rate\n2,2,90\n", "kg/ha", 0.0, MAX).expect("good");
        assert_eq!(p.rate(cell(1, 2)), Some(0.0));
    }

    #[test]
    fn summary_adds_up_by_hand() {
        // 2 along by 3 across, 40 m x 20 m cells: 0.08 ha each, 0.48 ha in all. Rates
        // 180, 100, 100 / 100, 100, 60 sum to 640 kg/ha; times 0.08 ha that is 51.2 kg.
        let g = grid(2, 3);
        let p = parse_csv(&g, b"m,n,rate\n1,1,180\n2,3,60\n", "kg/ha", 100.0, MAX).expect("good");
        let s = p.summary();
        assert_eq!(s.cells, 6);
        assert_eq!(s.explicit_cells, 2);
        assert_eq!(s.min_rate, 60.0);
        assert_eq!(s.max_rate, 180.0);
        assert!(close(s.mean_rate, 640.0 / 6.0), "{}", s.mean_rate);
        assert!(close(s.total_product, 51.2), "{}", s.total_product);
        assert!(close(s.area_ha, 0.48), "{}", s.area_ha);
        assert_eq!(s.product_unit, "kg");
        assert_eq!(s.unit, "kg/ha");
        assert_eq!(s.default_rate, 100.0);

        // Litres per hectare total in litres; a uniform field is all default.
        let p = Prescription::uniform(&g, "L/ha", 50.0, MAX).expect("good");
        let s = p.summary();
        assert_eq!((s.min_rate, s.max_rate, s.explicit_cells), (50.0, 50.0, 0));
        assert!(close(s.total_product, 24.0));
        assert_eq!(s.product_unit, "L");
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
        let got: Vec<_> = problems
            .iter()
            .map(|p| (p.line, p.field.as_deref()))
            .collect();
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
        let got: Vec<_> = problems
            .iter()
            .map(|p| (p.line, p.field.as_deref()))
            .collect();
        assert_eq!(
            got,
            [(None, Some("cells")), (Some(2), Some("unit"))],
            "{problems:#?}"
        );
    }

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
    fn nothing_partial_is_returned_on_error() {
        // The parsers answer `Result<Prescription, BadLines>`: on any problem there is no
        // prescription to store, however many lines were good. This only shows it.
        let g = grid(3, 2);
        let result = parse_csv(&g, b"m,n,rate\n1,1,5\n1,2,5\n2,1,bad\n", "kg/ha", 0.0, MAX);
        assert!(
            matches!(result, Err(BadLines(ref p)) if p.len() == 1),
            "{result:?}"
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

    #[test]
    fn a_list_in_code_is_checked_like_an_upload() {
        let g = grid(3, 2);
        let BadLines(problems) = Prescription::from_cells(
            &g,
            "kg/ha",
            f64::NAN,
            [
                (cell(1, 1), 1.0),
                (cell(1, 1), 2.0),
                (cell(5, 1), 1.0),
                (cell(2, 2), f64::INFINITY),
            ],
            MAX,
        )
        .expect_err("bad");
        let got: Vec<_> = problems
            .iter()
            .map(|p| (p.line, p.field.clone(), p.message.clone()))
            .collect();
        assert_eq!(got.len(), 4, "{got:#?}");
        assert_eq!(got[0].1.as_deref(), Some("default_rate"));
        assert_eq!(got[1].1.as_deref(), Some("cells[1]"));
        assert!(
            got[1].2.ends_with("first given at cells[0]"),
            "{}",
            got[1].2
        );
        assert_eq!(got[2].1.as_deref(), Some("cells[2].m"));
        assert_eq!(got[3].1.as_deref(), Some("cells[3].rate"));
        assert!(got.iter().all(|p| p.0.is_none()));
    }

    #[test]
    fn units_and_rates_are_normalised_and_checked() {
        let g = grid(3, 2);
        for good in ["kg/ha", "L/ha", "seeds/ha", "kg N/ha", "1234567890123/ha"] {
            let p =
                Prescription::uniform(&g, good, 1.0, MAX).unwrap_or_else(|e| panic!("{good}: {e}"));
            assert_eq!(p.product_unit(), good.trim_end_matches("/ha"));
        }
        for bad in ["kg/HA", " kg/ha", "kg/ha ", "ha", "kg", "12345678901234/ha"] {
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

    #[test]
    fn a_prescription_fits_only_its_own_grid() {
        let p = Prescription::uniform(&grid(3, 2), "kg/ha", 1.0, MAX).expect("good");
        assert!(p.fits(&grid(3, 2)));
        assert!(!p.fits(&grid(2, 3)));
        assert_eq!(p.grid(), &grid(3, 2));
    }

    /// A grid and a valid cell list for it, in random order, every cell given at most once.
    fn cell_sets() -> impl Strategy<Value = (FieldGrid, Vec<(CellIndex, f64)>, f64)> {
        (1u32..7, 1u32..7).prop_flat_map(|(along, across)| {
            let g = grid(along, across);
            let rate = prop_oneof![
                Just(0.0),
                0.0f64..1e6,
                (0u32..5000).prop_map(f64::from),
                1e-300f64..1e300
            ];
            let slots = prop::collection::vec(prop::option::of(rate), g.cell_count());
            (Just(g), slots, 0.0f64..500.0).prop_flat_map(|(g, slots, default_rate)| {
                let cells: Vec<_> = g
                    .cells()
                    .zip(slots)
                    .filter_map(|(c, rate)| rate.map(|r| (c, r)))
                    .collect();
                (Just(g), Just(cells).prop_shuffle(), Just(default_rate))
            })
        })
    }

    proptest! {
        #[test]
        fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
            let g = grid(3, 2);
            let _ = parse_csv(&g, &bytes, "kg/ha", 0.0, MAX);
            let _ = parse_json(&g, &bytes, MAX);
        }

        #[test]
        fn random_near_miss_text_never_panics(text in r#"[mnrate0-9,.\-eE\n\r "{}\[\]:\\a-z]{0,200}"#) {
            let g = grid(3, 2);
            let _ = parse_csv(&g, text.as_bytes(), "kg/ha", 0.0, MAX);
            let _ = parse_json(&g, text.as_bytes(), MAX);
        }

        /// Valid JSON with one byte changed or cut short: the scan must stay total on
        /// whatever serde_json lets through.
        #[test]
        fn mutated_json_never_panics(at in any::<prop::sample::Index>(), byte in any::<u8>(), cut: bool) {
            let g = grid(3, 2);
            let mut text = br#"{"unit":"kg/ha", "default_rate":1.5e1, "cells":[{"m":1,"n":2,"rate":3},{"m":2,"n":1,"rate":0}, [], "x\"y"], "z":{"a":[1,{"b":null}]}}"#.to_vec();
            let i = at.index(text.len());
            if cut { text.truncate(i) } else { text[i] = byte }
            let _ = parse_json(&g, &text, MAX);
            let _ = parse_csv(&g, &text, "kg/ha", 0.0, MAX);
        }

        #[test]
        fn valid_cell_sets_round_trip_through_csv_and_json((g, cells, default_rate) in cell_sets()) {
            // Under the default ceiling a set is good exactly when none of its rates is
            // above it.
            let capped = Prescription::from_cells(&g, "kg/ha", default_rate, cells.iter().copied(), MAX);
            let too_high = cells.iter().filter(|&&(_, rate)| rate > MAX).count();
            match &capped {
                Ok(_) => prop_assert_eq!(too_high, 0),
                Err(BadLines(problems)) => {
                    prop_assert_eq!(problems.len(), too_high);
                    prop_assert!(problems.iter().all(|p| p.message.starts_with("must be at most 5000 per ha")));
                }
            }
            // Without a ceiling every finite, non-negative rate is good, and survives a
            // GET and a PUT in either format.
            let p = Prescription::from_cells(&g, "kg/ha", default_rate, cells.iter().copied(), f64::INFINITY);
            let p = p.expect("a valid set");
            prop_assert_eq!(p.explicit_cells(), cells.len());
            for &(c, rate) in &cells {
                prop_assert_eq!(p.rate(c), Some(rate));
            }
            let json = serde_json::to_vec(&p).expect("serialises");
            prop_assert_eq!(parse_json(&g, &json, f64::INFINITY), Ok(p.clone()));
            let from_csv = parse_csv(&g, p.to_csv().as_bytes(), "kg/ha", default_rate, f64::INFINITY);
            if cells.is_empty() {
                prop_assert!(from_csv.is_err(), "a CSV of only a header is rejected");
            } else {
                prop_assert_eq!(from_csv, Ok(p));
            }
        }
    }
}
