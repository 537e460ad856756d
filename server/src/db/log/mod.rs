//! The device log: every message of every device, the record jobs are computed from.
//!
//! The log is the one table on the live path, so it is read and written through
//! `rusqlite` rather than sqlx: the log writer (`live::engine`) owns a [`LogDb`] on its own
//! thread and stores each group of messages in one transaction of prepared inserts, and
//! recomputations stream a job's rows from a read-only connection with [`LogDb::scan`].
//! Measured on the build machine, sqlx spends about 5 µs decoding a log row (it copies
//! every value and hands each row across threads) against 0.4 µs here, and a ten-hour job
//! is 360,000 rows. Both drivers share the one SQLite library, so both see one database.
//!
//! A row names its boot by a small integer ([`Boot`]), whose `sensors` say which sensor's
//! count each of the columns `c0` to `c7` holds, so a sample is stored as integers and
//! never as text. "Stored once" is the writer's rule, not an index: it stores a bridge
//! message only when its seq is above the highest its boot has stored
//! (`live::engine`), which [`LogDb::open_boot`] reads back after a restart.
//!
//! Its parts: [`types`] (what is stored and read, the same on both databases),
//! [`sqlite`] (the `rusqlite` side) and [`postgres`] (the sqlx side); [`LogDb`] here runs
//! each statement on the one its connection is.

mod postgres;
mod sqlite;
mod types;

pub use types::{
    Boot, BootError, Counts, DeviceWarning, Entry, Kind, LogError, LogResult, NewEntry, NewWarning,
    Row, SLOTS, Value,
};

use super::now_ms;
use postgres::{Pg, append_postgres, postgres_query, postgres_row, scan_postgres};
use rusqlite::Connection;
use sqlite::{append_sqlite, numbered, scan_sqlite, sqlite_row};

/// A connection to the log: read-write for the log writer, read-only for scans.
#[derive(Debug)]
pub struct LogDb {
    conn: Conn,
    /// `insert_sample(i + 1)`, for each number of count columns (SQLite).
    sample_inserts: Vec<String>,
}

/// The database under a [`LogDb`].
#[derive(Debug)]
enum Conn {
    Sqlite(Connection),
    Postgres(Pg),
}

/// The columns a scan reads, before the count columns it needs.
const SCANNED: &str = "id, boot_id, seq, t_ms, kind, CASE WHEN kind = 2 THEN key END, \
     CASE WHEN kind = 2 THEN note END, controller";

pub(super) fn seq_value(seq: Option<u64>) -> Option<i64> {
    // The session refuses seqs of 2^63 and above, so every stored one fits.
    seq.and_then(|s| i64::try_from(s).ok())
}

impl LogDb {
    /// Runs one statement (with `$1` placeholders); answers how many rows it changed.
    pub fn execute(&self, sql: &str, params: &[Value]) -> LogResult<u64> {
        match &self.conn {
            Conn::Sqlite(conn) => {
                let mut statement = conn.prepare_cached(&numbered(sql))?;
                Ok(statement.execute(rusqlite::params_from_iter(params))? as u64)
            }
            Conn::Postgres(pg) => pg.with(async |conn| {
                Ok(postgres_query(sql, params)
                    .execute(&mut *conn)
                    .await?
                    .rows_affected())
            }),
        }
    }

    /// Every row of a query (with `$1` placeholders).
    pub fn rows(&self, sql: &str, params: &[Value]) -> LogResult<Vec<Row>> {
        match &self.conn {
            Conn::Sqlite(conn) => {
                let mut statement = conn.prepare_cached(&numbered(sql))?;
                let columns = statement.column_count();
                let rows = statement.query_map(rusqlite::params_from_iter(params), |r| {
                    sqlite_row(r, columns)
                })?;
                Ok(rows.collect::<rusqlite::Result<_>>()?)
            }
            Conn::Postgres(pg) => pg.with(async |conn| {
                postgres_query(sql, params)
                    .fetch_all(&mut *conn)
                    .await?
                    .iter()
                    .map(postgres_row)
                    .collect()
            }),
        }
    }

