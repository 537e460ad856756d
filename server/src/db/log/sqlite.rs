//! The log on SQLite, through `rusqlite`: the connections the log writer, the scans and
//! the checkpoints open, and a batch stored and a device's rows streamed with prepared
//! statements.

use super::chunks::{Builders, Chunk};
use super::{
    CHUNK_PAGE, COUNT_RANGE, Conn, Entry, INSERT_CHUNK, Kind, LogDb, NewEntry, NewWarning, Row,
    SLOTS, Value, seq_value,
};
use rusqlite::{Connection, OpenFlags, params};
use std::path::Path;
use std::time::Duration;
use wheelgrid_core::units::Key;

/// `sql` with PostgreSQL's placeholders `$1` written as SQLite's numbered `?1`.
pub(super) fn numbered(sql: &str) -> String {
    let mut out = String::with_capacity(sql.len());
    let mut chars = sql.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '$' && chars.peek().is_some_and(char::is_ascii_digit) {
            out.push('?');
        } else {
            out.push(c);
        }
    }
    out
}

impl rusqlite::ToSql for Value {
    fn to_sql(&self) -> rusqlite::Result<rusqlite::types::ToSqlOutput<'_>> {
        match self {
            Value::Int(v) => v.to_sql(),
            Value::Real(v) => v.to_sql(),
            Value::Text(v) => v.to_sql(),
        }
    }
}

pub(super) fn sqlite_row(r: &rusqlite::Row, columns: usize) -> rusqlite::Result<Row> {
    use rusqlite::types::ValueRef;
    let mut values = Vec::with_capacity(columns);
    for i in 0..columns {
        values.push(match r.get_ref(i)? {
            ValueRef::Null => Value::Text(None),
            ValueRef::Integer(v) => Value::Int(Some(v)),
            ValueRef::Real(v) => Value::Real(Some(v)),
            ValueRef::Text(t) | ValueRef::Blob(t) => {
                Value::Text(Some(String::from_utf8_lossy(t).into_owned()))
            }
        });
    }
    Ok(Row(values))
}

/// The insert of a key or rejected frame.
const INSERT_OTHER: &str = "INSERT INTO device_log (device_id, boot_id, seq, t_ms, kind, key, note, \
     controller, received_ms, hash) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)";

/// The insert of a sample whose counts fill the first `slots` columns: only those are
/// bound (the rest stay NULL), as a plain program would write it.
fn insert_sample(slots: usize) -> String {
    let columns: Vec<String> = (0..slots).map(|i| format!("c{i}")).collect();
    let values: Vec<String> = (0..slots).map(|i| format!("?{}", i + 6)).collect();
    format!(
        "INSERT INTO device_log (device_id, boot_id, seq, t_ms, kind, {}, controller, received_ms, \
         hash) VALUES (?1, ?2, ?3, ?4, ?5, {}, ?{}, ?{}, ?{})",
        columns.join(", "),
        values.join(", "),
        slots + 6,
        slots + 7,
        slots + 8
    )
}

/// The insert of a device warning.
const INSERT_WARNING: &str =
    "INSERT INTO device_warnings (device_id, code, message, at_ms) VALUES ($1, $2, $3, $4)";

