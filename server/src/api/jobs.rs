//! Jobs: `/api/v1/jobs`. A job attaches a device: its messages from then on drive the
//! job, whose state is the core's state machine fed from the device log.

use super::calibrations;
use super::fields::check_name;
use crate::db::{self, jobs::JobRow, jobs::NewJob};
use crate::error::{AppError, AppResult};
use crate::extract::{ApiJson, ApiQuery, Id};
use crate::live::engine::Request;
use crate::live::replay::JobSetup;
use crate::live::{Hub, JobView};
use crate::state::AppState;
use axum::Json;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use futures_util::StreamExt as _;
use futures_util::stream::{self, Stream};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;
use wheelgrid_core::calibration::MAX_COEFFICIENT;
use wheelgrid_core::grid::{FieldGrid, LocalPoint};
use wheelgrid_core::job::Stay;
use wheelgrid_core::units::{Direction, Key};
use wheelgrid_core::validate::Checker;

/// A new job.
#[derive(Debug, Clone, Deserialize)]
pub struct JobBody {
    /// Name.
    pub name: String,
    /// The field to work.
    pub field_id: i64,
    /// The implement working it.
    pub implement_id: i64,
    /// The device (bridge) on the implement.
    pub device_id: i64,
    /// The coefficient `u` for every sensor (0 when neither this nor a calibration is given).
    #[serde(default)]
    pub coefficient: Option<f64>,
    /// A calibration whose coefficients to use instead.
    #[serde(default)]
    pub calibration_id: Option<i64>,
    /// The first pass's direction, `forward` when not given.
    #[serde(default)]
    pub start_direction: Option<Direction>,
}

/// A job in a list.
#[derive(Debug, Clone, Serialize)]
pub struct JobListItem {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// `running` or `finished`.
    pub state: String,
    /// Field.
    pub field_id: i64,
    /// Implement.
    pub implement_id: i64,
    /// Device.
    pub device_id: i64,
    /// Created, ms since the epoch.
    pub created_ms: i64,
    /// Finished, ms since the epoch.
    pub finished_ms: Option<i64>,
}

/// A key pressed from the office or a cab page.
#[derive(Debug, Clone, Deserialize)]
pub struct KeyBody {
    /// `pass_start`, `pass_end`, `pause`, `resume` or `marker`.
    pub key: Key,
}

/// Another correction to recompute with.
#[derive(Debug, Clone, Deserialize)]
pub struct RecomputeBody {
    /// A coefficient for every sensor.
    #[serde(default)]
    pub coefficient: Option<f64>,
    /// A calibration whose coefficients to use.
    #[serde(default)]
    pub calibration_id: Option<i64>,
}

/// `?format=` of the as-applied record.
#[derive(Debug, Clone, Deserialize)]
pub struct FormatQuery {
    /// `json` (default), `csv` or `geojson`.
    pub format: Option<String>,
}

/// One job row, or 404.
pub async fn load(state: &AppState, id: i64) -> AppResult<JobRow> {
    db::jobs::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("job", id))
}

