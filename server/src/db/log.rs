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

use super::now_ms;
use rusqlite::{Connection, OpenFlags, OptionalExtension, params};
use std::path::Path;
use std::time::Duration;
use wheelgrid_core::units::Key;

/// How many sensors a boot may name: the count columns of a row.
pub const SLOTS: usize = 8;

/// A sample's counts, by the slot of its boot's sensors.
pub type Counts = [Option<u32>; SLOTS];

/// What a log row holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Cumulative counts at one moment.
    Sample,
    /// A key, from the bridge (with a seq) or pressed from the office (without).
    Key,
    /// A bridge frame with a seq that failed a check, kept so its ack stays true.
    Rejected,
}

impl Kind {
    fn code(self) -> i64 {
        match self {
            Kind::Sample => 1,
            Kind::Key => 2,
            Kind::Rejected => 3,
        }
    }

    fn of_code(code: i64) -> Option<Kind> {
        match code {
            1 => Some(Kind::Sample),
            2 => Some(Kind::Key),
            3 => Some(Kind::Rejected),
            _ => None,
        }
    }
}

/// A message to store.
#[derive(Debug, Clone, PartialEq)]
pub struct NewEntry {
    /// The device.
    pub device_id: i64,
    /// The boot; `None` for keys pressed from the office.
    pub boot_id: Option<i64>,
    /// The bridge's seq; `None` for office keys and for frames whose seq was refused.
    pub seq: Option<u64>,
    /// The bridge's clock (for office keys, the latest known).
    pub t_ms: u64,
    /// What it is.
    pub kind: Kind,
    /// The key, for [`Kind::Key`].
    pub key: Option<Key>,
    /// The counts, for [`Kind::Sample`].
    pub counts: Counts,
    /// The error of a rejected frame, or the client's id of an office key.
    pub note: Option<String>,
}

/// A stored message, as jobs read it.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// Log position: the order everything is computed in.
    pub id: i64,
    /// The boot; `None` for office keys.
    pub boot_id: Option<i64>,
    /// The bridge's seq.
    pub seq: Option<u64>,
    /// The bridge's clock.
    pub t_ms: u64,
    /// What it is.
    pub kind: Kind,
    /// The key, for [`Kind::Key`].
    pub key: Option<Key>,
    /// The counts, for [`Kind::Sample`].
    pub counts: Counts,
    /// The client's id of an office key (other notes are not read back).
    pub press_id: Option<String>,
}

impl Entry {
    /// The entry a stored [`NewEntry`] became.
    pub fn stored(id: i64, e: &NewEntry) -> Entry {
        Entry {
            id,
            boot_id: e.boot_id,
            seq: e.seq,
            t_ms: e.t_ms,
            kind: e.kind,
            key: e.key,
            counts: e.counts,
            press_id: match e.kind {
                Kind::Key if e.seq.is_none() => e.note.clone(),
                _ => None,
            },
        }
    }
}

/// A boot epoch of a device, with the sensors its rows' count columns hold.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Boot {
    /// Its small integer.
    pub id: i64,
    /// The device.
    pub device_id: i64,
    /// The bridge's name for it.
    pub name: String,
    /// Slot `i` holds the count of `sensors[i]`.
    pub sensors: Vec<String>,
    /// The highest seq stored for it (0 if none).
    pub last_seq: u64,
}

/// A warning about a device, stored with the batch that raised it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NewWarning {
    /// The device.
    pub device_id: i64,
    /// `seq_gap`.
    pub code: &'static str,
    /// What happened.
    pub message: String,
}

/// Why [`LogDb::open_boot`] did not open a boot.
#[derive(Debug, thiserror::Error)]
pub enum BootError {
    /// The hello named more sensors than a row has columns for, counting the boot's
    /// earlier ones.
    #[error("a boot may name at most {SLOTS} sensors; with this hello it would have {0}")]
    TooManySensors(usize),
    /// The database failed.
    #[error(transparent)]
    Db(#[from] rusqlite::Error),
}

/// A connection to the log: read-write for the log writer, read-only for scans.
#[derive(Debug)]
pub struct LogDb {
    conn: Connection,
    /// `insert_sample(i + 1)`, for each number of count columns.
    sample_inserts: Vec<String>,
}

/// The insert of a key or rejected frame.
const INSERT_OTHER: &str = "INSERT INTO device_log (device_id, boot_id, seq, t_ms, kind, key, note, \
     received_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)";

/// The insert of a sample whose counts fill the first `slots` columns: only those are
/// bound (the rest stay NULL), as a plain program would write it.
fn insert_sample(slots: usize) -> String {
    let columns: Vec<String> = (0..slots).map(|i| format!("c{i}")).collect();
    let values: Vec<String> = (0..slots).map(|i| format!("?{}", i + 6)).collect();
    format!(
        "INSERT INTO device_log (device_id, boot_id, seq, t_ms, kind, {}, received_ms) \
         VALUES (?1, ?2, ?3, ?4, ?5, {}, ?{})",
        columns.join(", "),
        values.join(", "),
        slots + 6
    )
}

/// The columns a scan reads, before the count columns it needs.
const SCANNED: &str = "id, boot_id, seq, t_ms, kind, CASE WHEN kind = 2 THEN key END, \
     CASE WHEN kind = 2 AND seq IS NULL THEN note END";

fn seq_value(seq: Option<u64>) -> Option<i64> {
    // The session refuses seqs of 2^63 and above, so every stored one fits.
    seq.and_then(|s| i64::try_from(s).ok())
}

impl LogDb {
    fn of(conn: Connection) -> LogDb {
        LogDb {
            conn,
            sample_inserts: (1..=SLOTS).map(insert_sample).collect(),
        }
    }

