//! Turning a raw distance into the corrected distance used as `S`.
//!
//! Slip, soft soil, tyre load and the true rolling diameter make the raw distance wrong by
//! a few percent (docs/method.md section 4). A calibration measures that error either as the
//! study's coefficient `u` (equation 4, `y'' = y' (1 - u)`) or as a least-squares scale `k`
//! through the origin (`y'' = y' / k`, the exact inverse of `y' = k y`).

use serde::{Deserialize, Serialize};

/// How a sensor's raw distance is corrected.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "value")]
pub enum Correction {
    /// The study's coefficient: `y'' = y' (1 - u)`, `u` a fraction (0.038 for 3.8 %).
    Coefficient(f64),
    /// The least-squares scale: `y'' = y' / k`.
    Scale(f64),
}

impl Correction {
    /// No correction at all.
    pub const NONE: Correction = Correction::Coefficient(0.0);

    /// The corrected distance for a raw one.
    pub fn apply(self, raw_m: f64) -> f64 {
        raw_m * self.factor()
    }

    /// The factor a raw distance is multiplied by.
    pub fn factor(self) -> f64 {
        match self {
            Correction::Coefficient(u) => 1.0 - u,
            Correction::Scale(k) => 1.0 / k,
        }
    }

    /// The correction as a coefficient `u` (the API's `coefficient`): itself, or `k - 1`
    /// for a scale (`raw = true k`, so `u = (raw - true) / true`).
    pub fn coefficient(self) -> f64 {
        match self {
            Correction::Coefficient(u) => u,
            Correction::Scale(k) => k - 1.0,
        }
    }

    /// Whether the correction can be applied: finite, and leaving distances positive.
    pub fn is_usable(self) -> bool {
        let f = self.factor();
        f.is_finite() && f > 0.0
    }
}

impl Default for Correction {
    fn default() -> Self {
        Correction::NONE
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coefficient_and_scale_correct_a_raw_distance() {
        assert!((Correction::Coefficient(0.04).apply(100.0) - 96.0).abs() < 1e-12);
        assert!((Correction::Scale(1.04).apply(104.0) - 100.0).abs() < 1e-12);
        assert!((Correction::NONE.apply(12.5) - 12.5).abs() < 1e-15);
    }

    #[test]
    fn unusable_corrections_are_recognised() {
        assert!(Correction::Coefficient(0.5).is_usable());
        assert!(!Correction::Coefficient(1.0).is_usable());
        assert!(!Correction::Coefficient(f64::NAN).is_usable());
        assert!(!Correction::Scale(0.0).is_usable());
        assert!(!Correction::Scale(-1.0).is_usable());
    }
}
