//! Office work that changes what a device drives: starting, keying, finishing and
//! recomputing jobs, recording calibration runs live, revoking devices.
//!
//! Each action is one typed operation: a handler checks the request into it (every
//! problem at once, against the database every server shares), [`run`] hands it to the
//! [`Placement`] chosen at start, and the server serving the device does it
//! with the operation's `perform`, which asks that server's log writer. Every action has
//! this shape:
//!
//! ```text
//! handler ──check──► FinishJob ──run──► Placement ──here──► FinishJob::perform ──► Engine
//!                                           └──fleet──► the server holding the device
//! ```
//!
//! [`Placement`] is the seam: `Here` on a SQLite file, `Fleet` ([`fleet`]) on a
//! PostgreSQL database several servers share.
//!
//! The operations carry domain data, not request bodies: what one server tells another
//! is this module's to name, and renaming an API field changes nothing here.

pub(crate) mod fleet;

use crate::db::{self, Db, jobs::JobRow, jobs::JobStatus, jobs::NewJob};
use crate::error::{AppError, AppResult};
use crate::live::engine::Request;
use crate::live::{FinishedJob, Press, replay, replay::Replayed};
use crate::service::job_view::JobView;
use crate::service::jobs::{
    JobBody, KeyBody, MAX_PRESS_ID_CHARS, RecomputeBody, RecomputePreview, RecordSide,
    coefficients, primary_coefficient,
};
use crate::service::{check_name, jobs::load};
use crate::state::AppState;
use fleet::Fleet;
use replay::JobSetup;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;
use wheelgrid_core::calibration::Run;
use wheelgrid_core::job::Stay;
use wheelgrid_core::odometry::ImplementSpec;
use wheelgrid_core::units::{Direction, Key};
use wheelgrid_core::validate::Checker;

/// How long a press sent to a protocol-2 bridge is waited for before the answer says it
/// is not yet confirmed (the page sends it again, with the same id).
pub(crate) const PRESS_WAIT: std::time::Duration = std::time::Duration::from_secs(10);
/// A press may be stamped at most this far ahead of the server's clock (clocks differ).
const PRESS_AHEAD_MS: i64 = 60_000;

/// One office action, checked, as it is done where its device is served (and as one
/// server hands it to another).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case")]
pub(crate) enum OfficeOp {
    /// Start a job (boxed: its setup is most of the enum's size).
    Start(Box<StartJob>),
    /// Press a key for a running job.
    Key(PressKey),
    /// Finish a running job.
    Finish(FinishJob),
    /// Recompute a job with other corrections.
    Recompute(RecomputeJob),
    /// Record a calibration run live from a device.
    Attach(AttachRun),
    /// Stop recording a live calibration run.
    Detach(DetachRun),
    /// Revoke a device.
    Revoke(RevokeDevice),
}

/// What office work answered.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "answer", content = "value", rename_all = "snake_case")]
pub(crate) enum OfficeAnswer {
    /// A job started: its id.
    Started(i64),
    /// What became of a key.
    Pressed(Press),
    /// Done.
    Done,
    /// A device revoked: whether it existed.
    Revoked(bool),
}

/// One kind of office operation, and the answer it gives.
pub(crate) trait Op: Into<OfficeOp> {
    /// What it answers.
    type Answer;
    /// Its answer, out of what office work answered (`None`: another kind's).
    fn answer(answer: OfficeAnswer) -> Option<Self::Answer>;
}

/// Does office work where its device is served, and answers what it answered.
pub(crate) async fn run<O: Op>(state: &AppState, op: O) -> AppResult<O::Answer> {
    let answer = state.placement.perform(state, op.into()).await?;
    let shown = format!("{answer:?}");
    O::answer(answer)
        .ok_or_else(|| AppError::Internal(anyhow::anyhow!("office work answered {shown}")))
}

/// Where a device's office work is done, chosen once at start: here, on a SQLite file
/// (one server serves every device); or, on a PostgreSQL database several servers share
/// (docs/deploy.md), on the server holding the device's lease, through the fleet. The
/// leases, the requests servers hand each other and the replicas of jobs served
/// elsewhere all live behind this seam; nothing outside `office/` and the wiring
/// (`state.rs`, `lib.rs`) names `Placement` or the fleet (below the seam, the log writer
/// takes and ends the leases through `db::fleet`).
#[derive(Debug, Clone)]
pub(crate) enum Placement {
    /// Every device is served here.
    Here,
    /// Each device is served by the server holding its lease.
    Fleet(Arc<Fleet>),
}

