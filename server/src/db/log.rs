//! The device log: every message of every device, the record jobs are computed from.

use super::now_ms;
use sqlx::{FromRow, SqlitePool};

/// A stored log entry.
#[derive(Debug, Clone, PartialEq, FromRow)]
pub struct LogEntry {
    /// Log position: the order everything is computed in.
    pub id: i64,
    /// The device.
    pub device_id: i64,
    /// The bridge's boot epoch (for office keys, the device's latest).
    pub boot: String,
    /// The bridge's seq; `None` for keys pressed from the office or a page.
    pub seq: Option<i64>,
    /// The bridge's clock.
    pub t_ms: i64,
    /// `sample`, `key` or `rejected`.
    pub kind: String,
    /// The counts object, the key's name, or the error.
    pub body: String,
    /// When the server stored it, ms since the epoch.
    pub received_ms: i64,
}

/// An entry to store.
#[derive(Debug, Clone, PartialEq)]
pub struct NewEntry {
    /// The device.
    pub device_id: i64,
    /// Boot epoch.
    pub boot: String,
    /// Seq, `None` for office keys.
    pub seq: Option<i64>,
    /// Bridge clock.
    pub t_ms: i64,
    /// `sample`, `key` or `rejected`.
    pub kind: &'static str,
    /// Body.
    pub body: String,
}

const COLUMNS: &str = "id, device_id, boot, seq, t_ms, kind, body, received_ms";

/// Rows in one INSERT statement: 7 parameters a row, well inside SQLite's limit, and few
/// enough statements that the per-statement cost of the driver stops mattering.
const ROWS_PER_STATEMENT: usize = 128;

/// Stores a batch in one transaction: one commit (one fsync) for all of it, in
/// multi-row INSERTs. Answers, per entry, the stored entry, or `None` for a seq this
/// device and boot already stored (or that appears twice in the batch).
pub async fn insert_batch(
    pool: &SqlitePool,
    entries: &[NewEntry],
) -> sqlx::Result<Vec<Option<LogEntry>>> {
    let mut tx = pool.begin().await?;
    let now = now_ms();
    let mut stored = Vec::with_capacity(entries.len());
    for chunk in entries.chunks(ROWS_PER_STATEMENT) {
        let values: Vec<String> = (0..chunk.len())
            .map(|r| {
                let b = r * 7;
                format!(
                    "(${}, ${}, ${}, ${}, ${}, ${}, ${})",
                    b + 1,
                    b + 2,
                    b + 3,
                    b + 4,
                    b + 5,
                    b + 6,
                    b + 7
                )
            })
            .collect();
        let sql = format!(
            "INSERT INTO device_log (device_id, boot, seq, t_ms, kind, body, received_ms) VALUES {} \
             ON CONFLICT (device_id, boot, seq) DO NOTHING RETURNING {COLUMNS}",
            values.join(", ")
        );
        let mut query = sqlx::query_as::<_, LogEntry>(&sql);
        for e in chunk {
            query = query
                .bind(e.device_id)
                .bind(&e.boot)
                .bind(e.seq)
                .bind(e.t_ms)
                .bind(e.kind)
                .bind(&e.body)
                .bind(now);
        }
        // RETURNING gives the inserted rows in no promised order: match them back by
        // id order, which follows the VALUES order, and by key.
        let mut rows = query.fetch_all(&mut *tx).await?;
        rows.sort_by_key(|r| r.id);
        let mut rows = rows.into_iter().peekable();
        for e in chunk {
            let matches = rows.peek().is_some_and(|r| {
                r.device_id == e.device_id && r.boot == e.boot && r.seq == e.seq && r.kind == e.kind
            });
            stored.push(if matches { rows.next() } else { None });
        }
    }
    tx.commit().await?;
    Ok(stored)
}

