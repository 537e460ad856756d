//! The limits every input respects, in one place.
//!
//! docs/api.md ("Limits every input respects"): numbers outside what a farm can mean are refused,
//! naming the field, before anything is stored or commanded. The constants below are those
//! limits, and every check that applies one takes it from here: [`crate::grid::FieldGrid::new`]
//! (cell sizes, cell count), [`crate::calibration::Calibration::new`] and the run checks
//! (pole spacing, raw readings), [`crate::calibration::Calibration::capacity`] (the cell
//! length asked about) and the prescription parsers (the rate ceiling). Every limit is
//! inclusive: a value equal to it is accepted. A refusal says the allowed range and the
//! value it got, in the style of [`crate::validate::Checker::within_unit`].
//!
//! Two limits of the contract are kept with their own concern and only named here: the
//! coefficient bound [`MAX_COEFFICIENT`] (0.5 either way, exclusive, with the calibration
//! that measures coefficients; re-exported here), and the grid's own shape rules
//! ([`crate::grid::MAX_CELLS_PER_SIDE`], [`crate::grid::MAX_LEAN_DEG`]). The contract's
//! limit on metering delays has no counterpart here, since the core takes no metering
//! delay.
//!
//! The rate ceiling is the one limit a caller chooses: the server makes it configurable
//! (`WHEELGRID_MAX_RATE`, default [`DEFAULT_MAX_RATE`]), so the parsers and the job take
//! it as an argument rather than reading this constant, and `f64::INFINITY` means no
//! ceiling.

use crate::validate::Checker;

pub use crate::calibration::MAX_COEFFICIENT;

/// The highest rate a prescription may give a cell, per hectare in its unit, unless the
/// caller chooses another ceiling. 5,000 kg/ha is several times any fertilizer rate; a rate
/// above it is a unit or a decimal point gone wrong, and metering it would waste a field's
/// worth of product in one cell.
pub const DEFAULT_MAX_RATE: f64 = 5_000.0;

/// The shortest cell length `l1` and narrowest cell width `l2`, metres. Below half a metre
/// a cell is narrower than any implement can resolve.
pub const MIN_CELL_SIZE_M: f64 = 0.5;

/// The longest cell length `l1` and widest cell width `l2`, metres. A kilometre-long cell
/// is a whole field; beyond it the number is a unit mistake, and the cell formulas would
/// only grow the rounding of every later step.
pub const MAX_CELL_SIZE_M: f64 = 1_000.0;

/// The most cells a field may have, `Mmax Nmax`: a 2,000 x 2,000 grid, which keeps a
/// prescription of every cell (rates and flags) within a few tens of megabytes.
pub const MAX_CELLS: u64 = 4_000_000;

/// The shortest distance between marker poles, metres. Closer poles measure the driver's
/// reaction time at the marker key rather than the wheel.
pub const MIN_POLE_SPACING_M: f64 = 1.0;

/// The longest distance between marker poles, metres.
pub const MAX_POLE_SPACING_M: f64 = 1_000.0;

/// The longest raw distance a pole reading may have, metres. A calibration row is a few
/// hundred metres; a reading beyond 10 km is a counter or a typing mistake.
pub const MAX_RAW_READING_M: f64 = 10_000.0;

/// Checks a cell length or width (`cell_length_m`, `cell_width_m`) against
/// [`MIN_CELL_SIZE_M`] and [`MAX_CELL_SIZE_M`].
pub fn check_cell_size(c: &mut Checker, field: &str, value: f64) {
    c.within_unit(field, value, MIN_CELL_SIZE_M, MAX_CELL_SIZE_M, "m");
}

/// Checks a pole spacing against [`MIN_POLE_SPACING_M`] and [`MAX_POLE_SPACING_M`].
pub fn check_pole_spacing(c: &mut Checker, field: &str, value: f64) {
    c.within_unit(field, value, MIN_POLE_SPACING_M, MAX_POLE_SPACING_M, "m");
}

/// Whether `rate` is above the ceiling `max_rate`. A NaN ceiling refuses every rate: a
/// ceiling that is not a number is a caller's mistake, and refusing is the side that wastes
/// no product.
pub fn above_ceiling(rate: f64, max_rate: f64) -> bool {
    rate > max_rate || rate.is_nan() || max_rate.is_nan()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::validate::Invalid;

    #[test]
    fn limits_are_inclusive_and_refusals_say_the_range() {
        // `(check, value, expected message or None)`.
        type Check = fn(&mut Checker, &str, f64);
        let cases: [(Check, f64, Option<&str>); 9] = [
            (check_cell_size, 0.5, None),
            (check_cell_size, 1000.0, None),
            (
                check_cell_size,
                0.49,
                Some("must be between 0.5 m and 1000 m, got 0.49 m"),
            ),
            (
                check_cell_size,
                1.7e308,
                Some("must be between 0.5 m and 1000 m, got 1.7e308 m"),
            ),
            (
                check_cell_size,
                f64::INFINITY,
                Some("must be a finite number, got inf"),
            ),
            (check_pole_spacing, 1.0, None),
            (check_pole_spacing, 1000.0, None),
            (
                check_pole_spacing,
                0.9,
                Some("must be between 1 m and 1000 m, got 0.9 m"),
            ),
            (
                check_pole_spacing,
                1000.5,
                Some("must be between 1 m and 1000 m, got 1000.5 m"),
            ),
        ];
        for (check, value, expected) in cases {
            let mut c = Checker::new();
            check(&mut c, "x", value);
            let got = match c.finish(()) {
                Ok(()) => None,
                Err(Invalid(problems)) => Some(problems[0].message.clone()),
            };
            assert_eq!(got.as_deref(), expected, "{value}");
        }
    }

    #[test]
    fn the_rate_ceiling_is_inclusive_and_a_nan_ceiling_refuses() {
        let cases = [
            (5000.0, DEFAULT_MAX_RATE, false),
            (5000.000001, DEFAULT_MAX_RATE, true),
            (1e308, f64::INFINITY, false),
            (f64::INFINITY, f64::INFINITY, false),
            (0.0, f64::NAN, true),
            (f64::NAN, DEFAULT_MAX_RATE, true),
        ];
        for (rate, max_rate, above) in cases {
            assert_eq!(above_ceiling(rate, max_rate), above, "{rate} vs {max_rate}");
        }
    }
}
