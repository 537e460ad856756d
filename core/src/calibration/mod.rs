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
//!
//! This file holds what a calibration is given and checks: the setup a user describes
//! ([`CalibrationSpec`], checked into a [`Calibration`]) and the [`Run`]s of
//! [`PoleReading`]s it accepts. Beside it, `method` does the arithmetic of a report and of
//! a capacity question, `report` holds the answers ([`CalibrationReport`],
//! [`CapacityReport`]) and `csv` reads hand-logged runs.

mod csv;
#[cfg(test)]
mod fixtures;
mod method;
mod report;

// `self::` because the `csv` crate has the same name as the module.
pub use self::csv::{POLE_DISTANCE_TOLERANCE, parse_runs_csv};
pub use method::{CapacityQuery, DOUBLED_POLE_RATIO, ERROR_SLACK_M, MISSED_POLE_RATIO, Statistic};
pub use report::{
    CalibrationReport, CapacityReport, ErrorPoint, PoleReport, SensorCapacity, SensorReport,
    Warning, WarningCode,
};

use crate::correction::Correction;
use crate::limits::{MAX_RAW_READING_M, check_pole_spacing};
use crate::validate::{Checker, Invalid, number};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// Largest size of a coefficient `u`, exclusive. A sensor 50 % off is broken, not slipping,
/// and at `u = 1` the correction would turn every distance into 0. One of the contract's
/// limits (see [`crate::limits`]), kept here with the calibration that measures it.
pub const MAX_COEFFICIENT: f64 = 0.5;

/// How far a reading may lie from its pole's true distance, as a fraction of it, before it
/// looks more like a typing error than slip. Wheel slip is a few percent (the study's u is
/// under 5 %); a reading 15 % off is checked with the user before it is saved.
pub const PLAUSIBLE_DEVIATION: f64 = 0.15;

/// Whether a set of runs measures the coefficients or checks given ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum CalibrationKind {
    /// The runs measure each sensor's coefficient; corrected distances use the runs' own `u`.
    Calibration,
    /// The runs were driven with given coefficients; corrected distances use those.
    Validation,
}

/// Every sensor's raw distance when the marker key was pressed at one pole.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct PoleReading {
    /// The pole's number, from 1. Numbers may skip a pole that fell or was not set.
    #[cfg_attr(feature = "schema", schemars(range(min = 1)))]
    pub pole: u32,
    /// Raw distance from the start of the run, metres, by sensor name.
    pub raw_m: BTreeMap<String, f64>,
}

/// One drive past the poles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Run {
    /// The readings in the order they were taken, poles increasing.
    #[cfg_attr(feature = "schema", schemars(length(min = 1)))]
    pub readings: Vec<PoleReading>,
}

impl Run {
    /// The largest `|raw - true| / true` of any reading of any sensor, with poles every
    /// `pole_spacing_m`: a few hundredths for a real run, far more for a typing error. 0
    /// for a run with no readings.
    pub fn worst_deviation(&self, pole_spacing_m: f64) -> f64 {
        self.readings
            .iter()
            .flat_map(|r| {
                let true_m = f64::from(r.pole) * pole_spacing_m;
                r.raw_m
                    .values()
                    .map(move |raw| ((raw - true_m) / true_m).abs())
            })
            .filter(|d| d.is_finite())
            .fold(0.0, f64::max)
    }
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

impl Calibration {
    /// Checks a calibration description, naming every bad field.
    ///
    /// The pole spacing must be within
    /// [`MIN_POLE_SPACING_M`](crate::limits::MIN_POLE_SPACING_M) to
    /// [`MAX_POLE_SPACING_M`](crate::limits::MAX_POLE_SPACING_M). A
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
}

/// The problem with a raw reading beyond [`MAX_RAW_READING_M`].
fn reading_too_far(raw: f64) -> String {
    format!(
        "must be at most {MAX_RAW_READING_M} m (10 km), got {} m",
        number(raw)
    )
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

#[cfg(test)]
mod tests {
    use super::fixtures::{encoder_run, fields, paper_run, paper_setup, reading};
    use super::*;

    #[test]
    fn a_typing_error_stands_out_of_the_worst_deviation() {
        let paper = paper_run().worst_deviation(25.0);
        assert!(paper > 0.0 && paper < PLAUSIBLE_DEVIATION, "{paper}");
        let mut typo = paper_run();
        // 26.12 m at the first pole typed as 2612.
        typo.readings[0].raw_m.insert("encoder".into(), 2612.0);
        let d = typo.worst_deviation(25.0);
        assert!((d - (2612.0 - 25.0) / 25.0).abs() < 1e-9, "{d}");
        assert_eq!(Run { readings: vec![] }.worst_deviation(25.0), 0.0);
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
}
