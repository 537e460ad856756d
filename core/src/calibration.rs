//! Calibrating the distance sensors against marker poles, and validating a calibration.
//!
//! The operator sets marker poles along a row every `b` metres and drives past them,
//! pressing the marker key at each pole. At pole `i` the true distance is `y_i = i b` and
//! each sensor reports a raw distance `y'_i`. A calibration measures each sensor's error as
//! the study's coefficient (equations 2 to 4):
//!
//! ```text
//! u_i = (y'_i - y_i) / y_i        (2)
//! u   = (u_1 + ... + u_n) / n     (3)
//! y'' = y' (1 - u)                (4)
//! ```
//!
//! and, as an alternative, as the least-squares scale through the origin
//! `k = sum(y' y) / sum(y^2)` (corrected distance `y' / k`). A validation repeats the run
//! with given coefficients applied and reports the error that remains; from it
//! [`Calibration::capacity`] answers how long a row the system can work before the cell
//! under the implement is wrong by more than a tolerance. Hand-logged runs come in as CSV
//! through [`parse_runs_csv`].
//!
//! Everything here is arithmetic on readings already taken: no I/O, no clock.

use crate::correction::Correction;
use crate::limits::{
    MAX_POLE_SPACING_M, MAX_RAW_READING_M, MIN_POLE_SPACING_M, check_cell_size, check_pole_spacing,
};
use crate::validate::{BadLines, Checker, Invalid, LineProblem, number};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// A step between consecutive readings longer than this many times the expected pole
/// distance looks like a missed pole: at 1.5 the step is already halfway to the two pole
/// distances a missed marker press gives, while slip of a few percent stays far below it.
pub const MISSED_POLE_RATIO: f64 = 1.5;

/// A step shorter than this many times the expected pole distance looks like a doubled
/// pole: a marker pressed twice gives a step near 0, and 0.5 is halfway to a normal step.
pub const DOUBLED_POLE_RATIO: f64 = 0.5;

/// Largest size of a coefficient `u`, exclusive. A sensor 50 % off is broken, not slipping,
/// and at `u = 1` the correction would turn every distance into 0. One of the contract's
/// limits (see [`crate::limits`]), kept here with the calibration that measures it.
pub const MAX_COEFFICIENT: f64 = 0.5;

/// How close, relative to itself, a `true_m` of a CSV file must be to a whole multiple of
/// the pole spacing to count as that pole.
pub const POLE_DISTANCE_TOLERANCE: f64 = 1e-6;

/// Metres by which an error may exceed the allowed error and still pass, so that an error
/// equal to the allowance on paper is not failed by the last bits of a float subtraction.
pub const ERROR_SLACK_M: f64 = 1e-9;

/// Whether a set of runs measures the coefficients or checks given ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationKind {
    /// The runs measure each sensor's coefficient; corrected distances use the runs' own `u`.
    Calibration,
    /// The runs were driven with given coefficients; corrected distances use those.
    Validation,
}

/// Every sensor's raw distance when the marker key was pressed at one pole.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoleReading {
    /// The pole's number, from 1. Numbers may skip a pole that fell or was not set.
    pub pole: u32,
    /// Raw distance from the start of the run, metres, by sensor name.
    pub raw_m: BTreeMap<String, f64>,
}

/// One drive past the poles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Run {
    /// The readings in the order they were taken, poles increasing.
    pub readings: Vec<PoleReading>,
}

/// The sensor names that occur in any reading of `runs`, sorted, each once.
///
/// A command-line calibration has no form naming the sensors; it takes them from the file.
pub fn sensor_names(runs: &[Run]) -> Vec<String> {
    let names: BTreeSet<&String> = runs
        .iter()
        .flat_map(|run| &run.readings)
        .flat_map(|reading| reading.raw_m.keys())
        .collect();
    names.into_iter().cloned().collect()
}

/// A calibration as a user describes it, before it is checked (the API's field shape).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationSpec {
    /// Whether the runs measure coefficients or check given ones.
    pub kind: CalibrationKind,
    /// `b`: the distance between neighbouring poles, metres.
    pub pole_spacing_m: f64,
    /// The sensors on the wheel, by name (`encoder`, `proximity`).
    pub sensors: Vec<String>,
    /// For a validation, the coefficient `u` applied to each sensor, a fraction (0.038 for
    /// 3.8 %). A calibration takes none.
    #[serde(default)]
    pub coefficients: BTreeMap<String, f64>,
}

/// A checked calibration or validation setup. [`Calibration::new`] is the only way to
/// make one, so a validation always has a usable coefficient for every sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    kind: CalibrationKind,
    pole_spacing_m: f64,
    sensors: Vec<String>,
    coefficients: BTreeMap<String, f64>,
}

/// Which statistic over several runs judges a pole's remaining error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Statistic {
    /// The mean over runs of `|corrected - true|`: the typical row.
    #[default]
    Mean,
    /// The largest over runs of `|corrected - true|`: the worst row seen.
    Max,
}

/// What a capacity question asks (the API's field shape).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CapacityQuery {
    /// `l1`: the length of a cell along the rows, metres.
    pub cell_length_m: f64,
    /// `tau`: the largest positioning error allowed, as a fraction of a cell (0.06).
    pub tolerance: f64,
    /// Which statistic over runs judges each pole; the mean when not given.
    #[serde(default)]
    pub statistic: Statistic,
    /// A coefficient applied to every sensor instead of the one the runs carry; `0` judges
    /// the uncorrected readings.
    #[serde(default)]
    pub coefficient: Option<f64>,
}

/// The answer to a calibration or validation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationReport {
    /// Calibration or validation.
    pub kind: CalibrationKind,
    /// `b`, metres.
    pub pole_spacing_m: f64,
    /// How many runs the report is over.
    pub runs: usize,
    /// Each sensor's result, by name.
    pub sensors: BTreeMap<String, SensorReport>,
}

/// One sensor's result over every run.
///
/// With several runs each pole is first averaged over the runs that reached it (its
/// `raw_m`); `u` is then the mean over poles of the pole's `relative_error`, computed from
/// that mean raw distance, and `k` is the least-squares scale of the mean raw distances.
/// Both estimates are thus computed from the table the report shows, and each pole counts
/// once however many runs reached it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorReport {
    /// The coefficient `u` the corrected distances use: the runs' own for a calibration,
    /// the given one for a validation. `None` for a calibration without readings, which
    /// measures nothing.
    pub coefficient: Option<f64>,
    /// The coefficient these runs give by equations (2) and (3), whatever the kind; for a
    /// validation it shows whether the given coefficient still fits. `None` without readings.
    pub measured_coefficient: Option<f64>,
    /// `k = sum(y' y) / sum(y^2)` of the mean raw distances; `None` without readings or when
    /// it could not correct anything (every raw distance 0).
    pub least_squares_scale: Option<f64>,
    /// Every pole any run reached, in pole order.
    pub poles: Vec<PoleReport>,
    /// Readings that look wrong, and a coefficient too large to trust.
    pub warnings: Vec<Warning>,
}

impl SensorReport {
    /// The study's correction this report gives, when it gives one.
    pub fn correction(&self) -> Option<Correction> {
        self.coefficient.map(Correction::Coefficient)
    }

