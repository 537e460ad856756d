//! Jobs: which device's log, from where to where, computed with what.

use super::now_ms;
use sqlx::{FromRow, SqlitePool};

/// A job row.
#[derive(Debug, Clone, FromRow)]
pub struct JobRow {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// The field.
    pub field_id: i64,
    /// The implement.
    pub implement_id: i64,
    /// The device whose log drives it.
    pub device_id: i64,
    /// The calibration its corrections came from, if any.
    pub calibration_id: Option<i64>,
    /// The coefficient given, when no calibration was.
    pub coefficient: Option<f64>,
    /// `forward` or `reverse`.
    pub start_direction: String,
    /// `running` or `finished`.
    pub state: String,
    /// JSON snapshot of grid, implement, prescription and corrections.
    pub setup: String,
    /// The first log entry of the job.
    pub first_log_id: i64,
    /// The last log entry of a finished job.
    pub last_log_id: Option<i64>,
    /// Created, ms since the epoch.
    pub created_ms: i64,
    /// Finished, ms since the epoch.
    pub finished_ms: Option<i64>,
}

/// A job as written.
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
    /// Calibration.
    pub calibration_id: Option<i64>,
    /// Coefficient.
    pub coefficient: Option<f64>,
    /// Direction of the first pass.
    pub start_direction: String,
    /// Snapshot.
    pub setup: String,
    /// First log entry.
    pub first_log_id: i64,
}

const COLUMNS: &str = "id, name, field_id, implement_id, device_id, calibration_id, coefficient, start_direction, \
     state, setup, first_log_id, last_log_id, created_ms, finished_ms";

/// Adds a running job; answers it.
pub async fn insert(pool: &SqlitePool, j: &NewJob) -> sqlx::Result<JobRow> {
    sqlx::query_as(&format!(
        "INSERT INTO jobs (name, field_id, implement_id, device_id, calibration_id, coefficient, start_direction, \
         state, setup, first_log_id, created_ms) VALUES ($1, $2, $3, $4, $5, $6, $7, 'running', $8, $9, $10) \
         RETURNING {COLUMNS}"
    ))
    .bind(&j.name)
    .bind(j.field_id)
    .bind(j.implement_id)
    .bind(j.device_id)
    .bind(j.calibration_id)
    .bind(j.coefficient)
    .bind(&j.start_direction)
    .bind(&j.setup)
    .bind(j.first_log_id)
    .bind(now_ms())
    .fetch_one(pool)
    .await
}

/// One job.
pub async fn get(pool: &SqlitePool, id: i64) -> sqlx::Result<Option<JobRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM jobs WHERE id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
}

/// Every job, newest first.
pub async fn list(pool: &SqlitePool) -> sqlx::Result<Vec<JobRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM jobs ORDER BY id DESC"))
        .fetch_all(pool)
        .await
}

/// The running jobs.
pub async fn running(pool: &SqlitePool) -> sqlx::Result<Vec<JobRow>> {
    sqlx::query_as(&format!(
        "SELECT {COLUMNS} FROM jobs WHERE state = 'running' ORDER BY id"
    ))
    .fetch_all(pool)
    .await
}

/// Finishes a job at log position `last_log_id`.
pub async fn finish(pool: &SqlitePool, id: i64, last_log_id: i64) -> sqlx::Result<()> {
    sqlx::query(
        "UPDATE jobs SET state = 'finished', last_log_id = $1, finished_ms = $2 WHERE id = $3",
    )
    .bind(last_log_id)
    .bind(now_ms())
    .bind(id)
    .execute(pool)
    .await?;
    Ok(())
}

/// Replaces a job's corrections (a recompute).
pub async fn set_setup(
    pool: &SqlitePool,
    id: i64,
    setup: &str,
    calibration_id: Option<i64>,
    coefficient: Option<f64>,
) -> sqlx::Result<()> {
    sqlx::query("UPDATE jobs SET setup = $1, calibration_id = $2, coefficient = $3 WHERE id = $4")
        .bind(setup)
        .bind(calibration_id)
        .bind(coefficient)
        .bind(id)
        .execute(pool)
        .await?;
    Ok(())
}
