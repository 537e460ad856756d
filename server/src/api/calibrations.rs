//! Calibration and validation runs past marker poles: `/api/v1/calibrations`.

use crate::db::{self};
use crate::error::{AppError, AppResult};
use crate::extract::{ApiJson, ApiQuery, Id, Ids};
use crate::office::{self, AttachRun, DetachRun};
use crate::service::calibrations::{self, CalibrationBody, CalibrationView, load, runs, view};
use crate::state::AppState;
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use wheelgrid_core::calibration::{CapacityQuery, CapacityReport, Run};

/// Attaching a device.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "Attach")]
pub(crate) struct AttachBody {
    /// The device whose `marker` keys record the poles.
    pub device_id: i64,
}

/// A setup in a list.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "CalibrationListItem")]
pub(crate) struct CalibrationSummary {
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
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
pub(crate) struct CapacityParams {
    /// `l1`.
    #[schemars(range(min = wheelgrid_core::limits::MIN_CELL_SIZE_M, max = wheelgrid_core::limits::MAX_CELL_SIZE_M))]
    pub cell_length_m: f64,
    /// `tau`, a fraction.
    #[schemars(extend("exclusiveMinimum" = 0, "exclusiveMaximum" = 1))]
    pub tolerance: f64,
    /// `mean` (default) or `max`.
    #[serde(default)]
    pub statistic: Option<wheelgrid_core::calibration::Statistic>,
    /// A coefficient for every sensor instead of the setup's own.
    #[serde(default)]
    #[schemars(extend("exclusiveMinimum" = -wheelgrid_core::calibration::MAX_COEFFICIENT, "exclusiveMaximum" = wheelgrid_core::calibration::MAX_COEFFICIENT))]
    pub coefficient: Option<f64>,
}

/// `POST /api/v1/calibrations`: the sensors are the implement's.
pub(crate) async fn create(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<CalibrationBody>,
) -> AppResult<(StatusCode, Json<CalibrationView>)> {
    let id = calibrations::create(&state, body).await?;
    Ok((StatusCode::CREATED, Json(view(&state, id).await?)))
}

/// `GET /api/v1/calibrations`
pub(crate) async fn list(
    State(state): State<AppState>,
) -> AppResult<Json<Vec<CalibrationSummary>>> {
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
pub(crate) async fn get(
    State(state): State<AppState>,
    Id(id): Id,
) -> AppResult<Json<CalibrationView>> {
    Ok(Json(view(&state, id).await?))
}

/// `DELETE /api/v1/calibrations/{id}`: the setup goes with its runs.
pub(crate) async fn delete(State(state): State<AppState>, Id(id): Id) -> AppResult<StatusCode> {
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
pub(crate) async fn add_run(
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

/// `PUT /api/v1/calibrations/{id}`: a new name.
pub(crate) async fn rename(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<calibrations::RenameBody>,
) -> AppResult<Json<CalibrationView>> {
    calibrations::rename(&state, id, body).await?;
    Ok(Json(view(&state, id).await?))
}

/// `DELETE /api/v1/calibrations/{id}/runs/{run}`: removes one stored run (a typing error,
/// a run driven wrong); answers the results without it. Jobs keep the coefficients they
/// were started with.
pub(crate) async fn delete_run(
    State(state): State<AppState>,
    Ids(id, run): Ids,
) -> AppResult<Json<CalibrationView>> {
    load(&state, id).await?;
    if !db::calibrations::delete_run(&state.db.write, id, run).await? {
        return Err(AppError::NotFound(format!(
            "calibration {id} has no run {run}"
        )));
    }
    Ok(Json(view(&state, id).await?))
}

/// `GET /api/v1/calibrations/{id}/capacity?cell_length_m=40&tolerance=0.06`
pub(crate) async fn capacity(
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
pub(crate) async fn attach(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<AttachBody>,
) -> AppResult<Json<CalibrationView>> {
    let op = AttachRun::check(&state, id, body.device_id).await?;
    office::run(&state, op).await?;
    Ok(Json(view(&state, id).await?))
}

/// `POST /api/v1/calibrations/{id}/detach`: ends the live run and stores it.
pub(crate) async fn detach(
    State(state): State<AppState>,
    Id(id): Id,
) -> AppResult<Json<CalibrationView>> {
    let op = DetachRun::check(&state, id).await?;
    office::run(&state, op).await?;
    Ok(Json(view(&state, id).await?))
}