    /// The least-squares correction this report gives, when it gives one.
    pub fn least_squares_correction(&self) -> Option<Correction> {
        self.least_squares_scale.map(Correction::Scale)
    }
}

/// One sensor at one pole, over every run that reached it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoleReport {
    /// The pole's number.
    pub pole: u32,
    /// `y = pole * b`, metres.
    pub true_m: f64,
    /// `y'`: the mean raw distance over the runs that reached the pole, metres.
    pub raw_m: f64,
    /// How many runs reached the pole.
    pub readings: usize,
    /// `u_i = (y' - y) / y` of the mean raw distance (equation 2).
    pub relative_error: f64,
    /// `y'' = y' (1 - u)` of the mean raw distance (equation 4), metres.
    pub corrected_m: f64,
    /// `corrected_m - true_m`, signed, metres.
    pub residual_m: f64,
    /// The mean over runs of `|y'_run (1 - u) - y|`, metres.
    pub error_mean_m: f64,
    /// The largest over runs of `|y'_run (1 - u) - y|`, metres.
    pub error_max_m: f64,
    /// `y' / k` of the mean raw distance, metres, when there is a usable `k`.
    pub corrected_ls_m: Option<f64>,
    /// `corrected_ls_m - true_m`, signed, metres.
    pub residual_ls_m: Option<f64>,
}

/// What a warning is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WarningCode {
    /// A step near two pole distances or more: the marker was probably not pressed at a pole.
    MissedPole,
    /// A step near 0: the marker was probably pressed twice at one pole.
    DoubledPole,
    /// A coefficient of [`MAX_COEFFICIENT`] or more: the sensor or the pole spacing is wrong.
    LargeCoefficient,
}

/// A reading or result that looks wrong. Warnings do not stop a report: the operator
/// decides whether to drive the run again.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Warning {
    /// What the warning is about.
    pub code: WarningCode,
    /// The run, counted from 1 in the order given; `None` for a warning about all runs.
    pub run: Option<usize>,
    /// The pole whose reading looks wrong; `None` for a warning about all poles.
    pub pole: Option<u32>,
    /// What was seen and what it probably means, in words for the operator.
    pub message: String,
}

/// How long a row the system supports, per sensor.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CapacityReport {
    /// `l1`, metres.
    pub cell_length_m: f64,
    /// `tau`, a fraction of a cell.
    pub tolerance: f64,
    /// The statistic over runs that judged each pole.
    pub statistic: Statistic,
    /// The coefficient applied to every sensor instead of its own, when one was asked for.
    pub coefficient: Option<f64>,
    /// Each sensor's capacity, by name.
    pub sensors: BTreeMap<String, SensorCapacity>,
}

/// How long a row one sensor supports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorCapacity {
    /// The coefficient the errors were computed with; `None` for a calibration without
    /// readings.
    pub coefficient: Option<f64>,
    /// `tau * l1`: the largest cumulative error allowed, metres.
    pub allowed_error_m: f64,
    /// The farthest pole up to which every pole's error is within the allowance, metres;
    /// 0 when even the first pole fails. Never beyond the last pole a run reached, since
    /// nothing is known past it.
    pub max_row_length_m: f64,
    /// The error at each pole, in pole order, for plotting.
    pub errors: Vec<ErrorPoint>,
}

/// The remaining error at one pole.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ErrorPoint {
    /// The pole's number.
    pub pole: u32,
    /// `s = pole * b`, metres.
    pub true_m: f64,
    /// `e(s)`, by the asked statistic, metres.
    pub error_m: f64,
    /// `e(s) / l1`: the positioning error as a fraction of a cell.
    pub positioning_error: f64,
    /// Whether `e(s)` is within `tau * l1`.
    pub within_tolerance: bool,
}

impl Calibration {
    /// Checks a calibration description, naming every bad field.
    ///
    /// The pole spacing must be within [`MIN_POLE_SPACING_M`] to [`MAX_POLE_SPACING_M`]. A
    /// validation needs a coefficient for every sensor and none for an unknown one; a
    /// calibration takes no coefficients at all, since it measures them and a given one
    /// would be silently ignored.
    pub fn new(spec: CalibrationSpec) -> Result<Calibration, Invalid> {
        let mut c = Checker::new();
        check_pole_spacing(&mut c, "pole_spacing_m", spec.pole_spacing_m);
        if spec.sensors.is_empty() {
            c.problem("sensors", "name at least one sensor");
        }
        let mut seen = BTreeSet::new();
        for (i, name) in spec.sensors.iter().enumerate() {
            if name.trim().is_empty() {
                c.problem(format!("sensors[{i}]"), "a sensor needs a name");
            } else if !seen.insert(name.as_str()) {
                c.problem(format!("sensors[{i}]"), format!("{name} is named twice"));
            }
        }
        match spec.kind {
            CalibrationKind::Calibration => {
                for name in spec.coefficients.keys() {
                    c.problem(
                        format!("coefficients.{name}"),
                        "a calibration measures its own coefficients; give coefficients only \
                         for a validation",
                    );
                }
            }
            CalibrationKind::Validation => {
                for name in &seen {
                    if !spec.coefficients.contains_key(*name) {
                        c.problem(
                            format!("coefficients.{name}"),
                            "a validation needs the coefficient that was applied to this sensor",
                        );
                    }
                }
                for (name, &u) in &spec.coefficients {
                    let field = format!("coefficients.{name}");
                    if seen.contains(name.as_str()) {
                        check_coefficient(&mut c, &field, u);
                    } else {
                        c.problem(field, format!("{name} is not one of the sensors"));
                    }
                }
            }
        }
        let calibration = Calibration {
            kind: spec.kind,
            pole_spacing_m: spec.pole_spacing_m,
            sensors: spec.sensors,
            coefficients: spec.coefficients,
        };
        c.finish(calibration)
    }

    /// Calibration or validation.
    pub fn kind(&self) -> CalibrationKind {
        self.kind
    }

    /// `b`, metres.
    pub fn pole_spacing_m(&self) -> f64 {
        self.pole_spacing_m
    }

    /// The sensors, in the order they were named.
    pub fn sensors(&self) -> &[String] {
        &self.sensors
    }

    /// The given coefficient of a sensor; only a validation has them.
    pub fn given_coefficient(&self, sensor: &str) -> Option<f64> {
        self.coefficients.get(sensor).copied()
    }

    /// Checks one run, naming every bad field (`readings[2].pole`,
    /// `readings[2].raw_m.encoder`).
    ///
    /// A run needs at least one reading; poles are numbered from 1 and increase within the
    /// run; every reading has a finite, non-negative distance of at most
    /// [`MAX_RAW_READING_M`] from every sensor of the calibration and none from another
    /// sensor.
    pub fn check_run(&self, run: &Run) -> Result<(), Invalid> {
        let mut c = Checker::new();
        self.check_run_into(run, "", &mut c);
        c.finish(())
    }

    /// Checks every run, naming each bad field under its run (`runs[1].readings[0].pole`).
    pub fn check_runs(&self, runs: &[Run]) -> Result<(), Invalid> {
        let mut c = Checker::new();
        self.check_runs_into(runs, &mut c);
        c.finish(())
    }

