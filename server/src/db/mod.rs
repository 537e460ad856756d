//! The database: the only place SQL lives.
//!
//! One farm keeps everything in one SQLite file; a fleet runs several servers on one
//! PostgreSQL database (`docs/deploy.md`). `WHEELGRID_DATABASE_URL` picks: `postgres://`
//! or `postgresql://` selects PostgreSQL, `sqlite:` or a bare path SQLite. The office's
//! queries go through sqlx's `Any` driver, so each is written once in SQL both read: `$1`
//! placeholders, `BIGINT` and `DOUBLE PRECISION` columns, integers 0/1 for flags, text for
//! JSON documents. Written for one database only: the migrations (`migrations/sqlite`,
//! `migrations/postgres`), the device log's batch inserts ([`log`]), SQLite's pragmas,
//! checkpoints and `VACUUM INTO` backup, and the fleet's tables and locks ([`fleet`]),
//! which only PostgreSQL has.
//!
//! On SQLite, writes go through a pool of exactly one connection — SQLite has one writer
//! at a time anyway, and queueing in the pool is fairer than `SQLITE_BUSY` retries — while
//! reads use a small pool of read-only connections that WAL lets run beside the writer.
//! On PostgreSQL both are one pool. One file per table or aggregate; queries are checked
//! at run time (`query_as` + `FromRow`), so a fresh clone builds with no database, and
//! every query is exercised by a test on both databases.

pub mod calibrations;
pub mod catch_tests;
pub mod devices;
pub mod fields;
pub mod fleet;
pub mod implements;
pub mod jobs;
pub mod log;
pub mod notes;
pub mod prescriptions;
pub mod products;
pub mod records;
pub mod seals;
pub mod sessions;
pub mod settings;
pub mod sign_in;
pub mod tokens;
pub mod users;

use anyhow::Context;
use sqlx::postgres::{PgPool, PgPoolOptions};
use sqlx::sqlite::SqliteConnectOptions;
use sqlx::{AnyPool, any::AnyPoolOptions};
use std::path::PathBuf;
use std::str::FromStr;
use std::sync::Arc;
use std::time::Duration;
use tokio_util::sync::CancellationToken;

/// The pool every office query takes.
pub type Pool = AnyPool;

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

/// SQLite's migrations, embedded in the binary.
pub static SQLITE_MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations/sqlite");
/// PostgreSQL's migrations, embedded in the binary.
pub static POSTGRES_MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations/postgres");

/// How many read-only connections serve reads on SQLite.
const READ_CONNECTIONS: u32 = 4;
/// How many connections a server keeps to PostgreSQL, for the office and the log.
const POSTGRES_CONNECTIONS: u32 = 16;

/// Who opens a [`Db`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Opening {
    /// A command beside a server (`token create`, `backup`, ...): no claim.
    Command,
    /// A server, which claims the database for as long as it runs; a `standby` waits for
    /// the claim for as long as it takes.
    Server {
        /// Wait for the serving server to stop rather than give up.
        standby: bool,
    },
}

/// What a second server on a claimed database is told.
fn claimed_elsewhere(shown: &str, what: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "another wheelgrid server is serving the database {shown}: one server at a time serves \
         {what} (docs/deploy.md; --standby waits for it to stop)"
    )
}