/// The coefficients a job gets: a calibration's, one for all sensors, or none.
async fn coefficients(
    state: &AppState,
    c: &mut Checker,
    implement_id: i64,
    sensors: &[String],
    coefficient: Option<f64>,
    calibration_id: Option<i64>,
) -> AppResult<BTreeMap<String, f64>> {
    match (coefficient, calibration_id) {
        (Some(_), Some(_)) => {
            c.problem(
                "calibration_id",
                "give either coefficient or calibration_id, not both",
            );
            Ok(BTreeMap::new())
        }
        (Some(u), None) => {
            if !u.is_finite() || u.abs() >= MAX_COEFFICIENT {
                c.problem(
                    "coefficient",
                    format!("must be a fraction within ±{MAX_COEFFICIENT} (0.038 for 3.8 %)"),
                );
            }
            Ok(sensors.iter().map(|s| (s.clone(), u)).collect())
        }
        (None, Some(id)) => {
            let Some(row) = db::calibrations::get(&state.db.read, id).await? else {
                c.problem("calibration_id", format!("no calibration with id {id}"));
                return Ok(BTreeMap::new());
            };
            if row.implement_id != implement_id {
                c.problem(
                    "calibration_id",
                    format!(
                        "calibration {id} was measured with implement {}, not {implement_id}",
                        row.implement_id
                    ),
                );
                return Ok(BTreeMap::new());
            }
            let report = calibrations::view(state, id).await?.report;
            let mut out = BTreeMap::new();
            for sensor in sensors {
                match report.sensors.get(sensor).and_then(|s| s.coefficient) {
                    Some(u) => {
                        out.insert(sensor.clone(), u);
                    }
                    None => c.problem(
                        "calibration_id",
                        format!("calibration {id} has no coefficient for {sensor} yet: add a run"),
                    ),
                }
            }
            Ok(out)
        }
        (None, None) => Ok(sensors.iter().map(|s| (s.clone(), 0.0)).collect()),
    }
}

/// `POST /api/v1/jobs`: attaches the device.
pub async fn create(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<JobBody>,
) -> AppResult<(StatusCode, Json<JobView>)> {
    let mut c = Checker::new();
    check_name(&mut c, "name", &body.name);
    let field = db::fields::get(&state.db.read, body.field_id).await?;
    if field.is_none() {
        c.problem("field_id", format!("no field with id {}", body.field_id));
    }
    let implement = db::implements::get(&state.db.read, body.implement_id).await?;
    if implement.is_none() {
        c.problem(
            "implement_id",
            format!("no implement with id {}", body.implement_id),
        );
    }
    match db::devices::get(&state.db.read, body.device_id).await? {
        None => c.problem("device_id", format!("no device with id {}", body.device_id)),
        Some(d) if d.revoked_ms.is_some() => {
            c.problem("device_id", format!("device {} is revoked", body.device_id))
        }
        Some(_) => {}
    }
    let spec = implement.as_ref().map(|i| i.spec()).transpose()?;
    let sensors: Vec<String> = spec
        .as_ref()
        .map(|s| s.sensors.iter().map(|s| s.name.clone()).collect())
        .unwrap_or_default();
    let coefficients = coefficients(
        &state,
        &mut c,
        body.implement_id,
        &sensors,
        body.coefficient,
        body.calibration_id,
    )
    .await?;
    c.finish(())?;
    let (Some(field), Some(spec)) = (field, spec) else {
        return Err(AppError::Internal(anyhow::anyhow!("checked above")));
    };
    let prescription = db::prescriptions::get(&state.db.read, field.id)
        .await?
        .ok_or_else(|| {
            AppError::Conflict(format!(
                "field {} has no prescription; upload one before starting a job",
                field.id
            ))
        })?;
    let start_direction = body.start_direction.unwrap_or(Direction::Forward);
    let setup = JobSetup {
        grid: *field.grid()?.spec(),
        origin: field.origin(),
        implement: spec,
        prescription: serde_json::from_str(&prescription.document).map_err(anyhow::Error::from)?,
        coefficients,
        start_direction,
    };
    let job = NewJob {
        name: body.name.trim().to_string(),
        field_id: field.id,
        implement_id: body.implement_id,
        device_id: body.device_id,
        calibration_id: body.calibration_id,
        coefficient: body.coefficient,
        start_direction: start_direction.as_str().to_string(),
        setup: serde_json::to_string(&setup).map_err(anyhow::Error::from)?,
        first_log_id: 0,
    };
    let row = state
        .hub
        .ask(|reply| Request::StartJob { job, setup, reply })
        .await?;
    Ok((StatusCode::CREATED, Json(state.hub.job_view(&row).await?)))
}

