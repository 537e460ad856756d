//! The arithmetic of a calibration: each sensor's coefficient `u` (equations 2 and 3) and
//! least-squares scale `k`, the corrected distance and remaining error at every pole, the
//! warnings about a reading that looks wrong, and from the remaining errors the longest row
//! a calibration supports.
//!
//! Every run is checked (see [`Calibration::check_runs`]) before any of it is used.

use super::report::{
    CalibrationReport, CapacityReport, ErrorPoint, PoleReport, SensorCapacity, SensorReport,
    Warning, WarningCode,
};
use super::{Calibration, CalibrationKind, MAX_COEFFICIENT, Run, check_coefficient};
use crate::correction::Correction;
use crate::limits::check_cell_size;
use crate::validate::{Checker, Invalid};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A step between consecutive readings longer than this many times the expected pole
/// distance looks like a missed pole: at 1.5 the step is already halfway to the two pole
/// distances a missed marker press gives, while slip of a few percent stays far below it.
pub const MISSED_POLE_RATIO: f64 = 1.5;

/// A step shorter than this many times the expected pole distance looks like a doubled
/// pole: a marker pressed twice gives a step near 0, and 0.5 is halfway to a normal step.
pub const DOUBLED_POLE_RATIO: f64 = 0.5;

/// Metres by which an error may exceed the allowed error and still pass, so that an error
/// equal to the allowance on paper is not failed by the last bits of a float subtraction.
pub const ERROR_SLACK_M: f64 = 1e-9;

/// Which statistic over several runs judges a pole's remaining error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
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

impl Calibration {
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

#[cfg(test)]
mod tests {
    use super::super::CalibrationSpec;
    use super::super::fixtures::{encoder_run, fields, paper_run, paper_setup, reading, setup};
    use super::*;
    use proptest::prelude::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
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