impl Placement {
    /// The placement a server on `db` works with: the fleet on PostgreSQL (a serving
    /// process, opened with its claim), here on SQLite.
    pub(crate) async fn of(db: &Db) -> anyhow::Result<Placement> {
        Ok(match (db.postgres(), db.claim_pid().await?) {
            (Some(pool), Some(pid)) => Placement::Fleet(Fleet::new(pool.clone(), pid)),
            (Some(_), None) => anyhow::bail!("a server opens its database with Opening::Server"),
            (None, _) => Placement::Here,
        })
    }

    /// Whether this server takes up every running job and live run at start (on a
    /// shared database, each server takes a device's up as it leases it).
    pub(crate) fn serves_all(&self) -> bool {
        matches!(self, Placement::Here)
    }

    /// Starts listening to the other servers.
    pub(crate) fn start(&self, state: &AppState) {
        if let Placement::Fleet(fleet) = self {
            fleet.start(state);
        }
    }

    /// Stops listening to them (the server has stopped).
    pub(crate) fn stop(&self) {
        if let Placement::Fleet(fleet) = self {
            fleet.stop();
        }
    }

    /// Does office work where its device is served.
    pub(crate) async fn perform(&self, state: &AppState, op: OfficeOp) -> AppResult<OfficeAnswer> {
        match self {
            Placement::Here => op.perform(state).await,
            Placement::Fleet(fleet) => fleet.place(state, op).await,
        }
    }

    /// A device's bridge connected here: its lease comes here first.
    pub(crate) async fn bridge_arrives(&self, state: &AppState, device_id: i64) -> AppResult<()> {
        match self {
            Placement::Here => Ok(()),
            Placement::Fleet(fleet) => fleet.take(state, device_id, true).await.map(drop),
        }
    }

    /// Whether a running job not running here may be running on another server, and so
    /// is worth looking at again.
    pub(crate) fn elsewhere(&self) -> bool {
        matches!(self, Placement::Fleet(_))
    }

    /// The view of a running job served by another server, if there may be one.
    pub(crate) async fn running_view(
        &self,
        state: &AppState,
        row: &JobRow,
    ) -> AppResult<Option<JobView>> {
        match self {
            Placement::Here => Ok(None),
            Placement::Fleet(fleet) => fleet.running_view(state, row).await.map(Some),
        }
    }

    /// The as-applied record of a running job served by another server.
    pub(crate) async fn running_stays(
        &self,
        state: &AppState,
        row: &JobRow,
    ) -> AppResult<Option<Vec<Stay>>> {
        match self {
            Placement::Here => Ok(None),
            Placement::Fleet(fleet) => fleet.running_stays(state, row).await.map(Some),
        }
    }

    /// The run a calibration is recording live on another server: its device and the
    /// run so far, read back from the log.
    pub(crate) async fn live_run(
        &self,
        state: &AppState,
        calibration_id: i64,
    ) -> AppResult<Option<(i64, Run)>> {
        match self {
            Placement::Here => Ok(None),
            Placement::Fleet(_) => {
                crate::service::calibrations::replayed_run(state, calibration_id).await
            }
        }
    }
}

impl OfficeOp {
    /// The device whose server does it.
    pub(crate) fn device_id(&self) -> i64 {
        match self {
            OfficeOp::Start(op) => op.device_id,
            OfficeOp::Key(op) => op.device_id,
            OfficeOp::Finish(op) => op.device_id,
            OfficeOp::Recompute(op) => op.device_id,
            OfficeOp::Attach(op) => op.device_id,
            OfficeOp::Detach(op) => op.device_id,
            OfficeOp::Revoke(op) => op.device_id,
        }
    }