/// `GET /api/v1/jobs`
pub async fn list(State(state): State<AppState>) -> AppResult<Json<Vec<JobListItem>>> {
    let rows = db::jobs::list(&state.db.read).await?;
    Ok(Json(
        rows.into_iter()
            .map(|r| JobListItem {
                id: r.id,
                name: r.name,
                state: r.state,
                field_id: r.field_id,
                implement_id: r.implement_id,
                device_id: r.device_id,
                created_ms: r.created_ms,
                finished_ms: r.finished_ms,
            })
            .collect(),
    ))
}

/// `GET /api/v1/jobs/{id}`: the live state.
pub async fn get(State(state): State<AppState>, Id(id): Id) -> AppResult<Json<JobView>> {
    let row = load(&state, id).await?;
    Ok(Json(state.hub.job_view(&row).await?))
}

/// `POST /api/v1/jobs/{id}/keys`
pub async fn key(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<KeyBody>,
) -> AppResult<Json<JobView>> {
    let row = load(&state, id).await?;
    state
        .hub
        .ask(|reply| Request::OfficeKey {
            job_id: id,
            key: body.key,
            reply,
        })
        .await?;
    Ok(Json(state.hub.job_view(&row).await?))
}

/// `POST /api/v1/jobs/{id}/finish`: ends the job and detaches the device.
pub async fn finish(State(state): State<AppState>, Id(id): Id) -> AppResult<Json<JobView>> {
    load(&state, id).await?;
    state
        .hub
        .ask(|reply| Request::FinishJob { job_id: id, reply })
        .await?;
    let row = load(&state, id).await?;
    Ok(Json(state.hub.job_view(&row).await?))
}

/// `POST /api/v1/jobs/{id}/recompute`: the as-applied record recomputed from the
/// unchanged log with another coefficient or calibration, which the job keeps.
pub async fn recompute(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<RecomputeBody>,
) -> AppResult<Json<JobView>> {
    let row = load(&state, id).await?;
    let mut setup: JobSetup = serde_json::from_str(&row.setup)
        .map_err(|e| AppError::Internal(anyhow::anyhow!("job {id} setup: {e}")))?;
    let sensors: Vec<String> = setup
        .implement
        .sensors
        .iter()
        .map(|s| s.name.clone())
        .collect();
    let mut c = Checker::new();
    if body.coefficient.is_none() && body.calibration_id.is_none() {
        c.problem(
            "coefficient",
            "give a coefficient or a calibration_id to recompute with",
        );
    }
    setup.coefficients = coefficients(
        &state,
        &mut c,
        row.implement_id,
        &sensors,
        body.coefficient,
        body.calibration_id,
    )
    .await?;
    c.finish(())?;
    let (calibration_id, coefficient) = (body.calibration_id, body.coefficient);
    state
        .hub
        .ask(|reply| Request::Recompute {
            job_id: id,
            setup,
            calibration_id,
            coefficient,
            reply,
        })
        .await?;
    let row = load(&state, id).await?;
    Ok(Json(state.hub.job_view(&row).await?))
}

fn direction_of(setup: &JobSetup, pass: u32) -> Direction {
    if pass.is_multiple_of(2) {
        setup.start_direction
    } else {
        setup.start_direction.flipped()
    }
}

/// The ground a stay covered: the implement's swath over the stretch of its pass.
fn swath(grid: &FieldGrid, setup: &JobSetup, stay: &Stay) -> [LocalPoint; 4] {
    let d = setup.implement.working_width_m;
    let tan = grid.spec().lean_deg.to_radians().tan();
    let (x0, x1) = (d * f64::from(stay.pass), d * f64::from(stay.pass + 1));
    let (y0, y1) = match direction_of(setup, stay.pass) {
        Direction::Forward => (stay.from_m, stay.to_m),
        Direction::Reverse => (
            grid.row_length_m() - stay.to_m,
            grid.row_length_m() - stay.from_m,
        ),
    };
    [
        LocalPoint {
            x: x0,
            y: x0 * tan + y0,
        },
        LocalPoint {
            x: x1,
            y: x1 * tan + y0,
        },
        LocalPoint {
            x: x1,
            y: x1 * tan + y1,
        },
        LocalPoint {
            x: x0,
            y: x0 * tan + y1,
        },
    ]
}

