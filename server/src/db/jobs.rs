//! Jobs: which device's log, from where to where, computed with what.
//!
//! The log writer creates, finishes and recomputes jobs on its own connection (the
//! log's, [`LogDb`]), so a job's row changes in step with the live state; the office
//! reads them through sqlx.

use super::Pool;
use super::log::{LogDb, LogError, LogResult, Row};
use super::{Corrupt, now_ms};
use serde::{Deserialize, Serialize};
use sqlx::FromRow;

/// Whether a job's device still drives it: stored as `running` or `finished`, and so
/// named in the API.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum JobStatus {
    /// The device's messages drive it.
    Running,
    /// Ended; its record no longer changes but by a recompute.
    Finished,
}

impl JobStatus {
    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Running => "running",
            JobStatus::Finished => "finished",
        }
    }
}

impl JobStatus {
    fn of_name(name: &str) -> Option<JobStatus> {
        match name {
            "running" => Some(JobStatus::Running),
            "finished" => Some(JobStatus::Finished),
            _ => None,
        }
    }
}

/// How a stored state is read (`#[sqlx(try_from = "String")]`).
impl TryFrom<String> for JobStatus {
    type Error = String;

    fn try_from(name: String) -> Result<JobStatus, String> {
        JobStatus::of_name(&name).ok_or_else(|| format!("unknown job state '{name}'"))
    }
}

/// A job row.
#[derive(Debug, Clone, FromRow)]
pub struct JobRow {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// Field.
    pub field_id: i64,
    /// Implement.
    pub implement_id: i64,
    /// Device.
    pub device_id: i64,
    /// The calibration its coefficients came from.
    pub calibration_id: Option<i64>,
    /// The coefficient given instead.
    pub coefficient: Option<f64>,
    /// `forward` or `reverse`.
    pub start_direction: String,
    /// `running` or `finished`.
    #[sqlx(try_from = "String")]
    pub state: JobStatus,
    /// The JSON of its setup ([`JobSetup`]).
    pub setup: String,
    /// The prescription version it is computed with.
    pub prescription_version_id: Option<i64>,
    /// The first log entry it reads.
    pub first_log_id: i64,
    /// The last, once finished.
    pub last_log_id: Option<i64>,
    /// Created, ms since the epoch.
    pub created_ms: i64,
    /// Finished, ms since the epoch.
    pub finished_ms: Option<i64>,
    /// Archived (kept, out of the list's way), ms since the epoch.
    pub archived_ms: Option<i64>,
}

/// A job to create.
#[derive(Debug, Clone)]
pub struct NewJob {
    /// Name.
    pub name: String,
    /// Field.
    pub field_id: i64,
    /// Implement.
    pub implement_id: i64,
    /// Device.
    pub device_id: i64,
    /// The calibration its coefficients came from.
    pub calibration_id: Option<i64>,
    /// The coefficient given instead.
    pub coefficient: Option<f64>,
    /// The first pass's direction.
    pub start_direction: wheelgrid_core::units::Direction,
    /// Its setup's JSON.
    pub setup: String,
    /// The prescription version it is computed with.
    pub prescription_version_id: i64,
    /// The first log entry it reads.
    pub first_log_id: i64,
    /// The product it spreads, stored with it (never in a second statement a crash could
    /// fall between).
    pub product_id: Option<i64>,
}

const COLUMNS: &str = "id, name, field_id, implement_id, device_id, calibration_id, coefficient, start_direction, \
     state, setup, prescription_version_id, first_log_id, last_log_id, created_ms, finished_ms, archived_ms";

fn row(r: &Row) -> LogResult<JobRow> {
    Ok(JobRow {
        id: r.int(0)?,
        name: r.text(1)?,
        field_id: r.int(2)?,
        implement_id: r.int(3)?,
        device_id: r.int(4)?,
        calibration_id: r.opt_int(5)?,
        coefficient: r.opt_real(6)?,
        start_direction: r.text(7)?,
        state: JobStatus::of_name(&r.text(8)?).ok_or(LogError::Type(8, "a job state"))?,
        setup: r.text(9)?,
        prescription_version_id: r.opt_int(10)?,
        first_log_id: r.int(11)?,
        last_log_id: r.opt_int(12)?,
        created_ms: r.int(13)?,
        finished_ms: r.opt_int(14)?,
        archived_ms: r.opt_int(15)?,
    })
}

