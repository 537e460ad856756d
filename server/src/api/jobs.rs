//! Jobs: `/api/v1/jobs`. A job attaches a device: its messages from then on drive the
//! job, whose state is the core's state machine fed from the device log.

use super::calibrations;
use super::fields::check_name;
use crate::auth::{self, Access, Role};
use crate::db::{self, jobs::JobRow, jobs::NewJob};
use crate::error::{AppError, AppResult};
use crate::extract::{ApiJson, ApiQuery, Id};
use crate::live::engine::Request;
use crate::live::replay::{self, JobSetup};
use crate::live::{self, JobView};
use crate::state::AppState;
use axum::Json;
use axum::extract::State;
use axum::http::{HeaderMap, Method, StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use futures_util::stream::{self, Stream};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::convert::Infallible;
use std::time::{Duration, Instant};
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
    /// The client's id for this press (1 to 64 characters): a press repeated with the
    /// same id is applied once, so a page on a flaky link may retry until it hears back.
    #[serde(default)]
    pub id: Option<String>,
}

/// The longest press id.
pub const MAX_PRESS_ID_CHARS: usize = 64;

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
                    Some(u) if !u.is_finite() || u.abs() >= MAX_COEFFICIENT => c.problem(
                        "calibration_id",
                        format!(
                            "calibration {id} gives {sensor} a coefficient of {}, outside ±{MAX_COEFFICIENT}: \
                             a reading is probably wrong; correct or remove that run",
                            wheelgrid_core::validate::number(u)
                        ),
                    ),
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
    let grid = field.grid()?;
    let (version_id, prescription) = crate::cache::current(&state, field.id, &grid)
        .await?
        .ok_or_else(|| {
            AppError::Conflict(format!(
                "field {} has no prescription; upload one before starting a job",
                field.id
            ))
        })?;
    let start_direction = body.start_direction.unwrap_or(Direction::Forward);
    let setup = JobSetup {
        grid: *grid.spec(),
        origin: field.origin(),
        implement: spec,
        coefficients,
        start_direction,
    };
    let config = setup.config(&prescription, state.config.max_rate)?;
    let job = NewJob {
        name: body.name.trim().to_string(),
        field_id: field.id,
        implement_id: body.implement_id,
        device_id: body.device_id,
        calibration_id: body.calibration_id,
        coefficient: body.coefficient,
        start_direction: start_direction.as_str().to_string(),
        setup: serde_json::to_string(&setup).map_err(anyhow::Error::from)?,
        prescription_version_id: version_id,
        first_log_id: 0,
    };
    let row = state
        .hub
        .ask(|reply| Request::StartJob {
            job,
            setup,
            config: Box::new(config),
            reply,
        })
        .await?;
    Ok((
        StatusCode::CREATED,
        Json(live::job_view(&state, &row).await?),
    ))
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
    Ok(Json(live::job_view(&state, &row).await?))
}

/// `POST /api/v1/jobs/{id}/keys`
pub async fn key(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<KeyBody>,
) -> AppResult<Json<JobView>> {
    if let Some(press) = &body.id
        && (press.is_empty() || press.chars().count() > MAX_PRESS_ID_CHARS)
    {
        return Err(AppError::invalid_field(
            "id",
            format!("must be 1 to {MAX_PRESS_ID_CHARS} characters"),
        ));
    }
    let row = load(&state, id).await?;
    state
        .hub
        .ask(|reply| Request::OfficeKey {
            job_id: id,
            key: body.key,
            press_id: body.id,
            reply,
        })
        .await?;
    Ok(Json(live::job_view(&state, &row).await?))
}

/// `POST /api/v1/jobs/{id}/finish`: ends the job and detaches the device.
pub async fn finish(State(state): State<AppState>, Id(id): Id) -> AppResult<Json<JobView>> {
    load(&state, id).await?;
    state
        .hub
        .ask(|reply| Request::FinishJob { job_id: id, reply })
        .await?;
    let row = load(&state, id).await?;
    Ok(Json(live::job_view(&state, &row).await?))
}

