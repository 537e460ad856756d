//! Bridges and their device tokens.

use super::now_ms;
use sqlx::{FromRow, SqlitePool};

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
pub async fn insert(pool: &SqlitePool, name: &str, token_hash: &str) -> sqlx::Result<DeviceRow> {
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
pub async fn rename(pool: &SqlitePool, id: i64, name: &str) -> sqlx::Result<bool> {
    let done = sqlx::query("UPDATE devices SET name = $1 WHERE id = $2")
        .bind(name)
        .bind(id)
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}

/// Every device, revoked ones included, by id.
pub async fn list(pool: &SqlitePool) -> sqlx::Result<Vec<DeviceRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM devices ORDER BY id"))
        .fetch_all(pool)
        .await
}

/// One device.
pub async fn get(pool: &SqlitePool, id: i64) -> sqlx::Result<Option<DeviceRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM devices WHERE id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
}

/// The device of a token, live or revoked.
pub async fn by_token(pool: &SqlitePool, token_hash: &str) -> sqlx::Result<Option<DeviceRow>> {
    sqlx::query_as(&format!(
        "SELECT {COLUMNS} FROM devices WHERE token_hash = $1"
    ))
    .bind(token_hash)
    .fetch_optional(pool)
    .await
}

/// Revokes a device's token (the log writer's connection, so that nothing it sends is
/// stored after). Answers whether it was not revoked before.
pub fn revoke(conn: &rusqlite::Connection, id: i64) -> rusqlite::Result<bool> {
    let done = conn.execute(
        "UPDATE devices SET revoked_ms = ?1 WHERE id = ?2 AND revoked_ms IS NULL",
        rusqlite::params![now_ms(), id],
    )?;
    Ok(done == 1)
}

/// Whether a device exists (the log writer's connection).
pub fn exists(conn: &rusqlite::Connection, id: i64) -> rusqlite::Result<bool> {
    conn.query_row(
        "SELECT EXISTS (SELECT 1 FROM devices WHERE id = ?1)",
        rusqlite::params![id],
        |r| r.get(0),
    )
}

/// Whether a device's token is revoked (the log writer's connection).
pub fn is_revoked(conn: &rusqlite::Connection, id: i64) -> rusqlite::Result<bool> {
    use rusqlite::OptionalExtension;
    let revoked: Option<Option<i64>> = conn
        .query_row(
            "SELECT revoked_ms FROM devices WHERE id = ?1",
            rusqlite::params![id],
            |r| r.get(0),
        )
        .optional()?;
    Ok(!matches!(revoked, Some(None)))
}
