//! Calibration and validation setups and their runs past the poles.

use super::Pool;
use super::log::{LogDb, LogResult};
use super::{Corrupt, now_ms};
use sqlx::FromRow;
use wheelgrid_core::calibration::{Calibration, CalibrationKind, CalibrationSpec, Run};

/// The live recording of a calibration run, if one is under way.
pub async fn live_of(pool: &Pool, calibration_id: i64) -> sqlx::Result<Option<LiveRow>> {
    sqlx::query_as(
        "SELECT calibration_id, device_id, first_log_id, started_ms FROM calibration_live WHERE calibration_id = $1",
    )
    .bind(calibration_id)
    .fetch_optional(pool)
    .await
}

/// A calibration row; `sensors` and `coefficients` are JSON.
#[derive(Debug, Clone, FromRow)]
pub struct CalibrationRow {
    /// Id.
    pub id: i64,
    /// What the operator called it.
    pub name: String,
    /// The implement whose sensors were driven.
    pub implement_id: i64,
    /// `b`.
    pub pole_spacing_m: f64,
    /// `calibration` or `validation`.
    pub kind: String,
    /// JSON array of sensor names.
    pub sensors: String,
    /// JSON object of given coefficients (empty for a calibration).
    pub coefficients: String,
    /// How many runs it has.
    pub runs: i64,
    /// When it was made.
    pub created_ms: i64,
}

/// The name `calibrations.kind` stores a kind by.
pub fn kind_name(kind: CalibrationKind) -> &'static str {
    match kind {
        CalibrationKind::Calibration => "calibration",
        CalibrationKind::Validation => "validation",
    }
}

/// The kind a stored name names.
pub fn kind_of(name: &str) -> Option<CalibrationKind> {
    [CalibrationKind::Calibration, CalibrationKind::Validation]
        .into_iter()
        .find(|k| kind_name(*k) == name)
}

/// A calibration as written.
#[derive(Debug, Clone)]
pub struct NewCalibration {
    /// Name.
    pub name: String,
    /// Implement.
    pub implement_id: i64,
    /// `b`.
    pub pole_spacing_m: f64,
    /// Kind.
    pub kind: CalibrationKind,
    /// JSON array.
    pub sensors: String,
    /// JSON object.
    pub coefficients: String,
}

/// A run row; `readings` is the JSON of the API's run shape.
#[derive(Debug, Clone, FromRow)]
pub struct RunRow {
    /// Id.
    pub id: i64,
    /// JSON `{"readings":[...]}`.
    pub readings: String,
    /// `typed` or `live`.
    pub source: String,
    /// When it was added.
    pub created_ms: i64,
}

const SELECT: &str = "SELECT c.id, c.name, c.implement_id, c.pole_spacing_m, c.kind, c.sensors, c.coefficients, \
     (SELECT COUNT(*) FROM calibration_runs r WHERE r.calibration_id = c.id) AS runs, c.created_ms \
     FROM calibrations c";

/// Adds a setup; answers its id.
pub async fn insert(pool: &Pool, c: &NewCalibration) -> sqlx::Result<i64> {
    sqlx::query_scalar(
        "INSERT INTO calibrations (name, implement_id, pole_spacing_m, kind, sensors, coefficients, created_ms) \
         VALUES ($1, $2, $3, $4, $5, $6, $7) RETURNING id",
    )
    .bind(&c.name)
    .bind(c.implement_id)
    .bind(c.pole_spacing_m)
    .bind(kind_name(c.kind))
    .bind(&c.sensors)
    .bind(&c.coefficients)
    .bind(now_ms())
    .fetch_one(pool)
    .await
}

/// Every setup, newest first.
pub async fn list(pool: &Pool) -> sqlx::Result<Vec<CalibrationRow>> {
    sqlx::query_as(&format!("{SELECT} ORDER BY c.id DESC"))
        .fetch_all(pool)
        .await
}

