//! The log's own types, the same on SQLite and PostgreSQL: what is stored (an entry, a
//! boot, a warning), what a statement binds and answers ([`Value`], [`Row`]), and its
//! errors.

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
    pub(super) fn code(self) -> i64 {
        match self {
            Kind::Sample => 1,
            Kind::Key => 2,
            Kind::Rejected => 3,
        }
    }

    pub(super) fn of_code(code: i64) -> Option<Kind> {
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

impl NewEntry {
    /// A bridge's sample of `boot`, as a bridge sends it.
    pub fn sample(device_id: i64, boot_id: i64, seq: u64, t_ms: u64, counts: Counts) -> NewEntry {
        NewEntry {
            device_id,
            boot_id: Some(boot_id),
            seq: Some(seq),
            t_ms,
            kind: Kind::Sample,
            key: None,
            counts,
            note: None,
            controller: None,
        }
    }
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
    /// The entry a stored [`NewEntry`] became, exactly as [`super::LogDb::scan`] reads it
    /// back: a key and a press id only on a key, counts only on a sample, a seq a row
    /// cannot hold as none, a clock past `i64` as a row keeps it. (A scan also leaves out
    /// counts in slots no boot of the device names, which a session never fills.)
    pub fn stored(id: i64, e: &NewEntry) -> Entry {
        let key = e.kind == Kind::Key;
        Entry {
            id,
            boot_id: e.boot_id,
            seq: super::seq_value(e.seq).map(|s| s as u64),
            t_ms: (e.t_ms as i64).max(0) as u64,
            kind: e.kind,
            key: e.key.filter(|_| key),
            counts: match e.kind {
                Kind::Sample => e.counts,
                _ => [None; SLOTS],
            },
            press_id: e.note.clone().filter(|_| key),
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
    pub code: wheelgrid_core::job::WarningCode,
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
    /// The thread reading ahead of a replay could not start or failed
    /// ([`super::LogDb::scan_ahead`]).
    #[error("the log's reading thread: {0}")]
    Thread(String),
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

    /// Whether a statement broke a unique key: a row with its key is stored already.
    pub fn is_unique_violation(&self) -> bool {
        match self {
            LogError::Sqlite(rusqlite::Error::SqliteFailure(e, _)) => {
                e.extended_code == rusqlite::ffi::SQLITE_CONSTRAINT_PRIMARYKEY
                    || e.extended_code == rusqlite::ffi::SQLITE_CONSTRAINT_UNIQUE
            }
            LogError::Postgres(sqlx::Error::Database(e)) => e.code().as_deref() == Some("23505"),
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
pub struct Row(pub(super) Vec<Value>);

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
