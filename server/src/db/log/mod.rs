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
//! Chunks (`log_chunks`, [`chunks`]): a ten-hour job's rows still cost some 0.5 µs each
//! to read, which made a recompute or a restart's replay a few hundred milliseconds, so
//! the log writer also keeps a compact copy. As [`LogDb::append`] stores a batch, it
//! writes each entry ([`Entry::stored`], exactly what a scan reads) into its device's
//! builder, and a builder of [`CHUNK_ENTRIES`] entries is stored as one blob in the
//! batch's transaction, once a count of the rows in its range shows the chunk holds every
//! one of them. The rows stay the record: a chunk is a copy, dropped whenever in doubt (a
//! failed transaction drops the builders it touched, a count that differs drops the
//! chunk, [`LogDb::forget_device`] drops one on request), and never read in place of rows
//! it does not cover. [`LogDb::scan`] walks a device's chunks in id order, reading rows
//! for what lies before, between or after them, and decoding each chunk's entries in the
//! range asked for: the same entries in the same order as the rows alone would give.
//!
//! Its parts: [`types`] (what is stored and read, the same on both databases),
//! [`chain`] (each row's hash, linking it to the device's row before),
//! [`chunks`] (the chunks' encoding and builders), [`sqlite`] (the `rusqlite` side) and
//! [`postgres`] (the sqlx side); [`LogDb`] here runs each statement on the one its
//! connection is.

pub mod chain;
mod chunks;
mod postgres;
mod sqlite;
mod types;

pub use chunks::CHUNK_ENTRIES;

pub use types::{
    Boot, BootError, Counts, DeviceWarning, Entry, Kind, LogError, LogResult, NewEntry, NewWarning,
    Row, SLOTS, Value,
};

use super::now_ms;
use chunks::{Builders, Chunk};
use postgres::{
    Pg, append_chunked, chunk_page_postgres, postgres_query, postgres_row, scan_postgres,
};
use rusqlite::Connection;
use sqlite::{append_sqlite, chunk_page_sqlite, numbered, scan_sqlite, sqlite_row};

/// A connection to the log: read-write for the log writer, read-only for scans.
#[derive(Debug)]
pub struct LogDb {
    conn: Conn,
    /// `insert_sample(i + 1)`, for each number of count columns (SQLite).
    sample_inserts: Vec<String>,
    /// The log writer's chunks being written, one per device, each at most
    /// [`CHUNK_ENTRIES`] entries (some 10 KB); empty on a reader.
    builders: Builders,
    /// When an office reader's scans stop, checked between chunks.
    deadline: Option<std::time::Instant>,
    /// The log writer's chain heads, each device's latest hash ([`chain`]).
    heads: chain::Heads,
    /// Whether rows are stored with their hashes: always, but in the benchmark that
    /// prices the chain ([`LogDb::set_chained`]).
    chained: bool,
}

/// How many chunks a scan loads at once: some 600 KB of samples. The unit tests take two
/// at a time, so their few chunks already span pages.
const CHUNK_PAGE_LEN: i64 = if cfg!(test) { 2 } else { 64 };

/// How many rows a device has in a range of ids: a chunk must hold every one.
const COUNT_RANGE: &str =
    "SELECT COUNT(*) FROM device_log WHERE device_id = $1 AND id >= $2 AND id <= $3";

/// A chunk stored, unless one starts at the same id already.
const INSERT_CHUNK: &str = "INSERT INTO log_chunks (device_id, first_id, last_id, entries, data) \
     VALUES ($1, $2, $3, $4, $5) ON CONFLICT DO NOTHING";

/// A page of a device's chunks, by first id: from the last one starting at or before
/// `$2` (which may hold it) to those starting at `$3`. One statement, so a scan of a
/// job's latest entries costs one round trip more than its rows alone.
const CHUNK_PAGE: &str = "SELECT first_id, last_id, entries, data FROM log_chunks \
     WHERE device_id = $1 AND first_id <= $3 AND first_id >= COALESCE((SELECT first_id \
     FROM log_chunks WHERE device_id = $1 AND first_id <= $2 ORDER BY first_id DESC LIMIT 1), $2) \
     ORDER BY first_id LIMIT $4";

