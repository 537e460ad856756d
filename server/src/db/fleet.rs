//! What several servers on one PostgreSQL database tell each other (`crate::office::fleet`,
//! docs/deploy.md). PostgreSQL only: a SQLite file has one server.
//!
//! A device's lease is a session advisory lock, `(LEASE_SPACE, device id)`, taken and
//! given up by the log writer on its claim connection, through which it also writes the
//! log: a server whose connection is gone holds no lease and stores nothing more, and
//! PostgreSQL frees the leases of a server that died with its connection. The rest is
//! plain tables and `NOTIFY`.

use super::log::{LogDb, LogResult};
use sqlx::postgres::{PgListener, PgPool};

/// The first key of every device lease ("wl").
const LEASE_SPACE: i64 = 0x776c;

/// Asks for a device to be given up by whoever holds it; the payload is its id.
pub const RELEASE: &str = "wheelgrid_release";
/// A new office request; the payload is its id.
pub const REQUEST: &str = "wheelgrid_request";
/// An office request was answered; the payload is its id.
pub const ANSWER: &str = "wheelgrid_answer";

/// Takes a device's lease on the log writer's connection, if no other server holds it.
pub fn try_lease(db: &LogDb, device_id: i64) -> LogResult<bool> {
    let row = db.row(
        "SELECT CASE WHEN pg_try_advisory_lock(CAST($1 AS INT4), CAST($2 AS INT4)) THEN 1 ELSE 0 END",
        &[LEASE_SPACE.into(), device_id.into()],
    )?;
    Ok(row.map(|r| r.int(0)).transpose()?.unwrap_or(0) == 1)
}

/// Gives a device's lease up.
pub fn end_lease(db: &LogDb, device_id: i64) -> LogResult<()> {
    db.row(
        "SELECT CASE WHEN pg_advisory_unlock(CAST($1 AS INT4), CAST($2 AS INT4)) THEN 1 ELSE 0 END",
        &[LEASE_SPACE.into(), device_id.into()],
    )?;
    Ok(())
}

/// The backend process of the connection holding a device's lease, if one does.
pub async fn holder(pool: &PgPool, device_id: i64) -> sqlx::Result<Option<i32>> {
    sqlx::query_scalar(
        "SELECT pid FROM pg_locks WHERE locktype = 'advisory' AND granted \
         AND database = (SELECT oid FROM pg_database WHERE datname = current_database()) \
         AND classid = CAST($1 AS OID) AND objid = CAST($2 AS OID) AND objsubid = 2",
    )
    .bind(LEASE_SPACE)
    .bind(device_id)
    .fetch_optional(pool)
    .await
}

/// Ends a backend's session: the last resort against a server that holds a lease and
/// answers nothing (hung, or cut off from its bridges but not from the database).
pub async fn terminate(pool: &PgPool, pid: i32) -> sqlx::Result<()> {
    sqlx::query("SELECT pg_terminate_backend($1)")
        .bind(pid)
        .execute(pool)
        .await?;
    Ok(())
}

/// Notifies every server listening on `channel`.
pub async fn notify(pool: &PgPool, channel: &str, payload: i64) -> sqlx::Result<()> {
    sqlx::query("SELECT pg_notify($1, $2)")
        .bind(channel)
        .bind(payload.to_string())
        .execute(pool)
        .await?;
    Ok(())
}

/// A listener on every channel servers use.
pub async fn listen(pool: &PgPool) -> sqlx::Result<PgListener> {
    let mut listener = PgListener::connect_with(pool).await?;
    listener.listen_all([RELEASE, REQUEST, ANSWER]).await?;
    Ok(listener)
}

/// Stores an office request for a device; answers its id.
pub async fn ask(pool: &PgPool, device_id: i64, request: &str) -> sqlx::Result<i64> {
    sqlx::query_scalar(
        "INSERT INTO fleet_requests (device_id, request, created_ms) VALUES ($1, $2, $3) RETURNING id",
    )
    .bind(device_id)
    .bind(request)
    .bind(super::now_ms())
    .fetch_one(pool)
    .await
}

/// The device an untaken request is for.
pub async fn untaken_device(pool: &PgPool, id: i64) -> sqlx::Result<Option<i64>> {
    sqlx::query_scalar("SELECT device_id FROM fleet_requests WHERE id = $1 AND taken_by IS NULL")
        .bind(id)
        .fetch_optional(pool)
        .await
}

/// The untaken requests for a device, oldest first.
pub async fn untaken_for(pool: &PgPool, device_id: i64) -> sqlx::Result<Vec<i64>> {
    sqlx::query_scalar(
        "SELECT id FROM fleet_requests WHERE device_id = $1 AND taken_by IS NULL ORDER BY id",
    )
    .bind(device_id)
    .fetch_all(pool)
    .await
}

/// Takes a request made since `since_ms` for `server` to do, once: answers the request,
/// or `None` when another server took it first (or it is older).
pub async fn take(
    pool: &PgPool,
    id: i64,
    server: &str,
    since_ms: i64,
) -> sqlx::Result<Option<String>> {
    sqlx::query_scalar(
        "UPDATE fleet_requests SET taken_by = $1 WHERE id = $2 AND taken_by IS NULL AND created_ms >= $3 \
         RETURNING request",
    )
    .bind(server)
    .bind(id)
    .bind(since_ms)
    .fetch_optional(pool)
    .await
}

/// Deletes a request nobody took; answers whether it did.
pub async fn forget_untaken(pool: &PgPool, id: i64) -> sqlx::Result<bool> {
    let done = sqlx::query("DELETE FROM fleet_requests WHERE id = $1 AND taken_by IS NULL")
        .bind(id)
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}