    /// Does it here, on the server serving its device.
    pub(crate) async fn perform(self, state: &AppState) -> AppResult<OfficeAnswer> {
        Ok(match self {
            OfficeOp::Start(op) => OfficeAnswer::Started((*op).perform(state).await?),
            OfficeOp::Key(op) => OfficeAnswer::Pressed(op.perform(state).await?),
            OfficeOp::Finish(op) => {
                op.perform(state).await?;
                OfficeAnswer::Done
            }
            OfficeOp::Recompute(op) => {
                op.perform(state).await?;
                OfficeAnswer::Done
            }
            OfficeOp::Attach(op) => {
                op.perform(state).await?;
                OfficeAnswer::Done
            }
            OfficeOp::Detach(op) => {
                op.perform(state).await?;
                OfficeAnswer::Done
            }
            OfficeOp::Revoke(op) => OfficeAnswer::Revoked(op.perform(state).await?),
        })
    }
}

/// Implements [`Op`] for an operation answering `$answer` through `$pattern`.
macro_rules! op {
    ($op:ident, $variant:ident, $answer:ty, $pattern:pat => $value:expr) => {
        impl From<$op> for OfficeOp {
            fn from(op: $op) -> OfficeOp {
                OfficeOp::$variant(op.into())
            }
        }

        impl Op for $op {
            type Answer = $answer;
            fn answer(answer: OfficeAnswer) -> Option<$answer> {
                match answer {
                    $pattern => Some($value),
                    _ => None,
                }
            }
        }
    };
}

op!(StartJob, Start, i64, OfficeAnswer::Started(id) => id);
op!(PressKey, Key, Press, OfficeAnswer::Pressed(press) => press);
op!(FinishJob, Finish, (), OfficeAnswer::Done => ());
op!(RecomputeJob, Recompute, (), OfficeAnswer::Done => ());
op!(AttachRun, Attach, (), OfficeAnswer::Done => ());
op!(DetachRun, Detach, (), OfficeAnswer::Done => ());
op!(RevokeDevice, Revoke, bool, OfficeAnswer::Revoked(existed) => existed);

/// A job to start, its setup frozen.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct StartJob {
    /// Its name, trimmed.
    pub name: String,
    /// The field.
    pub field_id: i64,
    /// The implement.
    pub implement_id: i64,
    /// The device it attaches.
    pub device_id: i64,
    /// The calibration its coefficients came from.
    pub calibration_id: Option<i64>,
    /// The coefficient given instead.
    pub coefficient: Option<f64>,
    /// What it is computed with.
    pub setup: JobSetup,
    /// The field's prescription version it meters.
    pub prescription_version_id: i64,
    /// The product it spreads.
    #[serde(default)]
    pub product_id: Option<i64>,
}

