//! Calibration and validation runs past marker poles: `/api/v1/calibrations`.

use super::fields::check_name;
use crate::db::{self, calibrations::CalibrationRow, calibrations::NewCalibration};
use crate::error::{AppError, AppResult};
use crate::extract::{ApiJson, ApiQuery, Id};
use crate::live::engine::Request;
use crate::state::AppState;
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use wheelgrid_core::calibration::{
    Calibration, CalibrationKind, CalibrationReport, CalibrationSpec, CapacityQuery,
    CapacityReport, Run,
};
use wheelgrid_core::validate::{Checker, Invalid};

/// A setup as clients send it.
#[derive(Debug, Clone, Deserialize)]
pub struct CalibrationBody {
    /// What the operator calls it.
    pub name: String,
    /// The implement whose sensors are driven.
    pub implement_id: i64,
    /// `b`.
    pub pole_spacing_m: f64,
    /// `calibration` (measure `u`) or `validation` (check given coefficients).
    pub kind: CalibrationKind,
    /// For a validation, `u` per sensor.
    #[serde(default)]
    pub coefficients: BTreeMap<String, f64>,
}

/// A setup with its results, as the API answers it.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationView {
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
    /// The results: kind, spacing, runs, and per sensor every pole.
    #[serde(flatten)]
    pub report: CalibrationReport,
}

/// A run being recorded live.
#[derive(Debug, Clone, Serialize)]
pub struct LiveView {
    /// The device recording it.
    pub device_id: i64,
    /// The poles reached so far, with each sensor's raw distance; the results above
    /// include them as the last run.
    pub readings: Vec<wheelgrid_core::calibration::PoleReading>,
}

/// Attaching a device.
#[derive(Debug, Clone, Deserialize)]
pub struct AttachBody {
    /// The device whose `marker` keys record the poles.
    pub device_id: i64,
}

/// A setup in a list.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationSummary {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// Implement.
    pub implement_id: i64,
    /// `calibration` or `validation`.
    pub kind: String,
    /// `b`.
    pub pole_spacing_m: f64,
    /// How many runs.
    pub runs: i64,
    /// Created, ms since the epoch.
    pub created_ms: i64,
}

/// The query of `GET .../capacity`.
#[derive(Debug, Clone, Deserialize)]
pub struct CapacityParams {
    /// `l1`.
    pub cell_length_m: f64,
    /// `tau`, a fraction.
    pub tolerance: f64,
    /// `mean` (default) or `max`.
    #[serde(default)]
    pub statistic: Option<wheelgrid_core::calibration::Statistic>,
    /// A coefficient for every sensor instead of the setup's own.
    #[serde(default)]
    pub coefficient: Option<f64>,
}

fn corrupt(id: i64, what: &str, e: impl std::fmt::Display) -> AppError {
    AppError::Internal(anyhow::anyhow!(
        "stored calibration {id} has bad {what}: {e}"
    ))
}

impl CalibrationRow {
    fn setup(&self) -> AppResult<Calibration> {
        let kind = match self.kind.as_str() {
            "validation" => CalibrationKind::Validation,
            _ => CalibrationKind::Calibration,
        };
        let spec = CalibrationSpec {
            kind,
            pole_spacing_m: self.pole_spacing_m,
            sensors: serde_json::from_str(&self.sensors)
                .map_err(|e| corrupt(self.id, "sensors", e))?,
            coefficients: serde_json::from_str(&self.coefficients)
                .map_err(|e| corrupt(self.id, "coefficients", e))?,
        };
        Calibration::new(spec).map_err(|e| corrupt(self.id, "setup", e))
    }
}

/// The checked setup of a stored row.
pub fn setup_of(row: &CalibrationRow) -> AppResult<Calibration> {
    row.setup()
}

/// One setup, or 404.
pub async fn load(state: &AppState, id: i64) -> AppResult<CalibrationRow> {
    db::calibrations::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("calibration", id))
}

/// A setup's runs, in order.
pub async fn runs(state: &AppState, id: i64) -> AppResult<Vec<Run>> {
    db::calibrations::runs(&state.db.read, id)
        .await?
        .iter()
        .map(|r| serde_json::from_str(&r.readings).map_err(|e| corrupt(id, "run", e)))
        .collect()
}