/// What the chunks hold, over all devices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkStats {
    /// How many chunks.
    pub chunks: i64,
    /// How many entries they hold.
    pub entries: i64,
    /// How many bytes their entries take.
    pub bytes: i64,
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
    /// Whether this is the log on PostgreSQL.
    pub(super) fn is_postgres(&self) -> bool {
        matches!(self.conn, Conn::Postgres(_))
    }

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
    /// of it. Answers each entry's position. The entries join their devices' chunks, and
    /// the chunks they fill are stored in the same transaction; when it fails, the
    /// chunks being written of every device in the batch are dropped.
    ///
    /// Each row carries its hash in its device's chain ([`chain`]), linked to the head
    /// this writer last stored for the device, or, for a device it has not stored for
    /// yet, to the device's latest row, read first.
    pub fn append(&mut self, entries: &[NewEntry], warnings: &[NewWarning]) -> LogResult<Vec<i64>> {
        let now = now_ms();
        if !self.chained {
            return self.store(entries, &vec![None; entries.len()], warnings, now);
        }
        for device_id in self.heads.unknown(entries) {
            let head = chain::head(self, device_id)?;
            self.heads.learn(device_id, head);
        }
        let hashes = self.heads.link_batch(entries, now);
        let stored = self.store(entries, &hashes, warnings, now);
        if stored.is_err() {
            // Its devices' heads moved on to rows that are not stored: read them again.
            self.heads.forget(entries.iter().map(|e| e.device_id));
        }
        stored
    }

    /// Stores a batch with its rows' hashes ([`LogDb::append`]).
    fn store(
        &mut self,
        entries: &[NewEntry],
        hashes: &[Option<chain::Hash>],
        warnings: &[NewWarning],
        now: i64,
    ) -> LogResult<Vec<i64>> {
        let batch = (entries, hashes);
        let sample_inserts = &self.sample_inserts;
        let builders = &mut self.builders;
        let stored = match &mut self.conn {
            Conn::Sqlite(conn) => {
                append_sqlite(conn, sample_inserts, builders, batch, warnings, now)
                    .map_err(LogError::from)
            }
            Conn::Postgres(pg) => {
                pg.with(async |conn| append_chunked(conn, builders, batch, warnings, now).await)
            }
        };
        if stored.is_err() {
            // None of the batch's rows are stored, so what its builders took of it is not.
            self.builders.forget_batch(entries);
        }
        stored
    }

    /// Stores rows without their hashes when `chained` is false: only for the benchmark
    /// that prices the chain (docs/benchmarks.md). `wheelgrid verify` reports every row
    /// stored so after a chained one as a break.
    pub fn set_chained(&mut self, chained: bool) {
        self.chained = chained;
    }

    /// Drops a device's chunk being written, so the next entry this writer stores for it
    /// begins a new one, and its chain head, read again before its next row: for when
    /// another server may have stored the device's rows since (its lease moved and came
    /// back). Its entries so far are read from their rows.
    pub fn forget_device(&mut self, device_id: i64) {
        self.builders.forget(device_id);
        self.heads.forget([device_id]);
    }

    /// What the chunks hold, over all devices.
    pub fn chunk_stats(&self) -> LogResult<ChunkStats> {
        let row = self
            .row(
                "SELECT COUNT(*), CAST(COALESCE(SUM(entries), 0) AS BIGINT), \
                 CAST(COALESCE(SUM(LENGTH(data)), 0) AS BIGINT) FROM log_chunks",
                &[],
            )?
            .ok_or(LogError::Type(0, "a count"))?;
        Ok(ChunkStats {
            chunks: row.int(0)?,
            entries: row.int(1)?,
            bytes: row.int(2)?,
        })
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
    /// long the job. Where the device's chunks cover the range they are read, and its
    /// rows elsewhere; a chunk that does not read back as stored is read from its rows.
    pub fn scan(
        &self,
        device_id: i64,
        first: i64,
        last: Option<i64>,
        mut f: impl FnMut(&Entry),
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
        let rows = format!(
            "SELECT {SCANNED}, {} FROM device_log WHERE device_id = $1 AND id >= $2 AND id <= $3 ORDER BY id",
            counts.join(", ")
        );
        let last = last.unwrap_or(i64::MAX);
        let scan = Scan {
            db: self,
            device_id,
            rows: &rows,
            slots,
        };
        // The lowest id not read yet.
        let mut next = first;
        let mut n = 0;
        let mut decoded = Vec::new();
        while next <= last {
            // Each page but the first begins with the chunk read last, which is skipped:
            // every other one moves `next` on, so the walk ends.
            let page = self.chunk_page(device_id, next, last)?;
            for chunk in &page {
                if chunk.last_id < next {
                    continue;
                }
                self.within_budget()?;
                if chunk.first_id > next {
                    n += scan.rows(next, chunk.first_id - 1, &mut f)?;
                }
                let to = chunk.last_id.min(last);
                n += scan.chunk(chunk, next.max(chunk.first_id), to, &mut decoded, &mut f)?;
                match to.checked_add(1) {
                    Some(after) => next = after,
                    None => return Ok(n),
                }
            }
            if (page.len() as i64) < CHUNK_PAGE_LEN {
                break;
            }
        }
        if next <= last {
            n += scan.rows(next, last, &mut f)?;
        }
        Ok(n)
    }

    /// [`LogDb::scan`], with the reading and decoding done by `reader` (another
    /// connection to the same log) on a thread of its own, a few hundred entries ahead of
    /// `f`: for a long log on a machine with a core to spare, as the server's start
    /// replaying its running jobs is.
    pub fn scan_ahead(
        reader: LogDb,
        device_id: i64,
        first: i64,
        last: Option<i64>,
        mut f: impl FnMut(&Entry),
    ) -> LogResult<u64> {
        /// Entries handed over at a time.
        const BATCH: usize = 512;
        let (ahead, batches) = std::sync::mpsc::sync_channel::<Vec<Entry>>(4);
        let (recycle, spent) = std::sync::mpsc::channel::<Vec<Entry>>();
        std::thread::scope(|scope| {
            let reading = std::thread::Builder::new()
                .name("log-ahead".into())
                .spawn_scoped(scope, move || {
                    let mut batch = Vec::with_capacity(BATCH);
                    let read = reader.scan(device_id, first, last, |e| {
                        batch.push(e.clone());
                        if batch.len() == BATCH {
                            let next = spent.try_recv().unwrap_or_default();
                            // The consumer only goes when this thread has ended.
                            let _ = ahead.send(std::mem::replace(&mut batch, next));
                        }
                    });
                    let _ = ahead.send(batch);
                    read
                })
                .map_err(|e| LogError::Thread(e.to_string()))?;
            for mut batch in batches {
                batch.iter().for_each(&mut f);
                batch.clear();
                let _ = recycle.send(batch);
            }
            reading
                .join()
                .map_err(|_| LogError::Thread("the log's reader panicked".into()))?
        })
    }

    /// Up to [`CHUNK_PAGE_LEN`] of a device's chunks that may hold ids from `from` to
    /// `last`, in order.
    fn chunk_page(&self, device_id: i64, from: i64, last: i64) -> LogResult<Vec<Chunk>> {
        let page = (device_id, from, last, CHUNK_PAGE_LEN);
        match &self.conn {
            Conn::Sqlite(conn) => Ok(chunk_page_sqlite(conn, page)?),
            Conn::Postgres(pg) => pg.with(async |conn| chunk_page_postgres(conn, page).await),
        }
    }

    /// Fails once an office reader's budget has run out.
    fn within_budget(&self) -> LogResult<()> {
        match self.deadline {
            Some(deadline) if std::time::Instant::now() >= deadline => Err(LogError::Interrupted),
            _ => Ok(()),
        }
    }

    /// Copies what the WAL holds back into the database, without blocking the writer or
    /// waiting for readers. Answers the frames the WAL held when it copied every one of
    /// them: the writer's next transaction may then start the WAL file again from its
    /// beginning (see `live::engine::WalRestart`). PostgreSQL does its own.
    pub fn checkpoint(&self) -> LogResult<Option<i64>> {
        match &self.conn {
            Conn::Sqlite(conn) => {
                // (busy, frames in the WAL, frames copied into the database)
                let (busy, frames, copied): (i64, i64, i64) =
                    conn.query_row("PRAGMA wal_checkpoint(PASSIVE)", [], |r| {
                        Ok((r.get(0)?, r.get(1)?, r.get(2)?))
                    })?;
                Ok((busy == 0 && frames > 0 && copied == frames).then_some(frames))
            }
            _ => Ok(None),
        }
    }
}

