//! Settings an administrator edits on the pages, by name.

use super::{Pool, now_ms};

/// The farm's name, printed at the top of the application record.
pub const FARM_NAME: &str = "farm_name";

/// A setting's value, if it was ever set.
pub async fn get(pool: &Pool, name: &str) -> sqlx::Result<Option<String>> {
    sqlx::query_scalar("SELECT value FROM settings WHERE name = $1")
        .bind(name)
        .fetch_optional(pool)
        .await
}

/// Sets a setting (adding it, or replacing its value).
pub async fn set(pool: &Pool, name: &str, value: &str) -> sqlx::Result<()> {
    sqlx::query(
        "INSERT INTO settings (name, value, updated_ms) VALUES ($1, $2, $3) \
         ON CONFLICT (name) DO UPDATE SET value = excluded.value, updated_ms = excluded.updated_ms",
    )
    .bind(name)
    .bind(value)
    .bind(now_ms())
    .execute(pool)
    .await?;
    Ok(())
}
