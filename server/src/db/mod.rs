//! The database: the only place SQL lives.
//!
//! SQLite through sqlx, in WAL mode with foreign keys on. Writes go through a pool of
//! exactly one connection — SQLite has one writer at a time anyway, and queueing in the
//! pool is fairer than `SQLITE_BUSY` retries — while reads use a small pool of read-only
//! connections that WAL lets run beside the writer. One file per table or aggregate;
//! queries are checked at run time (`query_as` + `FromRow`), so a fresh clone builds with
//! no database, and every query is exercised by a test.

pub mod calibrations;
pub mod devices;
pub mod fields;
pub mod implements;
pub mod jobs;
pub mod log;
pub mod prescriptions;
pub mod sessions;
pub mod tokens;
pub mod users;

use anyhow::Context;
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous,
};
use std::path::PathBuf;
use std::str::FromStr;
use std::time::Duration;

/// Stored data that fails the checks it passed when it was written: a bug or a damaged
/// file, never the client's fault (answered 500, the detail logged). The one error of
/// every conversion from a row to a domain type.
#[derive(Debug, thiserror::Error)]
#[error("stored {what} {id} is corrupt: {detail}")]
pub struct Corrupt {
    /// What kind of row: `field`, `implement`, `job`, ...
    pub what: &'static str,
    /// Its id.
    pub id: i64,
    /// What is wrong with it.
    pub detail: String,
}

impl Corrupt {
    /// The row `what` `id` is corrupt because of `detail`.
    pub fn new(what: &'static str, id: i64, detail: impl std::fmt::Display) -> Corrupt {
        Corrupt {
            what,
            id,
            detail: detail.to_string(),
        }
    }
}

/// The migrations in `migrations/`, embedded in the binary.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations");

/// How many read-only connections serve reads.
const READ_CONNECTIONS: u32 = 4;

/// The database's two pools, and its file for the log's own connections (`log`).
#[derive(Debug, Clone)]
pub struct Db {
    /// The single writer of everything but the live tables.
    pub write: SqlitePool,
    /// Read-only connections.
    pub read: SqlitePool,
    /// The database file.
    pub path: PathBuf,
}

/// Turns `WHEELGRID_DATABASE_URL` into connection options: `sqlite://path`, `sqlite:path`
/// or a bare path.
fn options(url: &str) -> anyhow::Result<SqliteConnectOptions> {
    let url = if url.starts_with("sqlite:") {
        url.to_string()
    } else {
        format!("sqlite://{url}")
    };
    let options =
        SqliteConnectOptions::from_str(&url).with_context(|| format!("database URL '{url}'"))?;
    Ok(options
        .foreign_keys(true)
        .journal_mode(SqliteJournalMode::Wal)
        // FULL: a transaction that committed survives a power cut, not only a crash, which
        // is what an ack to a bridge promises.
        .synchronous(SqliteSynchronous::Full)
        .busy_timeout(Duration::from_secs(5))
        // 1 KiB pages for a new database (an existing one keeps its own): a commit writes
        // every page it touched in full, and the device log's index touches one page per
        // device in the commit, so smaller pages mean less to write for each message.
        .page_size(1024))
}

/// `path` with `suffix` added to its file name (`wheelgrid.db-wal`).
fn suffixed(path: &std::path::Path, suffix: &str) -> std::path::PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(suffix);
    name.into()
}

/// Makes `path` readable and writable by its owner only: creates it so (when `create`
/// and missing) or changes it (when it exists).
fn private_file(path: &std::path::Path, create: bool) -> std::io::Result<()> {
    match std::fs::metadata(path) {
        Ok(_) => set_private(path),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound && create => std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(false)
            .mode_private()
            .open(path)
            .map(|_| ()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
    }
}

#[cfg(unix)]
fn set_private(path: &std::path::Path) -> std::io::Result<()> {
    use std::os::unix::fs::PermissionsExt as _;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600))
}

#[cfg(not(unix))]
fn set_private(_: &std::path::Path) -> std::io::Result<()> {
    Ok(())
}

/// Opening a file owner-only where the system has modes.
trait ModePrivate {
    fn mode_private(&mut self) -> &mut Self;
}

