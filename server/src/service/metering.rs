//! What an implement's meter is known to do: the product per pulse its catch tests give
//! (docs/api.md, "Catch tests"), and the response time its finished jobs measured.
//!
//! A catch test counts toward the product per pulse while the implement's meter sensors
//! are exactly as they were when it was made: a test keeps their JSON ([`meter_key`]),
//! so changing the meter (another sensor, another section, another bound) leaves the
//! old tests listed but not counted.

use crate::db::{
    self, catch_tests::CatchTestRow, catch_tests::NewCatchTest, implements::ImplementRow,
};
use crate::error::{AppError, AppResult};
use crate::state::AppState;
use serde::{Deserialize, Serialize};
use wheelgrid_core::odometry::{ImplementSpec, SensorKind};
use wheelgrid_core::validate::Checker;

/// The most pulses one catch test may count.
pub(crate) const MAX_PULSES: f64 = 1e9;
/// The most product one catch test may catch, kg or litres.
pub(crate) const MAX_AMOUNT: f64 = 10_000.0;
/// Counting tests further apart than this (the largest product per pulse over the
/// smallest, less one) are warned about.
pub(crate) const TESTS_APART: f64 = 0.03;
/// The fewest measured changes a median response time is given from.
pub(crate) const MIN_DELAY_CHANGES: usize = 5;
/// The most finished jobs the median response time reaches back over.
pub(crate) const DELAY_JOBS: i64 = 10;

/// What a catch test's product was measured in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub(crate) enum CatchUnit {
    /// Weighed, kilograms.
    Kg,
    /// A liquid, litres.
    Litres,
}

impl CatchUnit {
    /// The stored name, which is also the body's field.
    pub(crate) fn as_str(self) -> &'static str {
        match self {
            CatchUnit::Kg => "kg",
            CatchUnit::Litres => "litres",
        }
    }

    fn of_name(name: &str) -> Option<CatchUnit> {
        [CatchUnit::Kg, CatchUnit::Litres]
            .into_iter()
            .find(|u| u.as_str() == name)
    }
}

/// A catch test as clients send it: the meter's pulses, and the product caught in
/// exactly one of `kg` or `litres`.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "CatchTestInput", extend("oneOf" = [
    {"required": ["kg"], "properties": {"kg": {"type": "number"}, "litres": {"type": "null"}}},
    {"required": ["litres"], "properties": {"litres": {"type": "number"}, "kg": {"type": "null"}}}
]))]
pub(crate) struct CatchTestBody {
    /// The meter's pulses while product was caught: a whole number, 1 to 10^9.
    #[schemars(range(min = 1, max = 1_000_000_000), extend("type" = "integer"))]
    pub pulses: f64,
    /// The product caught, kg (more than 0, at most 10,000).
    #[serde(default)]
    #[schemars(range(max = MAX_AMOUNT), extend("exclusiveMinimum" = 0))]
    pub kg: Option<f64>,
    /// Or, for a liquid, litres (more than 0, at most 10,000).
    #[serde(default)]
    #[schemars(range(max = MAX_AMOUNT), extend("exclusiveMinimum" = 0))]
    pub litres: Option<f64>,
}

/// The identity of an implement's meter: the JSON of its meter sensors, in order
/// (`None` without one).
pub(crate) fn meter_key(spec: &ImplementSpec) -> Option<String> {
    let meters: Vec<_> = spec
        .sensors
        .iter()
        .filter(|s| s.kind == SensorKind::Meter)
        .collect();
    if meters.is_empty() {
        return None;
    }
    serde_json::to_string(&meters).ok()
}

/// Whether a test counts toward the mean of an implement whose meter is `meter`.
pub(crate) fn counts(meter: Option<&str>, test: &CatchTestRow) -> bool {
    meter == Some(test.meter.as_str())
}

/// What the counting catch tests give.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CatchFigures {
    /// The mean product per pulse.
    pub kg_per_pulse: f64,
    /// What it is measured in.
    pub unit: CatchUnit,
    /// How many tests count.
    pub tests: usize,
    /// The largest product per pulse over the smallest, less one (0.05: 5 % apart).
    pub spread: f64,
}

