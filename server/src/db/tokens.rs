//! API tokens: a user's credentials for scripts and agronomy software.

use super::Pool;
use super::now_ms;
use super::users::{JOINED_COLUMNS, UserRow};
use sqlx::FromRow;

/// A token row, without its secret.
#[derive(Debug, Clone, FromRow)]
pub struct TokenRow {
    /// Id.
    pub id: i64,
    /// The user it acts for.
    pub user_id: i64,
    /// What the user called it.
    pub name: String,
    /// When it was made.
    pub created_ms: i64,
    /// When it was revoked, if it was.
    pub revoked_ms: Option<i64>,
}

/// Stores a new token's hash.
pub async fn insert(
    pool: &Pool,
    user_id: i64,
    name: &str,
    token_hash: &str,
) -> sqlx::Result<TokenRow> {
    sqlx::query_as(
        "INSERT INTO api_tokens (user_id, name, token_hash, created_ms) VALUES ($1, $2, $3, $4) \
         RETURNING id, user_id, name, created_ms, revoked_ms",
    )
    .bind(user_id)
    .bind(name)
    .bind(token_hash)
    .bind(now_ms())
    .fetch_one(pool)
    .await
}

/// The user of a live token.
pub async fn user_for(pool: &Pool, token_hash: &str) -> sqlx::Result<Option<UserRow>> {
    sqlx::query_as(&format!(
        "SELECT {JOINED_COLUMNS} FROM api_tokens t JOIN users u ON u.id = t.user_id \
         WHERE t.token_hash = $1 AND t.revoked_ms IS NULL"
    ))
    .bind(token_hash)
    .fetch_optional(pool)
    .await
}

/// A user's tokens, newest first.
pub async fn list_for_user(pool: &Pool, user_id: i64) -> sqlx::Result<Vec<TokenRow>> {
    sqlx::query_as(
        "SELECT id, user_id, name, created_ms, revoked_ms FROM api_tokens WHERE user_id = $1 ORDER BY id DESC",
    )
    .bind(user_id)
    .fetch_all(pool)
    .await
}

/// One token.
pub async fn get(pool: &Pool, id: i64) -> sqlx::Result<Option<TokenRow>> {
    sqlx::query_as("SELECT id, user_id, name, created_ms, revoked_ms FROM api_tokens WHERE id = $1")
        .bind(id)
        .fetch_optional(pool)
        .await
}

/// Revokes a token; answers whether it was live.
pub async fn revoke(pool: &Pool, id: i64) -> sqlx::Result<bool> {
    let done =
        sqlx::query("UPDATE api_tokens SET revoked_ms = $1 WHERE id = $2 AND revoked_ms IS NULL")
            .bind(now_ms())
            .bind(id)
            .execute(pool)
            .await?;
    Ok(done.rows_affected() == 1)
}

/// Revokes every live token of a user (a new password ends what the old one made);
/// answers how many.
pub async fn revoke_all_for(pool: &Pool, user_id: i64) -> sqlx::Result<u64> {
    let done = sqlx::query(
        "UPDATE api_tokens SET revoked_ms = $1 WHERE user_id = $2 AND revoked_ms IS NULL",
    )
    .bind(now_ms())
    .bind(user_id)
    .execute(pool)
    .await?;
    Ok(done.rows_affected())
}