/// The database session of a connection.
pub async fn backend_pid(conn: &mut sqlx::PgConnection) -> sqlx::Result<i32> {
    sqlx::query_scalar("SELECT pg_backend_pid()")
        .fetch_one(conn)
        .await
}

/// Stores a request's answer.
pub async fn answer(pool: &PgPool, id: i64, answer: &str) -> sqlx::Result<()> {
    sqlx::query("UPDATE fleet_requests SET answer = $1 WHERE id = $2")
        .bind(answer)
        .bind(id)
        .execute(pool)
        .await?;
    Ok(())
}

/// A request's answer, and who took it.
pub async fn answer_of(
    pool: &PgPool,
    id: i64,
) -> sqlx::Result<Option<(Option<String>, Option<String>)>> {
    sqlx::query_as("SELECT taken_by, answer FROM fleet_requests WHERE id = $1")
        .bind(id)
        .fetch_optional(pool)
        .await
}

/// Deletes a request its asker is done with.
pub async fn forget(pool: &PgPool, id: i64) -> sqlx::Result<()> {
    sqlx::query("DELETE FROM fleet_requests WHERE id = $1")
        .bind(id)
        .execute(pool)
        .await?;
    Ok(())
}

/// Deletes requests older than `before_ms`, which their askers gave up on long ago.
pub async fn forget_before(pool: &PgPool, before_ms: i64) -> sqlx::Result<()> {
    sqlx::query("DELETE FROM fleet_requests WHERE created_ms < $1")
        .bind(before_ms)
        .execute(pool)
        .await?;
    Ok(())
}

/// A leased device as its server sees it.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct DeviceState {
    /// The device.
    pub device_id: i64,
    /// Whether its bridge is connected.
    pub connected: bool,
    /// When a frame last came, ms since the epoch.
    pub last_seen_ms: Option<i64>,
    /// The running job it drives.
    pub job_id: Option<i64>,
    /// The calibration run it records.
    pub calibration_id: Option<i64>,
}

/// Stores what `server` sees of the devices it leases, and forgets its rows of the
/// devices it no longer does.
pub async fn publish(
    pool: &PgPool,
    server: &str,
    pid: i32,
    devices: &[DeviceState],
) -> sqlx::Result<()> {
    let ids: Vec<i64> = devices.iter().map(|d| d.device_id).collect();
    let connected: Vec<i64> = devices.iter().map(|d| i64::from(d.connected)).collect();
    let seen: Vec<Option<i64>> = devices.iter().map(|d| d.last_seen_ms).collect();
    let jobs: Vec<Option<i64>> = devices.iter().map(|d| d.job_id).collect();
    let runs: Vec<Option<i64>> = devices.iter().map(|d| d.calibration_id).collect();
    let mut tx = pool.begin().await?;
    sqlx::query("DELETE FROM fleet_devices WHERE server = $1 AND NOT (device_id = ANY($2))")
        .bind(server)
        .bind(&ids)
        .execute(&mut *tx)
        .await?;
    sqlx::query(
        "INSERT INTO fleet_devices (device_id, server, pid, connected, last_seen_ms, job_id, calibration_id, at_ms) \
         SELECT d, $1, $8, c, s, j, r, $7 FROM UNNEST($2::BIGINT[], $3::BIGINT[], $4::BIGINT[], $5::BIGINT[], $6::BIGINT[]) AS t (d, c, s, j, r) \
         ON CONFLICT (device_id) DO UPDATE SET server = EXCLUDED.server, pid = EXCLUDED.pid, connected = EXCLUDED.connected, \
         last_seen_ms = EXCLUDED.last_seen_ms, job_id = EXCLUDED.job_id, \
         calibration_id = EXCLUDED.calibration_id, at_ms = EXCLUDED.at_ms",
    )
    .bind(server)
    .bind(&ids)
    .bind(&connected)
    .bind(&seen)
    .bind(&jobs)
    .bind(&runs)
    .bind(super::now_ms())
    .bind(i64::from(pid))
    .execute(&mut *tx)
    .await?;
    tx.commit().await
}

/// What the other servers published since `since_ms` of the devices they still lease
/// (a server that died holds none).
pub async fn others(pool: &PgPool, server: &str, since_ms: i64) -> sqlx::Result<Vec<DeviceState>> {
    sqlx::query_as(
        "SELECT f.device_id, f.connected <> 0 AS connected, f.last_seen_ms, f.job_id, f.calibration_id \
         FROM fleet_devices f JOIN pg_locks l ON l.locktype = 'advisory' AND l.granted \
         AND l.database = (SELECT oid FROM pg_database WHERE datname = current_database()) \
         AND l.classid = CAST($3 AS OID) AND l.objid = CAST(f.device_id AS OID) AND l.objsubid = 2 \
         AND l.pid = f.pid \
         WHERE f.server <> $1 AND f.at_ms >= $2",
    )
    .bind(server)
    .bind(since_ms)
    .bind(LEASE_SPACE)
    .fetch_all(pool)
    .await
}

/// Forgets what a server published of one device (it gave the lease up).
pub async fn unpublish(pool: &PgPool, server: &str, device_id: i64) -> sqlx::Result<()> {
    sqlx::query("DELETE FROM fleet_devices WHERE server = $1 AND device_id = $2")
        .bind(server)
        .bind(device_id)
        .execute(pool)
        .await?;
    Ok(())
}