impl StartJob {
    /// Checks everything a new job's request names, every problem at once, and freezes
    /// its setup.
    pub(crate) async fn check(state: &AppState, body: JobBody) -> AppResult<StartJob> {
        let mut c = Checker::new();
        check_name(&mut c, "name", &body.name);
        let field = db::fields::get(&state.db.read, body.field_id).await?;
        if field.is_none() {
            c.conflict("field_id", format!("no field with id {}", body.field_id));
        }
        let implement = db::implements::get(&state.db.read, body.implement_id).await?;
        if implement.is_none() {
            c.conflict(
                "implement_id",
                format!("no implement with id {}", body.implement_id),
            );
        }
        match db::devices::get(&state.db.read, body.device_id).await? {
            None => c.conflict("device_id", format!("no device with id {}", body.device_id)),
            Some(d) if d.revoked_ms.is_some() => {
                c.conflict("device_id", format!("device {} is revoked", body.device_id))
            }
            Some(_) => {}
        }
        let spec = implement.as_ref().map(|i| i.spec()).transpose()?;
        let sensors: Vec<String> = spec
            .as_ref()
            .map(ImplementSpec::wheel_sensor_names)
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
        let product =
            crate::service::products::check_for_job(state, &mut c, body.product_id).await?;
        c.finish(())?;
        let (Some(field), Some(spec)) = (field, spec) else {
            return Err(AppError::Internal(anyhow::anyhow!("checked above")));
        };
        let kg_per_pulse = match &implement {
            Some(implement) => crate::service::metering::kg_per_pulse(state, implement).await?,
            None => None,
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
        if let Some(product) = &product {
            crate::service::products::check_unit(product, prescription.unit())?;
        }
        let setup = JobSetup {
            grid: *grid.spec(),
            origin: field.origin(),
            implement: spec,
            coefficients,
            start_direction: body.start_direction.unwrap_or(Direction::Forward),
            marks_m: field.marks_m()?,
            row_length_m: field.row_length_m,
            residual_per_m,
            kg_per_pulse,
            off_rate: state.config.off_rate,
        };
        Ok(StartJob {
            name: body.name.trim().to_string(),
            field_id: field.id,
            implement_id: body.implement_id,
            device_id: body.device_id,
            calibration_id: body.calibration_id,
            coefficient: body.coefficient,
            setup,
            prescription_version_id: version_id,
            product_id: body.product_id,
        })
    }

    /// Stores the job and attaches its device through the log writer; answers its id.
    async fn perform(self, state: &AppState) -> AppResult<i64> {
        let grid = self.setup.field_grid()?;
        let prescription =
            crate::cache::version(state, self.prescription_version_id, &grid).await?;
        let config = self.setup.config(&prescription, state.config.max_rate)?;
        let job = NewJob {
            name: self.name,
            field_id: self.field_id,
            implement_id: self.implement_id,
            device_id: self.device_id,
            calibration_id: self.calibration_id,
            coefficient: self.coefficient,
            start_direction: self.setup.start_direction,
            setup: serde_json::to_string(&self.setup).map_err(anyhow::Error::from)?,
            prescription_version_id: self.prescription_version_id,
            first_log_id: 0,
            product_id: self.product_id,
        };
        let row = state
            .hub
            .ask(|reply| Request::StartJob {
                job,
                setup: self.setup,
                config: Box::new(config),
                reply,
            })
            .await?;
        Ok(row.id)
    }
}

/// A key pressed from the office or a cab page.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct PressKey {
    /// The job.
    pub job_id: i64,
    /// Its device.
    pub device_id: i64,
    /// The key.
    pub key: Key,
    /// The client's id for the press (1 to [`MAX_PRESS_ID_CHARS`] characters): a press
    /// repeated with it is applied once.
    pub press_id: Option<String>,
    /// When it was pressed, ms since the Unix epoch on the server's clock.
    pub pressed_at_ms: Option<i64>,
}

impl PressKey {
    /// Checks a press for job `job_id`.
    pub(crate) async fn check(state: &AppState, job_id: i64, body: KeyBody) -> AppResult<PressKey> {
        if let Some(press) = &body.id
            && (press.is_empty() || press.chars().count() > MAX_PRESS_ID_CHARS)
        {
            return Err(AppError::invalid_field(
                "id",
                format!("must be 1 to {MAX_PRESS_ID_CHARS} characters"),
            ));
        }
        if let Some(at) = body.pressed_at_ms
            && (at < 0 || at > db::now_ms() + PRESS_AHEAD_MS)
        {
            return Err(AppError::invalid_field(
                "pressed_at_ms",
                "must be the moment the key was pressed, ms since the Unix epoch, not ahead of the server's clock",
            ));
        }
        let row = load(state, job_id).await?;
        Ok(PressKey {
            job_id,
            device_id: row.device_id,
            key: body.key,
            press_id: body.id,
            pressed_at_ms: body.pressed_at_ms,
        })
    }