    /// The first row of a query, if any.
    pub fn row(&self, sql: &str, params: &[Value]) -> LogResult<Option<Row>> {
        Ok(self.rows(sql, params)?.into_iter().next())
    }

    /// Runs `statements` in one transaction: all of them or none.
    pub fn in_transaction(&mut self, statements: &[(&str, Vec<Value>)]) -> LogResult<()> {
        match &mut self.conn {
            Conn::Sqlite(conn) => {
                let tx = conn.transaction()?;
                for (sql, params) in statements {
                    tx.prepare_cached(&numbered(sql))?
                        .execute(rusqlite::params_from_iter(params))?;
                }
                tx.commit()?;
                Ok(())
            }
            Conn::Postgres(pg) => pg.with(async |conn| {
                let mut tx = sqlx::Connection::begin(&mut *conn).await?;
                for (sql, params) in statements {
                    postgres_query(sql, params).execute(&mut *tx).await?;
                }
                tx.commit().await?;
                Ok(())
            }),
        }
    }

    /// Stores a batch, and the warnings it raised, in one transaction: one fsync for all
    /// of it. Answers each entry's position.
    pub fn append(&mut self, entries: &[NewEntry], warnings: &[NewWarning]) -> LogResult<Vec<i64>> {
        let now = now_ms();
        let sample_inserts = &self.sample_inserts;
        match &mut self.conn {
            Conn::Sqlite(conn) => Ok(append_sqlite(conn, sample_inserts, entries, warnings, now)?),
            Conn::Postgres(pg) => {
                pg.with(async |conn| append_postgres(conn, entries, warnings, now).await)
            }
        }
    }

    /// Opens a device's boot for a hello: the stored one with the hello's new sensor names
    /// added after its own, or a new one. Answers it with the highest seq it has stored.
    pub fn open_boot(
        &mut self,
        device_id: i64,
        name: &str,
        sensors: &[String],
    ) -> Result<Boot, BootError> {
        let found = self.row(
            "SELECT id, sensors, last_seq FROM device_boots WHERE device_id = $1 AND name = $2",
            &[device_id.into(), name.into()],
        )?;
        let Some(found) = found else {
            if sensors.len() > SLOTS {
                return Err(BootError::TooManySensors(sensors.len()));
            }
            let text = serde_json::to_string(sensors).unwrap_or_else(|_| "[]".into());
            let id = self
                .row(
                    "INSERT INTO device_boots (device_id, name, sensors, created_ms) \
                     VALUES ($1, $2, $3, $4) RETURNING id",
                    &[
                        device_id.into(),
                        name.into(),
                        text.as_str().into(),
                        now_ms().into(),
                    ],
                )?
                .map(|r| r.int(0))
                .transpose()?
                .ok_or(LogError::Type(0, "a new boot's id"))?;
            return Ok(Boot {
                id,
                device_id,
                name: name.to_string(),
                sensors: sensors.to_vec(),
                last_seq: 0,
            });
        };
        let (id, stored, floor) = (found.int(0)?, found.text(1)?, found.int(2)?);
        let mut known: Vec<String> = serde_json::from_str(&stored).unwrap_or_default();
        let before = known.len();
        for s in sensors {
            if !known.contains(s) {
                known.push(s.clone());
            }
        }
        if known.len() > SLOTS {
            return Err(BootError::TooManySensors(known.len()));
        }
        if known.len() != before {
            let text = serde_json::to_string(&known).unwrap_or_else(|_| "[]".into());
            self.execute(
                "UPDATE device_boots SET sensors = $1 WHERE id = $2",
                &[text.as_str().into(), id.into()],
            )?;
        }
        // The boot's latest row has its highest seq (seqs are stored rising); the column
        // is a floor kept when a connection ends, for rows carried over from before.
        let latest = self
            .row(
                "SELECT seq FROM device_log WHERE device_id = $1 AND boot_id = $2 AND seq IS NOT NULL \
                 ORDER BY id DESC LIMIT 1",
                &[device_id.into(), id.into()],
            )?
            .map(|r| r.int(0))
            .transpose()?;
        Ok(Boot {
            id,
            device_id,
            name: name.to_string(),
            sensors: known,
            last_seq: latest.unwrap_or(0).max(floor).max(0) as u64,
        })
    }

