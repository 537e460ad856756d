//! Prescriptions: every version ever uploaded, unchanged once written, and which one is
//! each field's current one. Jobs name the version they were started with.

use super::Pool;
use super::now_ms;
use sqlx::FromRow;

/// A stored version.
#[derive(Debug, Clone, FromRow)]
pub struct VersionRow {
    /// Its id.
    pub id: i64,
    /// The field it was uploaded for.
    pub field_id: i64,
    /// Its document in the compact stored form (`Prescription::to_stored`; versions
    /// carried over from before hold the upload form, which reads back too).
    pub document: String,
    /// `csv`, `json` or `geojson`.
    pub source_format: String,
    /// When, ms since the epoch.
    pub uploaded_ms: i64,
}

/// A field's current version, without its document.
#[derive(Debug, Clone, Copy, FromRow)]
pub struct Current {
    /// The version.
    pub version_id: i64,
    /// When it was uploaded.
    pub uploaded_ms: i64,
}

/// Stores a new version and makes it the field's current one, in one transaction;
/// versions no field and no job names any more are removed. Answers its id.
pub async fn put(
    pool: &Pool,
    field_id: i64,
    document: &str,
    source_format: &str,
) -> sqlx::Result<i64> {
    let mut tx = pool.begin().await?;
    let id: i64 = sqlx::query_scalar(
        "INSERT INTO prescription_versions (field_id, document, source_format, uploaded_ms) \
         VALUES ($1, $2, $3, $4) RETURNING id",
    )
    .bind(field_id)
    .bind(document)
    .bind(source_format)
    .bind(now_ms())
    .fetch_one(&mut *tx)
    .await?;
    sqlx::query(
        "INSERT INTO prescriptions (field_id, version_id) VALUES ($1, $2) \
         ON CONFLICT (field_id) DO UPDATE SET version_id = excluded.version_id",
    )
    .bind(field_id)
    .bind(id)
    .execute(&mut *tx)
    .await?;
    forget_unused(&mut tx, field_id).await?;
    tx.commit().await?;
    Ok(id)
}

async fn forget_unused(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    field_id: i64,
) -> sqlx::Result<()> {
    sqlx::query(
        "DELETE FROM prescription_versions WHERE field_id = $1 \
         AND id NOT IN (SELECT version_id FROM prescriptions WHERE field_id = $1) \
         AND id NOT IN (SELECT prescription_version_id FROM jobs \
                        WHERE field_id = $1 AND prescription_version_id IS NOT NULL)",
    )
    .bind(field_id)
    .execute(&mut **tx)
    .await?;
    Ok(())
}

/// A field's current version.
pub async fn current(pool: &Pool, field_id: i64) -> sqlx::Result<Option<Current>> {
    sqlx::query_as(
        "SELECT p.version_id, v.uploaded_ms FROM prescriptions p \
         JOIN prescription_versions v ON v.id = p.version_id WHERE p.field_id = $1",
    )
    .bind(field_id)
    .fetch_optional(pool)
    .await
}

/// One version, with its document.
pub async fn version(pool: &Pool, id: i64) -> sqlx::Result<Option<VersionRow>> {
    sqlx::query_as(
        "SELECT id, field_id, document, source_format, uploaded_ms FROM prescription_versions WHERE id = $1",
    )
    .bind(id)
    .fetch_optional(pool)
    .await
}

/// Removes a field's prescription; versions its jobs name stay. Answers whether it had
/// one.
pub async fn delete(pool: &Pool, field_id: i64) -> sqlx::Result<bool> {
    let mut tx = pool.begin().await?;
    let done = sqlx::query("DELETE FROM prescriptions WHERE field_id = $1")
        .bind(field_id)
        .execute(&mut *tx)
        .await?;
    forget_unused(&mut tx, field_id).await?;
    tx.commit().await?;
    Ok(done.rows_affected() == 1)
}
