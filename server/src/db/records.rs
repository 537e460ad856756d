//! What a finished job's record adds up to, kept once added up (`job_totals`): a cache
//! by the job's revision, so that the application record of a year reads each job's
//! totals here rather than replaying its log.

use super::{Pool, now_ms};
use wheelgrid_core::nutrients::Totals;

/// Job `job_id`'s totals as kept for `revision`, with its prescription's unit (whose
/// product the amount is in), if they were.
pub async fn totals(
    pool: &Pool,
    job_id: i64,
    revision: &str,
) -> sqlx::Result<Option<(Totals, String)>> {
    let row: Option<(f64, f64, i64, String)> = sqlx::query_as(
        "SELECT area_ha, amount, measured, unit FROM job_totals WHERE job_id = $1 AND revision = $2",
    )
    .bind(job_id)
    .bind(revision)
    .fetch_optional(pool)
    .await?;
    Ok(row.map(|(area_ha, amount, measured, unit)| {
        let totals = Totals {
            area_ha,
            amount,
            measured: measured == 1,
        };
        (totals, unit)
    }))
}

/// Keeps job `job_id`'s totals for `revision`, replacing any kept for another.
pub async fn keep_totals(
    pool: &Pool,
    job_id: i64,
    revision: &str,
    t: &Totals,
    unit: &str,
) -> sqlx::Result<()> {
    sqlx::query(
        "INSERT INTO job_totals (job_id, revision, area_ha, amount, measured, unit, computed_ms) \
         VALUES ($1, $2, $3, $4, $5, $6, $7) ON CONFLICT (job_id) DO UPDATE SET revision = excluded.revision, \
         area_ha = excluded.area_ha, amount = excluded.amount, measured = excluded.measured, \
         unit = excluded.unit, computed_ms = excluded.computed_ms",
    )
    .bind(job_id)
    .bind(revision)
    .bind(t.area_ha)
    .bind(t.amount)
    .bind(i64::from(t.measured))
    .bind(unit)
    .bind(now_ms())
    .execute(pool)
    .await?;
    Ok(())
}