/// One setup.
pub async fn get(pool: &Pool, id: i64) -> sqlx::Result<Option<CalibrationRow>> {
    sqlx::query_as(&format!("{SELECT} WHERE c.id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
}

/// Renames a setup; answers whether it exists.
pub async fn rename(pool: &Pool, id: i64, name: &str) -> sqlx::Result<bool> {
    let done = sqlx::query("UPDATE calibrations SET name = $1 WHERE id = $2")
        .bind(name)
        .bind(id)
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}

/// Removes a setup and its runs; answers whether it existed.
pub async fn delete(pool: &Pool, id: i64) -> sqlx::Result<bool> {
    let done = sqlx::query("DELETE FROM calibrations WHERE id = $1")
        .bind(id)
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}

/// Removes one run of a setup; answers whether it was there.
pub async fn delete_run(pool: &Pool, calibration_id: i64, run_id: i64) -> sqlx::Result<bool> {
    let done = sqlx::query("DELETE FROM calibration_runs WHERE calibration_id = $1 AND id = $2")
        .bind(calibration_id)
        .bind(run_id)
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}

/// Adds a run; answers its id.
pub async fn insert_run(
    pool: &Pool,
    calibration_id: i64,
    readings: &str,
    source: &str,
) -> sqlx::Result<i64> {
    sqlx::query_scalar(
        "INSERT INTO calibration_runs (calibration_id, readings, source, created_ms) VALUES ($1, $2, $3, $4) \
         RETURNING id",
    )
    .bind(calibration_id)
    .bind(readings)
    .bind(source)
    .bind(now_ms())
    .fetch_one(pool)
    .await
}

/// A setup's runs, in the order they were added.
pub async fn runs(pool: &Pool, calibration_id: i64) -> sqlx::Result<Vec<RunRow>> {
    sqlx::query_as(
        "SELECT id, readings, source, created_ms FROM calibration_runs WHERE calibration_id = $1 ORDER BY id",
    )
    .bind(calibration_id)
    .fetch_all(pool)
    .await
}

/// A live recording: which device, from which log entry.
#[derive(Debug, Clone, FromRow)]
pub struct LiveRow {
    /// The calibration.
    pub calibration_id: i64,
    /// The device.
    pub device_id: i64,
    /// The first log entry of the run.
    pub first_log_id: i64,
    /// When it started, ms since the epoch.
    pub started_ms: i64,
}

/// Starts recording a run live (the log writer's connection).
pub fn start_live(
    db: &LogDb,
    calibration_id: i64,
    device_id: i64,
    first_log_id: i64,
) -> LogResult<()> {
    db.execute(
        "INSERT INTO calibration_live (calibration_id, device_id, first_log_id, started_ms) VALUES ($1, $2, $3, $4)",
        &[
            calibration_id.into(),
            device_id.into(),
            first_log_id.into(),
            now_ms().into(),
        ],
    )?;
    Ok(())
}

/// Every live recording (a log connection, at start).
pub fn live_now(db: &LogDb, device_id: Option<i64>) -> LogResult<Vec<LiveRow>> {
    const COLUMNS: &str =
        "SELECT calibration_id, device_id, first_log_id, started_ms FROM calibration_live";
    let rows = match device_id {
        None => db.rows(&format!("{COLUMNS} ORDER BY calibration_id"), &[])?,
        Some(device_id) => db.rows(
            &format!("{COLUMNS} WHERE device_id = $1 ORDER BY calibration_id"),
            &[device_id.into()],
        )?,
    };
    rows.iter()
        .map(|r| {
            Ok(LiveRow {
                calibration_id: r.int(0)?,
                device_id: r.int(1)?,
                first_log_id: r.int(2)?,
                started_ms: r.int(3)?,
            })
        })
        .collect()
}

/// Ends a live recording, storing its run (when it reached a pole) in the same
/// transaction.
pub fn finish_live(db: &mut LogDb, calibration_id: i64, readings: Option<&str>) -> LogResult<()> {
    let mut statements = Vec::new();
    if let Some(readings) = readings {
        statements.push((
            "INSERT INTO calibration_runs (calibration_id, readings, source, created_ms) VALUES ($1, $2, 'live', $3)",
            vec![calibration_id.into(), readings.into(), now_ms().into()],
        ));
    }
    statements.push((
        "DELETE FROM calibration_live WHERE calibration_id = $1",
        vec![calibration_id.into()],
    ));
    db.in_transaction(&statements)
}

impl CalibrationRow {
    /// The checked setup.
    pub fn setup(&self) -> Result<Calibration, Corrupt> {
        let corrupt = |what: &str, e: &dyn std::fmt::Display| {
            Corrupt::new("calibration", self.id, format!("{what}: {e}"))
        };
        let kind = kind_of(&self.kind)
            .ok_or_else(|| corrupt("kind", &format!("unknown kind '{}'", self.kind)))?;
        let spec = CalibrationSpec {
            kind,
            pole_spacing_m: self.pole_spacing_m,
            sensors: serde_json::from_str(&self.sensors).map_err(|e| corrupt("sensors", &e))?,
            coefficients: serde_json::from_str(&self.coefficients)
                .map_err(|e| corrupt("coefficients", &e))?,
        };
        Calibration::new(spec).map_err(|e| corrupt("setup", &e))
    }
}

impl RunRow {
    /// The run, of the setup `calibration_id`.
    pub fn run(&self, calibration_id: i64) -> Result<Run, Corrupt> {
        serde_json::from_str(&self.readings).map_err(|e| {
            Corrupt::new(
                "calibration",
                calibration_id,
                format!("run {}: {e}", self.id),
            )
        })
    }
}