    /// The log writer's connection: foreign keys on, `synchronous=FULL` (an ack promises
    /// the message survives a power cut), and no automatic checkpoints, so a commit never
    /// pays for copying the WAL back (`checkpoint` does that, off the live path). When
    /// another connection holds the write lock, it waits in steps of 100 µs, not SQLite's
    /// default of whole milliseconds.
    pub fn writer(path: &Path) -> rusqlite::Result<LogDb> {
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )?;
        conn.pragma_update(None, "journal_mode", "wal")?;
        conn.pragma_update(None, "foreign_keys", true)?;
        conn.pragma_update(None, "synchronous", "full")?;
        conn.pragma_update(None, "wal_autocheckpoint", 0)?;
        conn.busy_handler(Some(|attempt| {
            std::thread::sleep(Duration::from_micros(100));
            // About five seconds, as the sqlx pools wait.
            attempt < 50_000
        }))?;
        conn.set_prepared_statement_cache_capacity(32);
        Ok(LogDb::of(conn))
    }

    /// A read-only connection for scans.
    pub fn reader(path: &Path) -> rusqlite::Result<LogDb> {
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )?;
        conn.busy_timeout(Duration::from_secs(5))?;
        Ok(LogDb::of(conn))
    }

    /// A read-only connection for office work with a time budget: once `budget` has
    /// passed since it was opened, its statements are interrupted (SQLite's progress
    /// handler), failing with `OperationInterrupted`.
    pub fn reader_for(path: &Path, budget: Duration) -> rusqlite::Result<LogDb> {
        let db = LogDb::reader(path)?;
        let deadline = std::time::Instant::now() + budget;
        db.conn
            .progress_handler(10_000, Some(move || std::time::Instant::now() >= deadline));
        Ok(db)
    }

    /// A connection that only checkpoints the WAL.
    pub fn checkpointer(path: &Path) -> rusqlite::Result<LogDb> {
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )?;
        conn.busy_timeout(Duration::from_secs(5))?;
        // A WAL file larger than this is cut back after a checkpoint.
        conn.pragma_update(None, "journal_size_limit", 64 * 1024 * 1024)?;
        Ok(LogDb::of(conn))
    }

    /// The connection, for the other tables the log writer keeps (jobs, live runs).
    pub fn conn(&self) -> &Connection {
        &self.conn
    }

    /// The connection, for a transaction.
    pub fn conn_mut(&mut self) -> &mut Connection {
        &mut self.conn
    }

    /// Stores a batch, and the warnings it raised, in one transaction: one fsync for all
    /// of it. Answers each entry's position.
    pub fn append(
        &mut self,
        entries: &[NewEntry],
        warnings: &[NewWarning],
    ) -> rusqlite::Result<Vec<i64>> {
        let now = now_ms();
        let tx = self.conn.transaction()?;
        let mut ids = Vec::with_capacity(entries.len());
        {
            let mut statements: [Option<rusqlite::CachedStatement>; SLOTS + 1] = Default::default();
            for e in entries {
                let (head, slots) = (
                    (
                        e.device_id,
                        e.boot_id,
                        seq_value(e.seq),
                        e.t_ms as i64,
                        e.kind.code(),
                    ),
                    e.counts
                        .iter()
                        .rposition(Option::is_some)
                        .map_or(1, |i| i + 1),
                );
                // Each statement is looked up once a batch, not once a row.
                let which = if e.kind == Kind::Sample {
                    slots - 1
                } else {
                    SLOTS
                };
                if statements[which].is_none() {
                    let sql = self
                        .sample_inserts
                        .get(which)
                        .map_or(INSERT_OTHER, String::as_str);
                    statements[which] = Some(tx.prepare_cached(sql)?);
                }
                let Some(insert) = statements[which].as_mut() else {
                    continue;
                };
                insert.raw_bind_parameter(1, head.0)?;
                insert.raw_bind_parameter(2, head.1)?;
                insert.raw_bind_parameter(3, head.2)?;
                insert.raw_bind_parameter(4, head.3)?;
                insert.raw_bind_parameter(5, head.4)?;
                if e.kind == Kind::Sample {
                    for (i, count) in e.counts.iter().take(slots).enumerate() {
                        insert.raw_bind_parameter(6 + i, count)?;
                    }
                    insert.raw_bind_parameter(6 + slots, now)?;
                } else {
                    insert.raw_bind_parameter(6, e.key.map(Key::as_str))?;
                    insert.raw_bind_parameter(7, &e.note)?;
                    insert.raw_bind_parameter(8, now)?;
                }
                insert.raw_execute()?;
                ids.push(tx.last_insert_rowid());
            }
            let mut warn = tx.prepare_cached(
                "INSERT INTO device_warnings (device_id, code, message, at_ms) VALUES (?1, ?2, ?3, ?4)",
            )?;
            for w in warnings {
                warn.execute(params![w.device_id, w.code, w.message, now])?;
            }
        }
        tx.commit()?;
        Ok(ids)
    }

    /// Opens a device's boot for a hello: the stored one with the hello's new sensor names
    /// added after its own, or a new one. Answers it with the highest seq it has stored.
    pub fn open_boot(
        &mut self,
        device_id: i64,
        name: &str,
        sensors: &[String],
    ) -> Result<Boot, BootError> {
        let found: Option<(i64, String, i64)> = self
            .conn
            .query_row(
                "SELECT id, sensors, last_seq FROM device_boots WHERE device_id = ?1 AND name = ?2",
                params![device_id, name],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
            .optional()?;
        let Some((id, stored, floor)) = found else {
            if sensors.len() > SLOTS {
                return Err(BootError::TooManySensors(sensors.len()));
            }
            let text = serde_json::to_string(sensors).unwrap_or_else(|_| "[]".into());
            self.conn.execute(
                "INSERT INTO device_boots (device_id, name, sensors, created_ms) VALUES (?1, ?2, ?3, ?4)",
                params![device_id, name, text, now_ms()],
            )?;
            return Ok(Boot {
                id: self.conn.last_insert_rowid(),
                device_id,
                name: name.to_string(),
                sensors: sensors.to_vec(),
                last_seq: 0,
            });
        };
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
            self.conn.execute(
                "UPDATE device_boots SET sensors = ?1 WHERE id = ?2",
                params![text, id],
            )?;
        }
        // The boot's latest row has its highest seq (seqs are stored rising); the column
        // is a floor kept when a connection ends, for rows carried over from before.
        let latest: Option<i64> = self
            .conn
            .query_row(
                "SELECT seq FROM device_log WHERE device_id = ?1 AND boot_id = ?2 AND seq IS NOT NULL \
                 ORDER BY id DESC LIMIT 1",
                params![device_id, id],
                |r| r.get(0),
            )
            .optional()?;
        Ok(Boot {
            id,
            device_id,
            name: name.to_string(),
            sensors: known,
            last_seq: latest.unwrap_or(0).max(floor).max(0) as u64,
        })
    }

    /// Keeps the highest seq of a boot, when its connection ends.
    pub fn close_boot(&self, boot_id: i64, last_seq: u64) -> rusqlite::Result<()> {
        self.conn.execute(
            "UPDATE device_boots SET last_seq = ?1 WHERE id = ?2 AND last_seq < ?1",
            params![seq_value(Some(last_seq)), boot_id],
        )?;
        Ok(())
    }

    /// Every boot of a device.
    pub fn boots(&self, device_id: i64) -> rusqlite::Result<Vec<Boot>> {
        let mut query = self.conn.prepare_cached(
            "SELECT id, name, sensors, last_seq FROM device_boots WHERE device_id = ?1 ORDER BY id",
        )?;
        let rows = query.query_map(params![device_id], |r| {
            let sensors: String = r.get(2)?;
            Ok(Boot {
                id: r.get(0)?,
                device_id,
                name: r.get(1)?,
                sensors: serde_json::from_str(&sensors).unwrap_or_default(),
                last_seq: r.get::<_, i64>(3)?.max(0) as u64,
            })
        })?;
        rows.collect()
    }

    /// Where a job or live run attached now starts: the device's latest sample, whose
    /// counts become the reference, or just past the end of its log when it has none.
    pub fn attach_point(&self, device_id: i64) -> rusqlite::Result<i64> {
        let sample: Option<i64> = self.conn.query_row(
            "SELECT MAX(id) FROM device_log WHERE device_id = ?1 AND kind = 1",
            params![device_id],
            |r| r.get(0),
        )?;
        match sample {
            Some(id) => Ok(id),
            None => Ok(self.last_id(device_id)? + 1),
        }
    }

    /// The position of a device's latest entry, 0 if none.
    pub fn last_id(&self, device_id: i64) -> rusqlite::Result<i64> {
        let id: Option<i64> = self.conn.query_row(
            "SELECT MAX(id) FROM device_log WHERE device_id = ?1",
            params![device_id],
            |r| r.get(0),
        )?;
        Ok(id.unwrap_or(0))
    }

    /// A device's latest bridge entry: its boot and clock, for keys pressed from the
    /// office.
    pub fn latest_clock(&self, device_id: i64) -> rusqlite::Result<Option<(i64, u64)>> {
        self.conn
            .query_row(
                "SELECT boot_id, t_ms FROM device_log WHERE device_id = ?1 AND seq IS NOT NULL \
                 ORDER BY id DESC LIMIT 1",
                params![device_id],
                |r| Ok((r.get(0)?, r.get::<_, i64>(1)?.max(0) as u64)),
            )
            .optional()
    }

    /// Calls `f` with each of a device's entries from position `first` to `last` (both
    /// included; to the end when `None`), in order, streaming: memory stays flat however
    /// long the job.
    pub fn scan(
        &self,
        device_id: i64,
        first: i64,
        last: Option<i64>,
        mut f: impl FnMut(&Entry),
    ) -> rusqlite::Result<u64> {
        // Only the count columns the device's boots use are read: a ten-hour job is
        // 360,000 rows, and each column read costs on every one.
        let slots: Option<i64> = self.conn.query_row(
            "SELECT MAX(json_array_length(sensors)) FROM device_boots WHERE device_id = ?1",
            params![device_id],
            |r| r.get(0),
        )?;
        let slots = (slots.unwrap_or(0).max(1) as usize).min(SLOTS);
        let counts: Vec<String> = (0..slots).map(|i| format!("c{i}")).collect();
        let mut query = self.conn.prepare_cached(&format!(
            "SELECT {SCANNED}, {} FROM device_log WHERE device_id = ?1 AND id >= ?2 AND id <= ?3 ORDER BY id",
            counts.join(", ")
        ))?;
        let mut rows = query.query(params![device_id, first, last.unwrap_or(i64::MAX)])?;
        let mut n = 0;
        while let Some(r) = rows.next()? {
            let Some(kind) = Kind::of_code(r.get(4)?) else {
                continue;
            };
            let mut counts = [None; SLOTS];
            if kind == Kind::Sample {
                for (i, c) in counts.iter_mut().take(slots).enumerate() {
                    *c = r.get::<_, Option<i64>>(7 + i)?.map(|v| v as u32);
                }
            }
            let key: Option<String> = r.get(5)?;
            f(&Entry {
                id: r.get(0)?,
                boot_id: r.get(1)?,
                seq: r.get::<_, Option<i64>>(2)?.map(|s| s.max(0) as u64),
                t_ms: r.get::<_, i64>(3)?.max(0) as u64,
                kind,
                key: key.as_deref().and_then(Key::from_name),
                counts,
                press_id: r.get(6)?,
            });
            n += 1;
        }
        Ok(n)
    }

    /// Copies what the WAL holds back into the database, without blocking the writer,
    /// and keeps the WAL file from growing without end.
    pub fn checkpoint(&self) -> rusqlite::Result<()> {
        self.conn
            .query_row("PRAGMA wal_checkpoint(PASSIVE)", [], |_| Ok(()))?;
        Ok(())
    }
}

