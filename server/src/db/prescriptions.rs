//! A field's prescription, stored whole as its canonical JSON document.

use super::now_ms;
use sqlx::{FromRow, SqlitePool};

/// A stored prescription.
#[derive(Debug, Clone, FromRow)]
pub struct PrescriptionRow {
    /// The field.
    pub field_id: i64,
    /// The canonical JSON form: unit, default rate, the cells given.
    pub document: String,
    /// How it was uploaded: `csv`, `json` or `geojson`.
    pub source_format: String,
    /// When.
    pub uploaded_ms: i64,
}

/// Stores a field's prescription in place of any earlier one, in one statement.
pub async fn put(
    pool: &SqlitePool,
    field_id: i64,
    document: &str,
    source_format: &str,
) -> sqlx::Result<()> {
    sqlx::query(
        "INSERT INTO prescriptions (field_id, document, source_format, uploaded_ms) VALUES ($1, $2, $3, $4) \
         ON CONFLICT (field_id) DO UPDATE SET document = excluded.document, \
         source_format = excluded.source_format, uploaded_ms = excluded.uploaded_ms",
    )
    .bind(field_id)
    .bind(document)
    .bind(source_format)
    .bind(now_ms())
    .execute(pool)
    .await?;
    Ok(())
}

/// A field's prescription.
pub async fn get(pool: &SqlitePool, field_id: i64) -> sqlx::Result<Option<PrescriptionRow>> {
    sqlx::query_as("SELECT field_id, document, source_format, uploaded_ms FROM prescriptions WHERE field_id = $1")
        .bind(field_id)
        .fetch_optional(pool)
        .await
}

/// Removes a field's prescription; answers whether there was one.
pub async fn delete(pool: &SqlitePool, field_id: i64) -> sqlx::Result<bool> {
    let done = sqlx::query("DELETE FROM prescriptions WHERE field_id = $1")
        .bind(field_id)
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}