    /// Keeps the highest seq of a boot, when its connection ends.
    pub fn close_boot(&self, boot_id: i64, last_seq: u64) -> LogResult<()> {
        self.execute(
            "UPDATE device_boots SET last_seq = $1 WHERE id = $2 AND last_seq < $1",
            &[seq_value(Some(last_seq)).into(), boot_id.into()],
        )?;
        Ok(())
    }

    /// Every boot of a device.
    pub fn boots(&self, device_id: i64) -> LogResult<Vec<Boot>> {
        self.rows(
            "SELECT id, name, sensors, last_seq FROM device_boots WHERE device_id = $1 ORDER BY id",
            &[device_id.into()],
        )?
        .iter()
        .map(|r| {
            Ok(Boot {
                id: r.int(0)?,
                device_id,
                name: r.text(1)?,
                sensors: serde_json::from_str(&r.text(2)?).unwrap_or_default(),
                last_seq: r.int(3)?.max(0) as u64,
            })
        })
        .collect()
    }

    /// Where a job or live run attached now starts: the device's latest sample, whose
    /// counts become the reference, or just past the end of its log when it has none.
    pub fn attach_point(&self, device_id: i64) -> LogResult<i64> {
        let sample = self
            .row(
                "SELECT MAX(id) FROM device_log WHERE device_id = $1 AND kind = 1",
                &[device_id.into()],
            )?
            .map(|r| r.opt_int(0))
            .transpose()?
            .flatten();
        match sample {
            Some(id) => Ok(id),
            None => Ok(self.last_id(device_id)? + 1),
        }
    }

    /// The position of a device's latest entry, 0 if none.
    pub fn last_id(&self, device_id: i64) -> LogResult<i64> {
        let id = self
            .row(
                "SELECT MAX(id) FROM device_log WHERE device_id = $1",
                &[device_id.into()],
            )?
            .map(|r| r.opt_int(0))
            .transpose()?
            .flatten();
        Ok(id.unwrap_or(0))
    }

    /// A device's latest sample: its boot and clock, for keys pressed from the office (a
    /// key's own clock may be earlier: one pressed on the cab page, entered late).
    pub fn latest_clock(&self, device_id: i64) -> LogResult<Option<(i64, u64)>> {
        self.row(
            "SELECT boot_id, t_ms FROM device_log WHERE device_id = $1 AND kind = 1 \
             ORDER BY id DESC LIMIT 1",
            &[device_id.into()],
        )?
        .map(|r| Ok((r.int(0)?, r.int(1)?.max(0) as u64)))
        .transpose()
    }

    /// Calls `f` with each of a device's entries from position `first` to `last` (both
    /// included; to the end when `None`), in order, streaming: memory stays flat however
    /// long the job.
    pub fn scan(
        &self,
        device_id: i64,
        first: i64,
        last: Option<i64>,
        f: impl FnMut(&Entry),
    ) -> LogResult<u64> {
        // Only the count columns the device's boots use are read: a ten-hour job is
        // 360,000 rows, and each column read costs on every one.
        let slots = self
            .boots(device_id)?
            .iter()
            .map(|b| b.sensors.len())
            .max()
            .unwrap_or(0)
            .clamp(1, SLOTS);
        let counts: Vec<String> = (0..slots).map(|i| format!("c{i}")).collect();
        let sql = format!(
            "SELECT {SCANNED}, {} FROM device_log WHERE device_id = $1 AND id >= $2 AND id <= $3 ORDER BY id",
            counts.join(", ")
        );
        let last = last.unwrap_or(i64::MAX);
        match &self.conn {
            Conn::Sqlite(conn) => Ok(scan_sqlite(conn, &sql, slots, (device_id, first, last), f)?),
            Conn::Postgres(pg) => pg.with(async |conn| {
                scan_postgres(conn, &sql, slots, (device_id, first, last), f).await
            }),
        }
    }