/// Tries `claim` every 100 ms: for a few seconds (a server killed a moment ago may still
/// hold it until its end is seen), or for as long as it takes for a `standby`.
async fn claim_with(
    standby: bool,
    mut claim: impl AsyncFnMut() -> anyhow::Result<bool>,
) -> anyhow::Result<bool> {
    let until = std::time::Instant::now() + CLAIM_WAIT;
    let mut told = false;
    loop {
        if claim().await? {
            return Ok(true);
        }
        if !standby && std::time::Instant::now() >= until {
            return Ok(false);
        }
        if standby && !told {
            tracing::info!(
                "standby: another server serves the database; taking over when it stops"
            );
            told = true;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Claims a SQLite database for this server: an exclusive lock on `FILE-server`, held
/// while the answered file is open (the system drops it when the process ends, however it
/// ends), so a second server or demo on the same file stops instead of writing the log
/// beside this one.
async fn claim_file(file: &std::path::Path, standby: bool) -> anyhow::Result<Arc<std::fs::File>> {
    let path = suffixed(file, "-server");
    let lock = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .mode_private()
        .open(&path)
        .with_context(|| format!("opening {}", path.display()))?;
    let claimed = claim_with(standby, async || {
        fs4::fs_std::FileExt::try_lock_exclusive(&lock)
            .with_context(|| format!("locking {}", path.display()))
    })
    .await?;
    if !claimed {
        return Err(claimed_elsewhere(
            &file.display().to_string(),
            "a SQLite file",
        ));
    }
    Ok(Arc::new(lock))
}

/// The connection holding a server's claim on a PostgreSQL database, through which its
/// log writer also writes: once the claim is lost, so is the connection, and nothing more
/// is stored or acknowledged.
pub type ClaimConnection = Arc<tokio::sync::Mutex<sqlx::PgConnection>>;

/// Opens a server's claim connection to a PostgreSQL database: the connection its log
/// writer writes through and holds its device leases on ([`fleet`]). Several servers
/// serve one database at once, each its own devices. Should the connection fail, or not
/// answer within seconds, `lost` is cancelled and the server's `main` stops it at once
/// (exit code 3): its leases are gone, and another server may already serve its devices. PostgreSQL probes an idle client
/// every few seconds, so even a machine that vanished frees its leases within about 15 s.
async fn claim_postgres(
    url: &str,
    standby: bool,
    lost: CancellationToken,
) -> anyhow::Result<ClaimConnection> {
    use sqlx::Connection as _;
    anyhow::ensure!(
        !standby,
        "--standby is for a SQLite file: on PostgreSQL every server serves at once, so start \
         another server instead (docs/deploy.md)"
    );
    // Named, so an administrator can tell it in pg_stat_activity.
    let options = sqlx::postgres::PgConnectOptions::from_str(url)
        .with_context(|| format!("reading the database URL {}", redacted(url)))?
        .application_name("wheelgrid-log");
    let mut conn = sqlx::PgConnection::connect_with(&options)
        .await
        .with_context(|| format!("opening the database {}", redacted(url)))?;
    sqlx::Executor::execute(
        &mut conn,
        "SET tcp_keepalives_idle = 5; SET tcp_keepalives_interval = 2; SET tcp_keepalives_count = 3",
    )
    .await
    .context("setting the claim's keepalives")?;
    let conn = Arc::new(tokio::sync::Mutex::new(conn));
    let watched = Arc::downgrade(&conn);
    tokio::spawn(async move {
        loop {
            tokio::time::sleep(CLAIM_PING).await;
            // Gone with its Db: the claim ends with the server that held it.
            let Some(conn) = watched.upgrade() else {
                return;
            };
            // Busy with the log writer's statement: in use, so not to be pinged now (a
            // statement on a lost connection fails by itself, storing nothing).
            let Ok(mut conn) = conn.try_lock() else {
                continue;
            };
            let alive = tokio::time::timeout(CLAIM_PING * 3, conn.ping()).await;
            if !matches!(alive, Ok(Ok(()))) {
                tracing::error!("lost the connection that claims the database: stopping");
                lost.cancel();
                return;
            }
        }
    });
    Ok(conn)
}

/// How often a server checks the connection that holds it.
const CLAIM_PING: Duration = Duration::from_secs(1);
/// How long a starting server waits for that lock.
const CLAIM_WAIT: Duration = Duration::from_secs(5);

/// Which database a [`Db`] is on.
#[derive(Debug, Clone)]
pub enum Backend {
    /// One SQLite file.
    Sqlite {
        /// The database file, which the log's own connections open.
        file: PathBuf,
        /// A server's claim: the locked `FILE-server`, unlocked when the last clone of
        /// the `Db` goes.
        claim: Option<Arc<std::fs::File>>,
    },
    /// A PostgreSQL database, perhaps shared by several servers.
    Postgres {
        /// The native pool the log's statements take.
        pool: PgPool,
        /// The runtime that drives it for the log's synchronous threads.
        runtime: tokio::runtime::Handle,
        /// A server's claim, whose connection the log writer writes through (`None` for
        /// the commands beside a server).
        claim: Option<ClaimConnection>,
    },
}

/// The database's pools.
#[derive(Debug, Clone)]
pub struct Db {
    /// The writer of everything but the live tables (SQLite: a single connection).
    pub write: Pool,
    /// Reads (SQLite: read-only connections).
    pub read: Pool,
    /// Which database, with what the log's connections need.
    pub backend: Backend,
    /// Cancelled when a server's claim on a PostgreSQL database is lost: `main` then
    /// stops the process, since another server may already serve its devices.
    pub claim_lost: CancellationToken,
}

/// Whether `url` names a PostgreSQL database.
pub fn is_postgres(url: &str) -> bool {
    url.starts_with("postgres://") || url.starts_with("postgresql://")
}

/// Turns a SQLite `WHEELGRID_DATABASE_URL` into its URL and file: `sqlite://path`,
/// `sqlite:path` or a bare path.
fn sqlite_url(url: &str) -> anyhow::Result<(String, PathBuf)> {
    let url = if url.starts_with("sqlite:") {
        url.to_string()
    } else {
        format!("sqlite://{url}")
    };
    let options =
        SqliteConnectOptions::from_str(&url).with_context(|| format!("database URL '{url}'"))?;
    Ok((url, options.get_filename().to_path_buf()))
}

/// The settings of every SQLite connection of the pools.
const SQLITE_PRAGMAS: &str = "PRAGMA foreign_keys = ON; PRAGMA busy_timeout = 5000; \
     PRAGMA journal_mode = WAL; PRAGMA synchronous = FULL;";

/// `url` with SQLite's open mode: `rwc` creates the file, `ro` opens it read-only.
fn with_mode(url: &str, mode: &str) -> String {
    let separator = if url.contains('?') { '&' } else { '?' };
    format!("{url}{separator}mode={mode}")
}

/// A SQLite pool of `connections` on `url`, each set up with [`SQLITE_PRAGMAS`]: FULL
/// sync, because a transaction that committed must survive a power cut, not only a
/// crash, which is what an ack to a bridge promises.
async fn sqlite_pool(url: &str, connections: u32, pragmas: &'static str) -> sqlx::Result<Pool> {
    AnyPoolOptions::new()
        .max_connections(connections)
        .after_connect(move |conn, _| {
            Box::pin(async move {
                sqlx::Executor::execute(&mut *conn, pragmas).await?;
                Ok(())
            })
        })
        .connect(url)
        .await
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
    /// Opens (creating a SQLite file if needed) and migrates the database. Several
    /// servers may start together on one PostgreSQL database: its migrations run under a
    /// lock (an advisory lock that sqlx takes), one server at a time.
    pub async fn open(url: &str) -> anyhow::Result<Db> {
        Db::open_as(url, Opening::Command).await
    }

    /// [`Db::open`] for a command on the database a server made: a SQLite file that does
    /// not exist is refused, so a mistyped path is not taken for a new, empty database
    /// that the command then reports success on.
    pub async fn open_existing(url: &str) -> anyhow::Result<Db> {
        if !is_postgres(url) {
            let (_, file) = sqlite_url(url)?;
            anyhow::ensure!(
                file.as_os_str() == ":memory:" || file.exists(),
                "there is no database at {}: a command works on the database a server made \
                 (check --database-url / WHEELGRID_DATABASE_URL)",
                file.display()
            );
        }
        Db::open(url).await
    }

    /// [`Db::open`] for `opening`: a server claims the database ([`Claim`]) before it
    /// migrates it, so a standby never changes the schema under the server it waits for.
    pub async fn open_as(url: &str, opening: Opening) -> anyhow::Result<Db> {
        sqlx::any::install_default_drivers();
        if is_postgres(url) {
            return Db::open_postgres(url, opening).await;
        }
        let (url, file) = sqlite_url(url)?;
        // Owner-only, before SQLite first opens it: its WAL and shared-memory files take
        // the database file's mode.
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
        // 1 KiB pages for a new database (an existing one keeps its own): a commit writes
        // every page it touched in full, and the device log's index touches one page per
        // device in the commit, so smaller pages mean less to write for each message.
        const FIRST: &str = "PRAGMA page_size = 1024; PRAGMA foreign_keys = ON; \
             PRAGMA busy_timeout = 5000; PRAGMA journal_mode = WAL; PRAGMA synchronous = FULL;";
        let write = sqlite_pool(&with_mode(&url, "rwc"), 1, FIRST)
            .await
            .with_context(|| format!("opening the database {url}"))?;
        let claim = match opening {
            Opening::Server { standby } => Some(claim_file(&file, standby).await?),
            Opening::Command => None,
        };
        SQLITE_MIGRATOR
            .run(&write)
            .await
            .context("migrating the database")?;
        let read = sqlite_pool(&with_mode(&url, "ro"), READ_CONNECTIONS, SQLITE_PRAGMAS)
            .await
            .context("opening read connections")?;
        Ok(Db {
            write,
            read,
            backend: Backend::Sqlite { file, claim },
            claim_lost: CancellationToken::new(),
        })
    }

    async fn open_postgres(url: &str, opening: Opening) -> anyhow::Result<Db> {
        let shown = redacted(url);
        let claim_lost = CancellationToken::new();
        let claim = match opening {
            Opening::Server { standby } => {
                Some(claim_postgres(url, standby, claim_lost.clone()).await?)
            }
            Opening::Command => None,
        };
        let pool = PgPoolOptions::new()
            .max_connections(POSTGRES_CONNECTIONS)
            .acquire_timeout(Duration::from_secs(10))
            .connect(url)
            .await
            .with_context(|| format!("opening the database {shown}"))?;
        POSTGRES_MIGRATOR
            .run(&pool)
            .await
            .context("migrating the database")?;
        let office = AnyPoolOptions::new()
            .max_connections(POSTGRES_CONNECTIONS)
            .acquire_timeout(Duration::from_secs(10))
            .connect(url)
            .await
            .with_context(|| format!("opening the database {shown}"))?;
        Ok(Db {
            write: office.clone(),
            read: office,
            backend: Backend::Postgres {
                pool,
                runtime: tokio::runtime::Handle::current(),
                claim,
            },
            claim_lost,
        })
    }

    /// The log writer's connection ([`log::LogDb::writer`]).
    pub fn log_writer(&self) -> log::LogResult<log::LogDb> {
        match &self.backend {
            Backend::Sqlite { file, .. } => Ok(log::LogDb::writer(file)?),
            Backend::Postgres {
                pool,
                runtime,
                claim,
            } => Ok(
                log::LogDb::postgres(pool.clone(), runtime.clone(), None).through(claim.clone())
            ),
        }
    }

    /// A connection of its own for office work that writes in bulk, as sealing a job's
    /// record does: on SQLite a writer like the log writer's (prepared statements, short
    /// transactions), on PostgreSQL the pool.
    pub fn bulk_writer(&self) -> log::LogResult<log::LogDb> {
        match &self.backend {
            Backend::Sqlite { file, .. } => Ok(log::LogDb::writer(file)?),
            Backend::Postgres { pool, runtime, .. } => {
                Ok(log::LogDb::postgres(pool.clone(), runtime.clone(), None))
            }
        }
    }

    /// A connection for reading the log, optionally with a time budget
    /// ([`log::LogDb::reader_for`]).
    pub fn log_reader(&self, budget: Option<Duration>) -> log::LogResult<log::LogDb> {
        match (&self.backend, budget) {
            (Backend::Sqlite { file, .. }, None) => Ok(log::LogDb::reader(file)?),
            (Backend::Sqlite { file, .. }, Some(budget)) => {
                Ok(log::LogDb::reader_for(file, budget)?)
            }
            (Backend::Postgres { pool, runtime, .. }, budget) => {
                Ok(log::LogDb::postgres(pool.clone(), runtime.clone(), budget))
            }
        }
    }

    /// The database session of a server's claim connection, on PostgreSQL.
    pub async fn claim_pid(&self) -> sqlx::Result<Option<i32>> {
        match &self.backend {
            Backend::Postgres {
                claim: Some(claim), ..
            } => Ok(Some(fleet::backend_pid(&mut *claim.lock().await).await?)),
            _ => Ok(None),
        }
    }

    /// The native pool, when the database is PostgreSQL.
    pub fn postgres(&self) -> Option<&PgPool> {
        match &self.backend {
            Backend::Postgres { pool, .. } => Some(pool),
            Backend::Sqlite { .. } => None,
        }
    }

    /// The SQLite file, when the database is one.
    pub fn file(&self) -> Option<&std::path::Path> {
        match &self.backend {
            Backend::Sqlite { file, .. } => Some(file),
            Backend::Postgres { .. } => None,
        }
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

    /// The database's size on disk: on SQLite the file and its WAL, on PostgreSQL
    /// `pg_database_size`.
    pub async fn size_bytes(&self) -> sqlx::Result<u64> {
        match &self.backend {
            Backend::Sqlite { file, .. } => {
                let mut wal = file.clone().into_os_string();
                wal.push("-wal");
                let len = |p: &std::path::Path| std::fs::metadata(p).map_or(0, |m| m.len());
                Ok(len(file) + len(std::path::Path::new(&wal)))
            }
            Backend::Postgres { pool, .. } => {
                let (bytes,): (i64,) =
                    sqlx::query_as("SELECT pg_database_size(current_database())")
                        .fetch_one(pool)
                        .await?;
                Ok(u64::try_from(bytes).unwrap_or(0))
            }
        }
    }

    /// Answers once the database does.
    pub async fn ping(&self) -> sqlx::Result<()> {
        sqlx::query("SELECT 1").execute(&self.read).await?;
        Ok(())
    }

    /// Closes the pools, waiting for queries in flight.
    pub async fn close(&self) {
        self.write.close().await;
        self.read.close().await;
        if let Backend::Postgres { pool, .. } = &self.backend {
            pool.close().await;
        }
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
    /// Products.
    Products,
}

/// Whether a row of `table` other than `except` is called `name`, ignoring case and
/// surrounding spaces.
pub async fn name_taken(
    pool: &Pool,
    table: Named,
    name: &str,
    except: Option<i64>,
) -> sqlx::Result<bool> {
    let (table, only) = match table {
        Named::Fields => ("fields", ""),
        Named::Implements => ("implements", ""),
        Named::Devices => ("devices", " AND revoked_ms IS NULL"),
        Named::Calibrations => ("calibrations", ""),
        Named::Products => ("products", ""),
    };
    let count: i64 = sqlx::query_scalar(&format!(
        "SELECT COUNT(*) FROM {table} WHERE LOWER(TRIM(name)) = LOWER(TRIM($1)) AND id <> $2{only}"
    ))
    .bind(name)
    .bind(except.unwrap_or(0))
    .fetch_one(pool)
    .await?;
    Ok(count > 0)
}

/// Whether an error is a foreign-key violation (a row still referenced elsewhere).
pub fn is_foreign_key_violation(e: &sqlx::Error) -> bool {
    matches!(e, sqlx::Error::Database(d) if d.is_foreign_key_violation())
}

/// What `wheelgrid backup` says on PostgreSQL instead of copying: its own tools do it.
pub const POSTGRES_BACKUP: &str = "the database is PostgreSQL, which wheelgrid does not copy: \
back it up with PostgreSQL's own tools, for example\n\n    \
pg_dump --format=custom --file=wheelgrid.dump \"$WHEELGRID_DATABASE_URL\"\n\n\
and restore it into an empty database with\n\n    \
pg_restore --dbname=\"$WHEELGRID_DATABASE_URL\" wheelgrid.dump\n\n\
(or its replication and point-in-time recovery; see docs/deploy.md)";

/// `url` without its password, to show in messages.
pub fn redacted(url: &str) -> String {
    let Ok(mut parsed) = url::Url::parse(url) else {
        return url.to_string();
    };
    if parsed.password().is_some() {
        let _ = parsed.set_password(Some("***"));
    }
    // libpq's URLs may also carry it as a parameter.
    if parsed.query_pairs().any(|(k, _)| k == "password") {
        let pairs: Vec<(String, String)> = parsed
            .query_pairs()
            .map(|(k, v)| {
                let v = if k == "password" {
                    "***".into()
                } else {
                    v.into_owned()
                };
                (k.into_owned(), v)
            })
            .collect();
        parsed.query_pairs_mut().clear().extend_pairs(pairs);
    }
    parsed.to_string()
}

#[cfg(test)]
mod tests {
    use super::redacted;

    #[test]
    fn a_urls_password_is_never_shown() {
        assert_eq!(
            redacted("postgres://wheelgrid:s3cret@db.example:5432/farm"),
            "postgres://wheelgrid:***@db.example:5432/farm"
        );
        assert_eq!(
            redacted("postgres://wheelgrid@db/farm?sslmode=require&password=s3cret"),
            "postgres://wheelgrid@db/farm?sslmode=require&password=***"
        );
        assert_eq!(redacted("sqlite://wheelgrid.db"), "sqlite://wheelgrid.db");
        assert_eq!(redacted("/var/lib/wheelgrid.db"), "/var/lib/wheelgrid.db");
    }
}

/// A 0/1 flag column, read as an integer on both databases (sqlx's `Any` reads a `bool`
/// only from a boolean, which SQLite has none of). Fields take it with
/// `#[sqlx(try_from = "Flag")]`.
#[derive(Debug, Clone, Copy)]
pub struct Flag(bool);

impl From<Flag> for bool {
    fn from(flag: Flag) -> bool {
        flag.0
    }
}

impl sqlx::Type<sqlx::Any> for Flag {
    fn type_info() -> sqlx::any::AnyTypeInfo {
        <i64 as sqlx::Type<sqlx::Any>>::type_info()
    }

    fn compatible(ty: &sqlx::any::AnyTypeInfo) -> bool {
        <i64 as sqlx::Type<sqlx::Any>>::compatible(ty)
    }
}

impl<'r> sqlx::Decode<'r, sqlx::Any> for Flag {
    fn decode(value: sqlx::any::AnyValueRef<'r>) -> Result<Flag, sqlx::error::BoxDynError> {
        Ok(Flag(<i64 as sqlx::Decode<sqlx::Any>>::decode(value)? != 0))
    }
}