/// `POST /api/v1/jobs/{id}/recompute`: the as-applied record recomputed from the
/// unchanged log with another coefficient or calibration, which the job keeps.
pub async fn recompute(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<RecomputeBody>,
) -> AppResult<Json<JobView>> {
    let row = load(&state, id).await?;
    let mut setup = live::setup_of(&row)?;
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
    let prescription = crate::cache::job_prescription(&state, &row, &setup).await?;
    let config = setup.config(&prescription, state.config.max_rate)?;
    // The replay runs on an office thread, to where the running job is now; the log
    // writer feeds what came since and swaps it in.
    let last = match state.hub.running_position(id) {
        Some(position) => Some(position),
        None => row.last_log_id,
    };
    let replayed =
        replay::replay_offloaded(&state, config, row.device_id, row.first_log_id, last).await?;
    let running = row.state == "running";
    let (replayed, finished) = if running {
        (Some(Box::new(replayed)), None)
    } else {
        (None, Some(replayed))
    };
    let kept = setup.clone();
    state
        .hub
        .ask(|reply| Request::Recompute {
            job_id: id,
            setup,
            replayed,
            calibration_id,
            coefficient,
            reply,
        })
        .await?;
    let row = load(&state, id).await?;
    if let Some(mut done) = finished {
        done.job.finish();
        let finished = live::FinishedJob {
            row: row.clone(),
            setup: kept,
            state: done.job.state(),
            stays: done.job.stays().to_vec(),
        };
        state
            .hub
            .keep_finished(id, Some(std::sync::Arc::new(finished)));
    }
    Ok(Json(live::job_view(&state, &row).await?))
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
/// `?format=csv`, or `?format=geojson` for a field with an origin. Written on an office
/// thread: a long job's record is large.
pub async fn as_applied(
    State(state): State<AppState>,
    Id(id): Id,
    ApiQuery(query): ApiQuery<FormatQuery>,
) -> AppResult<Response> {
    let row = load(&state, id).await?;
    let format = query.format.unwrap_or_else(|| "json".into());
    if !matches!(format.as_str(), "json" | "csv" | "geojson") {
        return Err(AppError::BadRequest(format!(
            "format must be json, csv or geojson, not '{format}'"
        )));
    }
    let setup = live::setup_of(&row)?;
    if format == "geojson" && setup.origin.is_none() {
        return Err(AppError::Conflict(format!(
            "job {id}'s field had no origin, so its record cannot be placed on a map"
        )));
    }
    let stays = live::stays(&state, &row).await?;
    let (content_type, body) = state
        .offload
        .run(move || -> AppResult<(&'static str, String)> {
            Ok(match format.as_str() {
                "csv" => ("text/csv; charset=utf-8", stays_csv(&stays)),
                "geojson" => ("application/geo+json", stays_geojson(&setup, &stays)?),
                _ => (
                    "application/json",
                    serde_json::to_string(&stays).map_err(anyhow::Error::from)?,
                ),
            })
        })
        .await??;
    Ok(([(header::CONTENT_TYPE, content_type)], body).into_response())
}

fn stays_csv(stays: &[Stay]) -> String {
    let mut csv = String::from("pass,m,n,from_m,to_m,area_ha,rate,amount_kg\n");
    for s in stays {
        csv.push_str(&format!(
            "{},{},{},{:.3},{:.3},{:.6},{},{:.4}\n",
            s.pass, s.m, s.n, s.from_m, s.to_m, s.area_ha, s.rate, s.amount_kg
        ));
    }
    csv
}

fn stays_geojson(setup: &JobSetup, stays: &[Stay]) -> AppResult<String> {
    let origin = setup
        .origin
        .ok_or_else(|| AppError::Conflict("the job's field had no origin".into()))?;
    let grid = setup.field_grid()?;
    let features: Vec<Value> = stays
        .iter()
        .map(|s| {
            let corners = swath(&grid, setup, s);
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
    Ok(json!({"type": "FeatureCollection", "features": features}).to_string())
}

/// A live feed ends after this long, and the browser reconnects (and is authenticated
/// again); `EventSource` does that by itself.
pub const FEED_LIFETIME: Duration = Duration::from_secs(10 * 60);
/// A live feed re-checks its credential this often, so a revoked token, a signed-out
/// session or a demoted user stops receiving within it.
pub const FEED_RECHECK: Duration = Duration::from_secs(2);
/// A live feed sends the state at least this often, so a page can tell a quiet job from
/// a lost feed.
pub const FEED_HEARTBEAT: Duration = Duration::from_secs(1);

/// Where one live feed is.
struct Feed {
    state: AppState,
    headers: HeaderMap,
    id: i64,
    changes: Option<tokio::sync::watch::Receiver<u64>>,
    first: Option<JobView>,
    opened: Instant,
    checked: Instant,
    done: bool,
}

impl Feed {
    /// Whether the credential that opened the feed still opens it.
    async fn still_allowed(&self) -> bool {
        match auth::authenticate(&self.state, &self.headers).await {
            Ok(me) => {
                auth::permit(&me, Access::Role(Role::Viewer), &Method::GET, &self.headers).is_ok()
            }
            Err(_) => false,
        }
    }

    /// The next event, or `None` when the feed ends.
    async fn next(&mut self) -> Option<Event> {
        if let Some(first) = self.first.take() {
            self.done = first.state != "running";
            return Some(event(&first));
        }
        if self.done {
            return None;
        }
        let shutdown = self.state.hub.shutdown.clone();
        let changed = async {
            match &mut self.changes {
                Some(rx) => {
                    if rx.changed().await.is_err() {
                        // The job stopped running: one last state, then the end.
                        self.changes = None;
                    }
                }
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            () = changed => {}
            () = tokio::time::sleep(FEED_HEARTBEAT) => {}
            () = shutdown.cancelled() => return None,
        }
        let now = Instant::now();
        if now.duration_since(self.opened) >= FEED_LIFETIME {
            return None;
        }
        if now.duration_since(self.checked) >= FEED_RECHECK {
            self.checked = now;
            if !self.still_allowed().await {
                self.done = true;
                return Some(
                    Event::default()
                        .event("ended")
                        .data(r#"{"reason":"unauthorized"}"#),
                );
            }
        }
        let view = match self.state.hub.running_view(self.id) {
            Some(view) => view,
            None => {
                let row = db::jobs::get(&self.state.db.read, self.id).await.ok()??;
                let view = live::job_view(&self.state, &row).await.ok()?;
                self.done = view.state != "running";
                view
            }
        };
        Some(event(&view))
    }
}

/// `GET /api/v1/jobs/{id}/live`: server-sent events, a `state` event (the job view) on
/// every change and at least once a second, coalesced so a slow viewer skips to the
/// latest and never slows ingest. The feed re-checks its credential every two seconds
/// (an `ended` event, then the end, when it no longer holds) and ends after ten minutes,
/// when the browser reconnects.
pub async fn live(
    State(state): State<AppState>,
    Id(id): Id,
    headers: HeaderMap,
) -> AppResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    let row = load(&state, id).await?;
    let first = live::job_view(&state, &row).await?;
    let now = Instant::now();
    let feed = Feed {
        changes: state.hub.subscribe_job(id),
        state,
        headers,
        id,
        first: Some(first),
        opened: now,
        checked: now,
        done: false,
    };
    let events = stream::unfold(feed, |mut feed| async move {
        let event = feed.next().await?;
        Some((Ok::<Event, Infallible>(event), feed))
    });
    Ok(Sse::new(events).keep_alive(KeepAlive::new().interval(Duration::from_secs(15))))
}

fn event(view: &JobView) -> Event {
    Event::default()
        .event("state")
        .data(serde_json::to_string(view).unwrap_or_default())
}
