//! The runs and setups the calibration's unit tests share: the study's run written out from
//! its table, one-sensor runs, and the setups they are checked against.

use super::{Calibration, CalibrationKind, CalibrationSpec, PoleReading, Run};
use crate::validate::Invalid;

pub(super) fn reading(pole: u32, raws: &[(&str, f64)]) -> PoleReading {
    PoleReading {
        pole,
        raw_m: raws.iter().map(|&(s, v)| (s.to_owned(), v)).collect(),
    }
}

/// A run of one sensor, `encoder`, from `(pole, raw)` pairs.
pub(super) fn encoder_run(readings: &[(u32, f64)]) -> Run {
    Run {
        readings: readings
            .iter()
            .map(|&(pole, raw)| reading(pole, &[("encoder", raw)]))
            .collect(),
    }
}

/// The study's run, written out from the table rather than parsed, so the method's tests
/// do not depend on the CSV reader.
pub(super) fn paper_run() -> Run {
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

pub(super) fn setup(
    kind: CalibrationKind,
    sensors: &[&str],
    coefficients: &[(&str, f64)],
) -> Calibration {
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

pub(super) fn paper_setup() -> Calibration {
    setup(CalibrationKind::Calibration, &["encoder", "proximity"], &[])
}

pub(super) fn fields(err: &Invalid) -> Vec<&str> {
    err.0.iter().map(|p| p.field.as_str()).collect()
}
