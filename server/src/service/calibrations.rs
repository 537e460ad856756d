//! Calibration and validation setups with their runs: what the API's answers, the
//! calibration pages and jobs' coefficient policy all read.

use crate::db::Db;
use crate::db::{self, Corrupt, calibrations::CalibrationRow, calibrations::NewCalibration};
use crate::error::{AppError, AppResult};
use crate::live::replay;
use crate::service::{check_name, check_unique_name};
use crate::state::AppState;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use wheelgrid_core::calibration::{
    Calibration, CalibrationKind, CalibrationReport, CalibrationSpec, CapacityQuery, PoleReading,
    Run, Statistic,
};
use wheelgrid_core::odometry::Implement;
use wheelgrid_core::validate::{Checker, Invalid};

/// A setup as clients send it. A calibration measures its own coefficients, so only a
/// validation gives them; the schema says so.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "CalibrationInput", extend(
    "if" = {"required": ["kind"], "properties": {"kind": {"const": "calibration"}}},
    "then" = {"properties": {"coefficients": {"maxProperties": 0}}}
))]
pub(crate) struct CalibrationBody {
    /// What the operator calls it.
    #[schemars(length(min = 1, max = crate::service::MAX_NAME_CHARS))]
    pub name: String,
    /// The implement whose sensors are driven.
    pub implement_id: i64,
    /// `b`.
    #[schemars(range(min = wheelgrid_core::limits::MIN_POLE_SPACING_M, max = wheelgrid_core::limits::MAX_POLE_SPACING_M))]
    pub pole_spacing_m: f64,
    /// `calibration` (measure `u`) or `validation` (check given coefficients).
    pub kind: CalibrationKind,
    /// For a validation, `u` per sensor.
    #[serde(default)]
    #[schemars(extend(
        "propertyNames" = {"pattern": wheelgrid_core::odometry::SENSOR_NAME_PATTERN},
        "additionalProperties" = {"type": "number",
            "exclusiveMinimum": -wheelgrid_core::calibration::MAX_COEFFICIENT,
            "exclusiveMaximum": wheelgrid_core::calibration::MAX_COEFFICIENT}
    ))]
    pub coefficients: BTreeMap<String, f64>,
}

/// A setup with its results, as the API answers it.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "Calibration")]
pub(crate) struct CalibrationView {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// Implement.
    pub implement_id: i64,
    /// Created, ms since the epoch.
    pub created_ms: i64,
    /// The run being recorded live, when a device is attached.
    pub live: Option<LiveView>,
    /// The stored runs, in the order they were added (a run being recorded live is not
    /// one yet).
    pub run_list: Vec<RunSummary>,
    /// The results: kind, spacing, runs, and per sensor every pole.
    #[serde(flatten)]
    pub report: CalibrationReport,
}

/// One stored run, as a setup's answer lists it.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "RunSummary")]
pub(crate) struct RunSummary {
    /// Id, for `DELETE .../runs/{run}`.
    pub id: i64,
    /// `typed` (by hand or CSV) or `live` (marker keys from a device).
    pub source: String,
    /// Added, ms since the epoch.
    pub created_ms: i64,
    /// How many poles it read.
    pub poles: usize,
    /// The largest `|raw - true| / true` of any of its readings, a fraction: a typing
    /// error (2612 for 26.12) shows here as a deviation no slip explains.
    pub worst_deviation: f64,
}

/// A run being recorded live.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "LiveRun")]
pub(crate) struct LiveView {
    /// The device recording it.
    pub device_id: i64,
    /// The poles reached so far, with each sensor's raw distance; the results above
    /// include them as the last run.
    pub readings: Vec<PoleReading>,
}

/// One setup, or 404.
pub(crate) async fn load(state: &AppState, id: i64) -> AppResult<CalibrationRow> {
    db::calibrations::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("calibration", id))
}

/// A setup's runs, in order.
pub(crate) async fn runs(state: &AppState, id: i64) -> AppResult<Vec<Run>> {
    db::calibrations::runs(&state.db.read, id)
        .await?
        .iter()
        .map(|r| Ok(r.run(id)?))
        .collect()
}

/// The full answer for one setup.
pub(crate) async fn view(state: &AppState, id: i64) -> AppResult<CalibrationView> {
    let row = load(state, id).await?;
    let stored = db::calibrations::runs(&state.db.read, id).await?;
    let mut runs = Vec::with_capacity(stored.len());
    let mut run_list = Vec::with_capacity(stored.len());
    for r in &stored {
        let run = r.run(id)?;
        run_list.push(RunSummary {
            id: r.id,
            source: r.source.clone(),
            created_ms: r.created_ms,
            poles: run.readings.len(),
            worst_deviation: run.worst_deviation(row.pole_spacing_m),
        });
        runs.push(run);
    }
    let live = match state.hub.live_run(id) {
        Some(here) => Some(here),
        // Recorded by another server (its device's): read back from the log.
        None => state.placement.live_run(state, id).await?,
    };
    let live = live.map(|(device_id, run)| LiveView {
        device_id,
        readings: run.readings,
    });
    if let Some(live) = &live
        && !live.readings.is_empty()
    {
        runs.push(Run {
            readings: live.readings.clone(),
        });
    }
    let report = row
        .setup()?
        .report(&runs)
        .map_err(|e| Corrupt::new("calibration", id, format!("runs: {e}")))?;
    Ok(CalibrationView {
        id,
        name: row.name,
        implement_id: row.implement_id,
        created_ms: row.created_ms,
        live,
        run_list,
        report,
    })
}