impl CatchFigures {
    /// Whether the tests are further apart than [`TESTS_APART`].
    pub(crate) fn apart(&self) -> bool {
        self.spread > TESTS_APART
    }

    /// What the operator is told when they are.
    pub(crate) fn apart_warning(&self) -> Option<String> {
        self.apart().then(|| {
            format!(
                "the {} catch tests that count are {:.1} % apart (more than {} %): weigh again, \
                 and remove the test that was off",
                self.tests,
                self.spread * 100.0,
                TESTS_APART * 100.0
            )
        })
    }
}

/// The figures of the tests counting for meter `meter`; `None` when none counts.
pub(crate) fn figures(
    meter: Option<&str>,
    tests: &[CatchTestRow],
) -> AppResult<Option<CatchFigures>> {
    let counting: Vec<&CatchTestRow> = tests.iter().filter(|t| counts(meter, t)).collect();
    let Some(first) = counting.first() else {
        return Ok(None);
    };
    let unit = CatchUnit::of_name(&first.unit)
        .ok_or_else(|| db::Corrupt::new("catch test", first.id, format!("unit {}", first.unit)))?;
    let per: Vec<f64> = counting.iter().map(|t| per_pulse(t)).collect();
    let min = per.iter().copied().fold(f64::INFINITY, f64::min);
    let max = per.iter().copied().fold(0.0, f64::max);
    Ok(Some(CatchFigures {
        kg_per_pulse: per.iter().sum::<f64>() / per.len() as f64,
        unit,
        tests: per.len(),
        spread: max / min - 1.0,
    }))
}

/// A test's product per pulse.
pub(crate) fn per_pulse(test: &CatchTestRow) -> f64 {
    test.amount / test.pulses as f64
}

/// An implement's catch tests, and its meter's key.
pub(crate) async fn tests_of(
    state: &AppState,
    implement: &ImplementRow,
) -> AppResult<(Option<String>, Vec<CatchTestRow>)> {
    let meter = meter_key(&implement.spec()?);
    let tests = db::catch_tests::list(&state.db.read, implement.id).await?;
    Ok((meter, tests))
}

/// The product per pulse a job on `implement` starts with: the mean of its counting
/// catch tests (`None` without a meter or a counting test).
pub(crate) async fn kg_per_pulse(
    state: &AppState,
    implement: &ImplementRow,
) -> AppResult<Option<f64>> {
    let meter = meter_key(&implement.spec()?);
    if meter.is_none() {
        return Ok(None);
    }
    // The write pool: a test recorded a moment ago counts for the job started now.
    let tests = db::catch_tests::list(&state.db.write, implement.id).await?;
    Ok(figures(meter.as_deref(), &tests)?.map(|f| f.kg_per_pulse))
}

/// Checks a catch test for `implement` (every problem at once): 422 naming `kind`
/// without a meter sensor.
pub(crate) fn check(
    implement: &ImplementRow,
    tests: &[CatchTestRow],
    body: &CatchTestBody,
) -> AppResult<NewCatchTest> {
    let Some(meter) = meter_key(&implement.spec()?) else {
        // A good test of an implement that has no meter yet: a conflict with what is stored.
        return Err(AppError::Taken {
            message: format!(
                "kind: implement {} has no meter sensor; give one of its sensors \"kind\": \"meter\" first",
                implement.id
            ),
            details: vec![serde_json::json!({"field": "kind",
                "message": "the implement has no sensor of kind meter to calibrate"})],
        });
    };
    let mut c = Checker::new();
    let pulses = body.pulses;
    if !((1.0..=MAX_PULSES).contains(&pulses) && pulses.fract() == 0.0) {
        c.problem(
            "pulses",
            "must be a whole number of pulses, 1 to 1000000000",
        );
    }
    let (field, unit, amount) = match (body.kg, body.litres) {
        (Some(kg), None) => ("kg", CatchUnit::Kg, kg),
        (None, Some(litres)) => ("litres", CatchUnit::Litres, litres),
        (Some(_), Some(_)) => {
            c.problem(
                "litres",
                "give the product caught in kg or in litres, not both",
            );
            ("kg", CatchUnit::Kg, f64::NAN)
        }
        (None, None) => {
            c.problem("kg", "give the product caught: kg (or litres for a liquid)");
            ("kg", CatchUnit::Kg, f64::NAN)
        }
    };
    if amount.is_nan() {
        // Told above.
    } else if !(amount > 0.0 && amount <= MAX_AMOUNT) {
        c.problem(field, "must be more than 0 and at most 10000");
    } else if let Some(other) = tests
        .iter()
        .find(|t| counts(Some(&meter), t) && t.unit != unit.as_str())
    {
        // A good test beside stored tests in the other unit: a conflict with what is stored.
        c.conflict(
            field,
            format!(
                "this implement's catch tests are in {}: record this one in {} too, or remove them first",
                other.unit, other.unit
            ),
        );
    }
    c.finish(NewCatchTest {
        implement_id: implement.id,
        pulses: pulses as i64,
        amount,
        unit: unit.as_str(),
        meter,
    })
    .map_err(AppError::from)
}