    fn check_runs_into(&self, runs: &[Run], c: &mut Checker) {
        for (r, run) in runs.iter().enumerate() {
            self.check_run_into(run, &format!("runs[{r}]."), c);
        }
    }

    fn check_run_into(&self, run: &Run, prefix: &str, c: &mut Checker) {
        if run.readings.is_empty() {
            c.problem(
                format!("{prefix}readings"),
                "a run needs at least one pole reading",
            );
        }
        let mut previous_pole: Option<u32> = None;
        for (i, reading) in run.readings.iter().enumerate() {
            let at = format!("{prefix}readings[{i}]");
            if reading.pole == 0 {
                c.problem(format!("{at}.pole"), "poles are numbered from 1");
            } else if let Some(previous) = previous_pole.filter(|&p| reading.pole <= p) {
                c.problem(
                    format!("{at}.pole"),
                    format!(
                        "must be greater than the pole before it ({previous}), got {}",
                        reading.pole
                    ),
                );
            }
            // Keep the largest pole so far, so one pole out of order is one problem and not
            // also a problem with every pole after it.
            previous_pole = previous_pole.max(Some(reading.pole));
            for name in &self.sensors {
                let field = format!("{at}.raw_m.{name}");
                match reading.raw_m.get(name) {
                    None => c.problem(
                        field,
                        "missing: every reading needs a distance from every sensor",
                    ),
                    Some(&raw) if !raw.is_finite() => {
                        c.problem(field, format!("must be a finite number, got {raw}"));
                    }
                    Some(&raw) if raw < 0.0 => {
                        c.problem(field, format!("must be 0 or more, got {raw}"));
                    }
                    Some(&raw) if raw > MAX_RAW_READING_M => {
                        c.problem(field, reading_too_far(raw));
                    }
                    Some(_) => {}
                }
            }
            for name in reading.raw_m.keys() {
                if !self.sensors.contains(name) {
                    c.problem(
                        format!("{at}.raw_m.{name}"),
                        format!(
                            "{name} is not one of this calibration's sensors ({})",
                            self.sensors.join(", ")
                        ),
                    );
                }
            }
        }
    }

    /// The report over `runs`, after checking every run as [`Calibration::check_runs`].
    ///
    /// Corrected distances use the runs' own `u` for a calibration and the given
    /// coefficients for a validation; see [`SensorReport`] for how several runs combine.
    /// With no runs every sensor is present with no poles and no warnings; its coefficient
    /// is the given one for a validation and `None` for a calibration, which has measured
    /// nothing.
    pub fn report(&self, runs: &[Run]) -> Result<CalibrationReport, Invalid> {
        self.check_runs(runs)?;
        let sensors = self
            .sensors
            .iter()
            .map(|name| (name.clone(), self.sensor_report(name, runs)))
            .collect();
        Ok(CalibrationReport {
            kind: self.kind,
            pole_spacing_m: self.pole_spacing_m,
            runs: runs.len(),
            sensors,
        })
    }

    /// How long a row each sensor supports for cells `l1` long and a tolerance `tau`.
    ///
    /// A pole's error `e(s)` is the asked statistic over runs of `|y'_run (1 - u) - y|`,
    /// where `u` is the query's coefficient if it has one, else the given coefficient of a
    /// validation, else the runs' own. The longest row is the farthest pole `s_j` with
    /// `e(s_k) <= tau l1` for every pole `s_k` up to it. Checks the query and every run
    /// first, naming every bad field; the cell length obeys the same limits as a field's
    /// ([`crate::limits::MIN_CELL_SIZE_M`] to [`crate::limits::MAX_CELL_SIZE_M`]), since it
    /// asks about cells a field could have.
    pub fn capacity(&self, runs: &[Run], query: &CapacityQuery) -> Result<CapacityReport, Invalid> {
        let mut c = Checker::new();
        check_cell_size(&mut c, "cell_length_m", query.cell_length_m);
        if !query.tolerance.is_finite() {
            c.problem(
                "tolerance",
                format!("must be a finite number, got {}", query.tolerance),
            );
        } else if query.tolerance <= 0.0 || query.tolerance >= 1.0 {
            c.problem(
                "tolerance",
                format!(
                    "must be a fraction of a cell between 0 and 1, exclusive (0.06 for 6 %), got {}",
                    query.tolerance
                ),
            );
        }
        if let Some(u) = query.coefficient {
            check_coefficient(&mut c, "coefficient", u);
        }
        self.check_runs_into(runs, &mut c);
        c.finish(())?;

        let allowed_error_m = query.tolerance * query.cell_length_m;
        let sensors = self
            .sensors
            .iter()
            .map(|name| {
                let series = self.series(name, runs);
                let coefficient = query
                    .coefficient
                    .or_else(|| self.coefficient_for(name, &series));
                // Without a coefficient there are no poles either, so nothing is corrected.
                let correction = Correction::Coefficient(coefficient.unwrap_or(0.0));
                let errors: Vec<ErrorPoint> = series
                    .iter()
                    .map(|pole| {
                        let (mean, max) = pole.errors(correction);
                        let error_m = match query.statistic {
                            Statistic::Mean => mean,
                            Statistic::Max => max,
                        };
                        ErrorPoint {
                            pole: pole.pole,
                            true_m: pole.true_m,
                            error_m,
                            positioning_error: error_m / query.cell_length_m,
                            within_tolerance: error_m <= allowed_error_m + ERROR_SLACK_M,
                        }
                    })
                    .collect();
                let max_row_length_m = errors
                    .iter()
                    .take_while(|point| point.within_tolerance)
                    .last()
                    .map_or(0.0, |point| point.true_m);
                let capacity = SensorCapacity {
                    coefficient,
                    allowed_error_m,
                    max_row_length_m,
                    errors,
                };
                (name.clone(), capacity)
            })
            .collect();
        Ok(CapacityReport {
            cell_length_m: query.cell_length_m,
            tolerance: query.tolerance,
            statistic: query.statistic,
            coefficient: query.coefficient,
            sensors,
        })
    }

    /// One sensor's readings gathered by pole over every run, in pole order.
    fn series(&self, sensor: &str, runs: &[Run]) -> Vec<PoleSeries> {
        let mut by_pole: BTreeMap<u32, Vec<f64>> = BTreeMap::new();
        for reading in runs.iter().flat_map(|run| &run.readings) {
            if let Some(&raw) = reading.raw_m.get(sensor) {
                by_pole.entry(reading.pole).or_default().push(raw);
            }
        }
        by_pole
            .into_iter()
            .map(|(pole, raw_m)| PoleSeries {
                pole,
                true_m: f64::from(pole) * self.pole_spacing_m,
                mean_raw_m: mean(&raw_m),
                raw_m,
            })
            .collect()
    }

    /// The coefficient a sensor's corrected distances use, before any override.
    fn coefficient_for(&self, sensor: &str, series: &[PoleSeries]) -> Option<f64> {
        match self.kind {
            CalibrationKind::Calibration => measured_coefficient(series),
            CalibrationKind::Validation => self.given_coefficient(sensor),
        }
    }

