//! Jobs: `/api/v1/jobs`. A job attaches a device: its messages from then on drive the
//! job, whose state is the core's state machine fed from the device log.

use crate::auth::{self, Access, Role};
use crate::db::{self, jobs::JobStatus};
use crate::error::{AppError, AppResult};
use crate::extract::{ApiJson, ApiQuery, Id};
use crate::office::{self, FinishJob, PressKey, RecomputeJob, StartJob};
use crate::service::exports::{self, Format};
use crate::service::job_view::{self, JobListItem, JobView};
use crate::service::jobs::{self, RecomputePreview, load};
pub(crate) use crate::service::jobs::{JobBody, KeyBody, RecomputeBody};
use crate::state::AppState;
use axum::Json;
use axum::extract::{Extension, State};
use axum::http::{HeaderMap, Method, StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use futures_util::stream::{self, Stream};
use serde::Deserialize;
use std::convert::Infallible;
use std::time::{Duration, Instant};

/// `?format=` of the as-applied record.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
pub(crate) struct FormatQuery {
    /// `json` (default), `csv`, `geojson`, `shapefile` or `isoxml` (each a zip).
    #[schemars(extend("enum" = ["json", "csv", "geojson", "shapefile", "isoxml"]))]
    pub format: Option<String>,
    /// Only the stays of this pass (counted from 0, as the record numbers them).
    pub pass: Option<u32>,
}

/// `POST /api/v1/jobs`: attaches the device.
pub(crate) async fn create(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<JobBody>,
) -> AppResult<(StatusCode, Json<JobView>)> {
    let op = StartJob::check(&state, body).await?;
    let id = office::run(&state, op).await?;
    Ok((StatusCode::CREATED, Json(view(&state, id).await?)))
}

/// `GET /api/v1/jobs[?field_id=3&from=2026-04-01&to=2026-04-30]`: newest first, of one
/// field and started in a span of days when asked.
pub(crate) async fn list(
    State(state): State<AppState>,
    ApiQuery(query): ApiQuery<crate::service::records::JobsQuery>,
) -> AppResult<Json<Vec<JobListItem>>> {
    let (filter, _, _) = query.filter()?;
    let rows = db::jobs::list_where(&state.db.read, &filter).await?;
    Ok(Json(rows.iter().map(JobListItem::from).collect()))
}

/// `GET /api/v1/jobs/{id}`: the live state.
pub(crate) async fn get(State(state): State<AppState>, Id(id): Id) -> AppResult<Json<JobView>> {
    Ok(Json(view(&state, id).await?))
}

/// Job `id`'s view.
async fn view(state: &AppState, id: i64) -> AppResult<JobView> {
    job_view::view(state, &load(state, id).await?).await
}

/// `POST /api/v1/jobs/{id}/keys`
pub(crate) async fn key(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<KeyBody>,
) -> AppResult<Json<JobView>> {
    let op = PressKey::check(&state, id, body).await?;
    let press = office::run(&state, op).await?;
    let mut view = view(&state, id).await?;
    view.press = Some(press);
    Ok(Json(view))
}

/// `POST /api/v1/jobs/{id}/finish`: ends the job and detaches the device.
pub(crate) async fn finish(State(state): State<AppState>, Id(id): Id) -> AppResult<Json<JobView>> {
    let op = FinishJob::check(&state, id).await?;
    office::run(&state, op).await?;
    crate::service::seal::seal_soon(&state, id);
    Ok(Json(view(&state, id).await?))
}

/// `PUT /api/v1/jobs/{id}/archived`: archives a finished job or brings it back.
pub(crate) async fn archive(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<jobs::ArchiveBody>,
) -> AppResult<Json<JobView>> {
    Ok(Json(jobs::archive(&state, id, body).await?))
}

/// `POST /api/v1/jobs/{id}/recompute`: the as-applied record recomputed from the
/// unchanged log with another coefficient or calibration, which the job keeps.
pub(crate) async fn recompute(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<RecomputeBody>,
) -> AppResult<Json<JobView>> {
    let op = RecomputeJob::check(&state, id, body).await?;
    office::run(&state, op).await?;
    crate::service::seal::seal_soon(&state, id);
    Ok(Json(view(&state, id).await?))
}

/// `POST /api/v1/jobs/{id}/recompute/preview`: what the recompute would change, stored
/// nowhere.
pub(crate) async fn recompute_preview(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<RecomputeBody>,
) -> AppResult<Json<RecomputePreview>> {
    let op = RecomputeJob::check(&state, id, body).await?;
    Ok(Json(op.preview(&state).await?))
}

/// `GET /api/v1/jobs/{id}/rates`: every cell's rate in the prescription version the job
/// runs with, in few bytes (a `RateRaster`), what the live map and the report draw.
pub(crate) async fn rates(State(state): State<AppState>, Id(id): Id) -> AppResult<Response> {
    let row = load(&state, id).await?;
    let version_id = row
        .prescription_version_id
        .ok_or_else(|| db::Corrupt::new("job", row.id, "names no prescription version"))?;
    let prescription = crate::cache::job_prescription(&state, &row, &row.setup()?).await?;
    let body = crate::cache::download(
        &state,
        version_id,
        prescription,
        crate::cache::Download::Raster,
    )
    .await?;
    Ok(([(header::CONTENT_TYPE, "application/json")], body).into_response())
}

/// `GET /api/v1/jobs/{id}/as-applied/cells`: the record cell by cell in few bytes, what
/// the live map and the report draw.
pub(crate) async fn as_applied_cells(
    State(state): State<AppState>,
    Id(id): Id,
    ApiQuery(query): ApiQuery<CellsQuery>,
) -> AppResult<Json<job_view::CellRecord>> {
    let row = load(&state, id).await?;
    Ok(Json(
        job_view::cell_record(&state, &row, query.before_pass).await?,
    ))
}

/// Query parameters of the record cell by cell.
#[derive(Debug, Deserialize, schemars::JsonSchema)]
pub(crate) struct CellsQuery {
    /// Only the stays of the passes before this one (counted from 0): the live map draws
    /// the pass running from its own stays.
    pub before_pass: Option<u32>,
}

/// The answer's header naming the finished job's sealed record's chain head.
const CHAIN_HEAD: &str = "x-wheelgrid-chain-head";
/// The header naming its version.
const RECORD_VERSION: &str = "x-wheelgrid-record-version";

/// `GET /api/v1/jobs/{id}/as-applied`: every stay in a cell while applying, in order;
/// `?format=csv`, or `?format=geojson` for a field with an origin.
pub(crate) async fn as_applied(
    State(state): State<AppState>,
    Id(id): Id,
    ApiQuery(query): ApiQuery<FormatQuery>,
) -> AppResult<Response> {
    let format = Format::parse(query.format.as_deref())?;
    let export = exports::as_applied(&state, id, format, query.pass).await?;
    // The JSON opens in the browser, the others save; all under the name.
    let how = if format == Format::Json {
        "inline"
    } else {
        "attachment"
    };
    let disposition = format!("{how}; filename=\"{}\"", export.name);
    let mut response = (
        [
            (header::CONTENT_TYPE, format.content_type().to_string()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        export.body,
    )
        .into_response();
    if let Some(seal) = export.seal {
        let headers = response.headers_mut();
        for (name, value) in [
            (CHAIN_HEAD, seal.head),
            (RECORD_VERSION, seal.version.to_string()),
        ] {
            if let Ok(value) = header::HeaderValue::from_str(&value) {
                headers.insert(name, value);
            }
        }
    }
    Ok(response)
}

/// A live feed ends after this long, and the browser reconnects (and is authenticated
/// again); `EventSource` does that by itself.
pub(crate) const FEED_LIFETIME: Duration = Duration::from_secs(10 * 60);
/// A live feed re-checks its credential this often, so a revoked token, a signed-out
/// session or a demoted user stops receiving within it.
pub(crate) const FEED_RECHECK: Duration = Duration::from_secs(2);
/// A live feed sends the state at least this often, so a page can tell a quiet job from
/// a lost feed.
pub(crate) const FEED_HEARTBEAT: Duration = Duration::from_secs(1);
/// How often a live feed looks at a job another server runs.
const REMOTE_POLL: Duration = Duration::from_millis(250);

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
    /// The last state sent (its seq and stays) and when.
    sent: Option<((u64, usize), Instant)>,
    /// One of the few feeds its user may hold, given back when the feed ends.
    _slot: crate::conn::FeedSlot,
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
            self.done = first.job.state != JobStatus::Running;
            return Some(event(&first));
        }
        if self.done {
            return None;
        }
        let shutdown = self.state.hub.shutdown().clone();
        loop {
            // The job may have come to this server (its device's lease taken here).
            if self.changes.is_none() {
                self.changes = self.state.hub.subscribe_job(self.id);
            }
            // A job served by another server is looked at here every REMOTE_POLL, and
            // sent when its log moved on (or a heartbeat is due).
            let remote = self.changes.is_none() && self.state.placement.elsewhere();
            let changed = async {
                match &mut self.changes {
                    Some(rx) => {
                        if rx.changed().await.is_err() {
                            // The job stopped running here: one last state, then the end
                            // (or the feed goes on from the server that runs it now).
                            self.changes = None;
                        }
                    }
                    None if remote => tokio::time::sleep(REMOTE_POLL).await,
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
            let view = match job_view::running_view(&self.state, self.id) {
                Some(view) => match db::jobs::get(&self.state.db.read, self.id).await {
                    Ok(Some(row)) => job_view::with_records(&self.state, &row, view.clone())
                        .await
                        .unwrap_or(view),
                    _ => view,
                },
                None => {
                    let row = db::jobs::get(&self.state.db.read, self.id).await.ok()??;
                    let view = job_view::view(&self.state, &row).await.ok()?;
                    self.done = view.job.state != JobStatus::Running;
                    view
                }
            };
            let quiet = self.sent.is_some_and(|(last, at)| {
                last == (view.seq, view.stays) && now.duration_since(at) < FEED_HEARTBEAT
            });
            if remote && !self.done && quiet {
                continue;
            }
            self.sent = Some(((view.seq, view.stays), now));
            return Some(event(&view));
        }
    }
}

/// `GET /api/v1/jobs/{id}/live`: server-sent events, a `state` event (the job view) on
/// every change and at least once a second, coalesced so a slow viewer skips to the
/// latest and never slows ingest. The feed re-checks its credential every two seconds
/// (an `ended` event, then the end, when it no longer holds) and ends after ten minutes,
/// when the browser reconnects. A user holds at most `WHEELGRID_FEEDS_PER_USER` feeds at
/// once (8 by default); one more is refused with 429 `too_many_feeds`, so one viewer's
/// open tabs cannot take the server's connections (docs/security.md).
pub(crate) async fn live(
    State(state): State<AppState>,
    Id(id): Id,
    Extension(me): Extension<auth::Principal>,
    headers: HeaderMap,
) -> AppResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    let most = state.config.connections.feeds_per_user;
    let slot = state.feeds.open(&me.username, most).ok_or_else(|| {
        AppError::TooManyFeeds(format!(
            "you have {most} live feeds open, as many as one user may; close one (a tab with a live map) first"
        ))
    })?;
    let row = load(&state, id).await?;
    let first = job_view::view(&state, &row).await?;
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
        sent: None,
        _slot: slot,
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