impl ModePrivate for std::fs::OpenOptions {
    #[cfg(unix)]
    fn mode_private(&mut self) -> &mut Self {
        use std::os::unix::fs::OpenOptionsExt as _;
        self.mode(0o600)
    }
    #[cfg(not(unix))]
    fn mode_private(&mut self) -> &mut Self {
        self
    }
}

impl Db {
    /// Opens (creating the file if needed) and migrates the database.
    pub async fn open(url: &str) -> anyhow::Result<Db> {
        let base = options(url)?;
        // Owner-only, before SQLite first opens it: its WAL and shared-memory files take
        // the database file's mode.
        let file = base.get_filename().to_path_buf();
        if file.as_os_str() != ":memory:" {
            for path in [
                file.clone(),
                suffixed(&file, "-wal"),
                suffixed(&file, "-shm"),
            ] {
                private_file(&path, path == file).with_context(|| {
                    format!("making {} readable by its owner only", path.display())
                })?;
            }
        }
        let write = SqlitePoolOptions::new()
            .max_connections(1)
            .connect_with(base.clone().create_if_missing(true))
            .await
            .with_context(|| format!("opening the database {url}"))?;
        MIGRATOR
            .run(&write)
            .await
            .context("migrating the database")?;
        let path = base.get_filename().to_path_buf();
        let read = SqlitePoolOptions::new()
            .max_connections(READ_CONNECTIONS)
            .connect_with(base.read_only(true))
            .await
            .context("opening read connections")?;
        Ok(Db { write, read, path })
    }

    /// A consistent copy of the live database at `path`, taken while it serves.
    ///
    /// `VACUUM INTO` reads one snapshot of the database and writes a compact new file; in
    /// WAL mode writers carry on meanwhile. The target must not exist.
    pub async fn backup(&self, path: &str) -> anyhow::Result<()> {
        // An empty owner-only file, which VACUUM INTO fills: a copy is as private as the
        // database.
        std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode_private()
            .open(path)
            .with_context(|| format!("creating the backup {path}"))?;
        sqlx::query("VACUUM INTO $1")
            .bind(path)
            .execute(&self.read)
            .await
            .context("VACUUM INTO")?;
        Ok(())
    }

    /// Answers once the database does.
    pub async fn ping(&self) -> sqlx::Result<()> {
        sqlx::query("SELECT 1").execute(&self.read).await?;
        Ok(())
    }

    /// Closes both pools, waiting for queries in flight.
    pub async fn close(&self) {
        self.write.close().await;
        self.read.close().await;
    }
}

/// Milliseconds since the Unix epoch: how every timestamp is stored.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// The tables whose rows a farmer tells apart by name, so no two may share one.
#[derive(Debug, Clone, Copy)]
pub enum Named {
    /// Fields.
    Fields,
    /// Implements.
    Implements,
    /// Devices whose token is not revoked (a revoked device's name may be used again).
    Devices,
    /// Calibration and validation setups.
    Calibrations,
}

/// Whether a row of `table` other than `except` is called `name`, ignoring case and
/// surrounding spaces.
pub async fn name_taken(
    pool: &SqlitePool,
    table: Named,
    name: &str,
    except: Option<i64>,
) -> sqlx::Result<bool> {
    let (table, only) = match table {
        Named::Fields => ("fields", ""),
        Named::Implements => ("implements", ""),
        Named::Devices => ("devices", " AND revoked_ms IS NULL"),
        Named::Calibrations => ("calibrations", ""),
    };
    sqlx::query_scalar(&format!(
        "SELECT COUNT(*) > 0 FROM {table} WHERE LOWER(TRIM(name)) = LOWER(TRIM($1)) AND id <> $2{only}"
    ))
    .bind(name)
    .bind(except.unwrap_or(0))
    .fetch_one(pool)
    .await
}

/// Whether an error is a foreign-key violation (a row still referenced elsewhere).
pub fn is_foreign_key_violation(e: &sqlx::Error) -> bool {
    matches!(e, sqlx::Error::Database(d) if d.message().contains("FOREIGN KEY"))
}