/// How many entries a device has.
pub async fn count(pool: &sqlx::SqlitePool, device_id: i64) -> sqlx::Result<i64> {
    sqlx::query_scalar("SELECT COUNT(*) FROM device_log WHERE device_id = $1")
        .bind(device_id)
        .fetch_one(pool)
        .await
}

/// A device warning.
#[derive(Debug, Clone, sqlx::FromRow, serde::Serialize, schemars::JsonSchema)]
pub struct DeviceWarning {
    /// `seq_gap`.
    pub code: String,
    /// What happened.
    pub message: String,
    /// When, ms since the epoch.
    pub at_ms: i64,
}

/// A device's latest warnings, newest first.
pub async fn warnings(
    pool: &sqlx::SqlitePool,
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

    #[test]
    fn an_office_readers_statements_stop_at_its_budget() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("log.db");
        drop(Connection::open(&path).expect("create"));
        // A query without end (a recursive count) is interrupted once the budget is spent.
        let db = LogDb::reader_for(&path, Duration::from_millis(300)).expect("reader");
        let started = std::time::Instant::now();
        let endless = db.conn.query_row(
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
        let one: i64 = plain
            .conn
            .query_row("SELECT 1", [], |r| r.get(0))
            .expect("runs");
        assert_eq!(one, 1);
    }
}