/// One scan's way of reading a device's rows and chunks.
struct Scan<'a> {
    db: &'a LogDb,
    device_id: i64,
    /// The rows' query.
    rows: &'a str,
    /// How many count columns it reads.
    slots: usize,
}

impl Scan<'_> {
    /// Calls `f` with the device's rows from id `first` to `last`; answers how many.
    fn rows(&self, first: i64, last: i64, f: &mut impl FnMut(&Entry)) -> LogResult<u64> {
        let range = (self.device_id, first, last);
        let (sql, slots) = (self.rows, self.slots);
        match &self.db.conn {
            Conn::Sqlite(conn) => Ok(scan_sqlite(conn, sql, slots, range, f)?),
            Conn::Postgres(pg) => {
                pg.with(async |conn| scan_postgres(conn, sql, slots, range, f).await)
            }
        }
    }

    /// Calls `f` with a chunk's entries from id `first` to `last`, or with the rows
    /// there when the chunk does not read back; answers how many.
    fn chunk(
        &self,
        chunk: &Chunk,
        first: i64,
        last: i64,
        decoded: &mut Vec<Entry>,
        f: &mut impl FnMut(&Entry),
    ) -> LogResult<u64> {
        if let Err(e) = chunks::decode(chunk, self.slots, decoded) {
            tracing::warn!(
                error = %e,
                device_id = self.device_id,
                first_id = chunk.first_id,
                "a log chunk does not read back: its rows are read instead"
            );
            return self.rows(first, last, f);
        }
        let mut n = 0;
        for e in decoded.iter().filter(|e| e.id >= first && e.id <= last) {
            f(e);
            n += 1;
        }
        Ok(n)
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
mod chunk_tests;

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
