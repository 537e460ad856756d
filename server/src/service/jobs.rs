//! Jobs: starting one (the coefficient policy included), keys from the office, finishing,
//! and recomputing with another correction.

use crate::db::{self, jobs::JobRow, jobs::JobSetup, jobs::JobStatus, jobs::NewJob};
use crate::error::{AppError, AppResult};
use crate::fleet::{self, Office};
use crate::live::engine::Request;
use crate::live::replay;
use crate::live::{self, JobView};
use crate::service::{calibrations, check_name};
use crate::state::AppState;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use wheelgrid_core::calibration::MAX_COEFFICIENT;
use wheelgrid_core::units::{Direction, Key};
use wheelgrid_core::validate::Checker;

/// A new job.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "JobInput")]
pub(crate) struct JobBody {
    /// Name.
    #[schemars(length(min = 1, max = crate::service::MAX_NAME_CHARS))]
    pub name: String,
    /// The field to work.
    pub field_id: i64,
    /// The implement working it.
    pub implement_id: i64,
    /// The device (bridge) on the implement.
    pub device_id: i64,
    /// The coefficient `u` for every sensor (0 when neither this nor a calibration is given).
    #[serde(default)]
    #[schemars(extend("exclusiveMinimum" = -wheelgrid_core::calibration::MAX_COEFFICIENT, "exclusiveMaximum" = wheelgrid_core::calibration::MAX_COEFFICIENT))]
    pub coefficient: Option<f64>,
    /// A calibration whose coefficients to use instead.
    #[serde(default)]
    pub calibration_id: Option<i64>,
    /// The first pass's direction, `forward` when not given.
    #[serde(default)]
    pub start_direction: Option<Direction>,
}

/// A key pressed from the office or a cab page.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "KeyPress")]
pub(crate) struct KeyBody {
    /// `pass_start`, `pass_end`, `pause`, `resume` or `marker`.
    pub key: Key,
    /// The client's id for this press (1 to 64 characters): a press repeated with the
    /// same id is applied once, so a page on a flaky link may retry until it hears back.
    #[serde(default)]
    #[schemars(length(min = 1, max = MAX_PRESS_ID_CHARS))]
    pub id: Option<String>,
    /// When the key was pressed, ms since the Unix epoch on the server's clock (a cab
    /// page sends its own clock corrected by its measured offset to the server's). A press
    /// that reaches the job after the implement moved on is placed where the implement
    /// was then; without it, the press counts where it arrives.
    #[serde(default)]
    pub pressed_at_ms: Option<i64>,
}

/// How long a press sent to a protocol-2 bridge is waited for before the answer says it
/// is not yet confirmed (the page sends it again, with the same id).
pub(crate) const PRESS_WAIT: std::time::Duration = std::time::Duration::from_secs(10);
/// A press may be stamped at most this far ahead of the server's clock (clocks differ).
const PRESS_AHEAD_MS: i64 = 60_000;

/// The longest press id.
pub(crate) const MAX_PRESS_ID_CHARS: usize = 64;

/// Archiving a job or bringing it back.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "Archive")]
pub(crate) struct ArchiveBody {
    /// `true` to archive, `false` to bring it back to the list.
    pub archived: bool,
}

/// Archives a finished job or brings it back. A running job is 409: finish it first.
pub(crate) async fn archive(state: &AppState, id: i64, body: ArchiveBody) -> AppResult<JobView> {
    let row = load(state, id).await?;
    if row.state == JobStatus::Running {
        return Err(AppError::Conflict(format!(
            "job {id} is still running; finish it first (POST /api/v1/jobs/{id}/finish, or Finish job on its live map)"
        )));
    }
    db::jobs::set_archived(&state.db.write, id, body.archived).await?;
    let row = db::jobs::get(&state.db.write, id)
        .await?
        .ok_or_else(|| AppError::not_found("job", id))?;
    live::job_view(state, &row).await
}

