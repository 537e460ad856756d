//! Hand-logged runs read from CSV: runs past the poles written down by hand rather than
//! recorded live from a bridge ([`crate::calibration_live`]).
//!
//! Every bad line of a file is reported on the line an editor shows, with its column and
//! what is wrong; a file with any bad line gives no runs at all.

use super::{PoleReading, Run, reading_too_far};
use crate::limits::{MAX_POLE_SPACING_M, MAX_RAW_READING_M, MIN_POLE_SPACING_M};
use crate::validate::{BadLines, LineProblem, number};
use std::collections::BTreeMap;

/// How close, relative to itself, a `true_m` of a CSV file must be to a whole multiple of
/// the pole spacing to count as that pole.
pub const POLE_DISTANCE_TOLERANCE: f64 = 1e-6;

/// Whether a pole spacing can turn true distances into poles: within the limits that
/// [`Calibration::new`](super::Calibration::new) checks.
fn spacing_usable(pole_spacing_m: f64) -> bool {
    (MIN_POLE_SPACING_M..=MAX_POLE_SPACING_M).contains(&pole_spacing_m)
}

/// How a CSV file names the pole of a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PoleColumn {
    /// `pole`: the pole's number.
    Number,
    /// `true_m`: the pole's true distance, a whole multiple of the spacing.
    TrueDistance,
}

/// What each column of a CSV file holds, read from its header.
struct Columns {
    names: Vec<String>,
    pole: Option<(usize, PoleColumn)>,
    run: Option<usize>,
    sensors: Vec<(usize, String)>,
}

/// The cells of one data line; `None` where a cell was bad and has been reported.
struct Row {
    run: Option<u32>,
    pole: Option<u32>,
    raw_m: Option<BTreeMap<String, f64>>,
}

/// Reads hand-logged runs from CSV.
///
/// The header names the columns: `pole` (the pole's number) or `true_m` (its true distance
/// in metres, a whole multiple of `pole_spacing_m` within [`POLE_DISTANCE_TOLERANCE`]
/// relative); optionally `run` (a whole number grouping lines into runs, which come out in
/// increasing run number; without it the file is one run); and every other column one
/// sensor's raw distance in metres, named `<sensor>_m` (the sensor is `<sensor>`; a column
/// without the suffix names the sensor as it is). Cells are trimmed and lines with every
/// cell empty are skipped.
///
/// Every bad line is reported with its 1-based line number (the header is line 1), its
/// column and what is wrong; nothing is returned when any line is bad. `pole_spacing_m` is
/// used only for a `true_m` column.
pub fn parse_runs_csv(text: &str, pole_spacing_m: f64) -> Result<Vec<Run>, BadLines> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let lines = LineNumbers::new(text);
    let mut records = reader
        .records()
        .filter(|record| !matches!(record, Ok(r) if r.iter().all(str::is_empty)));
    let mut problems = Vec::new();

    let header = match records.next() {
        None => {
            return Err(BadLines::whole_file(
                "the file is empty: it needs a header line and a line per pole",
            ));
        }
        Some(Err(e)) => return Err(BadLines(vec![csv_problem(&e, &lines)])),
        Some(Ok(record)) => record,
    };
    let header_line = lines.of(header.position());
    let columns = Columns::read(&header, header_line, pole_spacing_m, &mut problems);

    let mut runs: BTreeMap<u32, Vec<PoleReading>> = BTreeMap::new();
    // The largest pole so far in each run and the line it is on.
    let mut last_pole: BTreeMap<u32, (u32, Option<u64>)> = BTreeMap::new();
    for record in records {
        let record = match record {
            Ok(record) => record,
            Err(e) => {
                problems.push(csv_problem(&e, &lines));
                continue;
            }
        };
        let line = lines.of(record.position());
        let Some(row) = columns.read_row(&record, line, pole_spacing_m, &mut problems) else {
            continue;
        };
        let (Some(run), Some(pole)) = (row.run, row.pole) else {
            continue;
        };
        match last_pole.get(&run) {
            Some(&(previous, previous_line)) if pole <= previous => {
                let in_run = if columns.run.is_some() {
                    format!(" of run {run}")
                } else {
                    String::new()
                };
                let on_line = previous_line.map_or(String::new(), |l| format!(" on line {l}"));
                problems.push(LineProblem {
                    line,
                    field: columns.pole_column_name(),
                    message: format!(
                        "pole {pole} does not come after pole {previous}{on_line}{in_run}; \
                         poles must increase within a run"
                    ),
                    choices: Vec::new(),
                });
                continue;
            }
            _ => {}
        }
        last_pole.insert(run, (pole, line));
        if let Some(raw_m) = row.raw_m {
            runs.entry(run)
                .or_default()
                .push(PoleReading { pole, raw_m });
        }
    }

    if !problems.is_empty() {
        return Err(BadLines(problems));
    }
    if runs.is_empty() {
        return Err(BadLines::whole_file(
            "the file has a header but no readings: add a line per pole",
        ));
    }
    Ok(runs
        .into_values()
        .map(|readings| Run { readings })
        .collect())
}

