//! A field's prescription: `/api/v1/fields/{id}/prescription`.
//!
//! `PUT` takes CSV (`text/csv`, with `?unit=` and `?default_rate=` in the query), JSON
//! (`application/json`), and for a field with an origin GeoJSON (`application/geo+json`,
//! with the same query parameters), a zipped Shapefile or TaskData (`application/zip`)
//! or a `TASKDATA.XML` (`application/xml`): the media type names the core's
//! [`UploadFormat`]. An upload is checked whole against the field's grid and either
//! replaces the stored prescription in one statement or is rejected with every bad
//! line, leaving the stored one as it was.

use crate::cache::{self, Download};
use crate::db;
use crate::error::{AppError, AppResult};
use crate::extract::{ApiQuery, Id, UPLOAD_LIMIT, read_body};
use crate::service::fields;
use crate::service::prescriptions::{self, Upload, UploadAnswer, load};
use crate::state::AppState;
use axum::Json;
use axum::body::Body;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use wheelgrid_core::prescription::{DEFAULT_UNIT, Summary, UploadFormat};

/// Query parameters of an upload whose format carries no unit or default.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
pub(crate) struct UploadQuery {
    /// The rates' unit, `kg/ha` when not given.
    #[schemars(extend("pattern" = crate::openapi::unit_pattern()))]
    pub unit: Option<String>,
    /// The rate of cells the upload leaves out, 0 when not given.
    pub default_rate: Option<f64>,
    /// `true` to check the upload and answer its preview without storing it.
    #[serde(default)]
    pub dry_run: bool,
    /// For a Shapefile: the numeric attribute holding the rate (found when not given:
    /// the only numeric one, or one named like `rate`, `Tgt_Rate`, `target`).
    pub rate_field: Option<String>,
    /// For TaskData: the task to read (`TSK1`), the first when not given.
    pub task: Option<String>,
}

/// Query parameters of a download.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
pub(crate) struct DownloadQuery {
    /// `json` (the default) or `csv`.
    #[schemars(extend("enum" = ["json", "csv"]))]
    pub format: Option<String>,
}

/// The format of an upload, from its media type (415 for any other).
fn upload_format(headers: &HeaderMap) -> AppResult<UploadFormat> {
    let media_type = media_type(headers);
    UploadFormat::from_media_type(&media_type).ok_or_else(|| {
        AppError::UnsupportedMediaType(format!(
            "a prescription is {} (got '{media_type}')",
            UploadFormat::MEDIA_TYPES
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
pub(crate) async fn put(
    State(state): State<AppState>,
    Id(id): Id,
    ApiQuery(query): ApiQuery<UploadQuery>,
    headers: HeaderMap,
    body: Body,
) -> AppResult<Json<UploadAnswer>> {
    let field = fields::load(&state, id).await?;
    let format = upload_format(&headers)?;
    prescriptions::check_placeable(&field, format)?;
    let bytes = read_body(body, UPLOAD_LIMIT).await?;
    let upload = Upload {
        format,
        unit: query.unit.unwrap_or_else(|| DEFAULT_UNIT.to_string()),
        default_rate: query.default_rate.unwrap_or(0.0),
        bytes,
        store: !query.dry_run,
        rate_field: query.rate_field,
        task: query.task,
    };
    Ok(Json(prescriptions::upload(&state, &field, upload).await?))
}

/// `GET /api/v1/fields/{id}/prescription`: the JSON upload form (what PUT accepts), or
/// CSV with `?format=csv`. The bytes are the version's kept download, shared by every
/// reader (`cache::download`).
pub(crate) async fn get(
    State(state): State<AppState>,
    Id(id): Id,
    ApiQuery(query): ApiQuery<DownloadQuery>,
) -> AppResult<Response> {
    let format = match query.format.as_deref() {
        None | Some("json") => Download::Json,
        Some("csv") => Download::Csv,
        Some(other) => {
            return Err(AppError::BadRequest(format!(
                "format must be json or csv, not '{other}'"
            )));
        }
    };
    let field = fields::load(&state, id).await?;
    let (version_id, found) = cache::current(&state, id, &field.grid()?)
        .await?
        .ok_or_else(|| AppError::NotFound(format!("field {id} has no prescription")))?;
    let content_type = match format {
        Download::Csv => "text/csv; charset=utf-8",
        Download::Json | Download::Raster => "application/json",
    };
    let body = cache::download(&state, version_id, found, format).await?;
    Ok(([(header::CONTENT_TYPE, content_type)], body).into_response())
}

/// `GET /api/v1/fields/{id}/prescription/rates`: every cell's rate in few bytes, what the
/// field page draws (a `RateRaster`), kept per version like the downloads.
pub(crate) async fn rates(State(state): State<AppState>, Id(id): Id) -> AppResult<Response> {
    let field = fields::load(&state, id).await?;
    let (version_id, found) = cache::current(&state, id, &field.grid()?)
        .await?
        .ok_or_else(|| AppError::NotFound(format!("field {id} has no prescription")))?;
    let body = cache::download(&state, version_id, found, Download::Raster).await?;
    Ok(([(header::CONTENT_TYPE, "application/json")], body).into_response())
}

/// `GET /api/v1/fields/{id}/prescription/summary`
pub(crate) async fn summary(State(state): State<AppState>, Id(id): Id) -> AppResult<Json<Summary>> {
    let found = load(&state, id)
        .await?
        .ok_or_else(|| AppError::NotFound(format!("field {id} has no prescription")))?;
    Ok(Json(state.offload.run(move || found.summary()).await?))
}

/// `DELETE /api/v1/fields/{id}/prescription`
pub(crate) async fn delete(State(state): State<AppState>, Id(id): Id) -> AppResult<StatusCode> {
    fields::load(&state, id).await?;
    if db::prescriptions::delete(&state.db.write, id).await? {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(AppError::NotFound(format!(
            "field {id} has no prescription"
        )))
    }
}
