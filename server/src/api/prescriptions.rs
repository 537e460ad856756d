//! A field's prescription: `/api/v1/fields/{id}/prescription`.
//!
//! `PUT` takes CSV (`text/csv`, with `?unit=` and `?default_rate=` in the query), JSON
//! (`application/json`) or GeoJSON (`application/geo+json`, for a field with an origin,
//! with the same query parameters). An upload is checked whole against the field's grid
//! and either replaces the stored prescription in one statement or is rejected with
//! every bad line, leaving the stored one as it was.

use super::fields;
use crate::db;
use crate::error::{AppError, AppResult};
use crate::extract::{ApiQuery, Id, UPLOAD_LIMIT, read_body};
use crate::state::AppState;
use axum::Json;
use axum::body::Body;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use wheelgrid_core::prescription::{self, DEFAULT_UNIT, Prescription, Summary};
use wheelgrid_core::prescription_geojson::parse_geojson;

/// Query parameters of an upload whose format carries no unit or default.
#[derive(Debug, Clone, Deserialize)]
pub struct UploadQuery {
    /// The rates' unit, `kg/ha` when not given.
    pub unit: Option<String>,
    /// The rate of cells the upload leaves out, 0 when not given.
    pub default_rate: Option<f64>,
}

/// Query parameters of a download.
#[derive(Debug, Clone, Deserialize)]
pub struct DownloadQuery {
    /// `json` (the default) or `csv`.
    pub format: Option<String>,
}

/// What a good upload answers.
#[derive(Debug, Clone, Serialize)]
pub struct UploadAnswer {
    /// The field.
    pub field_id: i64,
    /// `csv`, `json` or `geojson`.
    pub source_format: &'static str,
    /// Cells, minimum, maximum and mean rate, total product.
    pub summary: Summary,
}

/// The stored prescription of a field, checked again against its current grid.
pub async fn load(state: &AppState, field_id: i64) -> AppResult<Option<Prescription>> {
    let field = fields::load(state, field_id).await?;
    let Some(row) = db::prescriptions::get(&state.db.read, field_id).await? else {
        return Ok(None);
    };
    let grid = field.grid()?;
    prescription::parse_json(&grid, row.document.as_bytes())
        .map(Some)
        .map_err(|e| {
            AppError::Internal(anyhow::anyhow!(
                "stored prescription of field {field_id} no longer parses: {e}"
            ))
        })
}

fn media_type(headers: &HeaderMap) -> String {
    let value = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    value
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase()
}

/// `PUT /api/v1/fields/{id}/prescription`
pub async fn put(
    State(state): State<AppState>,
    Id(id): Id,
    ApiQuery(query): ApiQuery<UploadQuery>,
    headers: HeaderMap,
    body: Body,
) -> AppResult<Json<UploadAnswer>> {
    let field = fields::load(&state, id).await?;
    let grid = field.grid()?;
    let format = match media_type(&headers).as_str() {
        "text/csv" => "csv",
        "application/json" => "json",
        "application/geo+json" => "geojson",
        other => {
            return Err(AppError::UnsupportedMediaType(format!(
                "a prescription is text/csv, application/json or application/geo+json (got '{other}')"
            )));
        }
    };
    if format == "geojson" && field.origin().is_none() {
        return Err(AppError::Conflict(format!(
            "field {id} has no origin, so a GeoJSON prescription cannot be placed on it; give the field an origin \
             (PUT /api/v1/fields/{id}) or upload CSV or JSON"
        )));
    }
    let bytes = read_body(body, UPLOAD_LIMIT).await?;
    let unit = query.unit.as_deref().unwrap_or(DEFAULT_UNIT);
    let default_rate = query.default_rate.unwrap_or(0.0);
    let parsed = match (format, field.origin()) {
        ("csv", _) => prescription::parse_csv(&grid, &bytes, unit, default_rate)?,
        ("geojson", Some(origin)) => parse_geojson(&grid, &origin, &bytes, unit, default_rate)?,
        _ => prescription::parse_json(&grid, &bytes)?,
    };
    let document = serde_json::to_string(&parsed).map_err(anyhow::Error::from)?;
    db::prescriptions::put(&state.db.write, id, &document, format).await?;
    Ok(Json(UploadAnswer {
        field_id: id,
        source_format: format,
        summary: parsed.summary(),
    }))
}

/// `GET /api/v1/fields/{id}/prescription`: the JSON upload form (what PUT accepts), or
/// CSV with `?format=csv`.
pub async fn get(
    State(state): State<AppState>,
    Id(id): Id,
    ApiQuery(query): ApiQuery<DownloadQuery>,
) -> AppResult<Response> {
    let found = load(&state, id)
        .await?
        .ok_or_else(|| AppError::NotFound(format!("field {id} has no prescription")))?;
    match query.format.as_deref() {
        None | Some("json") => Ok(Json(found).into_response()),
        Some("csv") => Ok((
            [(header::CONTENT_TYPE, "text/csv; charset=utf-8")],
            found.to_csv(),
        )
            .into_response()),
        Some(other) => Err(AppError::BadRequest(format!(
            "format must be json or csv, not '{other}'"
        ))),
    }
}

/// `GET /api/v1/fields/{id}/prescription/summary`
pub async fn summary(State(state): State<AppState>, Id(id): Id) -> AppResult<Json<Summary>> {
    let found = load(&state, id)
        .await?
        .ok_or_else(|| AppError::NotFound(format!("field {id} has no prescription")))?;
    Ok(Json(found.summary()))
}

/// `DELETE /api/v1/fields/{id}/prescription`
pub async fn delete(State(state): State<AppState>, Id(id): Id) -> AppResult<StatusCode> {
    fields::load(&state, id).await?;
    if db::prescriptions::delete(&state.db.write, id).await? {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(AppError::NotFound(format!(
            "field {id} has no prescription"
        )))
    }
}
