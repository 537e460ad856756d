//! What a finished job's record adds up to, kept once added up (`job_totals`): a cache
//! by the job's revision, so that the application record of a year reads each job's
//! totals here rather than replaying its log.

use super::{Pool, now_ms};
use wheelgrid_core::nutrients::Totals;

/// Job `job_id`'s totals as kept for `revision`, if they were.
pub async fn totals(pool: &Pool, job_id: i64, revision: &str) -> sqlx::Result<Option<Totals>> {
    let row: Option<(f64, f64, i64)> = sqlx::query_as(
        "SELECT area_ha, amount, measured FROM job_totals WHERE job_id = $1 AND revision = $2",
    )
    .bind(job_id)
    .bind(revision)
    .fetch_optional(pool)
    .await?;
    Ok(row.map(|(area_ha, amount, measured)| Totals {
        area_ha,
        amount,
        measured: measured == 1,
    }))
}

/// Keeps job `job_id`'s totals for `revision`, replacing any kept for another.
pub async fn keep_totals(pool: &Pool, job_id: i64, revision: &str, t: &Totals) -> sqlx::Result<()> {
    sqlx::query(
        "INSERT INTO job_totals (job_id, revision, area_ha, amount, measured, computed_ms) \
         VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (job_id) DO UPDATE SET revision = excluded.revision, \
         area_ha = excluded.area_ha, amount = excluded.amount, measured = excluded.measured, \
         computed_ms = excluded.computed_ms",
    )
    .bind(job_id)
    .bind(revision)
    .bind(t.area_ha)
    .bind(t.amount)
    .bind(i64::from(t.measured))
    .bind(now_ms())
    .execute(pool)
    .await?;
    Ok(())
}
