//! Browser sessions behind the `wheelgrid_session` cookie.

use super::now_ms;
use super::users::UserRow;
use sqlx::{FromRow, SqlitePool};

/// A live session and its user.
#[derive(Debug, Clone, FromRow)]
pub struct SessionRow {
    /// Id.
    #[sqlx(rename = "session_id")]
    pub id: i64,
    /// The token every state-changing request of the session must carry.
    pub csrf_token: String,
    /// When it ends.
    pub expires_ms: i64,
    /// The user.
    #[sqlx(flatten)]
    pub user: UserRow,
}

/// Starts a session.
pub async fn insert(
    pool: &SqlitePool,
    user_id: i64,
    token_hash: &str,
    csrf_token: &str,
    lifetime_ms: i64,
) -> sqlx::Result<i64> {
    let now = now_ms();
    sqlx::query_scalar(
        "INSERT INTO sessions (user_id, token_hash, csrf_token, created_ms, expires_ms) \
         VALUES ($1, $2, $3, $4, $5) RETURNING id",
    )
    .bind(user_id)
    .bind(token_hash)
    .bind(csrf_token)
    .bind(now)
    .bind(now + lifetime_ms)
    .fetch_one(pool)
    .await
}

/// The live session of a cookie.
pub async fn find(pool: &SqlitePool, token_hash: &str) -> sqlx::Result<Option<SessionRow>> {
    sqlx::query_as(
        "SELECT s.id AS session_id, s.csrf_token, s.expires_ms, \
                u.id, u.username, u.password_hash, u.role, u.must_change_password, u.created_ms \
         FROM sessions s JOIN users u ON u.id = s.user_id \
         WHERE s.token_hash = $1 AND s.expires_ms > $2",
    )
    .bind(token_hash)
    .bind(now_ms())
    .fetch_optional(pool)
    .await
}

/// Ends one session.
pub async fn delete(pool: &SqlitePool, id: i64) -> sqlx::Result<()> {
    sqlx::query("DELETE FROM sessions WHERE id = $1")
        .bind(id)
        .execute(pool)
        .await?;
    Ok(())
}

/// Ends every session of a user but `keep` (after a password change elsewhere).
pub async fn delete_others(pool: &SqlitePool, user_id: i64, keep: Option<i64>) -> sqlx::Result<()> {
    sqlx::query("DELETE FROM sessions WHERE user_id = $1 AND id != $2")
        .bind(user_id)
        .bind(keep.unwrap_or(-1))
        .execute(pool)
        .await?;
    Ok(())
}

/// Forgets sessions that have ended.
pub async fn delete_expired(pool: &SqlitePool) -> sqlx::Result<u64> {
    let done = sqlx::query("DELETE FROM sessions WHERE expires_ms <= $1")
        .bind(now_ms())
        .execute(pool)
        .await?;
    Ok(done.rows_affected())
}