    /// Answers what became of the press once the job has it (for a protocol-2 bridge,
    /// once the bridge has entered it and its message is stored: at most [`PRESS_WAIT`],
    /// then 503 and the page sends it again).
    async fn perform(self, state: &AppState) -> AppResult<Press> {
        let asked = state.hub.ask(|reply| Request::OfficeKey {
            job_id: self.job_id,
            key: self.key,
            press_id: self.press_id,
            pressed_at_ms: self.pressed_at_ms,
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
}

/// A running job to finish, detaching its device.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct FinishJob {
    /// The job.
    pub job_id: i64,
    /// Its device.
    pub device_id: i64,
}

impl FinishJob {
    /// Job `job_id`, to finish (404 when there is none).
    pub(crate) async fn check(state: &AppState, job_id: i64) -> AppResult<FinishJob> {
        let row = load(state, job_id).await?;
        Ok(FinishJob {
            job_id,
            device_id: row.device_id,
        })
    }

    /// Finishes the job through the log writer and keeps the response times it measured
    /// (read just before: the job is gone from the hub once finished, and what it
    /// measured in the moment between is at most one more change).
    async fn perform(self, state: &AppState) -> AppResult<()> {
        let delays = state
            .hub
            .running(self.job_id, |live| live.job.measured_delays_s());
        state
            .hub
            .ask(|reply| Request::FinishJob {
                job_id: self.job_id,
                reply,
            })
            .await?;
        if let Some(delays) = delays {
            let text = crate::service::metering::delays_json(&delays);
            db::jobs::set_measured_delays(&state.db.write, self.job_id, &text).await?;
        }
        Ok(())
    }
}

/// A job's as-applied record to recompute from its unchanged log with other
/// corrections, which the job keeps.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct RecomputeJob {
    /// The job.
    pub job_id: i64,
    /// Its device.
    pub device_id: i64,
    /// The coefficient of each sensor.
    pub coefficients: BTreeMap<String, f64>,
    /// The residual error per metre the calibration leaves (0 when not known).
    pub residual_per_m: f64,
    /// The calibration they came from.
    pub calibration_id: Option<i64>,
    /// The coefficient given instead.
    pub coefficient: Option<f64>,
}

impl RecomputeJob {
    /// Checks another correction for job `job_id`.
    pub(crate) async fn check(
        state: &AppState,
        job_id: i64,
        body: RecomputeBody,
    ) -> AppResult<RecomputeJob> {
        let row = load(state, job_id).await?;
        let setup = row.setup()?;
        let sensors = setup.implement.wheel_sensor_names();
        let mut c = Checker::new();
        if body.coefficient.is_none() && body.calibration_id.is_none() {
            c.problem(
                "coefficient",
                "give a coefficient or a calibration_id to recompute with",
            );
        }
        let (coefficients, residual_per_m) = coefficients(
            state,
            &mut c,
            row.implement_id,
            &sensors,
            &setup.implement.primary_sensor,
            body.coefficient,
            body.calibration_id,
        )
        .await?;
        c.finish(())?;
        Ok(RecomputeJob {
            job_id,
            device_id: row.device_id,
            coefficients,
            residual_per_m,
            calibration_id: body.calibration_id,
            coefficient: body.coefficient,
        })
    }

    /// The job's log replayed with the other corrections (on an office thread), up to
    /// where the running job is now, with the setup it ran with.
    async fn replay(&self, state: &AppState, row: &JobRow) -> AppResult<(JobSetup, Replayed)> {
        // Only the corrections change: the rest of the frozen setup stays as the job
        // started, its product per meter pulse too (a catch test made since is for the
        // jobs started after it).
        let mut setup = row.setup()?;
        (setup.coefficients, setup.residual_per_m) =
            (self.coefficients.clone(), self.residual_per_m);
        let prescription = crate::cache::job_prescription(state, row, &setup).await?;
        let config = setup.config(&prescription, state.config.max_rate)?;
        let last = match state.hub.running_position(row.id) {
            Some(position) => Some(position),
            None => row.last_log_id,
        };
        // Reports a bridge made with the job as it was are not checked against the job as
        // it is now: the replay reads them as made with another revision.
        let recomputed = JobRow {
            setup: serde_json::to_string(&setup).map_err(anyhow::Error::from)?,
            ..row.clone()
        };
        let replayed =
            replay::replay_offloaded(&state.db, &state.offload, config, &recomputed, last).await?;
        Ok((setup, replayed))
    }

    /// What the recompute would change, stored nowhere: the record as it is and as it
    /// would be, each judged against the job's prescription.
    pub(crate) async fn preview(self, state: &AppState) -> AppResult<RecomputePreview> {
        let row = load(state, self.job_id).await?;
        let (setup, mut replayed) = self.replay(state, &row).await?;
        if row.state == JobStatus::Finished {
            replayed.job.finish();
        }
        let prescription = crate::cache::job_prescription(state, &row, &setup).await?;
        let now = crate::service::job_view::stays(state, &row).await?;
        let current = row.setup()?;
        Ok(RecomputePreview::of(
            &prescription,
            RecordSide {
                calibration_id: row.calibration_id,
                coefficient: primary_coefficient(&current),
                stays: &now,
            },
            RecordSide {
                calibration_id: self.calibration_id,
                coefficient: primary_coefficient(&setup),
                stays: replayed.job.stays(),
            },
        ))
    }

