//! Prescriptions as CSV: reading an upload (a header `m,n,rate`, then one cell a line) and
//! writing the explicit cells back in the same shape.

use super::Prescription;
use super::builder::{Builder, Origin, Source};
use super::problems::{Problems, shown, upload_text};
use crate::grid::FieldGrid;
use crate::validate::BadLines;

/// The columns of a CSV upload.
const CSV_COLUMNS: [&str; 3] = ["m", "n", "rate"];

impl Prescription {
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
}

/// Reads a CSV upload (`text/csv`): a header `m,n,rate`, then one cell a line, every rate
/// at most `max_rate` (`f64::INFINITY` for no ceiling). A file whose first line has more
/// semicolons than commas is read as a European spreadsheet writes it: `;` between the
/// columns and a decimal comma in the rates (`m;n;rate` then `1;1;180,5`).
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
    let separator = separator(text);
    let decimal_comma = separator == b';';
    let mut reader = csv::ReaderBuilder::new()
        .delimiter(separator)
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
        let rate = csv_number(
            &mut builder,
            at,
            "rate",
            record.get(columns.rate),
            decimal_comma,
        );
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

/// The column separator of an upload: `;` when its first line has more semicolons than
/// commas, else `,`.
fn separator(text: &str) -> u8 {
    let first = text.lines().next().unwrap_or_default();
    if first.matches(';').count() > first.matches(',').count() {
        b';'
    } else {
        b','
    }
}

/// A CSV rate; with `decimal_comma`, `180,5` is 180.5 (and `1.234,5`, with a thousands
/// point, is refused rather than guessed at).
fn csv_number(
    builder: &mut Builder,
    at: Origin,
    name: &str,
    text: Option<&str>,
    decimal_comma: bool,
) -> Option<f64> {
    let text = text.unwrap_or_default();
    if text.is_empty() {
        builder.cell_problem(at, name, "is empty; give a number".to_string());
        return None;
    }
    let point = (decimal_comma && !text.contains('.')).then(|| text.replacen(',', ".", 1));
    match point.as_deref().unwrap_or(text).parse::<f64>() {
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

/// Whether text that claims to be CSV starts like JSON.
fn looks_like_json(text: &str) -> bool {
    text.trim_start().starts_with(['{', '['])
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{MAX, cell, grid};
    use super::super::parse_json;
    use super::*;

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
    fn a_european_spreadsheet_is_read_with_semicolons_and_decimal_commas() {
        let g = grid(3, 2);
        let european = b"m;n;rate\r\n1;1;180,5\r\n3;2;60\r\n";
        let p = parse_csv(&g, european, "kg/ha", 100.0, MAX).expect("good CSV");
        assert_eq!(p.rate(cell(1, 1)), Some(180.5));
        assert_eq!(p.rate(cell(3, 2)), Some(60.0));
        // A thousands point beside a decimal comma is not guessed at; a comma file keeps
        // its points.
        let BadLines(problems) =
            parse_csv(&g, b"m;n;rate\n1;1;1.234,5\n", "kg/ha", 100.0, MAX).expect_err("bad");
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert_eq!(
            (problems[0].line, problems[0].field.as_deref()),
            (Some(2), Some("rate"))
        );
        let p = parse_csv(&g, b"m,n,rate\n1,1,180.5\n", "kg/ha", 100.0, MAX).expect("good");
        assert_eq!(p.rate(cell(1, 1)), Some(180.5));
    }
}