/// Stores a new running job (the log writer's connection).
pub fn insert(db: &LogDb, j: &NewJob) -> LogResult<JobRow> {
    let stored = db.row(
        &format!(
            "INSERT INTO jobs (name, field_id, implement_id, device_id, calibration_id, coefficient, start_direction, \
             state, setup, prescription_version_id, first_log_id, created_ms, product_id) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, 'running', $8, $9, $10, $11, $12) RETURNING {COLUMNS}"
        ),
        &[
            j.name.as_str().into(),
            j.field_id.into(),
            j.implement_id.into(),
            j.device_id.into(),
            j.calibration_id.into(),
            j.coefficient.into(),
            j.start_direction.as_str().into(),
            j.setup.as_str().into(),
            j.prescription_version_id.into(),
            j.first_log_id.into(),
            now_ms().into(),
            j.product_id.into(),
        ],
    )?;
    row(&stored.ok_or(LogError::Type(0, "the new job"))?)
}

/// One job, on the log writer's connection.
pub fn get_now(db: &LogDb, id: i64) -> LogResult<Option<JobRow>> {
    db.row(
        &format!("SELECT {COLUMNS} FROM jobs WHERE id = $1"),
        &[id.into()],
    )?
    .map(|r| row(&r))
    .transpose()
}

/// The running jobs, of one device or of all, on a log connection.
pub fn running_now(db: &LogDb, device_id: Option<i64>) -> LogResult<Vec<JobRow>> {
    let rows = match device_id {
        None => db.rows(
            &format!("SELECT {COLUMNS} FROM jobs WHERE state = 'running' ORDER BY id"),
            &[],
        )?,
        Some(device_id) => db.rows(
            &format!(
                "SELECT {COLUMNS} FROM jobs WHERE state = 'running' AND device_id = $1 ORDER BY id"
            ),
            &[device_id.into()],
        )?,
    };
    rows.iter().map(row).collect()
}

/// Finishes a job at a log position.
pub fn finish(db: &LogDb, id: i64, last_log_id: i64) -> LogResult<()> {
    db.execute(
        "UPDATE jobs SET state = 'finished', last_log_id = $1, finished_ms = $2 WHERE id = $3",
        &[last_log_id.into(), now_ms().into(), id.into()],
    )?;
    Ok(())
}

/// Replaces a job's setup and where its coefficients came from (a recomputation).
pub fn set_setup(
    db: &LogDb,
    id: i64,
    setup: &str,
    calibration_id: Option<i64>,
    coefficient: Option<f64>,
) -> LogResult<()> {
    db.execute(
        "UPDATE jobs SET setup = $1, calibration_id = $2, coefficient = $3 WHERE id = $4",
        &[
            setup.into(),
            calibration_id.into(),
            coefficient.into(),
            id.into(),
        ],
    )?;
    Ok(())
}

/// Archives a finished job (`archived`) or brings it back; answers whether a finished
/// job with that id exists.
pub async fn set_archived(pool: &Pool, id: i64, archived: bool) -> sqlx::Result<bool> {
    let done = sqlx::query(
        "UPDATE jobs SET archived_ms = CASE WHEN $1 THEN COALESCE(archived_ms, $2) ELSE NULL END \
         WHERE id = $3 AND state = 'finished'",
    )
    .bind(archived)
    .bind(now_ms())
    .bind(id)
    .execute(pool)
    .await?;
    Ok(done.rows_affected() == 1)
}

/// One job.
pub async fn get(pool: &Pool, id: i64) -> sqlx::Result<Option<JobRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM jobs WHERE id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
}

/// Every job, newest first.
pub async fn list(pool: &Pool) -> sqlx::Result<Vec<JobRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM jobs ORDER BY id DESC"))
        .fetch_all(pool)
        .await
}