    fn sensor_report(&self, sensor: &str, runs: &[Run]) -> SensorReport {
        let series = self.series(sensor, runs);
        let measured = measured_coefficient(&series);
        let coefficient = self.coefficient_for(sensor, &series);
        let scale = least_squares_scale(&series);
        // Without a coefficient there are no poles either, so nothing is corrected.
        let correction = Correction::Coefficient(coefficient.unwrap_or(0.0));
        let poles = series
            .iter()
            .map(|pole| pole.report(correction, scale))
            .collect();

        let mut warnings = self.step_warnings(sensor, runs);
        if let Some(u) = coefficient.filter(|u| u.abs() >= MAX_COEFFICIENT) {
            warnings.push(Warning {
                code: WarningCode::LargeCoefficient,
                run: None,
                pole: None,
                message: format!(
                    "{sensor} reads {:.1} % off; slip is a few percent, so the sensor's \
                     setup or the pole spacing is probably wrong",
                    u * 100.0
                ),
            });
        }
        SensorReport {
            coefficient,
            measured_coefficient: measured,
            least_squares_scale: scale,
            poles,
            warnings,
        }
    }

    /// Compares each step between consecutive readings of a run, and from the start to
    /// the first reading, with the distance between their poles.
    fn step_warnings(&self, sensor: &str, runs: &[Run]) -> Vec<Warning> {
        let mut warnings = Vec::new();
        for (r, run) in runs.iter().enumerate() {
            let run_number = r + 1;
            let mut previous_pole = 0u32;
            let mut previous_raw_m = 0.0;
            for reading in &run.readings {
                let Some(&raw_m) = reading.raw_m.get(sensor) else {
                    continue;
                };
                let expected_m =
                    f64::from(reading.pole.saturating_sub(previous_pole)) * self.pole_spacing_m;
                let step_m = raw_m - previous_raw_m;
                let ratio = step_m / expected_m;
                let seen = format!(
                    "run {run_number}, {sensor}: the step to pole {} is {step_m:.2} m where \
                     {expected_m:.2} m was expected",
                    reading.pole
                );
                if ratio > MISSED_POLE_RATIO {
                    warnings.push(Warning {
                        code: WarningCode::MissedPole,
                        run: Some(run_number),
                        pole: Some(reading.pole),
                        message: format!(
                            "{seen}; the marker was probably not pressed at a pole, so from \
                             here on each reading belongs to the next pole"
                        ),
                    });
                } else if ratio < DOUBLED_POLE_RATIO {
                    warnings.push(Warning {
                        code: WarningCode::DoubledPole,
                        run: Some(run_number),
                        pole: Some(reading.pole),
                        message: format!(
                            "{seen}; the marker was probably pressed twice at one pole, so \
                             from here on each reading belongs to the pole before"
                        ),
                    });
                }
                previous_pole = reading.pole;
                previous_raw_m = raw_m;
            }
        }
        warnings
    }
}

/// The problem with a raw reading beyond [`MAX_RAW_READING_M`].
fn reading_too_far(raw: f64) -> String {
    format!(
        "must be at most {MAX_RAW_READING_M} m (10 km), got {} m",
        number(raw)
    )
}

/// Whether a pole spacing can turn true distances into poles: within the limits that
/// [`Calibration::new`] checks.
fn spacing_usable(pole_spacing_m: f64) -> bool {
    (MIN_POLE_SPACING_M..=MAX_POLE_SPACING_M).contains(&pole_spacing_m)
}

/// Records a problem unless `u` is a usable coefficient: finite, a fraction smaller than
/// [`MAX_COEFFICIENT`] either way.
fn check_coefficient(c: &mut Checker, field: &str, u: f64) {
    if !u.is_finite() {
        c.problem(field, format!("must be a finite number, got {u}"));
    } else if u.abs() >= MAX_COEFFICIENT || !Correction::Coefficient(u).is_usable() {
        c.problem(
            field,
            format!(
                "must be a fraction between -{MAX_COEFFICIENT} and {MAX_COEFFICIENT}, \
                 exclusive (0.038 for 3.8 %), got {u}"
            ),
        );
    }
}

/// One sensor's readings at one pole, over every run that reached it; never empty.
struct PoleSeries {
    pole: u32,
    true_m: f64,
    raw_m: Vec<f64>,
    mean_raw_m: f64,
}

impl PoleSeries {
    /// `u_i` of the mean raw distance (equation 2); `true_m` is positive since poles start at 1.
    fn relative_error(&self) -> f64 {
        (self.mean_raw_m - self.true_m) / self.true_m
    }

    /// The mean and the largest over runs of `|corrected - true|`.
    fn errors(&self, correction: Correction) -> (f64, f64) {
        let errors: Vec<f64> = self
            .raw_m
            .iter()
            .map(|&raw| (correction.apply(raw) - self.true_m).abs())
            .collect();
        (mean(&errors), errors.iter().copied().fold(0.0, f64::max))
    }

    fn report(&self, correction: Correction, scale: Option<f64>) -> PoleReport {
        let corrected_m = correction.apply(self.mean_raw_m);
        let corrected_ls_m = scale.map(|k| Correction::Scale(k).apply(self.mean_raw_m));
        let (error_mean_m, error_max_m) = self.errors(correction);
        PoleReport {
            pole: self.pole,
            true_m: self.true_m,
            raw_m: self.mean_raw_m,
            readings: self.raw_m.len(),
            relative_error: self.relative_error(),
            corrected_m,
            residual_m: corrected_m - self.true_m,
            error_mean_m,
            error_max_m,
            corrected_ls_m,
            residual_ls_m: corrected_ls_m.map(|c| c - self.true_m),
        }
    }
}

/// `u`, the mean of the poles' relative errors (equation 3); `None` without poles.
fn measured_coefficient(series: &[PoleSeries]) -> Option<f64> {
    if series.is_empty() {
        return None;
    }
    let relative_errors: Vec<f64> = series.iter().map(PoleSeries::relative_error).collect();
    Some(mean(&relative_errors))
}

/// `k = sum(y' y) / sum(y^2)` of the poles' mean raw distances; `None` without poles or
/// when `k` could not correct a distance (every raw distance 0).
fn least_squares_scale(series: &[PoleSeries]) -> Option<f64> {
    let raw_times_true: f64 = series.iter().map(|p| p.mean_raw_m * p.true_m).sum();
    let true_squared: f64 = series.iter().map(|p| p.true_m * p.true_m).sum();
    let k = raw_times_true / true_squared;
    Correction::Scale(k).is_usable().then_some(k)
}