impl LogDb {
    fn of(conn: Connection) -> LogDb {
        LogDb {
            conn: Conn::Sqlite(conn),
            sample_inserts: (1..=SLOTS).map(insert_sample).collect(),
            builders: Builders::default(),
            deadline: None,
            heads: Default::default(),
            chained: true,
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
        let mut db = LogDb::reader(path)?;
        let deadline = std::time::Instant::now() + budget;
        // Chunks are decoded between statements: the scan checks the deadline itself too.
        db.deadline = Some(deadline);
        if let Conn::Sqlite(conn) = &db.conn {
            conn.progress_handler(10_000, Some(move || std::time::Instant::now() >= deadline));
        }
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
}

/// Stores a batch with its rows' `hashes` and its warnings in one transaction, and the
/// chunks its entries fill (checked against the rows first, [`store_chunks_sqlite`]).
pub(super) fn append_sqlite(
    conn: &mut Connection,
    sample_inserts: &[String],
    builders: &mut Builders,
    (entries, hashes): (&[NewEntry], &[Option<super::chain::Hash>]),
    warnings: &[NewWarning],
    now: i64,
) -> rusqlite::Result<Vec<i64>> {
    let tx = conn.transaction()?;
    let mut ids = Vec::with_capacity(entries.len());
    {
        let mut statements: [Option<rusqlite::CachedStatement>; SLOTS + 1] = Default::default();
        for (e, hash) in entries.iter().zip(hashes) {
            let slots = e
                .counts
                .iter()
                .rposition(Option::is_some)
                .map_or(1, |i| i + 1);
            // Each statement is looked up once a batch, not once a row.
            let which = if e.kind == Kind::Sample {
                slots - 1
            } else {
                SLOTS
            };
            if statements[which].is_none() {
                let sql = sample_inserts
                    .get(which)
                    .map_or(INSERT_OTHER, String::as_str);
                statements[which] = Some(tx.prepare_cached(sql)?);
            }
            let Some(insert) = statements[which].as_mut() else {
                continue;
            };
            insert.raw_bind_parameter(1, e.device_id)?;
            insert.raw_bind_parameter(2, e.boot_id)?;
            insert.raw_bind_parameter(3, seq_value(e.seq))?;
            insert.raw_bind_parameter(4, e.t_ms as i64)?;
            insert.raw_bind_parameter(5, e.kind.code())?;
            if e.kind == Kind::Sample {
                for (i, count) in e.counts.iter().take(slots).enumerate() {
                    insert.raw_bind_parameter(6 + i, count)?;
                }
                insert.raw_bind_parameter(6 + slots, &e.controller)?;
                insert.raw_bind_parameter(7 + slots, now)?;
                insert.raw_bind_parameter(8 + slots, hash.as_ref().map(|h| &h[..]))?;
            } else {
                insert.raw_bind_parameter(6, e.key.map(Key::as_str))?;
                insert.raw_bind_parameter(7, &e.note)?;
                insert.raw_bind_parameter(8, &e.controller)?;
                insert.raw_bind_parameter(9, now)?;
                insert.raw_bind_parameter(10, hash.as_ref().map(|h| &h[..]))?;
            }
            insert.raw_execute()?;
            ids.push(tx.last_insert_rowid());
        }
        let full = builders.extend(entries, &ids);
        store_chunks_sqlite(&tx, full, builders);
        let mut warn = tx.prepare_cached(&numbered(INSERT_WARNING))?;
        for w in warnings {
            warn.execute(params![w.device_id, w.code.as_str(), w.message, now])?;
        }
    }
    tx.commit()?;
    Ok(ids)
}

/// Stores filled chunks in the batch's transaction, each only if its device has exactly
/// its entries' number of rows in its range (another connection may have stored one of
/// the device's rows between them); a chunk that is not stored drops its device's
/// builder. A failure here fails no row: SQLite undoes the one statement.
fn store_chunks_sqlite(tx: &rusqlite::Transaction, full: Vec<Chunk>, builders: &mut Builders) {
    for chunk in full {
        let stored = (|| -> rusqlite::Result<bool> {
            let rows: i64 = tx.prepare_cached(&numbered(COUNT_RANGE))?.query_row(
                params![chunk.device_id, chunk.first_id, chunk.last_id],
                |r| r.get(0),
            )?;
            if !chunk.holds_all(rows) {
                return Ok(false);
            }
            let inserted = tx
                .prepare_cached(&numbered(INSERT_CHUNK))?
                .execute(params![
                    chunk.device_id,
                    chunk.first_id,
                    chunk.last_id,
                    chunk.entries,
                    chunk.data
                ])?;
            if inserted == 0 {
                tracing::debug!(
                    device_id = chunk.device_id,
                    "a log chunk dropped: one is stored there"
                );
            }
            Ok(inserted == 1)
        })();
        match stored {
            Ok(true) => {}
            Ok(false) => builders.forget(chunk.device_id),
            Err(e) => {
                tracing::warn!(error = %e, device_id = chunk.device_id, "storing a log chunk failed");
                builders.forget(chunk.device_id);
            }
        }
    }
}

/// Up to `limit` of a device's chunks that may hold ids from `from` to `last`, in order.
pub(super) fn chunk_page_sqlite(
    conn: &Connection,
    (device_id, from, last, limit): (i64, i64, i64, i64),
) -> rusqlite::Result<Vec<Chunk>> {
    let mut query = conn.prepare_cached(&numbered(CHUNK_PAGE))?;
    let chunks = query.query_map(params![device_id, from, last, limit], |r| {
        Ok(Chunk {
            device_id,
            first_id: r.get(0)?,
            last_id: r.get(1)?,
            // A count that is no count reads as an empty chunk, which is refused.
            entries: u32::try_from(r.get::<_, i64>(2)?).unwrap_or(0),
            data: r.get(3)?,
        })
    })?;
    chunks.collect()
}

pub(super) fn scan_sqlite(
    conn: &Connection,
    sql: &str,
    slots: usize,
    (device_id, first, last): (i64, i64, i64),
    mut f: impl FnMut(&Entry),
) -> rusqlite::Result<u64> {
    let mut query = conn.prepare_cached(&numbered(sql))?;
    let mut rows = query.query(params![device_id, first, last])?;
    let mut n = 0;
    while let Some(r) = rows.next()? {
        let Some(kind) = Kind::of_code(r.get(4)?) else {
            continue;
        };
        let mut counts = [None; SLOTS];
        if kind == Kind::Sample {
            for (i, c) in counts.iter_mut().take(slots).enumerate() {
                *c = r.get::<_, Option<i64>>(8 + i)?.map(|v| v as u32);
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
            controller: r.get(7)?,
        });
        n += 1;
    }
    Ok(n)
}