/// Line numbers of a text as an editor counts them.
///
/// The CSV reader's own line number of a record is where it began looking for it, which
/// after a blank line is the blank line; the line is instead counted here from the first
/// byte of the record itself.
struct LineNumbers<'a> {
    text: &'a [u8],
    newlines: Vec<usize>,
}

impl<'a> LineNumbers<'a> {
    fn new(text: &'a str) -> LineNumbers<'a> {
        let text = text.as_bytes();
        let newlines = text
            .iter()
            .enumerate()
            .filter(|&(_, &b)| b == b'\n')
            .map(|(i, _)| i)
            .collect();
        LineNumbers { text, newlines }
    }

    /// The 1-based line of the first byte at or after `position` that is not a line end.
    fn of(&self, position: Option<&csv::Position>) -> Option<u64> {
        let start = usize::try_from(position?.byte()).ok()?;
        let skipped = self
            .text
            .get(start..)?
            .iter()
            .take_while(|&&b| b == b'\n' || b == b'\r')
            .count();
        let before = self.newlines.partition_point(|&n| n < start + skipped);
        u64::try_from(before + 1).ok()
    }
}

/// A line the CSV reader itself could not read.
fn csv_problem(e: &csv::Error, lines: &LineNumbers) -> LineProblem {
    LineProblem {
        line: lines.of(e.position()),
        field: None,
        message: format!("cannot read this line as CSV: {e}"),
        choices: Vec::new(),
    }
}

impl Columns {
    /// Reads the header, reporting every problem with it.
    fn read(
        header: &csv::StringRecord,
        line: Option<u64>,
        pole_spacing_m: f64,
        problems: &mut Vec<LineProblem>,
    ) -> Columns {
        let mut columns = Columns {
            names: header.iter().map(str::to_owned).collect(),
            pole: None,
            run: None,
            sensors: Vec::new(),
        };
        let mut problem = |field: Option<&str>, message: String| {
            problems.push(LineProblem {
                line,
                field: field.map(str::to_owned),
                message,
                choices: Vec::new(),
            });
        };
        for (i, name) in header.iter().enumerate() {
            let pole_column = match name {
                "pole" => Some(PoleColumn::Number),
                "true_m" => Some(PoleColumn::TrueDistance),
                _ => None,
            };
            if name.is_empty() {
                problem(None, format!("column {} has no name", i + 1));
            } else if let Some(kind) = pole_column {
                if columns.pole.is_some() {
                    problem(
                        Some(name),
                        "give the pole once, as either pole or true_m".to_owned(),
                    );
                } else {
                    columns.pole = Some((i, kind));
                }
            } else if name == "run" {
                if columns.run.is_some() {
                    problem(Some(name), "the run column appears twice".to_owned());
                } else {
                    columns.run = Some(i);
                }
            } else {
                let sensor = name.strip_suffix("_m").unwrap_or(name);
                if sensor.is_empty() {
                    problem(Some(name), "the column names no sensor".to_owned());
                } else if columns.sensors.iter().any(|(_, s)| s == sensor) {
                    problem(Some(name), format!("sensor {sensor} has two columns"));
                } else {
                    columns.sensors.push((i, sensor.to_owned()));
                }
            }
        }
        if columns.pole.is_none() {
            problem(
                None,
                "no pole or true_m column: name each line's pole by its number (pole) or by \
                 its true distance in metres (true_m)"
                    .to_owned(),
            );
        }
        if columns.sensors.is_empty() {
            problem(
                None,
                "no sensor column: add a column of raw distances in metres per sensor, such \
                 as encoder_m"
                    .to_owned(),
            );
        }
        let uses_spacing = matches!(columns.pole, Some((_, PoleColumn::TrueDistance)));
        if uses_spacing && !spacing_usable(pole_spacing_m) {
            problems.push(LineProblem {
                line: None,
                field: Some("pole_spacing_m".to_owned()),
                message: format!(
                    "must be between {MIN_POLE_SPACING_M} m and {MAX_POLE_SPACING_M} m to turn \
                     true_m into poles, got {} m",
                    number(pole_spacing_m)
                ),
                choices: Vec::new(),
            });
        }
        columns
    }