/// The mean of `values`; NaN for none, so callers pass at least one.
fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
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
            });
            return None;
        }
        let cell = |i: usize| record.get(i).unwrap_or("");
        let mut problem = |i: usize, message: String| {
            problems.push(LineProblem {
                line,
                field: self.names.get(i).cloned(),
                message,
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
    use super::*;
    use proptest::prelude::*;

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

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    fn reading(pole: u32, raws: &[(&str, f64)]) -> PoleReading {
        PoleReading {
            pole,
            raw_m: raws.iter().map(|&(s, v)| (s.to_owned(), v)).collect(),
        }
    }

    /// A run of one sensor, `encoder`, from `(pole, raw)` pairs.
    fn encoder_run(readings: &[(u32, f64)]) -> Run {
        Run {
            readings: readings
                .iter()
                .map(|&(pole, raw)| reading(pole, &[("encoder", raw)]))
                .collect(),
        }
    }

    /// The study's run, written out from the table rather than parsed, so the method's tests
    /// do not depend on the CSV reader.
    fn paper_run() -> Run {
        let table = [
            (1, 26.12, 26.14),
            (2, 51.96, 52.02),
            (3, 77.66, 77.65),
            (4, 103.80, 103.81),
            (5, 129.26, 129.24),
            (6, 155.50, 155.50),
        ];
        Run {
            readings: table
                .iter()
                .map(|&(pole, e, p)| reading(pole, &[("encoder", e), ("proximity", p)]))
                .collect(),
        }
    }

    fn setup(kind: CalibrationKind, sensors: &[&str], coefficients: &[(&str, f64)]) -> Calibration {
        Calibration::new(CalibrationSpec {
            kind,
            pole_spacing_m: 25.0,
            sensors: sensors.iter().map(|s| s.to_string()).collect(),
            coefficients: coefficients
                .iter()
                .map(|&(s, u)| (s.to_owned(), u))
                .collect(),
        })
        .expect("valid setup")
    }

    fn paper_setup() -> Calibration {
        setup(CalibrationKind::Calibration, &["encoder", "proximity"], &[])
    }

    fn query(
        cell_length_m: f64,
        tolerance: f64,
        statistic: Statistic,
        coefficient: Option<f64>,
    ) -> CapacityQuery {
        CapacityQuery {
            cell_length_m,
            tolerance,
            statistic,
            coefficient,
        }
    }

    fn fields(err: &Invalid) -> Vec<&str> {
        err.0.iter().map(|p| p.field.as_str()).collect()
    }

    #[test]
    fn paper_run_gives_the_published_coefficients() {
        // Equations (2) and (3) by hand from the table.
        let encoder = ((26.12 - 25.0) / 25.0
            + (51.96 - 50.0) / 50.0
            + (77.66 - 75.0) / 75.0
            + (103.80 - 100.0) / 100.0
            + (129.26 - 125.0) / 125.0
            + (155.50 - 150.0) / 150.0)
            / 6.0;
        let proximity = ((26.14 - 25.0) / 25.0
            + (52.02 - 50.0) / 50.0
            + (77.65 - 75.0) / 75.0
            + (103.81 - 100.0) / 100.0
            + (129.24 - 125.0) / 125.0
            + (155.50 - 150.0) / 150.0)
            / 6.0;
        // The study publishes 3.8036 % and 3.8337 %.
        assert!(close(encoder, 0.038036, 5e-7), "{encoder}");
        assert!(close(proximity, 0.038337, 5e-7), "{proximity}");

        let report = paper_setup().report(&[paper_run()]).expect("valid run");
        for (sensor, by_hand) in [("encoder", encoder), ("proximity", proximity)] {
            let s = &report.sensors[sensor];
            let u = s.coefficient.expect("a coefficient");
            assert!(close(u, by_hand, 1e-15), "{sensor}: {u} vs {by_hand}");
            assert_eq!(s.measured_coefficient, s.coefficient);
            assert!(s.warnings.is_empty(), "{sensor}: {:?}", s.warnings);
        }
        // Pole 1 of the encoder, equation (4) by hand.
        let pole = &report.sensors["encoder"].poles[0];
        assert_eq!((pole.pole, pole.readings), (1, 1));
        assert!(close(pole.true_m, 25.0, 1e-12));
        assert!(close(pole.relative_error, 0.0448, 1e-12));
        assert!(close(pole.corrected_m, 26.12 * (1.0 - encoder), 1e-12));
        assert!(close(
            pole.error_mean_m,
            (26.12 * (1.0 - encoder) - 25.0).abs(),
            1e-12
        ));
        assert!(close(pole.error_max_m, pole.error_mean_m, 1e-15));
        assert!(close(pole.residual_m, pole.corrected_m - 25.0, 1e-15));
    }

    #[test]
    fn paper_run_gives_the_published_least_squares_scales() {
        let true_squared =
            25.0 * 25.0 + 50.0 * 50.0 + 75.0 * 75.0 + 100.0 * 100.0 + 125.0 * 125.0 + 150.0 * 150.0;
        let encoder = (26.12 * 25.0
            + 51.96 * 50.0
            + 77.66 * 75.0
            + 103.80 * 100.0
            + 129.26 * 125.0
            + 155.50 * 150.0)
            / true_squared;
        let proximity = (26.14 * 25.0
            + 52.02 * 50.0
            + 77.65 * 75.0
            + 103.81 * 100.0
            + 129.24 * 125.0
            + 155.50 * 150.0)
            / true_squared;
        assert!(close(encoder, 1.036273, 5e-7), "{encoder}");
        assert!(close(proximity, 1.036295, 5e-7), "{proximity}");

        let report = paper_setup().report(&[paper_run()]).expect("valid run");
        for (sensor, by_hand, last_raw) in [
            ("encoder", encoder, 155.50),
            ("proximity", proximity, 155.50),
        ] {
            let s = &report.sensors[sensor];
            let k = s.least_squares_scale.expect("a scale");
            assert!(close(k, by_hand, 1e-15), "{sensor}: {k} vs {by_hand}");
            assert_eq!(s.least_squares_correction(), Some(Correction::Scale(k)));
            let last = s.poles.last().expect("six poles");
            let corrected = last.corrected_ls_m.expect("a corrected distance");
            assert!(close(corrected, last_raw / by_hand, 1e-12));
            assert!(close(
                last.residual_ls_m.expect("a residual"),
                corrected - 150.0,
                1e-15
            ));
        }
    }

    #[test]
    fn paper_run_capacity_uncorrected_and_corrected() {
        let calibration = paper_setup();
        let runs = [paper_run()];
        // `check(cell length, tolerance, coefficient override, expected rows by sensor)`.
        let check = |l1: f64, tau: f64, coefficient: Option<f64>, expected: [(&str, f64); 2]| {
            let q = query(l1, tau, Statistic::Mean, coefficient);
            let report = calibration.capacity(&runs, &q).expect("valid query");
            for (sensor, length) in expected {
                let s = &report.sensors[sensor];
                assert!(close(s.allowed_error_m, tau * l1, 1e-12));
                assert_eq!(
                    s.max_row_length_m, length,
                    "{sensor} at {l1} m, {tau}, {coefficient:?}"
                );
            }
        };
        // Uncorrected, the encoder is off by 1.12, 1.96, 2.66 m at the first three poles and
        // 40 m cells at 6 % allow 2.4 m: the third pole fails. The proximity sensor is off
        // by 1.14, 2.02, 2.65 m and fails there too.
        check(
            40.0,
            0.06,
            Some(0.0),
            [("encoder", 50.0), ("proximity", 50.0)],
        );
        // Corrected with its own u, the largest error left is 0.66 m (encoder) and 0.72 m
        // (proximity), at pole 5: every pole passes, and the answer is the last pole, not
        // more, because nothing is known beyond it.
        check(40.0, 0.06, None, [("encoder", 150.0), ("proximity", 150.0)]);
        // A 1 % tolerance (0.4 m) stops both at pole 5: the row may include pole 4 only.
        check(40.0, 0.01, None, [("encoder", 100.0), ("proximity", 100.0)]);

        let q = query(40.0, 0.06, Statistic::Mean, None);
        let report = calibration.capacity(&runs, &q).expect("valid query");
        let u = 0.038036;
        let errors: Vec<f64> = report.sensors["encoder"]
            .errors
            .iter()
            .map(|e| e.error_m)
            .collect();
        let by_hand = [
            (26.12 * (1.0 - u) - 25.0_f64).abs(),
            (51.96 * (1.0 - u) - 50.0_f64).abs(),
            (77.66 * (1.0 - u) - 75.0_f64).abs(),
            (103.80 * (1.0 - u) - 100.0_f64).abs(),
            (129.26 * (1.0 - u) - 125.0_f64).abs(),
            (155.50 * (1.0 - u) - 150.0_f64).abs(),
        ];
        for (e, h) in errors.iter().zip(by_hand) {
            assert!(close(*e, h, 1e-4), "{e} vs {h}");
        }
        assert!(close(errors[4], 0.657, 1e-3), "{}", errors[4]);
        let first = &report.sensors["encoder"].errors[0];
        assert!(close(first.positioning_error, first.error_m / 40.0, 1e-15));
    }

    #[test]
    fn capacity_is_zero_when_the_first_pole_fails() {
        let q = query(10.0, 0.05, Statistic::Mean, Some(0.0));
        let report = paper_setup()
            .capacity(&[paper_run()], &q)
            .expect("valid query");
        // 0.5 m allowed, 1.12 m off at the first pole.
        assert_eq!(report.sensors["encoder"].max_row_length_m, 0.0);
        assert_eq!(report.sensors["encoder"].coefficient, Some(0.0));
        assert!(!report.sensors["encoder"].errors[0].within_tolerance);
    }

    #[test]
    fn an_error_equal_to_the_allowance_passes() {
        // 102.4 - 100 is 2.4000000000000057 in floats; 2.4 m is allowed.
        let calibration = setup(
            CalibrationKind::Validation,
            &["encoder"],
            &[("encoder", 0.0)],
        );
        let run = encoder_run(&[(4, 102.4)]);
        let q = query(40.0, 0.06, Statistic::Mean, None);
        let report = calibration.capacity(&[run], &q).expect("valid query");
        assert_eq!(report.sensors["encoder"].max_row_length_m, 100.0);
    }

    #[test]
    fn a_skipped_pole_counts_by_its_number() {
        // Pole 3 fell; the readings at poles 1, 2, 4, 5 are 4 % long.
        let run = encoder_run(&[(1, 26.0), (2, 52.0), (4, 104.0), (5, 130.0)]);
        let calibration = setup(CalibrationKind::Calibration, &["encoder"], &[]);
        let report = calibration.report(&[run]).expect("valid run");
        let s = &report.sensors["encoder"];
        let poles: Vec<(u32, f64)> = s.poles.iter().map(|p| (p.pole, p.true_m)).collect();
        assert_eq!(poles, [(1, 25.0), (2, 50.0), (4, 100.0), (5, 125.0)]);
        assert!(close(s.coefficient.expect("a coefficient"), 0.04, 1e-12));
        assert!(close(s.least_squares_scale.expect("a scale"), 1.04, 1e-12));
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    }

    #[test]
    fn missed_and_doubled_poles_raise_warnings() {
        let calibration = setup(CalibrationKind::Calibration, &["encoder"], &[]);
        // `check(readings, expected warnings as (code, pole))`, all in run 1. Only warnings
        // about a pole count: a run that starts a pole late is also far off on the whole.
        let check = |readings: &[(u32, f64)], expected: &[(WarningCode, u32)]| {
            let report = calibration
                .report(&[encoder_run(readings)])
                .expect("valid run");
            let warnings = &report.sensors["encoder"].warnings;
            let seen: Vec<(WarningCode, u32)> = warnings
                .iter()
                .filter_map(|w| Some((w.code, w.pole?)))
                .collect();
            assert_eq!(seen, expected, "{readings:?}");
            assert!(
                warnings
                    .iter()
                    .filter(|w| w.pole.is_some())
                    .all(|w| w.run == Some(1))
            );
        };
        let clean = [(1, 26.0), (2, 52.0), (3, 78.0), (4, 104.0), (5, 130.0)];
        check(&clean, &[]);
        // Not pressed at pole 3: the reading logged as pole 3 was taken at pole 4.
        let missed = [(1, 26.0), (2, 52.0), (3, 104.0), (4, 130.0), (5, 156.0)];
        check(&missed, &[(WarningCode::MissedPole, 3)]);
        // Pressed twice at pole 2: the reading logged as pole 3 was taken at pole 2.
        let doubled = [(1, 26.0), (2, 52.0), (3, 52.3), (4, 78.0), (5, 104.0)];
        check(&doubled, &[(WarningCode::DoubledPole, 3)]);
        // The step from the start counts too: not pressed at pole 1.
        check(&[(1, 52.0), (2, 78.0)], &[(WarningCode::MissedPole, 1)]);
        // A skipped pole is a long step that was expected.
        check(&[(1, 26.0), (2, 52.0), (4, 104.0)], &[]);
    }

    #[test]
    fn a_coefficient_too_large_to_be_slip_is_flagged() {
        let calibration = setup(CalibrationKind::Calibration, &["encoder"], &[]);
        let run = encoder_run(&[(1, 40.0), (2, 80.0)]);
        let report = calibration.report(&[run]).expect("valid run");
        let codes: Vec<WarningCode> = report.sensors["encoder"]
            .warnings
            .iter()
            .map(|w| w.code)
            .collect();
        assert!(codes.contains(&WarningCode::LargeCoefficient), "{codes:?}");
    }

    #[test]
    fn validation_uses_the_given_coefficients_over_two_runs() {
        let calibration = setup(
            CalibrationKind::Validation,
            &["encoder"],
            &[("encoder", 0.04)],
        );
        let runs = [
            encoder_run(&[(1, 26.0), (2, 52.0)]),
            encoder_run(&[(1, 26.5), (2, 52.5)]),
        ];
        let report = calibration.report(&runs).expect("valid runs");
        assert_eq!(report.kind, CalibrationKind::Validation);
        assert_eq!(report.runs, 2);
        let s = &report.sensors["encoder"];
        assert_eq!(s.coefficient, Some(0.04));
        assert_eq!(s.correction(), Some(Correction::Coefficient(0.04)));
        // The runs' own u, from the poles' mean raw distances 26.25 and 52.25 m.
        let own = ((26.25 - 25.0) / 25.0 + (52.25 - 50.0) / 50.0) / 2.0;
        assert!(close(s.measured_coefficient.expect("measured"), own, 1e-12));
        // k is still computed from the data.
        let k = (26.25 * 25.0 + 52.25 * 50.0) / (25.0 * 25.0 + 50.0 * 50.0);
        assert!(close(s.least_squares_scale.expect("a scale"), k, 1e-12));

        // `(pole, mean raw, corrected, error mean, error max)`, by hand with u = 0.04.
        let expected = [
            (1, 26.25, 26.25 * 0.96, (0.04 + 0.44) / 2.0, 0.44),
            (2, 52.25, 52.25 * 0.96, (0.08 + 0.40) / 2.0, 0.40),
        ];
        assert_eq!(s.poles.len(), expected.len());
        for (pole, (number, raw, corrected, mean, max)) in s.poles.iter().zip(expected) {
            assert_eq!((pole.pole, pole.readings), (number, 2));
            assert!(
                close(pole.raw_m, raw, 1e-12),
                "pole {number} raw {}",
                pole.raw_m
            );
            assert!(
                close(pole.corrected_m, corrected, 1e-12),
                "pole {number} corrected"
            );
            assert!(
                close(pole.error_mean_m, mean, 1e-12),
                "pole {number} mean {}",
                pole.error_mean_m
            );
            assert!(
                close(pole.error_max_m, max, 1e-12),
                "pole {number} max {}",
                pole.error_max_m
            );
        }
    }

    #[test]
    fn max_and_mean_give_different_rows() {
        let calibration = setup(
            CalibrationKind::Validation,
            &["encoder"],
            &[("encoder", 0.0)],
        );
        // Pole 1 is 0.2 and 0.4 m off, pole 2 is 0.5 and 1.5 m off: the mean (1.0 m) at
        // pole 2 is within 1.2 m, the worst run (1.5 m) is not.
        let runs = [
            encoder_run(&[(1, 25.2), (2, 50.5)]),
            encoder_run(&[(1, 25.4), (2, 51.5)]),
        ];
        let length = |statistic| {
            let q = query(20.0, 0.06, statistic, None);
            let report = calibration.capacity(&runs, &q).expect("valid query");
            report.sensors["encoder"].max_row_length_m
        };
        assert_eq!(length(Statistic::Mean), 50.0);
        assert_eq!(length(Statistic::Max), 25.0);
    }

    #[test]
    fn no_runs_report_sensors_with_nothing_measured() {
        let report = paper_setup().report(&[]).expect("no runs is valid");
        assert_eq!(report.runs, 0);
        for s in report.sensors.values() {
            assert_eq!((s.coefficient, s.least_squares_scale), (None, None));
            assert!(s.poles.is_empty() && s.warnings.is_empty());
        }
        let validation = setup(
            CalibrationKind::Validation,
            &["encoder"],
            &[("encoder", 0.03)],
        );
        let report = validation.report(&[]).expect("no runs is valid");
        assert_eq!(report.sensors["encoder"].coefficient, Some(0.03));
        assert_eq!(report.sensors["encoder"].measured_coefficient, None);
        let q = query(40.0, 0.06, Statistic::Max, None);
        let capacity = paper_setup().capacity(&[], &q).expect("valid query");
        assert_eq!(capacity.sensors["encoder"].max_row_length_m, 0.0);
        assert_eq!(capacity.sensors["encoder"].coefficient, None);
    }

    #[test]
    fn check_run_names_every_bad_field() {
        let calibration = paper_setup();
        let run = Run {
            readings: vec![
                reading(0, &[("encoder", f64::NAN), ("proximity", 26.0)]),
                reading(2, &[("encoder", -1.0), ("radar", 3.0)]),
                reading(2, &[("encoder", 78.0), ("proximity", 78.0)]),
                reading(4, &[("encoder", 104.0), ("proximity", f64::INFINITY)]),
            ],
        };
        let err = calibration.check_run(&run).unwrap_err();
        assert_eq!(
            fields(&err),
            [
                "readings[0].pole",
                "readings[0].raw_m.encoder",
                "readings[1].raw_m.encoder",
                "readings[1].raw_m.proximity",
                "readings[1].raw_m.radar",
                "readings[2].pole",
                "readings[3].raw_m.proximity",
            ]
        );
        let empty = Run { readings: vec![] };
        assert_eq!(
            fields(&calibration.check_run(&empty).unwrap_err()),
            ["readings"]
        );
        // The report checks its runs too, naming the run.
        let err = calibration.report(&[paper_run(), empty]).unwrap_err();
        assert_eq!(fields(&err), ["runs[1].readings"]);
    }

    #[test]
    fn a_bad_setup_names_every_field() {
        let err = Calibration::new(CalibrationSpec {
            kind: CalibrationKind::Validation,
            pole_spacing_m: 0.0,
            sensors: vec![
                "encoder".into(),
                "encoder".into(),
                " ".into(),
                "proximity".into(),
            ],
            coefficients: [("encoder", 0.7), ("radar", 0.01)]
                .iter()
                .map(|&(s, u)| (s.to_owned(), u))
                .collect(),
        })
        .unwrap_err();
        assert_eq!(
            fields(&err),
            [
                "pole_spacing_m",
                "sensors[1]",
                "sensors[2]",
                "coefficients.proximity",
                "coefficients.encoder",
                "coefficients.radar",
            ]
        );
        let err = Calibration::new(CalibrationSpec {
            kind: CalibrationKind::Calibration,
            pole_spacing_m: f64::NAN,
            sensors: vec![],
            coefficients: [("encoder".to_owned(), 0.03)].into_iter().collect(),
        })
        .unwrap_err();
        assert_eq!(
            fields(&err),
            ["pole_spacing_m", "sensors", "coefficients.encoder"]
        );
    }

    #[test]
    fn a_bad_capacity_query_names_every_field() {
        let calibration = paper_setup();
        let bad_run = encoder_run(&[(1, 26.0)]);
        let q = query(0.0, 1.0, Statistic::Mean, Some(0.5));
        let err = calibration.capacity(&[bad_run], &q).unwrap_err();
        assert_eq!(
            fields(&err),
            [
                "cell_length_m",
                "tolerance",
                "coefficient",
                "runs[0].readings[0].raw_m.proximity"
            ]
        );
    }

    #[test]
    fn pole_spacings_and_raw_readings_obey_the_contract_limits() {
        /// The field named and the words, when the case is refused.
        type Refusal = Option<(&'static str, &'static str)>;
        // `(pole spacing, raw reading of the encoder at pole 1, expected refusal)`.
        let cases: [(f64, f64, Refusal); 6] = [
            (1.0, 10_000.0, None),
            (1000.0, 0.0, None),
            (
                0.5,
                1.0,
                Some((
                    "pole_spacing_m",
                    "must be between 1 m and 1000 m, got 0.5 m",
                )),
            ),
            (
                1000.5,
                1.0,
                Some((
                    "pole_spacing_m",
                    "must be between 1 m and 1000 m, got 1000.5 m",
                )),
            ),
            (
                25.0,
                10_000.5,
                Some((
                    "readings[0].raw_m.encoder",
                    "must be at most 10000 m (10 km), got 10000.5 m",
                )),
            ),
            (
                25.0,
                1e300,
                Some((
                    "readings[0].raw_m.encoder",
                    "must be at most 10000 m (10 km), got 1e300 m",
                )),
            ),
        ];
        for (spacing, raw, expected) in cases {
            let calibration = Calibration::new(CalibrationSpec {
                kind: CalibrationKind::Calibration,
                pole_spacing_m: spacing,
                sensors: vec!["encoder".into()],
                coefficients: BTreeMap::new(),
            });
            let result = calibration.and_then(|c| c.check_run(&encoder_run(&[(1, raw)])));
            let got = result
                .err()
                .map(|Invalid(p)| (p[0].field.clone(), p[0].message.clone()));
            let expected = expected.map(|(f, m)| (f.to_owned(), m.to_owned()));
            assert_eq!(got, expected, "spacing {spacing}, raw {raw}");
        }
    }

    #[test]
    fn a_capacity_query_asks_about_cells_a_field_could_have() {
        let calibration = paper_setup();
        // `(cell length, expected message)`.
        let cases = [
            (0.5, None),
            (1000.0, None),
            (0.1, Some("must be between 0.5 m and 1000 m, got 0.1 m")),
            (
                1.7e308,
                Some("must be between 0.5 m and 1000 m, got 1.7e308 m"),
            ),
            (f64::INFINITY, Some("must be a finite number, got inf")),
        ];
        for (cell_length_m, expected) in cases {
            let q = query(cell_length_m, 0.06, Statistic::Mean, None);
            let got = calibration.capacity(&[paper_run()], &q).err();
            let got = got.map(|Invalid(p)| (p[0].field.clone(), p[0].message.clone()));
            let expected = expected.map(|m| ("cell_length_m".to_owned(), m.to_owned()));
            assert_eq!(got, expected, "cell_length_m {cell_length_m}");
        }
    }

    #[test]
    fn a_csv_obeys_the_same_limits_on_its_line() {
        let err = parse_runs_csv("true_m,encoder_m\n25,26\n50,12000\n", 25.0).unwrap_err();
        assert_eq!(
            err.0,
            [LineProblem {
                line: Some(3),
                field: Some("encoder_m".to_owned()),
                message: "must be at most 10000 m (10 km), got 12000 m".to_owned(),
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

    #[test]
    fn a_csv_without_its_columns_says_so() {
        // `check(text, spacing, expected (line, field) of each problem)`.
        let check = |text: &str, spacing: f64, expected: &[(Option<u64>, Option<&str>)]| {
            let err = parse_runs_csv(text, spacing).unwrap_err();
            let seen: Vec<(Option<u64>, Option<&str>)> =
                err.0.iter().map(|p| (p.line, p.field.as_deref())).collect();
            assert_eq!(seen, expected, "{text:?}: {err}");
        };
        check("", 25.0, &[(None, None)]);
        check(" \n\n", 25.0, &[(None, None)]);
        check("encoder_m,proximity_m\n26,26\n", 25.0, &[(Some(1), None)]);
        check("pole,run\n1,1\n", 25.0, &[(Some(1), None)]);
        check("pole,encoder_m\n", 25.0, &[(None, None)]);
        check(
            "pole,true_m,encoder_m,_m,encoder\n1,25,26,1,26\n",
            25.0,
            &[
                (Some(1), Some("true_m")),
                (Some(1), Some("_m")),
                (Some(1), Some("encoder")),
            ],
        );
        check(
            "true_m,encoder_m\n25,26\n",
            0.0,
            &[(None, Some("pole_spacing_m"))],
        );
    }

    #[test]
    fn json_shapes_match_the_api() {
        let run: Run = serde_json::from_str(
            r#"{"readings":[{"pole":1,"raw_m":{"encoder":26.12,"proximity":26.14}}]}"#,
        )
        .expect("the API's run shape");
        assert_eq!(run.readings[0].raw_m["proximity"], 26.14);
        let spec: CalibrationSpec = serde_json::from_str(
            r#"{"kind":"validation","pole_spacing_m":25,"sensors":["encoder"],"coefficients":{"encoder":0.038}}"#,
        )
        .expect("the API's setup shape");
        assert_eq!(spec.kind, CalibrationKind::Validation);

        let report = paper_setup().report(&[paper_run()]).expect("valid run");
        let json = serde_json::to_value(&report).expect("serializable");
        assert_eq!(json["kind"], "calibration");
        assert_eq!(json["runs"], 1);
        let encoder = &json["sensors"]["encoder"];
        for key in ["coefficient", "least_squares_scale", "poles", "warnings"] {
            assert!(!encoder[key].is_null(), "{key}");
        }
        let pole = &encoder["poles"][0];
        for key in [
            "pole",
            "true_m",
            "raw_m",
            "relative_error",
            "corrected_m",
            "error_mean_m",
            "error_max_m",
            "corrected_ls_m",
        ] {
            assert!(pole[key].is_number(), "{key}");
        }

        let missed = setup(CalibrationKind::Calibration, &["encoder"], &[])
            .report(&[encoder_run(&[(1, 52.0)])])
            .expect("valid run");
        let warning =
            serde_json::to_value(&missed.sensors["encoder"].warnings[0]).expect("serializable");
        assert_eq!(warning["code"], "missed_pole");
        assert_eq!(
            (warning["run"].as_u64(), warning["pole"].as_u64()),
            (Some(1), Some(1))
        );

        let q: CapacityQuery =
            serde_json::from_str(r#"{"cell_length_m":50,"tolerance":0.05}"#).expect("query");
        assert_eq!((q.statistic, q.coefficient), (Statistic::Mean, None));
        let capacity = paper_setup()
            .capacity(&[paper_run()], &q)
            .expect("valid query");
        let json = serde_json::to_value(&capacity).expect("serializable");
        assert_eq!(json["statistic"], "mean");
        let encoder = &json["sensors"]["encoder"];
        assert!(encoder["allowed_error_m"].is_number() && encoder["max_row_length_m"].is_number());
        assert!(
            encoder["errors"][0]["true_m"].is_number()
                && encoder["errors"][0]["error_m"].is_number()
        );
    }

    proptest! {
        /// A constant slip `s` is measured as `u = s`; correcting by it leaves `y s^2`,
        /// since `y (1 + s)(1 - s) = y (1 - s^2)`; the least-squares scale is `1 + s` and
        /// corrects exactly.
        #[test]
        fn constant_slip_is_measured_exactly(
            s in -0.1f64..0.1,
            spacing in 1.0f64..100.0,
            poles in 1u32..30,
        ) {
            let run = Run {
                readings: (1..=poles)
                    .map(|pole| reading(pole, &[("encoder", f64::from(pole) * spacing * (1.0 + s))]))
                    .collect(),
            };
            let calibration = Calibration::new(CalibrationSpec {
                kind: CalibrationKind::Calibration,
                pole_spacing_m: spacing,
                sensors: vec!["encoder".into()],
                coefficients: BTreeMap::new(),
            })
            .expect("valid setup");
            let report = calibration.report(&[run]).expect("valid run");
            let sensor = &report.sensors["encoder"];
            let u = sensor.coefficient.expect("a coefficient");
            let k = sensor.least_squares_scale.expect("a scale");
            prop_assert!(close(u, s, 1e-9), "u = {} for s = {}", u, s);
            prop_assert!(close(k, 1.0 + s, 1e-9), "k = {} for s = {}", k, s);
            for pole in &sensor.poles {
                let y = pole.true_m;
                prop_assert!(close(pole.error_mean_m, y * s * s, 1e-9 * y), "pole {}", pole.pole);
                prop_assert!(close(Correction::Scale(k).apply(pole.raw_m), y, 1e-9 * y));
                prop_assert!(close(pole.corrected_ls_m.expect("corrected"), y, 1e-9 * y));
            }
        }
    }
}