/// A new name for a setup (what it measured stays as it is).
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "CalibrationChange")]
pub(crate) struct RenameBody {
    /// What the operator calls it.
    #[schemars(length(min = 1, max = crate::service::MAX_NAME_CHARS))]
    pub name: String,
}

/// Renames a setup.
pub(crate) async fn rename(state: &AppState, id: i64, body: RenameBody) -> AppResult<()> {
    let mut c = Checker::new();
    check_name(&mut c, "name", &body.name);
    check_unique_name(state, &mut c, db::Named::Calibrations, &body.name, Some(id)).await?;
    c.finish(())?;
    if !db::calibrations::rename(&state.db.write, id, body.name.trim()).await? {
        return Err(AppError::not_found("calibration", id));
    }
    Ok(())
}

/// Adds a setup; its sensors are its implement's. Answers its id.
pub(crate) async fn create(state: &AppState, body: CalibrationBody) -> AppResult<i64> {
    let mut c = Checker::new();
    check_name(&mut c, "name", &body.name);
    check_unique_name(state, &mut c, db::Named::Calibrations, &body.name, None).await?;
    let implement = match db::implements::get(&state.db.read, body.implement_id).await? {
        Some(row) => Some(row),
        None => {
            c.conflict(
                "implement_id",
                format!("no implement with id {}", body.implement_id),
            );
            None
        }
    };
    let sensors: Vec<String> = match &implement {
        // A meter counts product, not distance: a calibration is of the wheel's sensors.
        Some(row) => row.spec()?.wheel_sensor_names(),
        None => body.coefficients.keys().cloned().collect(),
    };
    let spec = CalibrationSpec {
        kind: body.kind,
        pole_spacing_m: body.pole_spacing_m,
        sensors: sensors.clone(),
        coefficients: body.coefficients.clone(),
    };
    if let Err(Invalid(problems)) = Calibration::new(spec) {
        for p in problems {
            // The sensors come from the implement, not the body, so their problems are its;
            // without an implement there are no sensors to speak of.
            match (p.field.starts_with("sensors"), &implement) {
                (true, Some(_)) => c.problem("implement_id", p.message),
                (true, None) => {}
                (false, _) => c.problem(p.field, p.message),
            }
        }
    }
    c.finish(())?;
    let row = NewCalibration {
        name: body.name.trim().to_string(),
        implement_id: body.implement_id,
        pole_spacing_m: body.pole_spacing_m,
        kind: body.kind,
        sensors: serde_json::to_string(&sensors).map_err(anyhow::Error::from)?,
        coefficients: serde_json::to_string(&body.coefficients).map_err(anyhow::Error::from)?,
    };
    let id = db::calibrations::insert(&state.db.write, &row).await?;
    Ok(id)
}

/// The positioning tolerance the job form judges a field's rows by: 6 % of a cell, the
/// study's.
pub(crate) const ROW_TOLERANCE: f64 = 0.06;

/// How long a row setup `row` supports for cells of each of `cell_lengths_m` at
/// [`ROW_TOLERANCE`], by its weakest sensor, in the same order; `None` while it has no
/// run. Its runs are read once for all the lengths.
pub(crate) async fn supported_rows_m(
    state: &AppState,
    row: &CalibrationRow,
    cell_lengths_m: &[f64],
) -> AppResult<Vec<Option<f64>>> {
    let runs = runs(state, row.id).await?;
    let setup = row.setup()?;
    Ok(cell_lengths_m
        .iter()
        .map(|&cell_length_m| {
            if runs.is_empty() {
                return None;
            }
            let query = CapacityQuery {
                cell_length_m,
                tolerance: ROW_TOLERANCE,
                statistic: Statistic::default(),
                coefficient: None,
            };
            // Stored runs passed their checks; a question it cannot answer is no answer.
            let report = setup.capacity(&runs, &query).ok()?;
            report
                .sensors
                .values()
                .map(|s| s.max_row_length_m)
                .reduce(f64::min)
        })
        .collect())
}

/// A calibration run being recorded live (by another server), read back from its
/// device's log: the device, and the run so far.
pub(crate) async fn replayed_run(
    state: &AppState,
    calibration_id: i64,
) -> AppResult<Option<(i64, Run)>> {
    let Some(live) = crate::db::calibrations::live_of(&state.db.read, calibration_id).await? else {
        return Ok(None);
    };
    let implement = implement_of(&state.db, calibration_id).await?;
    let db = state.db.clone();
    let run = state
        .offload
        .run(move || {
            let db = db.log_reader(Some(crate::offload::BUDGET))?;
            let (run, _) = replay::replay_run(&db, live.device_id, &implement, live.first_log_id)?;
            crate::db::log::LogResult::Ok(run.run())
        })
        .await??;
    Ok(Some((live.device_id, run)))
}

/// The implement of a calibration's setup.
pub(crate) async fn implement_of(db: &Db, calibration_id: i64) -> anyhow::Result<Implement> {
    let row = crate::db::calibrations::get(&db.read, calibration_id)
        .await?
        .ok_or_else(|| anyhow::anyhow!("no calibration {calibration_id}"))?;
    let implement = crate::db::implements::get(&db.read, row.implement_id)
        .await?
        .ok_or_else(|| anyhow::anyhow!("no implement {}", row.implement_id))?;
    Ok(implement.implement()?)
}
