//! People who sign in, with their role.

use super::Pool;
use super::now_ms;
use serde::Serialize;
use sqlx::FromRow;
use wheelgrid_core::units::Units;

/// What a user may do, stored by its name in `users.role`. Ordered: each role may do everything the ones below it may.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Reads everything, changes nothing.
    Viewer,
    /// Also works fields, implements, prescriptions, calibrations and jobs.
    Operator,
    /// Also manages users and devices.
    Admin,
}

impl Role {
    /// The name stored and shown.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Viewer => "viewer",
            Role::Operator => "operator",
            Role::Admin => "admin",
        }
    }

    /// The role of a stored name.
    pub fn from_name(name: &str) -> Option<Role> {
        [Role::Viewer, Role::Operator, Role::Admin]
            .into_iter()
            .find(|r| r.as_str() == name)
    }
}

/// How a stored role is read (`#[sqlx(try_from = "String")]`).
impl TryFrom<String> for Role {
    type Error = String;

    fn try_from(name: String) -> Result<Role, String> {
        Role::from_name(&name).ok_or_else(|| format!("unknown role '{name}'"))
    }
}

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
    #[sqlx(try_from = "String")]
    pub role: Role,
    /// Set for a one-time password: the user must choose a new one first.
    #[sqlx(try_from = "super::Flag")]
    pub must_change_password: bool,
    /// When the one-time password stops working, ms since the epoch.
    pub one_time_until_ms: Option<i64>,
    /// When it was made.
    pub created_ms: i64,
    /// The units they read the pages' figures in.
    #[sqlx(try_from = "String")]
    pub units: Units,
}

impl UserRow {
    /// Whether the password is a one-time one whose time is up.
    pub fn one_time_expired(&self, now_ms: i64) -> bool {
        self.must_change_password && self.one_time_until_ms.is_some_and(|until| until <= now_ms)
    }
}

const COLUMNS: &str = "id, username, password_hash, role, must_change_password, \
     one_time_until_ms, created_ms, units";

/// The user's columns as `u.` of a join (sessions, tokens).
pub(super) const JOINED_COLUMNS: &str = "u.id, u.username, u.password_hash, u.role, \
     u.must_change_password, u.one_time_until_ms, u.created_ms, u.units";

/// How many users there are.
pub async fn count(pool: &Pool) -> sqlx::Result<i64> {
    sqlx::query_scalar("SELECT COUNT(*) FROM users")
        .fetch_one(pool)
        .await
}

/// What keeps at least one administrator: the row is not an administrator, or another
/// is. Checked inside the statement that changes the row, so two administrators demoting
/// each other at once cannot both pass it (the writes are one at a time).
const ANOTHER_ADMIN_OR_NONE: &str =
    "(role <> 'admin' OR (SELECT COUNT(*) FROM users WHERE role = 'admin') > 1)";

/// Adds a user; `None` when the name is taken. `one_time_until_ms` makes the password a
/// one-time one, working until then.
pub async fn insert(
    pool: &Pool,
    username: &str,
    password_hash: &str,
    role: Role,
    one_time_until_ms: Option<i64>,
) -> sqlx::Result<Option<UserRow>> {
    let result = sqlx::query_as::<_, UserRow>(&format!(
        "INSERT INTO users (username, password_hash, role, must_change_password, \
                            one_time_until_ms, created_ms) \
         VALUES ($1, $2, $3, $4, $5, $6) RETURNING {COLUMNS}"
    ))
    .bind(username)
    .bind(password_hash)
    .bind(role.as_str())
    .bind(i64::from(one_time_until_ms.is_some()))
    .bind(one_time_until_ms)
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
pub async fn get(pool: &Pool, id: i64) -> sqlx::Result<Option<UserRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM users WHERE id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
}

/// One user by name.
pub async fn by_username(pool: &Pool, username: &str) -> sqlx::Result<Option<UserRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM users WHERE username = $1"))
        .bind(username)
        .fetch_optional(pool)
        .await
}

/// Every user, by name.
pub async fn list(pool: &Pool) -> sqlx::Result<Vec<UserRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM users ORDER BY username"))
        .fetch_all(pool)
        .await
}

/// Changes a user's role, unless that would leave no administrator; answers whether it
/// changed (`false`: no such user, or the last administrator).
pub async fn set_role(pool: &Pool, id: i64, role: Role) -> sqlx::Result<bool> {
    let mut tx = lock_administrators(pool).await?;
    let done = sqlx::query(&format!(
        "UPDATE users SET role = $1 WHERE id = $2 AND ($1 = 'admin' OR {ANOTHER_ADMIN_OR_NONE})"
    ))
    .bind(role.as_str())
    .bind(id)
    .execute(&mut *tx)
    .await?;
    tx.commit().await?;
    Ok(done.rows_affected() == 1)
}

/// A transaction holding the administrators' rows, so that two demotions or deletions at
/// once cannot each count the other as the administrator left: on PostgreSQL the second
/// waits for the first and then sees it (each statement reads anew); on SQLite, whose one
/// writer already runs them one after the other, it changes nothing.
async fn lock_administrators(pool: &Pool) -> sqlx::Result<sqlx::Transaction<'static, sqlx::Any>> {
    let mut tx = pool.begin().await?;
    sqlx::query("UPDATE users SET role = role WHERE role = 'admin'")
        .execute(&mut *tx)
        .await?;
    Ok(tx)
}

/// Sets the units a user reads the pages in; answers whether the user exists.
pub async fn set_units(pool: &Pool, id: i64, units: Units) -> sqlx::Result<bool> {
    let done = sqlx::query("UPDATE users SET units = $1 WHERE id = $2")
        .bind(units.as_str())
        .bind(id)
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}

/// Makes a user an administrator, by name (the command line's way back when none is
/// left); answers whether the user exists.
pub async fn promote(pool: &Pool, username: &str) -> sqlx::Result<bool> {
    let done = sqlx::query("UPDATE users SET role = 'admin' WHERE username = $1")
        .bind(username)
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}

/// Sets a user's password hash; with `one_time_until_ms` a one-time password, which must
/// be changed at next sign-in and works until then.
pub async fn set_password(
    pool: &Pool,
    id: i64,
    password_hash: &str,
    one_time_until_ms: Option<i64>,
) -> sqlx::Result<bool> {
    let done = sqlx::query(
        "UPDATE users SET password_hash = $1, must_change_password = $2, one_time_until_ms = $3 \
         WHERE id = $4",
    )
    .bind(password_hash)
    .bind(i64::from(one_time_until_ms.is_some()))
    .bind(one_time_until_ms)
    .bind(id)
    .execute(pool)
    .await?;
    Ok(done.rows_affected() == 1)
}

/// Removes a user with their tokens and sessions, unless they are the last
/// administrator; answers whether it removed them.
pub async fn delete(pool: &Pool, id: i64) -> sqlx::Result<bool> {
    let mut tx = lock_administrators(pool).await?;
    let done = sqlx::query(&format!(
        "DELETE FROM users WHERE id = $1 AND {ANOTHER_ADMIN_OR_NONE}"
    ))
    .bind(id)
    .execute(&mut *tx)
    .await?;
    tx.commit().await?;
    Ok(done.rows_affected() == 1)
}
