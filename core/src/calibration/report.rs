//! The answers of a calibration: the report of a calibration or validation run by sensor and
//! by pole, with its warnings, and the report of how long a row each sensor supports.
//!
//! These are plain data, made by the method (`method.rs`) and serialised as the API answers.

use super::CalibrationKind;
use super::method::Statistic;
use crate::correction::Correction;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The answer to a calibration or validation.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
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
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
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

    /// The largest error the coefficient leaves per metre: the worst `|y'_run (1 - u) - y|
    /// / y` over the poles, which a job's `uncertainty_m` grows by. `None` without readings.
    pub fn residual_per_m(&self) -> Option<f64> {
        self.poles
            .iter()
            .filter(|p| p.true_m > 0.0 && p.error_max_m.is_finite())
            .map(|p| p.error_max_m / p.true_m)
            .reduce(f64::max)
    }
}

/// One sensor at one pole, over every run that reached it.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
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
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "schema", schemars(rename = "CalibrationWarningCode"))]
#[serde(rename_all = "snake_case")]
pub enum WarningCode {
    /// A step near two pole distances or more: the marker was probably not pressed at a pole.
    MissedPole,
    /// A step near 0: the marker was probably pressed twice at one pole.
    DoubledPole,
    /// A coefficient of [`MAX_COEFFICIENT`](super::MAX_COEFFICIENT) or more: the sensor or
    /// the pole spacing is wrong.
    LargeCoefficient,
}

/// A reading or result that looks wrong. Warnings do not stop a report: the operator
/// decides whether to drive the run again.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "schema", schemars(rename = "CalibrationWarning"))]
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
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "schema", schemars(rename = "Capacity"))]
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
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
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
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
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

#[cfg(test)]
mod tests {
    use super::super::fixtures::{encoder_run, paper_run, paper_setup, setup};
    use super::super::{CalibrationSpec, CapacityQuery, Run};
    use super::*;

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
}