    fn pole_column_name(&self) -> Option<String> {
        self.pole.and_then(|(i, _)| self.names.get(i)).cloned()
    }

    /// Reads one data line, reporting every bad cell; `None` when the line has the wrong
    /// number of cells, which leaves no cell trustworthy.
    fn read_row(
        &self,
        record: &csv::StringRecord,
        line: Option<u64>,
        pole_spacing_m: f64,
        problems: &mut Vec<LineProblem>,
    ) -> Option<Row> {
        if record.len() != self.names.len() {
            problems.push(LineProblem {
                line,
                field: None,
                message: format!(
                    "expected {} columns as in the header, got {}",
                    self.names.len(),
                    record.len()
                ),
                choices: Vec::new(),
            });
            return None;
        }
        let cell = |i: usize| record.get(i).unwrap_or("");
        let mut problem = |i: usize, message: String| {
            problems.push(LineProblem {
                line,
                field: self.names.get(i).cloned(),
                message,
                choices: Vec::new(),
            });
        };

        // Without a run column the whole file is one run.
        let run = match self.run {
            None => Some(0),
            Some(i) => match cell(i).parse::<u32>() {
                Ok(run) => Some(run),
                Err(_) => {
                    problem(i, format!("not a whole number: '{}'", cell(i)));
                    None
                }
            },
        };

        let pole = match self.pole {
            None => None,
            Some((i, PoleColumn::Number)) => match cell(i).parse::<u32>() {
                Ok(0) => {
                    problem(i, "poles are numbered from 1, got 0".to_owned());
                    None
                }
                Ok(pole) => Some(pole),
                Err(_) => {
                    problem(i, format!("not a whole pole number: '{}'", cell(i)));
                    None
                }
            },
            Some((i, PoleColumn::TrueDistance)) => match parse_metres(cell(i)) {
                Err(message) => {
                    problem(i, message);
                    None
                }
                Ok(true_m) => match pole_of_distance(true_m, pole_spacing_m) {
                    Ok(pole) => Some(pole),
                    Err(Some(message)) => {
                        problem(i, message);
                        None
                    }
                    // The spacing itself is bad and has been reported once for the file.
                    Err(None) => None,
                },
            },
        };

        let mut raw_m = BTreeMap::new();
        let mut sensors_ok = true;
        for (i, sensor) in &self.sensors {
            match parse_metres(cell(*i)).and_then(|raw| {
                if raw > MAX_RAW_READING_M {
                    Err(reading_too_far(raw))
                } else {
                    Ok(raw)
                }
            }) {
                Ok(raw) => {
                    raw_m.insert(sensor.clone(), raw);
                }
                Err(message) => {
                    problem(*i, message);
                    sensors_ok = false;
                }
            }
        }
        Some(Row {
            run,
            pole,
            raw_m: sensors_ok.then_some(raw_m),
        })
    }
}

/// A distance cell: a finite number of metres, 0 or more.
fn parse_metres(cell: &str) -> Result<f64, String> {
    if cell.is_empty() {
        return Err("no distance given".to_owned());
    }
    match cell.parse::<f64>() {
        Err(_) => Err(format!("not a number: '{cell}'")),
        Ok(value) if !value.is_finite() => Err(format!("must be a finite number, got {cell}")),
        Ok(value) if value < 0.0 => Err(format!("must be 0 or more, got {cell}")),
        Ok(value) => Ok(value),
    }
}

/// The pole at true distance `true_m`: an error message when it is not a pole distance, and
/// `Err(None)` when the spacing is unusable (reported once for the whole file).
fn pole_of_distance(true_m: f64, pole_spacing_m: f64) -> Result<u32, Option<String>> {
    if !spacing_usable(pole_spacing_m) {
        return Err(None);
    }
    let nearest = (true_m / pole_spacing_m).round();
    if nearest < 1.0 || nearest > f64::from(u32::MAX) {
        return Err(Some(format!(
            "{true_m} m is not a pole distance: the first pole is at {pole_spacing_m} m"
        )));
    }
    if (true_m - nearest * pole_spacing_m).abs() > POLE_DISTANCE_TOLERANCE * true_m {
        return Err(Some(format!(
            "{true_m} m is not a whole multiple of the pole spacing {pole_spacing_m} m"
        )));
    }
    // In range and whole, checked above.
    Ok(nearest as u32)
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{encoder_run, paper_run};
    use super::super::sensor_names;
    use super::*;

    /// The study's run: poles every 25 m, the encoder and the proximity sensor on one wheel.
    const PAPER_CSV: &str = "\
true_m,encoder_m,proximity_m
25,26.12,26.14
50,51.96,52.02
75,77.66,77.65
100,103.80,103.81
125,129.26,129.24
150,155.50,155.50
";

    #[test]
    fn a_csv_obeys_the_same_limits_on_its_line() {
        let err = parse_runs_csv("true_m,encoder_m\n25,26\n50,12000\n", 25.0).unwrap_err();
        assert_eq!(
            err.0,
            [LineProblem {
                line: Some(3),
                field: Some("encoder_m".to_owned()),
                message: "must be at most 10000 m (10 km), got 12000 m".to_owned(),
                choices: Vec::new(),
            }]
        );
        let err = parse_runs_csv("true_m,encoder_m\n25,26\n", 0.5).unwrap_err();
        assert_eq!(
            err.0,
            [LineProblem {
                line: None,
                field: Some("pole_spacing_m".to_owned()),
                message: "must be between 1 m and 1000 m to turn true_m into poles, got 0.5 m"
                    .to_owned(),
                choices: Vec::new(),
            }]
        );
        // Numbered poles need no spacing, so a bad one does not matter to them.
        assert!(parse_runs_csv("pole,encoder_m\n1,26\n", 0.5).is_ok());
    }

    #[test]
    fn the_paper_csv_parses_to_the_paper_run() {
        let runs = parse_runs_csv(PAPER_CSV, 25.0).expect("the study's file");
        assert_eq!(runs, [paper_run()]);
        assert_eq!(sensor_names(&runs), ["encoder", "proximity"]);
        // Pole numbers, unsuffixed sensor names, spaces and blank lines read the same.
        let by_number = "pole , encoder\n\n 1, 26.12\n  \n2,51.96\n";
        let runs = parse_runs_csv(by_number, f64::NAN).expect("pole numbers need no spacing");
        assert_eq!(runs, [encoder_run(&[(1, 26.12), (2, 51.96)])]);
    }

    #[test]
    fn a_run_column_splits_the_file_into_runs() {
        let text = "run,pole,encoder_m\n2,1,26.5\n1,1,26.0\n1,2,52.0\n2,2,52.5\n";
        let runs = parse_runs_csv(text, 25.0).expect("two runs");
        assert_eq!(
            runs,
            [
                encoder_run(&[(1, 26.0), (2, 52.0)]),
                encoder_run(&[(1, 26.5), (2, 52.5)]),
            ]
        );
    }

    #[test]
    fn every_bad_csv_line_is_listed() {
        let text = "\
true_m,encoder_m,proximity_m,run
25,26.12,26.14,1
50,abc,52.02,1

60,61,62,1
75,77.66,-1,1
100,103.8,1
50,51,52,1
125,inf,129,x
0,1,2,2
150,,155.5,1
";
        let err = parse_runs_csv(text, 25.0).unwrap_err();
        let seen: Vec<(Option<u64>, Option<&str>)> =
            err.0.iter().map(|p| (p.line, p.field.as_deref())).collect();
        assert_eq!(
            seen,
            [
                (Some(3), Some("encoder_m")),
                (Some(5), Some("true_m")),
                (Some(6), Some("proximity_m")),
                (Some(7), None),
                (Some(8), Some("true_m")),
                (Some(9), Some("run")),
                (Some(9), Some("encoder_m")),
                (Some(10), Some("true_m")),
                (Some(11), Some("encoder_m")),
            ],
            "{err}"
        );
        assert!(
            err.0[1].message.contains("multiple"),
            "{}",
            err.0[1].message
        );
        assert!(err.0[3].message.contains("columns"), "{}", err.0[3].message);
        assert!(
            err.0[4].message.contains("after pole 3 on line 6"),
            "{}",
            err.0[4].message
        );
    }
}