/// Another correction to recompute with.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "Recompute")]
pub(crate) struct RecomputeBody {
    /// A coefficient for every sensor.
    #[serde(default)]
    #[schemars(extend("exclusiveMinimum" = -wheelgrid_core::calibration::MAX_COEFFICIENT, "exclusiveMaximum" = wheelgrid_core::calibration::MAX_COEFFICIENT))]
    pub coefficient: Option<f64>,
    /// A calibration whose coefficients to use.
    #[serde(default)]
    pub calibration_id: Option<i64>,
}

/// One job row, or 404.
pub(crate) async fn load(state: &AppState, id: i64) -> AppResult<JobRow> {
    db::jobs::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("job", id))
}

/// The coefficients a job gets: a calibration's, one for all sensors, or none; and the
/// residual error per metre of the primary sensor the calibration leaves (0 when not
/// known), which the job's `uncertainty_m` grows by.
async fn coefficients(
    state: &AppState,
    c: &mut Checker,
    implement_id: i64,
    sensors: &[String],
    primary: &str,
    coefficient: Option<f64>,
    calibration_id: Option<i64>,
) -> AppResult<(BTreeMap<String, f64>, f64)> {
    let unknown = |map| Ok((map, 0.0));
    match (coefficient, calibration_id) {
        (Some(_), Some(_)) => {
            c.problem(
                "calibration_id",
                "give either coefficient or calibration_id, not both",
            );
            unknown(BTreeMap::new())
        }
        (Some(u), None) => {
            if !u.is_finite() || u.abs() >= MAX_COEFFICIENT {
                c.problem(
                    "coefficient",
                    format!("must be a fraction within ±{MAX_COEFFICIENT} (0.038 for 3.8 %)"),
                );
            }
            unknown(sensors.iter().map(|s| (s.clone(), u)).collect())
        }
        (None, Some(id)) => {
            let Some(row) = db::calibrations::get(&state.db.read, id).await? else {
                c.problem("calibration_id", format!("no calibration with id {id}"));
                return unknown(BTreeMap::new());
            };
            if row.implement_id != implement_id {
                c.problem(
                    "calibration_id",
                    format!(
                        "calibration {id} was measured with implement {}, not {implement_id}",
                        row.implement_id
                    ),
                );
                return unknown(BTreeMap::new());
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
            let residual = report
                .sensors
                .get(primary)
                .and_then(|s| s.residual_per_m())
                .unwrap_or(0.0);
            Ok((out, residual))
        }
        (None, None) => unknown(sensors.iter().map(|s| (s.clone(), 0.0)).collect()),
    }
}

/// Starts a job: checks everything the body names (every problem at once), freezes its
/// setup and attaches the device through the log writer of the server serving it.
pub(crate) async fn start(state: &AppState, body: JobBody) -> AppResult<JobView> {
    let id: i64 = fleet::office(state, body.device_id, Office::Start { body }).await?;
    let row = load(state, id).await?;
    live::job_view(state, &row).await
}

/// [`start`] on this server, which serves the device; answers the job's id.
pub(crate) async fn start_here(state: &AppState, body: JobBody) -> AppResult<i64> {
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
    let primary = spec
        .as_ref()
        .map(|s| s.primary_sensor.clone())
        .unwrap_or_default();
    let (coefficients, residual_per_m) = coefficients(
        state,
        &mut c,
        body.implement_id,
        &sensors,
        &primary,
        body.coefficient,
        body.calibration_id,
    )
    .await?;
    c.finish(())?;
    let (Some(field), Some(spec)) = (field, spec) else {
        return Err(AppError::Internal(anyhow::anyhow!("checked above")));
    };
    let grid = field.grid()?;
    let (version_id, prescription) = crate::cache::current(state, field.id, &grid)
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
        marks_m: field.marks_m()?,
        row_length_m: field.row_length_m,
        residual_per_m,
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
    Ok(row.id)
}

/// Presses a key from the office or a cab page; a press repeated with the same id is
/// applied once.
pub(crate) async fn press_key(state: &AppState, id: i64, body: KeyBody) -> AppResult<JobView> {
    if let Some(press) = &body.id
        && (press.is_empty() || press.chars().count() > MAX_PRESS_ID_CHARS)
    {
        return Err(AppError::invalid_field(
            "id",
            format!("must be 1 to {MAX_PRESS_ID_CHARS} characters"),
        ));
    }
    if let Some(at) = body.pressed_at_ms
        && (at < 0 || at > crate::db::now_ms() + PRESS_AHEAD_MS)
    {
        return Err(AppError::invalid_field(
            "pressed_at_ms",
            "must be the moment the key was pressed, ms since the Unix epoch, not ahead of the server's clock",
        ));
    }
    let row = load(state, id).await?;
    let op = Office::Key { job_id: id, body };
    let press = fleet::office::<live::Press>(state, row.device_id, op).await?;
    let mut view = live::job_view(state, &load(state, id).await?).await?;
    view.press = Some(press);
    Ok(view)
}

/// [`press_key`] on this server, which serves the job's device; answers what became of
/// the press once the job has it (for a protocol-2 bridge, once the bridge has entered
/// it and its message is stored: at most [`PRESS_WAIT`], then 503 and the page sends it
/// again).
pub(crate) async fn press_key_here(
    state: &AppState,
    id: i64,
    body: KeyBody,
) -> AppResult<live::Press> {
    load(state, id).await?;
    let asked = state.hub.ask(|reply| Request::OfficeKey {
        job_id: id,
        key: body.key,
        press_id: body.id,
        pressed_at_ms: body.pressed_at_ms,
        reply,
    });
    match tokio::time::timeout(PRESS_WAIT, asked).await {
        Ok(answer) => answer,
        Err(_) => Err(AppError::Busy(
            "the press went to the bridge and is not confirmed yet: send it again with the same id"
                .into(),
        )),
    }
}

/// Ends a job and detaches its device.
pub(crate) async fn finish(state: &AppState, id: i64) -> AppResult<JobView> {
    let row = load(state, id).await?;
    fleet::office::<()>(state, row.device_id, Office::Finish { job_id: id }).await?;
    live::job_view(state, &load(state, id).await?).await
}

/// [`finish`] on this server, which serves the job's device.
pub(crate) async fn finish_here(state: &AppState, id: i64) -> AppResult<()> {
    load(state, id).await?;
    state
        .hub
        .ask(|reply| Request::FinishJob { job_id: id, reply })
        .await
}

/// Recomputes a job's as-applied record from its unchanged log with another coefficient
/// or calibration, which the job keeps. The replay runs on an office thread, up to where
/// the running job is now; the log writer feeds what came since and swaps it in.
pub(crate) async fn recompute(
    state: &AppState,
    id: i64,
    body: RecomputeBody,
) -> AppResult<JobView> {
    let row = load(state, id).await?;
    let op = Office::Recompute { job_id: id, body };
    fleet::office::<()>(state, row.device_id, op).await?;
    live::job_view(state, &load(state, id).await?).await
}

/// [`recompute`] on this server, which serves the job's device.
pub(crate) async fn recompute_here(
    state: &AppState,
    id: i64,
    body: RecomputeBody,
) -> AppResult<()> {
    let row = load(state, id).await?;
    let mut setup = row.setup()?;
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
    let primary = setup.implement.primary_sensor.clone();
    (setup.coefficients, setup.residual_per_m) = coefficients(
        state,
        &mut c,
        row.implement_id,
        &sensors,
        &primary,
        body.coefficient,
        body.calibration_id,
    )
    .await?;
    c.finish(())?;
    let (calibration_id, coefficient) = (body.calibration_id, body.coefficient);
    let prescription = crate::cache::job_prescription(state, &row, &setup).await?;
    let config = setup.config(&prescription, state.config.max_rate)?;
    // The replay runs on an office thread, to where the running job is now; the log
    // writer feeds what came since and swaps it in.
    let last = match state.hub.running_position(id) {
        Some(position) => Some(position),
        None => row.last_log_id,
    };
    // Reports a bridge made with the job as it was are not checked against the job as
    // it is now: the replay reads them as made with another revision.
    let recomputed = JobRow {
        setup: serde_json::to_string(&setup).map_err(anyhow::Error::from)?,
        ..row.clone()
    };
    let replayed = replay::replay_offloaded(state, config, &recomputed, last).await?;
    let running = row.state == JobStatus::Running;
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
    let row = load(state, id).await?;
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
    Ok(())
}
