//! Bridges and their device tokens.

use super::Pool;
use super::log::{LogDb, LogResult};
use super::now_ms;
use sqlx::FromRow;

/// A device row, without its token.
#[derive(Debug, Clone, FromRow)]
pub struct DeviceRow {
    /// Id.
    pub id: i64,
    /// What the farm calls it.
    pub name: String,
    /// When it was registered.
    pub created_ms: i64,
    /// When its token was revoked, if it was.
    pub revoked_ms: Option<i64>,
}

const COLUMNS: &str = "id, name, created_ms, revoked_ms";

/// Registers a device with its token's hash.
pub async fn insert(pool: &Pool, name: &str, token_hash: &str) -> sqlx::Result<DeviceRow> {
    sqlx::query_as(&format!(
        "INSERT INTO devices (name, token_hash, created_ms) VALUES ($1, $2, $3) RETURNING {COLUMNS}"
    ))
    .bind(name)
    .bind(token_hash)
    .bind(now_ms())
    .fetch_one(pool)
    .await
}

/// Renames a device; answers whether it exists.
pub async fn rename(pool: &Pool, id: i64, name: &str) -> sqlx::Result<bool> {
    let done = sqlx::query("UPDATE devices SET name = $1 WHERE id = $2")
        .bind(name)
        .bind(id)
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}

/// Every device, revoked ones included, by id.
pub async fn list(pool: &Pool) -> sqlx::Result<Vec<DeviceRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM devices ORDER BY id"))
        .fetch_all(pool)
        .await
}

/// One device.
pub async fn get(pool: &Pool, id: i64) -> sqlx::Result<Option<DeviceRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM devices WHERE id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
}

/// The device of a token, live or revoked.
pub async fn by_token(pool: &Pool, token_hash: &str) -> sqlx::Result<Option<DeviceRow>> {
    sqlx::query_as(&format!(
        "SELECT {COLUMNS} FROM devices WHERE token_hash = $1"
    ))
    .bind(token_hash)
    .fetch_optional(pool)
    .await
}

/// Revokes a device's token (the log writer's connection, so that nothing it sends is
/// stored after). Answers whether it was not revoked before.
pub fn revoke(db: &LogDb, id: i64) -> LogResult<bool> {
    let done = db.execute(
        "UPDATE devices SET revoked_ms = $1 WHERE id = $2 AND revoked_ms IS NULL",
        &[now_ms().into(), id.into()],
    )?;
    Ok(done == 1)
}

/// Whether a device exists (the log writer's connection).
pub fn exists(db: &LogDb, id: i64) -> LogResult<bool> {
    Ok(db
        .row("SELECT id FROM devices WHERE id = $1", &[id.into()])?
        .is_some())
}

/// Whether a device's token is revoked, or the device unknown (the log writer's
/// connection).
pub fn is_revoked(db: &LogDb, id: i64) -> LogResult<bool> {
    let revoked = db.row("SELECT revoked_ms FROM devices WHERE id = $1", &[id.into()])?;
    match revoked {
        Some(r) => Ok(r.opt_int(0)?.is_some()),
        None => Ok(true),
    }
}

/// A device's latest sample, with the boot it came in: slot `i` (`c0` to `c7`) holds the
/// count of the boot's `sensors[i]`.
#[derive(Debug, Clone, FromRow)]
pub struct LatestSample {
    /// The boot's name (counts start again with a new one).
    pub boot: String,
    /// The boot's sensors, a JSON array of names.
    pub sensors: String,
    /// The bridge's clock.
    pub t_ms: i64,
    /// When the server received it, ms since the epoch.
    pub received_ms: i64,
    /// Slot 0.
    pub c0: Option<i64>,
    /// Slot 1.
    pub c1: Option<i64>,
    /// Slot 2.
    pub c2: Option<i64>,
    /// Slot 3.
    pub c3: Option<i64>,
    /// Slot 4.
    pub c4: Option<i64>,
    /// Slot 5.
    pub c5: Option<i64>,
    /// Slot 6.
    pub c6: Option<i64>,
    /// Slot 7.
    pub c7: Option<i64>,
}

impl LatestSample {
    /// The counts, slot by slot.
    pub fn slots(&self) -> [Option<i64>; 8] {
        [
            self.c0, self.c1, self.c2, self.c3, self.c4, self.c5, self.c6, self.c7,
        ]
    }
}

/// A device's latest stored sample (a read beside the log writer, which it never waits
/// for: what the writer has committed).
pub async fn latest_sample(pool: &Pool, device_id: i64) -> sqlx::Result<Option<LatestSample>> {
    sqlx::query_as(
        "SELECT b.name AS boot, b.sensors, l.t_ms, l.received_ms, \
         l.c0, l.c1, l.c2, l.c3, l.c4, l.c5, l.c6, l.c7 \
         FROM device_log l JOIN device_boots b ON b.id = l.boot_id \
         WHERE l.device_id = $1 AND l.kind = 1 ORDER BY l.id DESC LIMIT 1",
    )
    .bind(device_id)
    .fetch_optional(pool)
    .await
}
