//! Browser sessions behind the `wheelgrid_session` cookie.

use super::Pool;
use super::now_ms;
use super::users::{JOINED_COLUMNS, UserRow};
use sqlx::FromRow;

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
    /// When it ends unless used again.
    pub idle_until_ms: i64,
    /// The user.
    #[sqlx(flatten)]
    pub user: UserRow,
}

/// Starts a session that ends after `lifetime_ms`, or `idle_ms` after its last use.
pub async fn insert(
    pool: &Pool,
    user_id: i64,
    token_hash: &str,
    csrf_token: &str,
    lifetime_ms: i64,
    idle_ms: i64,
) -> sqlx::Result<i64> {
    let now = now_ms();
    sqlx::query_scalar(
        "INSERT INTO sessions (user_id, token_hash, csrf_token, created_ms, expires_ms, idle_until_ms) \
         VALUES ($1, $2, $3, $4, $5, $6) RETURNING id",
    )
    .bind(user_id)
    .bind(token_hash)
    .bind(csrf_token)
    .bind(now)
    .bind(now + lifetime_ms)
    .bind(now + idle_ms.min(lifetime_ms))
    .fetch_one(pool)
    .await
}

/// Keeps a session in use until `until` (never past its end, never sooner than it was).
pub async fn keep_until(pool: &Pool, id: i64, until: i64) -> sqlx::Result<()> {
    sqlx::query(
        "UPDATE sessions SET idle_until_ms = CASE WHEN $1 < expires_ms THEN $1 ELSE expires_ms END \
         WHERE id = $2 AND idle_until_ms < $1",
    )
    .bind(until)
    .bind(id)
    .execute(pool)
    .await?;
    Ok(())
}

/// The live session of a cookie.
pub async fn find(pool: &Pool, token_hash: &str) -> sqlx::Result<Option<SessionRow>> {
    sqlx::query_as(&format!(
        "SELECT s.id AS session_id, s.csrf_token, s.expires_ms, s.idle_until_ms, {JOINED_COLUMNS} \
         FROM sessions s JOIN users u ON u.id = s.user_id \
         WHERE s.token_hash = $1 AND s.expires_ms > $2 AND s.idle_until_ms > $2"
    ))
    .bind(token_hash)
    .bind(now_ms())
    .fetch_optional(pool)
    .await
}

/// Ends one session.
pub async fn delete(pool: &Pool, id: i64) -> sqlx::Result<()> {
    sqlx::query("DELETE FROM sessions WHERE id = $1")
        .bind(id)
        .execute(pool)
        .await?;
    Ok(())
}

/// Ends every session of a user but `keep` (after a password change elsewhere).
pub async fn delete_others(pool: &Pool, user_id: i64, keep: Option<i64>) -> sqlx::Result<()> {
    sqlx::query("DELETE FROM sessions WHERE user_id = $1 AND id != $2")
        .bind(user_id)
        .bind(keep.unwrap_or(-1))
        .execute(pool)
        .await?;
    Ok(())
}

/// Forgets sessions that have ended.
pub async fn delete_expired(pool: &Pool) -> sqlx::Result<u64> {
    let done = sqlx::query("DELETE FROM sessions WHERE expires_ms <= $1 OR idle_until_ms <= $1")
        .bind(now_ms())
        .execute(pool)
        .await?;
    Ok(done.rows_affected())
}
