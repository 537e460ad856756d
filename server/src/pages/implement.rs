//! The implement page: its description and the form that changes it, and, for an
//! implement with a meter sensor, what is known of its meter: the catch tests and the
//! product per pulse they give (a test is recorded here, its pulses counted from a
//! connected bridge), and the response time its finished jobs measured, offered as its
//! metering delay.

use super::views::{Chrome, DeviceItem, ImplementForm, ImplementItem, script_json, when};
use super::{Page, PageResult, chrome, device_rows, html};
use crate::db::{self, catch_tests::CatchTestRow, implements::ImplementRow};
use crate::error::AppError;
#[allow(unused_imports)] // The templates call them: `{{ t("key") }}`.
use crate::i18n::Words;
use crate::service::metering;
use askama::Template;
use axum::extract::Path;
use serde_json::json;
use wheelgrid_core::odometry::{ImplementSpec, SensorKind};

#[derive(Template)]
#[template(path = "implement.html")]
pub(super) struct ImplementPage {
    pub chrome: Chrome,
    pub implement: ImplementItem,
    pub form: ImplementForm,
    /// Calibrations measured with its wheel and sensors: those cannot change.
    pub calibrations: i64,
    /// What is known of its meter, when it has one.
    pub meter: Option<MeterPanel>,
    /// The devices a catch test's pulses may be counted from.
    pub devices: Vec<DeviceItem>,
    /// The page script's data.
    pub data: String,
}

/// An implement's meter, as its page shows it.
pub(super) struct MeterPanel {
    /// The meter sensors, in words.
    pub sensors: String,
    /// The product per pulse the counting tests give.
    pub per_pulse: Option<f64>,
    /// Its unit: `kg` or `litres`.
    pub unit: &'static str,
    /// How many tests count.
    pub counting: usize,
    /// How far apart they are, percent.
    pub spread_percent: Option<f64>,
    /// The warning when that is more than 3 %.
    pub warning: Option<String>,
    /// Every test, oldest first.
    pub tests: Vec<CatchTestItem>,
    /// The response time the implement's jobs measured.
    pub delay: Option<MeasuredDelay>,
}

/// One catch test in the page's list.
pub(super) struct CatchTestItem {
    pub id: i64,
    pub pulses: i64,
    pub amount: f64,
    pub unit: String,
    pub per_pulse: f64,
    /// Whether it counts toward the product per pulse.
    pub counts: bool,
    pub made: super::views::When,
}

/// The measured response time, and the change that makes it the metering delay.
pub(super) struct MeasuredDelay {
    /// Seconds, to the tenth.
    pub seconds: f64,
    /// How many measured changes it is the median of.
    pub changes: usize,
    /// Whether the implement's metering delay is already this.
    pub in_use: bool,
    /// The body of the `PUT` that makes it the metering delay: the implement as it is,
    /// with this delay.
    pub body: String,
}

pub(super) async fn implement_page(Page { state, me }: Page, Path(id): Path<i64>) -> PageResult {
    let implement = db::implements::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("implement", id))?;
    let spec = implement.spec()?;
    let meter = match metering::meter_key(&spec) {
        None => None,
        Some(_) => {
            let (key, tests) = metering::tests_of(&state, &implement).await?;
            let delay = metering::measured_delay(&state, id).await?;
            Some(MeterPanel::of(
                &implement,
                &spec,
                key.as_deref(),
                &tests,
                delay,
            )?)
        }
    };
    let counted = spec
        .sensors
        .iter()
        .find(|s| s.kind == SensorKind::Meter)
        .map(|s| s.name.clone());
    let devices = device_rows(&state)
        .await?
        .into_iter()
        .filter(|d| !d.revoked)
        .collect();
    html(ImplementPage {
        chrome: chrome(&me, implement.name.clone()),
        implement: ImplementItem::of(&implement),
        form: ImplementForm::edit(&implement),
        calibrations: implement.calibrations,
        meter,
        devices,
        data: script_json(&json!({"id": id, "meter_sensor": counted})),
    })
}

impl MeterPanel {
    fn of(
        row: &ImplementRow,
        spec: &ImplementSpec,
        key: Option<&str>,
        tests: &[CatchTestRow],
        delay: Option<(f64, usize)>,
    ) -> Result<MeterPanel, AppError> {
        let figures = metering::figures(key, tests)?;
        let sensors = spec
            .sensors
            .iter()
            .filter(|s| s.kind == SensorKind::Meter)
            .map(|s| match s.section {
                Some(k) => format!("{} (section {})", s.name, k + 1),
                None => s.name.clone(),
            })
            .collect::<Vec<_>>()
            .join(", ");
        let delay = delay.map(|(seconds, changes)| {
            let seconds = (seconds * 10.0).round() / 10.0;
            let mut body = json!(spec);
            body["name"] = json!(row.name);
            // A meter gives no pulses a revolution: left out, as it was given.
            for sensor in body["sensors"].as_array_mut().into_iter().flatten() {
                if sensor["kind"] == "meter" && sensor["pulses_per_rev"] == 0 {
                    sensor.as_object_mut().map(|s| s.remove("pulses_per_rev"));
                }
            }
            body["metering_delay_s"] = json!(seconds);
            MeasuredDelay {
                seconds,
                changes,
                in_use: row.metering_delay_s == seconds,
                body: body.to_string(),
            }
        });
        Ok(MeterPanel {
            sensors,
            per_pulse: figures.as_ref().map(|f| f.kg_per_pulse),
            unit: figures.as_ref().map_or("kg", |f| f.unit.as_str()),
            counting: figures.as_ref().map_or(0, |f| f.tests),
            spread_percent: figures
                .as_ref()
                .filter(|f| f.tests > 1)
                .map(|f| f.spread * 100.0),
            warning: figures.as_ref().and_then(|f| f.apart_warning()),
            tests: tests
                .iter()
                .map(|t| CatchTestItem {
                    id: t.id,
                    pulses: t.pulses,
                    amount: t.amount,
                    unit: t.unit.clone(),
                    per_pulse: metering::per_pulse(t),
                    counts: metering::counts(key, t),
                    made: when(Some(t.created_ms)),
                })
                .collect(),
            delay,
        })
    }
}