/// The median response time of an implement's latest jobs and how many measured
/// changes it is the median of: its finished jobs that measured any, newest first,
/// taken until they hold at least [`MIN_DELAY_CHANGES`] changes or [`DELAY_JOBS`] jobs
/// are taken; `None` while they hold fewer.
pub(crate) async fn measured_delay(
    state: &AppState,
    implement_id: i64,
) -> AppResult<Option<(f64, usize)>> {
    let stored = db::jobs::measured_delays(&state.db.read, implement_id, DELAY_JOBS).await?;
    let mut delays = Vec::new();
    for text in &stored {
        let job: Vec<f64> = serde_json::from_str(text).map_err(|e| {
            db::Corrupt::new(
                "implement",
                implement_id,
                format!("a job's measured delays: {e}"),
            )
        })?;
        delays.extend(job.into_iter().filter(|d| d.is_finite()));
        if delays.len() >= MIN_DELAY_CHANGES {
            break;
        }
    }
    let n = delays.len();
    Ok(wheelgrid_core::numeric::median(delays)
        .map(|m| (m, n))
        .filter(|(_, n)| *n >= MIN_DELAY_CHANGES))
}

/// The JSON a job's measured response times are stored as (rounded to the millisecond).
pub(crate) fn delays_json(delays_s: &[f64]) -> String {
    let rounded: Vec<f64> = delays_s
        .iter()
        .filter(|d| d.is_finite())
        .map(|d| (d * 1000.0).round() / 1000.0)
        .collect();
    serde_json::to_string(&rounded).unwrap_or_else(|_| "[]".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test(id: i64, pulses: i64, amount: f64, meter: &str) -> CatchTestRow {
        CatchTestRow {
            id,
            implement_id: 1,
            pulses,
            amount,
            unit: "kg".into(),
            meter: meter.into(),
            created_ms: 0,
        }
    }

    #[test]
    fn the_mean_counts_only_tests_made_with_the_meter_as_it_is() {
        let tests = [
            test(1, 1000, 10.0, "old"),
            test(2, 1000, 8.0, "now"),
            test(3, 1000, 8.4, "now"),
        ];
        let f = figures(Some("now"), &tests).unwrap().unwrap();
        assert_eq!(f.tests, 2);
        assert!((f.kg_per_pulse - 0.0082).abs() < 1e-12);
        assert!((f.spread - 0.05).abs() < 1e-12);
        assert!(f.apart());
        assert_eq!(figures(Some("other"), &tests).unwrap(), None);
        assert_eq!(figures(None, &tests).unwrap(), None);
    }

    #[test]
    fn tests_within_three_percent_are_not_apart() {
        let tests = [test(1, 1000, 8.0, "m"), test(2, 1000, 8.2, "m")];
        assert!(!figures(Some("m"), &tests).unwrap().unwrap().apart());
    }

    #[test]
    fn the_median_of_odd_and_even_counts() {
        use wheelgrid_core::numeric::median;
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(Vec::new()), None);
    }

    #[test]
    fn delays_are_stored_to_the_millisecond() {
        assert_eq!(delays_json(&[1.23456, f64::NAN, 2.0]), "[1.235,2.0]");
    }
}
