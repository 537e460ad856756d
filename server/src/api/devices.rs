//! Devices (bridges) and their tokens: `/api/v1/devices`.

use crate::auth::{new_secret, token_hash};
use crate::db::{self, devices::DeviceRow};
use crate::error::{AppError, AppResult};
use crate::extract::{ApiJson, Id};
use crate::live::{Attached, BridgeStatus};
use crate::office::{self, RevokeDevice};
use crate::service::{check_name, check_unique_name};
use crate::state::AppState;
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use wheelgrid_core::validate::Checker;

/// A device as clients send it.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "NewDevice")]
pub(crate) struct DeviceBody {
    /// What the farm calls it (`cab-pi`).
    #[schemars(length(min = 1, max = crate::service::MAX_NAME_CHARS))]
    pub name: String,
}

/// A device as the API answers it; the token only once, when it is made.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "Device")]
pub(crate) struct DeviceView {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// The device token, shown this once.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub token: Option<String>,
    /// Whether its token was revoked.
    pub revoked: bool,
    /// Registered, ms since the epoch.
    pub created_ms: i64,
    /// Revoked, ms since the epoch.
    pub revoked_ms: Option<i64>,
    /// Its connection now.
    pub bridge: BridgeStatus,
    /// What it drives: `{"job": id}` or `{"calibration": id}`, `null` when nothing.
    pub attached: Option<AttachedView>,
    /// How many messages its log holds (in single answers, not lists).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub messages: Option<i64>,
    /// Its latest warnings, newest first (in single answers, not lists).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warnings: Option<Vec<crate::db::log::DeviceWarning>>,
}

/// What a device drives, as its view shows it.
#[derive(Debug, Clone, Copy, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub(crate) enum AttachedView {
    /// A running job, by id.
    Job(i64),
    /// A calibration run being recorded, by the calibration's id.
    Calibration(i64),
}

impl DeviceView {
    fn of(state: &AppState, row: &DeviceRow, token: Option<String>) -> DeviceView {
        let attached = state.hub.attached(row.id).map(|a| match a {
            Attached::Job(id) => AttachedView::Job(id),
            Attached::Calibration(id) => AttachedView::Calibration(id),
        });
        let bridge = state.hub.device_status(row.id);
        DeviceView {
            bridge,
            attached,
            messages: None,
            warnings: None,
            id: row.id,
            name: row.name.clone(),
            token,
            revoked: row.revoked_ms.is_some(),
            created_ms: row.created_ms,
            revoked_ms: row.revoked_ms,
        }
    }
}

/// `POST /api/v1/devices`: the answer holds the device token, the only time it is shown.
pub(crate) async fn create(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<DeviceBody>,
) -> AppResult<(StatusCode, Json<DeviceView>)> {
    let mut c = Checker::new();
    check_name(&mut c, "name", &body.name);
    check_unique_name(&state, &mut c, db::Named::Devices, &body.name, None).await?;
    c.finish(())?;
    let token = new_secret("wgd_")?;
    let row = db::devices::insert(&state.db.write, body.name.trim(), &token_hash(&token)).await?;
    Ok((
        StatusCode::CREATED,
        Json(DeviceView::of(&state, &row, Some(token))),
    ))
}

/// `GET /api/v1/devices`
pub(crate) async fn list(State(state): State<AppState>) -> AppResult<Json<Vec<DeviceView>>> {
    let rows = db::devices::list(&state.db.read).await?;
    Ok(Json(
        rows.iter()
            .map(|r| DeviceView::of(&state, r, None))
            .collect(),
    ))
}

/// `GET /api/v1/devices/{id}`
pub(crate) async fn get(State(state): State<AppState>, Id(id): Id) -> AppResult<Json<DeviceView>> {
    let row = db::devices::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("device", id))?;
    let mut view = DeviceView::of(&state, &row, None);
    view.messages = Some(db::log::count(&state.db.read, id).await?);
    view.warnings = Some(db::log::warnings(&state.db.read, id, 20).await?);
    Ok(Json(view))
}

/// `PUT /api/v1/devices/{id}`: renames a device; its token and log stay as they are.
pub(crate) async fn rename(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<DeviceBody>,
) -> AppResult<Json<DeviceView>> {
    let mut c = Checker::new();
    check_name(&mut c, "name", &body.name);
    check_unique_name(&state, &mut c, db::Named::Devices, &body.name, Some(id)).await?;
    c.finish(())?;
    if !db::devices::rename(&state.db.write, id, body.name.trim()).await? {
        return Err(AppError::not_found("device", id));
    }
    let row = db::devices::get(&state.db.write, id)
        .await?
        .ok_or_else(|| AppError::not_found("device", id))?;
    Ok(Json(DeviceView::of(&state, &row, None)))
}

/// `DELETE /api/v1/devices/{id}`: revokes the token and closes the device's connection;
/// the device stays listed, revoked, so its log keeps a name. The log writer does it, so
/// nothing the device sends after it is stored, however its connection raced it.
pub(crate) async fn revoke(State(state): State<AppState>, Id(id): Id) -> AppResult<StatusCode> {
    let existed = office::run(&state, RevokeDevice { device_id: id }).await?;
    if !existed {
        return Err(AppError::not_found("device", id));
    }
    Ok(StatusCode::NO_CONTENT)
}

/// A connected device's latest counts, as the API answers them.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "DeviceCounts")]
pub(crate) struct CountsView {
    /// The device.
    pub device_id: i64,
    /// The bridge's boot the counts belong to: counts start again with a new boot, so
    /// two readings make a difference only within one boot.
    pub boot: String,
    /// The bridge's clock at the sample, ms.
    pub t_ms: i64,
    /// When the server received it, ms since the epoch.
    pub received_ms: i64,
    /// The cumulative count of each sensor the sample gave (unsigned 32-bit: the
    /// difference of two readings is taken modulo 2^32).
    pub counts: std::collections::BTreeMap<String, i64>,
}

/// `GET /api/v1/devices/{id}/counts`: the latest sample's counts of a connected device,
/// read from what its log holds (a catch test reads the meter's count at its start and
/// at its end); 409 when it is not connected or has sent none.
pub(crate) async fn counts(
    State(state): State<AppState>,
    Id(id): Id,
) -> AppResult<Json<CountsView>> {
    let row = db::devices::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("device", id))?;
    if !state.hub.device_status(id).connected {
        return Err(AppError::Conflict(format!(
            "device {} ({}) is not connected: start its bridge first",
            id, row.name
        )));
    }
    let sample = db::devices::latest_sample(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::Conflict(format!("device {id} has sent no counts yet")))?;
    let sensors: Vec<String> = serde_json::from_str(&sample.sensors)
        .map_err(|e| db::Corrupt::new("device boot", id, e))?;
    let counts = sensors
        .into_iter()
        .zip(sample.slots())
        .filter_map(|(name, count)| Some((name, count?)))
        .collect();
    Ok(Json(CountsView {
        device_id: id,
        boot: sample.boot,
        t_ms: sample.t_ms,
        received_ms: sample.received_ms,
        counts,
    }))
}
