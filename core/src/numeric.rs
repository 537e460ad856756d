//! Rounding that does not flicker at a cell boundary, and the median of a few figures.
//!
//! docs/method.md section 2: a quotient within 1e-9 of a whole number counts as that
//! number. A distance of 39.999999999999 m on 40 m cells is cell 1, not a
//! rounding accident away from it.

/// How close to a whole number a quotient must be to count as that number.
pub const WHOLE_TOLERANCE: f64 = 1e-9;

/// `ceil(x)`, except that `x` within [`WHOLE_TOLERANCE`] of a whole number is that number.
pub fn ceil_tolerant(x: f64) -> i64 {
    let nearest = x.round();
    if (x - nearest).abs() <= WHOLE_TOLERANCE {
        nearest as i64
    } else {
        x.ceil() as i64
    }
}

/// `floor(x)`, except that `x` within [`WHOLE_TOLERANCE`] of a whole number is that number.
pub fn floor_tolerant(x: f64) -> i64 {
    let nearest = x.round();
    if (x - nearest).abs() <= WHOLE_TOLERANCE {
        nearest as i64
    } else {
        x.floor() as i64
    }
}

/// The median of `values`: the middle one, or the mean of the two middle ones of an even
/// count; `None` for none. NaNs sort last, as `f64::total_cmp` has them.
pub fn median(mut values: Vec<f64>) -> Option<f64> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    values.sort_by(f64::total_cmp);
    Some(if n % 2 == 1 {
        values[n / 2]
    } else {
        (values[n / 2 - 1] + values[n / 2]) / 2.0
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whole_numbers_within_tolerance_do_not_flicker() {
        let cases = [
            (1.0, 1, 1),
            (1.0 + 1e-12, 1, 1),
            (1.0 - 1e-12, 1, 1),
            (1.0 + 1e-6, 2, 1),
            (1.0 - 1e-6, 1, 0),
            (0.0, 0, 0),
            (2.5, 3, 2),
            (-0.5, 0, -1),
        ];
        for (x, ceil, floor) in cases {
            assert_eq!(ceil_tolerant(x), ceil, "ceil_tolerant({x})");
            assert_eq!(floor_tolerant(x), floor, "floor_tolerant({x})");
        }
    }
}