/// The full answer for one setup.
pub async fn view(state: &AppState, id: i64) -> AppResult<CalibrationView> {
    let row = load(state, id).await?;
    let mut runs = runs(state, id).await?;
    let live = state.hub.live_run(id).map(|(device_id, run)| LiveView {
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
        .map_err(|e| corrupt(id, "runs", e))?;
    Ok(CalibrationView {
        id,
        name: row.name,
        implement_id: row.implement_id,
        created_ms: row.created_ms,
        live,
        report,
    })
}

/// `POST /api/v1/calibrations`: the sensors are the implement's.
pub async fn create(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<CalibrationBody>,
) -> AppResult<(StatusCode, Json<CalibrationView>)> {
    let mut c = Checker::new();
    check_name(&mut c, "name", &body.name);
    let implement = match db::implements::get(&state.db.read, body.implement_id).await? {
        Some(row) => Some(row),
        None => {
            c.problem(
                "implement_id",
                format!("no implement with id {}", body.implement_id),
            );
            None
        }
    };
    let sensors: Vec<String> = match &implement {
        Some(row) => row.spec()?.sensors.into_iter().map(|s| s.name).collect(),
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
    let kind = match body.kind {
        CalibrationKind::Calibration => "calibration",
        CalibrationKind::Validation => "validation",
    };
    let row = NewCalibration {
        name: body.name.trim().to_string(),
        implement_id: body.implement_id,
        pole_spacing_m: body.pole_spacing_m,
        kind: kind.to_string(),
        sensors: serde_json::to_string(&sensors).map_err(anyhow::Error::from)?,
        coefficients: serde_json::to_string(&body.coefficients).map_err(anyhow::Error::from)?,
    };
    let id = db::calibrations::insert(&state.db.write, &row).await?;
    Ok((StatusCode::CREATED, Json(view(&state, id).await?)))
}

/// `GET /api/v1/calibrations`
pub async fn list(State(state): State<AppState>) -> AppResult<Json<Vec<CalibrationSummary>>> {
    let rows = db::calibrations::list(&state.db.read).await?;
    Ok(Json(
        rows.into_iter()
            .map(|r| CalibrationSummary {
                id: r.id,
                name: r.name,
                implement_id: r.implement_id,
                kind: r.kind,
                pole_spacing_m: r.pole_spacing_m,
                runs: r.runs,
                created_ms: r.created_ms,
            })
            .collect(),
    ))
}

/// `GET /api/v1/calibrations/{id}`
pub async fn get(State(state): State<AppState>, Id(id): Id) -> AppResult<Json<CalibrationView>> {
    Ok(Json(view(&state, id).await?))
}

/// `DELETE /api/v1/calibrations/{id}`: the setup goes with its runs.
pub async fn delete(State(state): State<AppState>, Id(id): Id) -> AppResult<StatusCode> {
    match db::calibrations::delete(&state.db.write, id).await {
        Ok(true) => Ok(StatusCode::NO_CONTENT),
        Ok(false) => Err(AppError::not_found("calibration", id)),
        Err(e) if db::is_foreign_key_violation(&e) => Err(AppError::Conflict(format!(
            "calibration {id} is used by a job; it stays with the job's record"
        ))),
        Err(e) => Err(e.into()),
    }
}

/// `POST /api/v1/calibrations/{id}/runs`: one run typed in by hand; answers the results
/// with it.
pub async fn add_run(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(run): ApiJson<Run>,
) -> AppResult<(StatusCode, Json<CalibrationView>)> {
    let row = load(&state, id).await?;
    row.setup()?.check_run(&run)?;
    let readings = serde_json::to_string(&run).map_err(anyhow::Error::from)?;
    db::calibrations::insert_run(&state.db.write, id, &readings, "typed").await?;
    Ok((StatusCode::CREATED, Json(view(&state, id).await?)))
}

/// `GET /api/v1/calibrations/{id}/capacity?cell_length_m=40&tolerance=0.06`
pub async fn capacity(
    State(state): State<AppState>,
    Id(id): Id,
    ApiQuery(params): ApiQuery<CapacityParams>,
) -> AppResult<Json<CapacityReport>> {
    let row = load(&state, id).await?;
    let query = CapacityQuery {
        cell_length_m: params.cell_length_m,
        tolerance: params.tolerance,
        statistic: params.statistic.unwrap_or_default(),
        coefficient: params.coefficient,
    };
    Ok(Json(
        row.setup()?.capacity(&runs(&state, id).await?, &query)?,
    ))
}

/// `POST /api/v1/calibrations/{id}/attach`: each `marker` key from the device records
/// the next pole for every sensor, from where the device is now (pole 0).
pub async fn attach(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<AttachBody>,
) -> AppResult<Json<CalibrationView>> {
    load(&state, id).await?;
    match db::devices::get(&state.db.read, body.device_id).await? {
        None => {
            return Err(AppError::invalid_field(
                "device_id",
                format!("no device with id {}", body.device_id),
            ));
        }
        Some(d) if d.revoked_ms.is_some() => {
            return Err(AppError::invalid_field(
                "device_id",
                format!("device {} is revoked", body.device_id),
            ));
        }
        Some(_) => {}
    }
    let device_id = body.device_id;
    let implement = crate::live::calibration_implement(&state.db, id).await?;
    state
        .hub
        .ask(|reply| Request::AttachCalibration {
            calibration_id: id,
            device_id,
            implement,
            reply,
        })
        .await?;
    Ok(Json(view(&state, id).await?))
}

/// `POST /api/v1/calibrations/{id}/detach`: ends the live run and stores it.
pub async fn detach(State(state): State<AppState>, Id(id): Id) -> AppResult<Json<CalibrationView>> {
    load(&state, id).await?;
    state
        .hub
        .ask(|reply| Request::DetachCalibration {
            calibration_id: id,
            reply,
        })
        .await?;
    Ok(Json(view(&state, id).await?))
}
