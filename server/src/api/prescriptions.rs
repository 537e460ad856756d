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
use std::sync::Arc;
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

/// The current prescription of a field, parsed (kept parsed by [`crate::cache`]).
pub async fn load(state: &AppState, field_id: i64) -> AppResult<Option<Arc<Prescription>>> {
    let field = fields::load(state, field_id).await?;
    let grid = field.grid()?;
    Ok(crate::cache::current(state, field_id, &grid)
        .await?
        .map(|(_, p)| p))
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
    let unit = query.unit.unwrap_or_else(|| DEFAULT_UNIT.to_string());
    let default_rate = query.default_rate.unwrap_or(0.0);
    let max_rate = state.config.max_rate;
    let origin = field.origin();
    // Parsing, placing polygons and writing the document cost CPU in proportion to the
    // field: an office thread does it.
    let (parsed, document) = state
        .offload
        .run(move || -> AppResult<(Prescription, String)> {
            let parsed = match (format, origin) {
                ("csv", _) => {
                    prescription::parse_csv(&grid, &bytes, &unit, default_rate, max_rate)?
                }
                ("geojson", Some(origin)) => {
                    parse_geojson(&grid, &origin, &bytes, &unit, default_rate, max_rate)?
                }
                _ => prescription::parse_json(&grid, &bytes, max_rate)?,
            };
            let document = parsed.to_stored();
            Ok((parsed, document))
        })
        .await??;
    let version = db::prescriptions::put(&state.db.write, id, &document, format).await?;
    let summary = parsed.summary();
    crate::cache::keep(&state, version, Arc::new(parsed));
    Ok(Json(UploadAnswer {
        field_id: id,
        source_format: format,
        summary,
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
    let csv = match query.format.as_deref() {
        None | Some("json") => false,
        Some("csv") => true,
        Some(other) => {
            return Err(AppError::BadRequest(format!(
                "format must be json or csv, not '{other}'"
            )));
        }
    };
    // A million cells are 25 MB of JSON: written on an office thread.
    let (content_type, body) = state
        .offload
        .run(move || -> AppResult<(&'static str, String)> {
            Ok(if csv {
                ("text/csv; charset=utf-8", found.to_csv())
            } else {
                (
                    "application/json",
                    serde_json::to_string(&*found).map_err(anyhow::Error::from)?,
                )
            })
        })
        .await??;
    Ok(([(header::CONTENT_TYPE, content_type)], body).into_response())
}

/// `GET /api/v1/fields/{id}/prescription/summary`
pub async fn summary(State(state): State<AppState>, Id(id): Id) -> AppResult<Json<Summary>> {
    let found = load(&state, id)
        .await?
        .ok_or_else(|| AppError::NotFound(format!("field {id} has no prescription")))?;
    Ok(Json(state.offload.run(move || found.summary()).await?))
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