/// `GET /api/v1/jobs/{id}/as-applied`: every stay in a cell while applying, in order;
/// `?format=csv`, or `?format=geojson` for a field with an origin.
pub async fn as_applied(
    State(state): State<AppState>,
    Id(id): Id,
    ApiQuery(query): ApiQuery<FormatQuery>,
) -> AppResult<Response> {
    let row = load(&state, id).await?;
    let stays = state.hub.stays(&row).await?;
    match query.format.as_deref() {
        None | Some("json") => Ok(Json(stays).into_response()),
        Some("csv") => {
            let mut csv = String::from("pass,m,n,from_m,to_m,area_ha,rate,amount_kg\n");
            for s in &stays {
                csv.push_str(&format!(
                    "{},{},{},{:.3},{:.3},{:.6},{},{:.4}\n",
                    s.pass, s.m, s.n, s.from_m, s.to_m, s.area_ha, s.rate, s.amount_kg
                ));
            }
            Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], csv).into_response())
        }
        Some("geojson") => {
            let setup: JobSetup = serde_json::from_str(&row.setup)
                .map_err(|e| AppError::Internal(anyhow::anyhow!("job {id} setup: {e}")))?;
            let origin = setup.origin.ok_or_else(|| {
                AppError::Conflict(format!(
                    "job {id}'s field had no origin, so its record cannot be placed on a map"
                ))
            })?;
            let grid = FieldGrid::new(setup.grid).map_err(|e| anyhow::anyhow!("{e}"))?;
            let features: Vec<Value> = stays
                .iter()
                .map(|s| {
                    let corners = swath(&grid, &setup, s);
                    let mut ring: Vec<Value> = corners
                        .iter()
                        .map(|p| {
                            let q = origin.to_lat_lon(*p);
                            json!([q.lon, q.lat])
                        })
                        .collect();
                    ring.push(ring[0].clone());
                    json!({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]},
                           "properties": serde_json::to_value(s).unwrap_or(Value::Null)})
                })
                .collect();
            let doc = json!({"type": "FeatureCollection", "features": features});
            Ok((
                [(header::CONTENT_TYPE, "application/geo+json")],
                doc.to_string(),
            )
                .into_response())
        }
        Some(other) => Err(AppError::BadRequest(format!(
            "format must be json, csv or geojson, not '{other}'"
        ))),
    }
}

/// `GET /api/v1/jobs/{id}/live`: server-sent events, one `state` event per change (the
/// job view), coalesced so a slow viewer skips to the latest and never slows ingest.
pub async fn live(
    State(state): State<AppState>,
    Id(id): Id,
) -> AppResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    let row = load(&state, id).await?;
    let first = state.hub.job_view(&row).await?;
    let feed = state.hub.subscribe_job(id);
    let hub: Arc<Hub> = state.hub.clone();
    let start = stream::once(async move { Ok::<Event, Infallible>(event(&first)) });
    let updates = stream::unfold((hub, feed), move |(hub, feed)| async move {
        let mut feed = feed?;
        feed.changed().await.ok()?;
        feed.borrow_and_update();
        let view = hub.running_view(id);
        let out = match &view {
            Some(v) => event(v),
            None => {
                // The job finished: one last state, then the stream ends.
                let row = db::jobs::get(&hub.db.read, id).await.ok()??;
                event(&hub.job_view(&row).await.ok()?)
            }
        };
        Some((Ok::<Event, Infallible>(out), (hub, view.map(|_| feed))))
    });
    Ok(Sse::new(start.chain(updates))
        .keep_alive(KeepAlive::new().interval(Duration::from_secs(15))))
}

fn event(view: &JobView) -> Event {
    Event::default()
        .event("state")
        .data(serde_json::to_string(view).unwrap_or_default())
}