/// The highest seq stored for a device and boot, 0 if none.
pub async fn last_seq(pool: &SqlitePool, device_id: i64, boot: &str) -> sqlx::Result<i64> {
    let seq: Option<i64> =
        sqlx::query_scalar("SELECT MAX(seq) FROM device_log WHERE device_id = $1 AND boot = $2")
            .bind(device_id)
            .bind(boot)
            .fetch_one(pool)
            .await?;
    Ok(seq.unwrap_or(0))
}

/// Where a job or live run attached now should start: the device's latest sample, whose
/// counts become the reference, or just past the end of its log when it has none.
pub async fn attach_point(pool: &SqlitePool, device_id: i64) -> sqlx::Result<i64> {
    let last_sample: Option<i64> = sqlx::query_scalar(
        "SELECT MAX(id) FROM device_log WHERE device_id = $1 AND kind = 'sample'",
    )
    .bind(device_id)
    .fetch_one(pool)
    .await?;
    match last_sample {
        Some(id) => Ok(id),
        None => Ok(last_id(pool, device_id).await? + 1),
    }
}

/// The position of a device's latest entry, 0 if none.
pub async fn last_id(pool: &SqlitePool, device_id: i64) -> sqlx::Result<i64> {
    let id: Option<i64> = sqlx::query_scalar("SELECT MAX(id) FROM device_log WHERE device_id = $1")
        .bind(device_id)
        .fetch_one(pool)
        .await?;
    Ok(id.unwrap_or(0))
}

/// A device's latest bridge entry's boot and clock, for keys pressed from the office.
pub async fn latest_bridge_clock(
    pool: &SqlitePool,
    device_id: i64,
) -> sqlx::Result<Option<(String, i64)>> {
    sqlx::query_as(
        "SELECT boot, t_ms FROM device_log WHERE device_id = $1 AND seq IS NOT NULL ORDER BY id DESC LIMIT 1",
    )
    .bind(device_id)
    .fetch_optional(pool)
    .await
}

/// A device's entries from position `first` to `last` (both included; no end when
/// `None`), in order.
pub async fn range(
    pool: &SqlitePool,
    device_id: i64,
    first: i64,
    last: Option<i64>,
) -> sqlx::Result<Vec<LogEntry>> {
    sqlx::query_as(&format!(
        "SELECT {COLUMNS} FROM device_log WHERE device_id = $1 AND id >= $2 AND id <= $3 ORDER BY id"
    ))
    .bind(device_id)
    .bind(first)
    .bind(last.unwrap_or(i64::MAX))
    .fetch_all(pool)
    .await
}

/// How many entries a device has.
pub async fn count(pool: &SqlitePool, device_id: i64) -> sqlx::Result<i64> {
    sqlx::query_scalar("SELECT COUNT(*) FROM device_log WHERE device_id = $1")
        .bind(device_id)
        .fetch_one(pool)
        .await
}

/// Records a warning about a device.
pub async fn warn(
    pool: &SqlitePool,
    device_id: i64,
    code: &str,
    message: &str,
) -> sqlx::Result<()> {
    sqlx::query(
        "INSERT INTO device_warnings (device_id, code, message, at_ms) VALUES ($1, $2, $3, $4)",
    )
    .bind(device_id)
    .bind(code)
    .bind(message)
    .bind(now_ms())
    .execute(pool)
    .await?;
    Ok(())
}

/// A device warning.
#[derive(Debug, Clone, FromRow, serde::Serialize)]
pub struct DeviceWarning {
    /// `seq_gap`.
    pub code: String,
    /// What happened.
    pub message: String,
    /// When, ms since the epoch.
    pub at_ms: i64,
}

/// A device's latest warnings, newest first.
pub async fn warnings(
    pool: &SqlitePool,
    device_id: i64,
    limit: i64,
) -> sqlx::Result<Vec<DeviceWarning>> {
    sqlx::query_as("SELECT code, message, at_ms FROM device_warnings WHERE device_id = $1 ORDER BY id DESC LIMIT $2")
        .bind(device_id)
        .bind(limit)
        .fetch_all(pool)
        .await
}
