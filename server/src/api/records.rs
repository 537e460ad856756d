//! The application record, `/api/v1/records`, the job notes, and the farm's settings.

use crate::auth::Principal;
use crate::error::{AppError, AppResult};
use crate::extract::{ApiJson, ApiQuery, Id};
use crate::service::notes::{self, NotesBody, NotesView};
use crate::service::records::{self, RecordsQuery};
use crate::state::AppState;
use axum::Json;
use axum::extract::{Extension, State};
use axum::http::{HeaderMap, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};

/// Whether a request asks for CSV: `?format=csv`, or `Accept: text/csv` without a
/// `format`; `?format=` other than `json` or `csv` is 422 naming `format`.
fn wants_csv(format: Option<&str>, headers: &HeaderMap) -> AppResult<bool> {
    match format {
        Some("csv") => Ok(true),
        Some("json") => Ok(false),
        Some(other) => Err(AppError::invalid_field(
            "format",
            format!("must be json or csv, not '{other}'"),
        )),
        None => Ok(headers
            .get(header::ACCEPT)
            .and_then(|a| a.to_str().ok())
            .is_some_and(|a| a.contains("text/csv"))),
    }
}

/// `GET /api/v1/records?from=2026-01-01&to=2026-12-31[&field_id=3][&format=csv]`
pub(crate) async fn list(
    State(state): State<AppState>,
    ApiQuery(query): ApiQuery<RecordsQuery>,
    headers: HeaderMap,
) -> AppResult<Response> {
    let csv = wants_csv(query.format.as_deref(), &headers)?;
    let span = query.span()?;
    let applications = records::applications(&state, &span).await?;
    if !csv {
        return Ok(Json(applications).into_response());
    }
    let body = state
        .offload
        .run(move || records::csv(&applications))
        .await??;
    let name = format!(
        "application-record_{}_{}.csv",
        records::day_text(span.from),
        records::day_text(span.to)
    );
    Ok((
        [
            (header::CONTENT_TYPE, "text/csv; charset=utf-8".to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{name}\""),
            ),
        ],
        body,
    )
        .into_response())
}

/// `PUT /api/v1/jobs/{id}/notes {"text": ".."}`: a new version, every one kept.
pub(crate) async fn put_notes(
    State(state): State<AppState>,
    Id(id): Id,
    Extension(me): Extension<Principal>,
    ApiJson(body): ApiJson<NotesBody>,
) -> AppResult<Json<NotesView>> {
    Ok(Json(notes::put(&state, id, &me.username, &body).await?))
}

/// `GET /api/v1/jobs/{id}/notes`: every version, newest first.
pub(crate) async fn notes(
    State(state): State<AppState>,
    Id(id): Id,
) -> AppResult<Json<Vec<NotesView>>> {
    Ok(Json(notes::list(&state, id).await?))
}

/// The farm's settings.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "Settings")]
pub(crate) struct SettingsBody {
    /// The farm's name, printed at the top of the application record (1 to 100
    /// characters; `wheelgrid` until set).
    #[schemars(length(min = 1, max = crate::service::MAX_NAME_CHARS))]
    pub farm_name: String,
}

/// `GET /api/v1/settings`
pub(crate) async fn settings(State(state): State<AppState>) -> AppResult<Json<SettingsBody>> {
    Ok(Json(SettingsBody {
        farm_name: records::farm_name(&state).await?,
    }))
}

/// `PUT /api/v1/settings {"farm_name": ".."}` (administrators).
pub(crate) async fn put_settings(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<SettingsBody>,
) -> AppResult<Json<SettingsBody>> {
    let mut c = wheelgrid_core::validate::Checker::new();
    crate::service::check_name(&mut c, "farm_name", &body.farm_name);
    c.finish(())?;
    let name = body.farm_name.trim();
    crate::db::settings::set(&state.db.write, crate::db::settings::FARM_NAME, name).await?;
    Ok(Json(SettingsBody {
        farm_name: name.to_string(),
    }))
}