/// What a job is computed with (the core's, stored as JSON in the job's row).
pub use wheelgrid_core::job::JobSetup;

impl JobRow {
    /// The job's revision, as a protocol-2 bridge is told it and reports it back: it
    /// changes with whatever the job is computed with (its setup, its prescription
    /// version, the server's rate ceiling), so every server of a fleet names it alike.
    pub fn revision(&self, max_rate: f64) -> String {
        use sha2::Digest as _;
        let mut hash = sha2::Sha256::new();
        hash.update(self.setup.as_bytes());
        hash.update(self.prescription_version_id.unwrap_or(0).to_le_bytes());
        hash.update(max_rate.to_bits().to_le_bytes());
        hash.finalize()[..8]
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// The setup the job was created (or last recomputed) with.
    pub fn setup(&self) -> Result<JobSetup, Corrupt> {
        serde_json::from_str(&self.setup).map_err(|e| Corrupt::new("job", self.id, e))
    }
}

/// Stores the response times (T50s, seconds) a job measured, as a JSON array.
pub async fn set_measured_delays(pool: &Pool, id: i64, delays: &str) -> sqlx::Result<()> {
    sqlx::query("UPDATE jobs SET measured_delays = $1 WHERE id = $2")
        .bind(delays)
        .bind(id)
        .execute(pool)
        .await?;
    Ok(())
}

/// The response times (JSON arrays) of an implement's latest `limit` finished jobs that
/// measured any, newest finished first.
pub async fn measured_delays(
    pool: &Pool,
    implement_id: i64,
    limit: i64,
) -> sqlx::Result<Vec<String>> {
    sqlx::query_scalar(
        "SELECT measured_delays FROM jobs WHERE implement_id = $1 AND state = 'finished' \
         AND measured_delays IS NOT NULL AND measured_delays <> '[]' \
         ORDER BY finished_ms DESC, id DESC LIMIT $2",
    )
    .bind(implement_id)
    .bind(limit)
    .fetch_all(pool)
    .await
}

/// Which jobs a list or a record asks for: of one field, and in a span of time.
#[derive(Debug, Clone, Copy, Default)]
pub struct JobFilter {
    /// Only the jobs on this field.
    pub field_id: Option<i64>,
    /// Only jobs at or after this time (ms since the epoch): started, or for finished
    /// only, finished.
    pub from_ms: Option<i64>,
    /// Only jobs before this time.
    pub until_ms: Option<i64>,
    /// Only finished jobs, by the time they finished (else every job, by when it started).
    pub finished: bool,
}

/// The jobs `filter` asks for: every job newest first, or the finished ones by the time
/// they finished, oldest first (archived too: archiving hides a job from lists, and a
/// record must still show it).
pub async fn list_where(pool: &Pool, filter: &JobFilter) -> sqlx::Result<Vec<JobRow>> {
    let at = if filter.finished {
        "finished_ms"
    } else {
        "created_ms"
    };
    let mut clauses = Vec::new();
    let mut n = 0;
    let mut next = || {
        n += 1;
        n
    };
    if filter.finished {
        clauses.push("state = 'finished'".to_string());
    }
    if filter.field_id.is_some() {
        clauses.push(format!("field_id = ${}", next()));
    }
    if filter.from_ms.is_some() {
        clauses.push(format!("{at} >= ${}", next()));
    }
    if filter.until_ms.is_some() {
        clauses.push(format!("{at} < ${}", next()));
    }
    let condition = if clauses.is_empty() {
        String::new()
    } else {
        format!(" WHERE {}", clauses.join(" AND "))
    };
    let order = if filter.finished {
        "finished_ms, id"
    } else {
        "id DESC"
    };
    let sql = format!("SELECT {COLUMNS} FROM jobs{condition} ORDER BY {order}");
    let mut query = sqlx::query_as(&sql);
    for value in [filter.field_id, filter.from_ms, filter.until_ms]
        .into_iter()
        .flatten()
    {
        query = query.bind(value);
    }
    query.fetch_all(pool).await
}
