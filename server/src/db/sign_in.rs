//! What the servers on one database share for signing in: their signing key, the wrong
//! passwords counted per address, account and device cookie, and the sign-in forms
//! already posted (docs/security.md, V6 and V3/V4/V10).

use super::Pool;
use sqlx::FromRow;

/// The secret named `name`, made from `fresh` by whichever server asks first: two servers
/// starting together both insert, one wins, and both read the winner's.
pub async fn key(pool: &Pool, name: &str, fresh: &str, now_ms: i64) -> sqlx::Result<String> {
    sqlx::query(
        "INSERT INTO server_keys (name, secret, created_ms) VALUES ($1, $2, $3) \
         ON CONFLICT (name) DO NOTHING",
    )
    .bind(name)
    .bind(fresh)
    .bind(now_ms)
    .execute(pool)
    .await?;
    sqlx::query_scalar("SELECT secret FROM server_keys WHERE name = $1")
        .bind(name)
        .fetch_one(pool)
        .await
}

/// What one subject (an address, an account, a device cookie) has done.
#[derive(Debug, Clone, FromRow)]
pub struct Strikes {
    /// Which.
    pub subject: String,
    /// Wrong passwords counted.
    pub failures: i64,
    /// No try before this, ms since the epoch.
    pub until_ms: i64,
}

/// The counts of `subjects` that still make a try wait at `now_ms`.
pub async fn waiting(pool: &Pool, subjects: &[String], now_ms: i64) -> sqlx::Result<Vec<Strikes>> {
    if subjects.is_empty() {
        return Ok(Vec::new());
    }
    let marks: Vec<String> = (0..subjects.len()).map(|i| format!("${}", i + 2)).collect();
    let sql = format!(
        "SELECT subject, failures, until_ms FROM sign_in_strikes \
         WHERE until_ms > $1 AND subject IN ({})",
        marks.join(", ")
    );
    let mut query = sqlx::query_as(&sql).bind(now_ms);
    for subject in subjects {
        query = query.bind(subject.clone());
    }
    query.fetch_all(pool).await
}

/// Counts one more wrong password against `subject` (starting again from one when its
/// last was before `forget_before_ms`); answers the count.
pub async fn strike(
    pool: &Pool,
    subject: &str,
    now_ms: i64,
    forget_before_ms: i64,
) -> sqlx::Result<i64> {
    sqlx::query_scalar(
        "INSERT INTO sign_in_strikes (subject, failures, until_ms, last_ms) VALUES ($1, 1, 0, $2) \
         ON CONFLICT (subject) DO UPDATE SET \
           failures = CASE WHEN sign_in_strikes.last_ms < $3 THEN 1 \
                      ELSE sign_in_strikes.failures + 1 END, \
           last_ms = $2 \
         RETURNING failures",
    )
    .bind(subject)
    .bind(now_ms)
    .bind(forget_before_ms)
    .fetch_one(pool)
    .await
}

/// Makes `subject`'s next try wait until `until_ms` (never sooner than it already must).
pub async fn hold_until(pool: &Pool, subject: &str, until_ms: i64) -> sqlx::Result<()> {
    sqlx::query("UPDATE sign_in_strikes SET until_ms = $1 WHERE subject = $2 AND until_ms < $1")
        .bind(until_ms)
        .bind(subject)
        .execute(pool)
        .await?;
    Ok(())
}

/// Forgets `subject`'s wrong passwords (a right one).
pub async fn clear(pool: &Pool, subject: &str) -> sqlx::Result<()> {
    sqlx::query("DELETE FROM sign_in_strikes WHERE subject = $1")
        .bind(subject)
        .execute(pool)
        .await?;
    Ok(())
}

/// Forgets counts not added to since `before_ms` and waiting no more.
pub async fn forget_strikes(pool: &Pool, before_ms: i64, now_ms: i64) -> sqlx::Result<u64> {
    let done = sqlx::query("DELETE FROM sign_in_strikes WHERE last_ms < $1 AND until_ms <= $2")
        .bind(before_ms)
        .bind(now_ms)
        .execute(pool)
        .await?;
    Ok(done.rows_affected())
}

/// Marks a sign-in form's nonce used; answers `false` when it was already (a second post
/// of the same form, on this server or another). Forgets the marks of forms that have
/// expired by now.
pub async fn use_form(
    pool: &Pool,
    nonce: &str,
    expires_ms: i64,
    now_ms: i64,
) -> sqlx::Result<bool> {
    sqlx::query("DELETE FROM used_sign_in_forms WHERE expires_ms <= $1")
        .bind(now_ms)
        .execute(pool)
        .await?;
    let done = sqlx::query(
        "INSERT INTO used_sign_in_forms (nonce, expires_ms) VALUES ($1, $2) \
         ON CONFLICT (nonce) DO NOTHING",
    )
    .bind(nonce)
    .bind(expires_ms)
    .execute(pool)
    .await?;
    Ok(done.rows_affected() == 1)
}
