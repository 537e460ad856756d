//! People who sign in, with their role.

use super::now_ms;
use crate::auth::Role;
use sqlx::{FromRow, SqlitePool};

/// A user row.
#[derive(Debug, Clone, FromRow)]
pub struct UserRow {
    /// Id.
    pub id: i64,
    /// Unique sign-in name.
    pub username: String,
    /// argon2id PHC string.
    pub password_hash: String,
    /// What they may do.
    pub role: Role,
    /// Set for a one-time password: the user must choose a new one first.
    pub must_change_password: bool,
    /// When it was made.
    pub created_ms: i64,
}

const COLUMNS: &str = "id, username, password_hash, role, must_change_password, created_ms";

/// How many users there are.
pub async fn count(pool: &SqlitePool) -> sqlx::Result<i64> {
    sqlx::query_scalar("SELECT COUNT(*) FROM users")
        .fetch_one(pool)
        .await
}

/// What keeps at least one administrator: the row is not an administrator, or another
/// is. Checked inside the statement that changes the row, so two administrators demoting
/// each other at once cannot both pass it (the writes are one at a time).
const ANOTHER_ADMIN_OR_NONE: &str =
    "(role <> 'admin' OR (SELECT COUNT(*) FROM users WHERE role = 'admin') > 1)";

/// Adds a user; `None` when the name is taken.
pub async fn insert(
    pool: &SqlitePool,
    username: &str,
    password_hash: &str,
    role: Role,
    must_change_password: bool,
) -> sqlx::Result<Option<UserRow>> {
    let result = sqlx::query_as::<_, UserRow>(&format!(
        "INSERT INTO users (username, password_hash, role, must_change_password, created_ms) \
         VALUES ($1, $2, $3, $4, $5) RETURNING {COLUMNS}"
    ))
    .bind(username)
    .bind(password_hash)
    .bind(role)
    .bind(must_change_password)
    .bind(now_ms())
    .fetch_one(pool)
    .await;
    match result {
        Ok(row) => Ok(Some(row)),
        Err(sqlx::Error::Database(e)) if e.is_unique_violation() => Ok(None),
        Err(e) => Err(e),
    }
}

/// One user by id.
pub async fn get(pool: &SqlitePool, id: i64) -> sqlx::Result<Option<UserRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM users WHERE id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
}

/// One user by name.
pub async fn by_username(pool: &SqlitePool, username: &str) -> sqlx::Result<Option<UserRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM users WHERE username = $1"))
        .bind(username)
        .fetch_optional(pool)
        .await
}

/// Every user, by name.
pub async fn list(pool: &SqlitePool) -> sqlx::Result<Vec<UserRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM users ORDER BY username"))
        .fetch_all(pool)
        .await
}

/// Changes a user's role, unless that would leave no administrator; answers whether it
/// changed (`false`: no such user, or the last administrator).
pub async fn set_role(pool: &SqlitePool, id: i64, role: Role) -> sqlx::Result<bool> {
    let done = sqlx::query(&format!(
        "UPDATE users SET role = $1 WHERE id = $2 AND ($1 = 'admin' OR {ANOTHER_ADMIN_OR_NONE})"
    ))
    .bind(role)
    .bind(id)
    .execute(pool)
    .await?;
    Ok(done.rows_affected() == 1)
}

/// Makes a user an administrator, by name (the command line's way back when none is
/// left); answers whether the user exists.
pub async fn promote(pool: &SqlitePool, username: &str) -> sqlx::Result<bool> {
    let done = sqlx::query("UPDATE users SET role = 'admin' WHERE username = $1")
        .bind(username)
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}

/// Sets a user's password hash and whether it must be changed at next sign-in.
pub async fn set_password(
    pool: &SqlitePool,
    id: i64,
    password_hash: &str,
    must_change: bool,
) -> sqlx::Result<bool> {
    let done =
        sqlx::query("UPDATE users SET password_hash = $1, must_change_password = $2 WHERE id = $3")
            .bind(password_hash)
            .bind(must_change)
            .bind(id)
            .execute(pool)
            .await?;
    Ok(done.rows_affected() == 1)
}

/// Removes a user with their tokens and sessions, unless they are the last
/// administrator; answers whether it removed them.
pub async fn delete(pool: &SqlitePool, id: i64) -> sqlx::Result<bool> {
    let done = sqlx::query(&format!(
        "DELETE FROM users WHERE id = $1 AND {ANOTHER_ADMIN_OR_NONE}"
    ))
    .bind(id)
    .execute(pool)
    .await?;
    Ok(done.rows_affected() == 1)
}