    /// The replay runs on an office thread, up to where the running job is now; the log
    /// writer feeds what came since and swaps it in.
    async fn perform(self, state: &AppState) -> AppResult<()> {
        let id = self.job_id;
        let row = load(state, id).await?;
        let (setup, replayed) = self.replay(state, &row).await?;
        let (replayed, finished) = match row.state {
            JobStatus::Running => (Some(Box::new(replayed)), None),
            JobStatus::Finished => (None, Some(replayed)),
        };
        let kept = setup.clone();
        state
            .hub
            .ask(|reply| Request::Recompute {
                job_id: id,
                setup,
                replayed,
                calibration_id: self.calibration_id,
                coefficient: self.coefficient,
                reply,
            })
            .await?;
        if let Some(mut done) = finished {
            done.job.finish();
            let delays = crate::service::metering::delays_json(&done.job.measured_delays_s());
            db::jobs::set_measured_delays(&state.db.write, id, &delays).await?;
            let finished = FinishedJob {
                row: load(state, id).await?,
                setup: kept,
                state: done.job.state(),
                stays: done.job.stays().to_vec(),
            };
            state.hub.keep_finished(id, Some(Arc::new(finished)));
        }
        Ok(())
    }
}

/// A calibration run to record live from a device: each `marker` key records the next
/// pole for every sensor, from where the device is now (pole 0).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct AttachRun {
    /// The calibration.
    pub calibration_id: i64,
    /// The device.
    pub device_id: i64,
}

impl AttachRun {
    /// Checks that calibration `calibration_id` (404) and the device `device_id` (409)
    /// exist, and the device is not revoked (409).
    pub(crate) async fn check(
        state: &AppState,
        calibration_id: i64,
        device_id: i64,
    ) -> AppResult<AttachRun> {
        crate::service::calibrations::load(state, calibration_id).await?;
        let problem = match db::devices::get(&state.db.read, device_id).await? {
            None => format!("no device with id {device_id}"),
            Some(d) if d.revoked_ms.is_some() => format!("device {device_id} is revoked"),
            Some(_) => {
                return Ok(AttachRun {
                    calibration_id,
                    device_id,
                });
            }
        };
        Err(AppError::conflict_field("device_id", problem))
    }

    async fn perform(self, state: &AppState) -> AppResult<()> {
        let implement =
            crate::service::calibrations::implement_of(&state.db, self.calibration_id).await?;
        state
            .hub
            .ask(|reply| Request::AttachCalibration {
                calibration_id: self.calibration_id,
                device_id: self.device_id,
                implement,
                reply,
            })
            .await
    }
}

/// A live calibration run to end and store.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct DetachRun {
    /// The calibration.
    pub calibration_id: i64,
    /// The device recording it.
    pub device_id: i64,
}

impl DetachRun {
    /// Calibration `calibration_id`'s live run (404 for no calibration, 409 when it is
    /// not recording).
    pub(crate) async fn check(state: &AppState, calibration_id: i64) -> AppResult<DetachRun> {
        crate::service::calibrations::load(state, calibration_id).await?;
        match db::calibrations::live_of(&state.db.read, calibration_id).await? {
            Some(live) => Ok(DetachRun {
                calibration_id,
                device_id: live.device_id,
            }),
            None => Err(AppError::Conflict(format!(
                "calibration {calibration_id} is not recording"
            ))),
        }
    }

    async fn perform(self, state: &AppState) -> AppResult<()> {
        state
            .hub
            .ask(|reply| Request::DetachCalibration {
                calibration_id: self.calibration_id,
                reply,
            })
            .await
    }
}

/// A device to revoke: its token stops working and its connection closes. The log
/// writer does it, so nothing the device sends after it is stored, however its
/// connection raced it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct RevokeDevice {
    /// The device.
    pub device_id: i64,
}

impl RevokeDevice {
    /// Answers whether the device existed.
    async fn perform(self, state: &AppState) -> AppResult<bool> {
        state
            .hub
            .ask(|reply| Request::Revoke {
                device_id: self.device_id,
                reply,
            })
            .await
    }
}