    /// Copies what the WAL holds back into the database, without blocking the writer,
    /// and keeps the WAL file from growing without end. PostgreSQL does its own.
    pub fn checkpoint(&self) -> LogResult<()> {
        if let Conn::Sqlite(conn) = &self.conn {
            conn.query_row("PRAGMA wal_checkpoint(PASSIVE)", [], |_| Ok(()))?;
        }
        Ok(())
    }
}

/// A device's last message (its boot and seq) before position `before`, if any: where
/// a job attached there begins in the bridge's stream.
pub fn last_message_before(
    db: &LogDb,
    device_id: i64,
    before: i64,
) -> LogResult<Option<(i64, u64)>> {
    db.row(
        "SELECT boot_id, seq FROM device_log WHERE device_id = $1 AND id < $2 \
         AND seq IS NOT NULL ORDER BY id DESC LIMIT 1",
        &[device_id.into(), before.into()],
    )?
    .map(|r| Ok((r.int(0)?, r.int(1)?.max(0) as u64)))
    .transpose()
}

/// How many entries a device has.
pub async fn count(pool: &super::Pool, device_id: i64) -> sqlx::Result<i64> {
    sqlx::query_scalar("SELECT COUNT(*) FROM device_log WHERE device_id = $1")
        .bind(device_id)
        .fetch_one(pool)
        .await
}

/// The newest entry of a device's log received by `before_ms`, on PostgreSQL (several
/// servers): every entry before it has committed.
pub fn settled(db: &LogDb, device_id: i64, before_ms: i64) -> LogResult<Option<i64>> {
    let row = db.row(
        "SELECT MAX(id) FROM device_log WHERE device_id = $1 AND received_ms <= $2",
        &[device_id.into(), before_ms.into()],
    )?;
    Ok(row.map(|r| r.opt_int(0)).transpose()?.flatten())
}

/// A device's latest warnings, newest first.
pub async fn warnings(
    pool: &super::Pool,
    device_id: i64,
    limit: i64,
) -> sqlx::Result<Vec<DeviceWarning>> {
    sqlx::query_as("SELECT code, message, at_ms FROM device_warnings WHERE device_id = $1 ORDER BY id DESC LIMIT $2")
        .bind(device_id)
        .bind(limit)
        .fetch_all(pool)
        .await
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn an_office_readers_statements_stop_at_its_budget() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("log.db");
        drop(Connection::open(&path).expect("create"));
        // A query without end (a recursive count) is interrupted once the budget is spent.
        let db = LogDb::reader_for(&path, Duration::from_millis(300)).expect("reader");
        let started = std::time::Instant::now();
        let Conn::Sqlite(conn) = &db.conn else {
            unreachable!("a SQLite reader")
        };
        let endless = conn.query_row(
            "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n) \
             SELECT COUNT(*) FROM n",
            [],
            |r| r.get::<_, i64>(0),
        );
        let e = endless.expect_err("interrupted");
        assert_eq!(
            e.sqlite_error_code(),
            Some(rusqlite::ErrorCode::OperationInterrupted)
        );
        let took = started.elapsed();
        assert!(
            took >= Duration::from_millis(300) && took < Duration::from_secs(5),
            "{took:?}"
        );
        // It reads as the budget's 503, not a server fault.
        let answer = crate::error::AppError::from(e);
        assert!(
            matches!(&answer, crate::error::AppError::Busy(m) if m.contains("30 s")),
            "{answer:?}"
        );
        // A reader without a budget (start-up replays) is not interrupted.
        let plain = LogDb::reader(&path).expect("reader");
        let one = plain.row("SELECT 1", &[]).expect("runs").expect("a row");
        assert_eq!(one.int(0).expect("an integer"), 1);
    }
}
