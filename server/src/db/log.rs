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
use rusqlite::{Connection, OpenFlags, params};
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
    /// The error of a rejected frame, or the client's id of a key pressed from the office
    /// or the cab page.
    pub note: Option<String>,
    /// What the rate controller got as a result of it ([`Entry::controller`]).
    pub controller: Option<String>,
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
    /// The client's id of a key pressed from the office or the cab page (other notes
    /// are not read back).
    pub press_id: Option<String>,
    /// What the rate controller got as a result of it: `None` the command the server
    /// computed (a protocol-1 message in time, an office key, rows from before this
    /// column), `held` nothing (a protocol-1 message from a backlog), or what a
    /// protocol-2 bridge reported: `unchanged` or the command as JSON.
    pub controller: Option<String>,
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
                Kind::Key => e.note.clone(),
                _ => None,
            },
            controller: e.controller.clone(),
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
    Db(#[from] LogError),
}

/// A failure of the log's connection.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// SQLite failed.
    #[error(transparent)]
    Sqlite(#[from] rusqlite::Error),
    /// PostgreSQL failed.
    #[error(transparent)]
    Postgres(#[from] sqlx::Error),
    /// An office reader's budget ran out ([`LogDb::reader_for`]).
    #[error("interrupted: the time budget ran out")]
    Interrupted,
    /// A column held another type than the statement's reader expected.
    #[error("log row: column {0} is not {1}")]
    Type(usize, &'static str),
}

impl From<rusqlite::types::FromSqlError> for LogError {
    fn from(e: rusqlite::types::FromSqlError) -> LogError {
        LogError::Sqlite(e.into())
    }
}

impl LogError {
    /// Whether a statement stopped because its reader's budget ran out.
    pub fn interrupted(&self) -> bool {
        match self {
            LogError::Interrupted => true,
            LogError::Sqlite(e) => {
                e.sqlite_error_code() == Some(rusqlite::ErrorCode::OperationInterrupted)
            }
            _ => false,
        }
    }
}

/// What the log's connection answers.
pub type LogResult<T> = Result<T, LogError>;

/// A parameter or column of the log connection's statements, typed even when null (so
/// PostgreSQL knows a null's type).
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// An integer.
    Int(Option<i64>),
    /// A real.
    Real(Option<f64>),
    /// Text.
    Text(Option<String>),
}

impl From<i64> for Value {
    fn from(v: i64) -> Value {
        Value::Int(Some(v))
    }
}

impl From<Option<i64>> for Value {
    fn from(v: Option<i64>) -> Value {
        Value::Int(v)
    }
}

impl From<Option<f64>> for Value {
    fn from(v: Option<f64>) -> Value {
        Value::Real(v)
    }
}

impl From<&str> for Value {
    fn from(v: &str) -> Value {
        Value::Text(Some(v.to_string()))
    }
}

impl From<Option<&str>> for Value {
    fn from(v: Option<&str>) -> Value {
        Value::Text(v.map(str::to_string))
    }
}

/// A row the log's connection read.
#[derive(Debug, Clone)]
pub struct Row(Vec<Value>);

impl Row {
    /// Column `i`, an integer or null.
    pub fn opt_int(&self, i: usize) -> LogResult<Option<i64>> {
        match self.0.get(i) {
            Some(Value::Int(v)) => Ok(*v),
            Some(Value::Real(None) | Value::Text(None)) => Ok(None),
            _ => Err(LogError::Type(i, "an integer")),
        }
    }

    /// Column `i`, an integer.
    pub fn int(&self, i: usize) -> LogResult<i64> {
        self.opt_int(i)?.ok_or(LogError::Type(i, "an integer"))
    }

    /// Column `i`, a real or null (an integer is widened).
    pub fn opt_real(&self, i: usize) -> LogResult<Option<f64>> {
        match self.0.get(i) {
            Some(Value::Real(v)) => Ok(*v),
            Some(Value::Int(v)) => Ok(v.map(|v| v as f64)),
            Some(Value::Text(None)) => Ok(None),
            _ => Err(LogError::Type(i, "a real")),
        }
    }

    /// Column `i`, text or null.
    pub fn opt_text(&self, i: usize) -> LogResult<Option<String>> {
        match self.0.get(i) {
            Some(Value::Text(v)) => Ok(v.clone()),
            Some(Value::Int(None) | Value::Real(None)) => Ok(None),
            _ => Err(LogError::Type(i, "text")),
        }
    }

    /// Column `i`, text.
    pub fn text(&self, i: usize) -> LogResult<String> {
        self.opt_text(i)?.ok_or(LogError::Type(i, "text"))
    }
}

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

/// PostgreSQL for a synchronous thread: the server's pool, driven by its runtime.
#[derive(Debug)]
struct Pg {
    pool: sqlx::PgPool,
    runtime: tokio::runtime::Handle,
    /// When an office reader's statements stop.
    deadline: Option<std::time::Instant>,
    /// The server's claim, when this is its log writer: every statement goes through the
    /// connection holding it, so once the claim is lost nothing more is stored.
    claim: Option<super::ClaimConnection>,
}

impl Pg {
    /// Runs `work` on a connection: the claim's for the server's log writer, else one of
    /// the pool's.
    fn with<T>(
        &self,
        work: impl AsyncFnOnce(&mut sqlx::PgConnection) -> LogResult<T>,
    ) -> LogResult<T> {
        self.run(async {
            match &self.claim {
                Some(claim) => work(&mut *claim.lock().await).await,
                None => work(&mut *self.pool.acquire().await?).await,
            }
        })
    }

    /// Runs `work` to its end, or to the reader's deadline.
    fn run<T>(&self, work: impl std::future::Future<Output = LogResult<T>>) -> LogResult<T> {
        match self.deadline {
            None => self.runtime.block_on(work),
            Some(deadline) => self.runtime.block_on(async {
                tokio::time::timeout_at(deadline.into(), work)
                    .await
                    .unwrap_or(Err(LogError::Interrupted))
            }),
        }
    }
}

/// `sql` with PostgreSQL's placeholders `$1` written as SQLite's numbered `?1`.
fn numbered(sql: &str) -> String {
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

fn sqlite_row(r: &rusqlite::Row, columns: usize) -> rusqlite::Result<Row> {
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

fn postgres_row(r: &sqlx::postgres::PgRow) -> LogResult<Row> {
    use sqlx::{Column as _, Row as _, TypeInfo as _};
    let mut values = Vec::with_capacity(r.columns().len());
    for (i, column) in r.columns().iter().enumerate() {
        values.push(match column.type_info().name() {
            "INT8" => Value::Int(r.try_get(i)?),
            "INT4" => Value::Int(r.try_get::<Option<i32>, _>(i)?.map(i64::from)),
            "INT2" => Value::Int(r.try_get::<Option<i16>, _>(i)?.map(i64::from)),
            "BOOL" => Value::Int(r.try_get::<Option<bool>, _>(i)?.map(i64::from)),
            "FLOAT8" => Value::Real(r.try_get(i)?),
            "FLOAT4" => Value::Real(r.try_get::<Option<f32>, _>(i)?.map(f64::from)),
            _ => Value::Text(r.try_get(i)?),
        });
    }
    Ok(Row(values))
}

/// `sql` with `params` bound, for PostgreSQL.
fn postgres_query<'q>(
    sql: &'q str,
    params: &'q [Value],
) -> sqlx::query::Query<'q, sqlx::Postgres, sqlx::postgres::PgArguments> {
    let mut query = sqlx::query(sql);
    for p in params {
        query = match p {
            Value::Int(v) => query.bind(*v),
            Value::Real(v) => query.bind(*v),
            Value::Text(v) => query.bind(v.as_deref()),
        };
    }
    query
}

/// The insert of a key or rejected frame.
const INSERT_OTHER: &str = "INSERT INTO device_log (device_id, boot_id, seq, t_ms, kind, key, note, \
     controller, received_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)";

/// The insert of a sample whose counts fill the first `slots` columns: only those are
/// bound (the rest stay NULL), as a plain program would write it.
fn insert_sample(slots: usize) -> String {
    let columns: Vec<String> = (0..slots).map(|i| format!("c{i}")).collect();
    let values: Vec<String> = (0..slots).map(|i| format!("?{}", i + 6)).collect();
    format!(
        "INSERT INTO device_log (device_id, boot_id, seq, t_ms, kind, {}, controller, received_ms) \
         VALUES (?1, ?2, ?3, ?4, ?5, {}, ?{}, ?{})",
        columns.join(", "),
        values.join(", "),
        slots + 6,
        slots + 7
    )
}

/// A batch of log rows and the warnings it raised on PostgreSQL: one statement of arrays,
/// so one round trip and one commit however many rows (a statement is a transaction of
/// its own; the warnings' insert is a data-modifying `WITH`, which runs whether or not it
/// is read). The ids come from one sequence in the order of `u.o`, the rows' order: the
/// sort is below the insert in the plan, so each row draws its id after it.
const INSERT_BATCH: &str = "WITH warned AS (INSERT INTO device_warnings (device_id, code, message, at_ms) \
     SELECT w.d, w.c, w.m, $16 FROM UNNEST($17::int8[], $18::text[], $19::text[]) AS w(d, c, m)) \
     INSERT INTO device_log (device_id, boot_id, seq, t_ms, kind, key, \
     c0, c1, c2, c3, c4, c5, c6, c7, note, controller, received_ms) \
     SELECT u.d, u.b, u.s, u.t, u.k, u.key, u.c0, u.c1, u.c2, u.c3, u.c4, u.c5, u.c6, u.c7, u.n, u.g, $16 \
     FROM UNNEST($1::int8[], $2::int8[], $3::int8[], $4::int8[], $5::int8[], $6::text[], \
     $7::int8[], $8::int8[], $9::int8[], $10::int8[], $11::int8[], $12::int8[], $13::int8[], \
     $14::int8[], $15::text[], $20::text[]) WITH ORDINALITY \
     AS u(d, b, s, t, k, key, c0, c1, c2, c3, c4, c5, c6, c7, n, g, o) ORDER BY u.o RETURNING id";

/// The insert of a device warning.
const INSERT_WARNING: &str =
    "INSERT INTO device_warnings (device_id, code, message, at_ms) VALUES ($1, $2, $3, $4)";

/// The columns a scan reads, before the count columns it needs.
const SCANNED: &str = "id, boot_id, seq, t_ms, kind, CASE WHEN kind = 2 THEN key END, \
     CASE WHEN kind = 2 THEN note END, controller";

fn seq_value(seq: Option<u64>) -> Option<i64> {
    // The session refuses seqs of 2^63 and above, so every stored one fits.
    seq.and_then(|s| i64::try_from(s).ok())
}

impl LogDb {
    fn of(conn: Connection) -> LogDb {
        LogDb {
            conn: Conn::Sqlite(conn),
            sample_inserts: (1..=SLOTS).map(insert_sample).collect(),
        }
    }

    /// The log on PostgreSQL, through the server's pool; its statements run on `runtime`
    /// while the calling thread waits. `budget` limits an office reader, as
    /// [`LogDb::reader_for`] does on SQLite.
    pub fn postgres(
        pool: sqlx::PgPool,
        runtime: tokio::runtime::Handle,
        budget: Option<Duration>,
    ) -> LogDb {
        LogDb {
            conn: Conn::Postgres(Pg {
                pool,
                runtime,
                deadline: budget.map(|b| std::time::Instant::now() + b),
                claim: None,
            }),
            sample_inserts: Vec::new(),
        }
    }

    /// This log on PostgreSQL through the connection holding the server's `claim`: a
    /// server that lost its claim (a standby may serve already) has lost that connection
    /// too, so it stores nothing more, and its bridges are acked nothing more.
    pub fn through(mut self, claim: Option<super::ClaimConnection>) -> LogDb {
        if let Conn::Postgres(pg) = &mut self.conn {
            pg.claim = claim;
        }
        self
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

fn append_sqlite(
    conn: &mut Connection,
    sample_inserts: &[String],
    entries: &[NewEntry],
    warnings: &[NewWarning],
    now: i64,
) -> rusqlite::Result<Vec<i64>> {
    let tx = conn.transaction()?;
    let mut ids = Vec::with_capacity(entries.len());
    {
        let mut statements: [Option<rusqlite::CachedStatement>; SLOTS + 1] = Default::default();
        for e in entries {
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
            } else {
                insert.raw_bind_parameter(6, e.key.map(Key::as_str))?;
                insert.raw_bind_parameter(7, &e.note)?;
                insert.raw_bind_parameter(8, &e.controller)?;
                insert.raw_bind_parameter(9, now)?;
            }
            insert.raw_execute()?;
            ids.push(tx.last_insert_rowid());
        }
        let mut warn = tx.prepare_cached(&numbered(INSERT_WARNING))?;
        for w in warnings {
            warn.execute(params![w.device_id, w.code, w.message, now])?;
        }
    }
    tx.commit()?;
    Ok(ids)
}

async fn append_postgres(
    conn: &mut sqlx::PgConnection,
    entries: &[NewEntry],
    warnings: &[NewWarning],
    now: i64,
) -> LogResult<Vec<i64>> {
    let column = |f: &dyn Fn(&NewEntry) -> Option<i64>| -> Vec<Option<i64>> {
        entries.iter().map(f).collect()
    };
    let count = |slot: usize| column(&|e| e.counts[slot].map(i64::from));
    let mut ids: Vec<i64> = sqlx::query_scalar(INSERT_BATCH)
        .bind(column(&|e| Some(e.device_id)))
        .bind(column(&|e| e.boot_id))
        .bind(column(&|e| seq_value(e.seq)))
        .bind(column(&|e| Some(e.t_ms as i64)))
        .bind(column(&|e| Some(e.kind.code())))
        .bind(
            entries
                .iter()
                .map(|e| e.key.map(|k| k.as_str().to_string()))
                .collect::<Vec<_>>(),
        )
        .bind(count(0))
        .bind(count(1))
        .bind(count(2))
        .bind(count(3))
        .bind(count(4))
        .bind(count(5))
        .bind(count(6))
        .bind(count(7))
        .bind(entries.iter().map(|e| e.note.clone()).collect::<Vec<_>>())
        .bind(now)
        .bind(warnings.iter().map(|w| w.device_id).collect::<Vec<_>>())
        .bind(warnings.iter().map(|w| w.code).collect::<Vec<_>>())
        .bind(
            warnings
                .iter()
                .map(|w| w.message.as_str())
                .collect::<Vec<_>>(),
        )
        .bind(
            entries
                .iter()
                .map(|e| e.controller.clone())
                .collect::<Vec<_>>(),
        )
        .fetch_all(&mut *conn)
        .await?;
    // One statement draws its ids from the sequence in the order it inserts, which is the
    // order of the entries.
    ids.sort_unstable();
    Ok(ids)
}

fn scan_sqlite(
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

async fn scan_postgres(
    conn: &mut sqlx::PgConnection,
    sql: &str,
    slots: usize,
    (device_id, first, last): (i64, i64, i64),
    mut f: impl FnMut(&Entry),
) -> LogResult<u64> {
    use futures_util::TryStreamExt as _;
    use sqlx::Row as _;
    let mut rows = sqlx::query(sql)
        .bind(device_id)
        .bind(first)
        .bind(last)
        .fetch(&mut *conn);
    let mut n = 0;
    while let Some(r) = rows.try_next().await? {
        let Some(kind) = Kind::of_code(r.try_get(4)?) else {
            continue;
        };
        let mut counts = [None; SLOTS];
        if kind == Kind::Sample {
            for (i, c) in counts.iter_mut().take(slots).enumerate() {
                *c = r.try_get::<Option<i64>, _>(8 + i)?.map(|v| v as u32);
            }
        }
        let key: Option<String> = r.try_get(5)?;
        f(&Entry {
            id: r.try_get(0)?,
            boot_id: r.try_get(1)?,
            seq: r.try_get::<Option<i64>, _>(2)?.map(|s| s.max(0) as u64),
            t_ms: r.try_get::<i64, _>(3)?.max(0) as u64,
            kind,
            key: key.as_deref().and_then(Key::from_name),
            counts,
            press_id: r.try_get(6)?,
            controller: r.try_get(7)?,
        });
        n += 1;
    }
    Ok(n)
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
