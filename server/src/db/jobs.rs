//! Jobs: which device's log, from where to where, computed with what.
//!
//! The log writer creates, finishes and recomputes jobs on its own connection
//! (`rusqlite`, like the log), so a job's row changes in step with the live state; the
//! office reads them through sqlx.

use super::{Corrupt, now_ms};
use rusqlite::{Connection, OptionalExtension, params};
use serde::{Deserialize, Serialize};
use sqlx::{FromRow, SqlitePool};
use std::collections::BTreeMap;
use std::sync::Arc;
use wheelgrid_core::correction::Correction;
use wheelgrid_core::grid::{FieldGrid, GridSpec, Origin};
use wheelgrid_core::job::JobConfig;
use wheelgrid_core::odometry::{Implement, ImplementSpec};
use wheelgrid_core::prescription::Prescription;
use wheelgrid_core::units::Direction;

/// Whether a job's device still drives it: stored as `running` or `finished`, and so
/// named in the API.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, sqlx::Type, schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
#[sqlx(rename_all = "lowercase")]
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

impl rusqlite::types::FromSql for JobStatus {
    fn column_result(value: rusqlite::types::ValueRef<'_>) -> rusqlite::types::FromSqlResult<Self> {
        match value.as_str()? {
            "running" => Ok(JobStatus::Running),
            "finished" => Ok(JobStatus::Finished),
            _ => Err(rusqlite::types::FromSqlError::InvalidType),
        }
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
    /// `forward` or `reverse`.
    pub start_direction: String,
    /// Its setup's JSON.
    pub setup: String,
    /// The prescription version it is computed with.
    pub prescription_version_id: i64,
    /// The first log entry it reads.
    pub first_log_id: i64,
}

const COLUMNS: &str = "id, name, field_id, implement_id, device_id, calibration_id, coefficient, start_direction, \
     state, setup, prescription_version_id, first_log_id, last_log_id, created_ms, finished_ms, archived_ms";

fn row(r: &rusqlite::Row) -> rusqlite::Result<JobRow> {
    Ok(JobRow {
        id: r.get(0)?,
        name: r.get(1)?,
        field_id: r.get(2)?,
        implement_id: r.get(3)?,
        device_id: r.get(4)?,
        calibration_id: r.get(5)?,
        coefficient: r.get(6)?,
        start_direction: r.get(7)?,
        state: r.get(8)?,
        setup: r.get(9)?,
        prescription_version_id: r.get(10)?,
        first_log_id: r.get(11)?,
        last_log_id: r.get(12)?,
        created_ms: r.get(13)?,
        finished_ms: r.get(14)?,
        archived_ms: r.get(15)?,
    })
}

/// Stores a new running job (the log writer's connection).
pub fn insert(conn: &Connection, j: &NewJob) -> rusqlite::Result<JobRow> {
    conn.query_row(
        &format!(
            "INSERT INTO jobs (name, field_id, implement_id, device_id, calibration_id, coefficient, start_direction, \
             state, setup, prescription_version_id, first_log_id, created_ms) \
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, 'running', ?8, ?9, ?10, ?11) RETURNING {COLUMNS}"
        ),
        params![
            j.name,
            j.field_id,
            j.implement_id,
            j.device_id,
            j.calibration_id,
            j.coefficient,
            j.start_direction,
            j.setup,
            j.prescription_version_id,
            j.first_log_id,
            now_ms()
        ],
        row,
    )
}

/// One job, on the log writer's connection.
pub fn get_now(conn: &Connection, id: i64) -> rusqlite::Result<Option<JobRow>> {
    conn.query_row(
        &format!("SELECT {COLUMNS} FROM jobs WHERE id = ?1"),
        params![id],
        row,
    )
    .optional()
}

/// Every running job, on the log writer's connection (at start).
pub fn running_now(conn: &Connection) -> rusqlite::Result<Vec<JobRow>> {
    let mut query = conn.prepare(&format!(
        "SELECT {COLUMNS} FROM jobs WHERE state = 'running' ORDER BY id"
    ))?;
    let rows = query.query_map([], row)?;
    rows.collect()
}

/// Finishes a job at a log position.
pub fn finish(conn: &Connection, id: i64, last_log_id: i64) -> rusqlite::Result<()> {
    conn.execute(
        "UPDATE jobs SET state = 'finished', last_log_id = ?1, finished_ms = ?2 WHERE id = ?3",
        params![last_log_id, now_ms(), id],
    )?;
    Ok(())
}

/// Replaces a job's setup and where its coefficients came from (a recomputation).
pub fn set_setup(
    conn: &Connection,
    id: i64,
    setup: &str,
    calibration_id: Option<i64>,
    coefficient: Option<f64>,
) -> rusqlite::Result<()> {
    conn.execute(
        "UPDATE jobs SET setup = ?1, calibration_id = ?2, coefficient = ?3 WHERE id = ?4",
        params![setup, calibration_id, coefficient, id],
    )?;
    Ok(())
}

/// Archives a finished job (`archived`) or brings it back; answers whether a finished
/// job with that id exists.
pub async fn set_archived(pool: &SqlitePool, id: i64, archived: bool) -> sqlx::Result<bool> {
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

/// What a job is computed with, frozen when it is created (or recomputed), so that later
/// changes to the field or implement never change its record. The prescription is the
/// version the job's row names.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JobSetup {
    /// The field's grid.
    pub grid: GridSpec,
    /// Where it is on Earth.
    pub origin: Option<Origin>,
    /// The implement.
    pub implement: ImplementSpec,
    /// The coefficient `u` of each sensor (equation 4).
    pub coefficients: BTreeMap<String, f64>,
    /// The first pass's direction.
    pub start_direction: Direction,
    /// The field's reference marks when the job started (none for jobs from before).
    #[serde(default)]
    pub marks_m: Vec<f64>,
    /// The field's row length when given.
    #[serde(default)]
    pub row_length_m: Option<f64>,
    /// The calibration's residual error per metre of the primary sensor (0: unknown).
    #[serde(default)]
    pub residual_per_m: f64,
}

impl JobSetup {
    /// The checked grid.
    pub fn field_grid(&self) -> anyhow::Result<FieldGrid> {
        FieldGrid::new(self.grid).map_err(|e| anyhow::anyhow!("job grid: {e}"))
    }

    /// The checked configuration of the core's job, with its prescription.
    pub fn config(
        &self,
        prescription: &Arc<Prescription>,
        max_rate: f64,
    ) -> anyhow::Result<JobConfig> {
        let grid = self.field_grid()?;
        let implement =
            Implement::new(&self.implement).map_err(|e| anyhow::anyhow!("job implement: {e}"))?;
        if !prescription.fits(&grid) {
            anyhow::bail!("the job's prescription does not fit its grid");
        }
        let corrections = implement
            .sensors()
            .iter()
            .map(|s| {
                Correction::Coefficient(self.coefficients.get(&s.name).copied().unwrap_or(0.0))
            })
            .collect();
        Ok(JobConfig {
            grid,
            implement,
            prescription: prescription.clone(),
            corrections,
            start_direction: self.start_direction,
            max_rate,
            accuracy: wheelgrid_core::job::Accuracy {
                marks_m: self.marks_m.clone(),
                row_length_m: self.row_length_m,
                residual_per_m: self.residual_per_m,
                without_look_ahead: false,
            },
        })
    }
}

impl JobRow {
    /// The setup the job was created (or last recomputed) with.
    pub fn setup(&self) -> Result<JobSetup, Corrupt> {
        serde_json::from_str(&self.setup).map_err(|e| Corrupt::new("job", self.id, e))
    }
}
