//! Catch tests: product caught and weighed while an implement's meter turned.

use super::Pool;
use super::now_ms;
use sqlx::FromRow;

/// A catch test row.
#[derive(Debug, Clone, FromRow)]
pub struct CatchTestRow {
    /// Id.
    pub id: i64,
    /// The implement whose meter turned.
    pub implement_id: i64,
    /// The meter's pulses while product was caught.
    pub pulses: i64,
    /// The product caught, in `unit`.
    pub amount: f64,
    /// `kg` or `litres`.
    pub unit: String,
    /// The JSON of the implement's meter sensors when the test was made: a test counts
    /// while the implement's meter sensors are still exactly these.
    pub meter: String,
    /// When it was made, ms since the epoch.
    pub created_ms: i64,
}

/// A catch test as written.
#[derive(Debug, Clone)]
pub struct NewCatchTest {
    /// The implement.
    pub implement_id: i64,
    /// Pulses.
    pub pulses: i64,
    /// Product caught.
    pub amount: f64,
    /// `kg` or `litres`.
    pub unit: &'static str,
    /// The JSON of the implement's meter sensors now.
    pub meter: String,
}

const COLUMNS: &str = "id, implement_id, pulses, amount, unit, meter, created_ms";

/// Stores a catch test; answers it as stored.
pub async fn insert(pool: &Pool, t: &NewCatchTest) -> sqlx::Result<CatchTestRow> {
    sqlx::query_as(&format!(
        "INSERT INTO catch_tests (implement_id, pulses, amount, unit, meter, created_ms) \
         VALUES ($1, $2, $3, $4, $5, $6) RETURNING {COLUMNS}"
    ))
    .bind(t.implement_id)
    .bind(t.pulses)
    .bind(t.amount)
    .bind(t.unit)
    .bind(&t.meter)
    .bind(now_ms())
    .fetch_one(pool)
    .await
}

/// An implement's catch tests, oldest first.
pub async fn list(pool: &Pool, implement_id: i64) -> sqlx::Result<Vec<CatchTestRow>> {
    sqlx::query_as(&format!(
        "SELECT {COLUMNS} FROM catch_tests WHERE implement_id = $1 ORDER BY id"
    ))
    .bind(implement_id)
    .fetch_all(pool)
    .await
}

/// Removes one of an implement's catch tests; answers whether it had it.
pub async fn delete(pool: &Pool, implement_id: i64, id: i64) -> sqlx::Result<bool> {
    let done = sqlx::query("DELETE FROM catch_tests WHERE id = $1 AND implement_id = $2")
        .bind(id)
        .bind(implement_id)
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}
