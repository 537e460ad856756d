//! A job's notes: every version kept, with who wrote it and when.

use super::{Pool, now_ms};
use sqlx::FromRow;

/// One version of a job's notes.
#[derive(Debug, Clone, FromRow)]
pub struct NoteRow {
    /// Id (later versions have higher ones).
    pub id: i64,
    /// The job.
    pub job_id: i64,
    /// The text.
    pub text: String,
    /// Who wrote it.
    pub user_name: String,
    /// When, ms since the epoch.
    pub at_ms: i64,
}

const COLUMNS: &str = "id, job_id, text, user_name, at_ms";

/// Adds a version of job `job_id`'s notes; answers it.
pub async fn insert(
    pool: &Pool,
    job_id: i64,
    text: &str,
    user_name: &str,
) -> sqlx::Result<NoteRow> {
    sqlx::query_as(&format!(
        "INSERT INTO job_notes (job_id, text, user_name, at_ms) VALUES ($1, $2, $3, $4) RETURNING {COLUMNS}"
    ))
    .bind(job_id)
    .bind(text)
    .bind(user_name)
    .bind(now_ms())
    .fetch_one(pool)
    .await
}

/// Every version of job `job_id`'s notes, newest first.
pub async fn list(pool: &Pool, job_id: i64) -> sqlx::Result<Vec<NoteRow>> {
    sqlx::query_as(&format!(
        "SELECT {COLUMNS} FROM job_notes WHERE job_id = $1 ORDER BY id DESC"
    ))
    .bind(job_id)
    .fetch_all(pool)
    .await
}

/// The latest version of job `job_id`'s notes, if it has any.
pub async fn latest(pool: &Pool, job_id: i64) -> sqlx::Result<Option<NoteRow>> {
    sqlx::query_as(&format!(
        "SELECT {COLUMNS} FROM job_notes WHERE job_id = $1 ORDER BY id DESC LIMIT 1"
    ))
    .bind(job_id)
    .fetch_optional(pool)
    .await
}
