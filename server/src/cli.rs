//! The `wheelgrid` command line: its subcommands and their flags.

use crate::calibrate;
use anyhow::Context as _;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use wheelgrid_core::calibration::Statistic;

/// Variable-rate fertilizing without GPS: wheel pulses to grid cell to rate.
#[derive(Debug, Parser)]
#[command(name = "wheelgrid", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the server: the REST API, the bridge endpoint and the pages.
    ///
    /// On a first start with no users (and no bootstrap token), an administrator `admin`
    /// is created and its one-time password printed once; it must be changed at first
    /// sign-in.
    Serve(Box<ServeArgs>),
    /// Write a consistent copy of the database to PATH, safely while the server runs.
    Backup {
        /// Where to write the copy; must not exist yet.
        path: PathBuf,
        /// Where the database is.
        #[command(flatten)]
        database: DatabaseArgs,
    },
    /// Manage API tokens directly in the database (for automation and lost passwords).
    Token {
        /// What to do with tokens.
        #[command(subcommand)]
        command: TokenCommand,
    },
    /// Manage users directly in the database (for when no administrator is left).
    User {
        /// What to do with users.
        #[command(subcommand)]
        command: UserCommand,
    },
    /// Compute the correction coefficient of a hand-logged run past marker poles.
    ///
    /// FILE is a CSV with a header line: a `pole` (number) or `true_m` (metres) column, an
    /// optional `run` column when the file holds several runs, and one `<sensor>_m` column
    /// of raw distance per sensor. Prints, per sensor, each pole's true and raw distance,
    /// relative error u_i, corrected distance and remaining error; the coefficient u; the
    /// least-squares scale; and the longest row the calibration supports.
    Calibrate(CalibrateArgs),
    /// Check every chain in the database: each device's log and each finished job's
    /// sealed record, with the prescription and log entries its record names.
    ///
    /// Prints each break (which device or job, which entry, what does not hold) and exits
    /// 1 if there is any; otherwise prints how many entries it checked and exits 0. Safe
    /// while the server runs.
    Verify {
        /// Where the database is.
        #[command(flatten)]
        database: DatabaseArgs,
    },
}

/// Where the database is.
#[derive(Debug, clap::Args)]
pub struct DatabaseArgs {
    /// The database: `sqlite://PATH` or a path for SQLite (`serve` creates a missing one;
    /// the other commands refuse it), or `postgres://USER[:PASSWORD]@HOST[:PORT]/DB` for
    /// PostgreSQL. Migrated on start.
    #[arg(
        long,
        env = "WHEELGRID_DATABASE_URL",
        hide_env_values = true,
        default_value = "sqlite://wheelgrid.db"
    )]
    pub database_url: String,
}

/// Flags of `wheelgrid serve`.
#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// Address to listen on; port 0 picks a free port (the chosen address is printed).
    #[arg(long, env = "WHEELGRID_LISTEN", default_value = "127.0.0.1:8080")]
    pub listen: String,
    /// Where the database is.
    #[command(flatten)]
    pub database: DatabaseArgs,
    /// When set, this token is accepted as an administrator's API token (automation,
    /// tests). Read from the environment only, so it does not show in process lists.
    #[arg(skip = std::env::var("WHEELGRID_BOOTSTRAP_TOKEN").ok().filter(|t| !t.is_empty()))]
    pub bootstrap_token: Option<String>,
    /// The highest rate a prescription may give, per hectare (in its unit): an upload with
    /// a higher one is refused, naming the line.
    #[arg(long, env = "WHEELGRID_MAX_RATE", default_value_t = wheelgrid_core::limits::DEFAULT_MAX_RATE,
          value_parser = positive_number)]
    pub max_rate: f64,
    /// How far a meter's measured rate may differ from the commanded one, a fraction
    /// (0.10 for 10 %), before a job warns `off_rate` (docs/method.md section 12).
    #[arg(long, env = "WHEELGRID_OFF_RATE", default_value_t = wheelgrid_core::job::DEFAULT_OFF_RATE,
          value_parser = off_rate_fraction)]
    pub off_rate: f64,
    /// Below this much free space (MB) on the database's disk, bridge messages are refused
    /// with `storage_full` rather than stored, and the dashboard says so.
    #[arg(long, env = "WHEELGRID_MIN_FREE_MB", default_value_t = crate::state::DEFAULT_MIN_FREE_MB)]
    pub min_free_mb: u64,
    /// Host names (comma-separated) the server answers to besides its IP addresses,
    /// `localhost`, the machine's name and the listen address: `farm.example.org` when a
    /// proxy or DNS gives it one. Requests for any other name are refused (421), which
    /// stops DNS rebinding.
    #[arg(long, env = "WHEELGRID_ALLOWED_HOSTS", default_value = "")]
    pub allowed_hosts: String,
    /// Stores the log without its chain: only for the benchmark that prices the chain
    /// (docs/benchmarks.md, bench/load.sh). `wheelgrid verify` counts such rows as stored
    /// outside the chain, and reports each one after a chained row of its device as a
    /// break. Never for a farm's server, so not in `--help`.
    #[arg(long, env = "WHEELGRID_UNCHAINED_LOG", hide = true)]
    pub unchained_log: bool,
    /// How the log writer, which every bridge's ack waits for, is scheduled: `realtime`
    /// runs it under the real-time policy where the system allows it (root, CAP_SYS_NICE
    /// or LimitRTPRIO=1), so office work never holds a core it wakes on; `normal` runs it
    /// as any other program's threads.
    #[arg(long, env = "WHEELGRID_LIVE_PRIORITY", value_enum, default_value_t = crate::worlds::LivePriority::Realtime)]
    pub live_priority: crate::worlds::LivePriority,
    /// A TLS proxy (Caddy, nginx) in front serves HTTPS and WSS and appends the client's
    /// address to X-Forwarded-For: cookies become Secure with the __Host- prefix, answers
    /// carry HSTS, and throttles count the forwarded address. Listen on 127.0.0.1 then, so
    /// only the proxy reaches the server.
    #[arg(long, env = "WHEELGRID_BEHIND_TLS_PROXY", value_parser = clap::builder::BoolishValueParser::new())]
    pub behind_tls_proxy: bool,
    /// Behind a TLS proxy: the proxies' addresses (comma-separated) whose X-Forwarded-For
    /// is believed; by default only a proxy on this machine (loopback). A request from
    /// any other peer counts as that peer's, whatever it forwards.
    #[arg(
        long,
        env = "WHEELGRID_TRUSTED_PROXIES",
        value_name = "ADDRESSES",
        default_value = ""
    )]
    pub trusted_proxies: String,
    /// Serve HTTPS and WSS with this PEM certificate chain (leaf first); needs --tls-key.
    /// Cookies become Secure with the __Host- prefix and answers carry HSTS. Bridges then
    /// connect with --server https://NAME:PORT (and --ca-cert for a farm's own CA).
    #[arg(
        long,
        env = "WHEELGRID_TLS_CERT",
        requires = "tls_key",
        value_name = "PEM"
    )]
    pub tls_cert: Option<PathBuf>,
    /// The PEM private key of --tls-cert.
    #[arg(
        long,
        env = "WHEELGRID_TLS_KEY",
        requires = "tls_cert",
        value_name = "PEM"
    )]
    pub tls_key: Option<PathBuf>,
    /// On a SQLite file: when another server serves it, wait for that one to stop or die
    /// and take over (listening only then), instead of giving up after 5 s. On
    /// PostgreSQL every server serves at once, and this is refused (docs/deploy.md).
    #[arg(long, env = "WHEELGRID_STANDBY", value_parser = clap::builder::BoolishValueParser::new())]
    pub standby: bool,
    /// An office session ends after this many minutes without use (a page opened, a form
    /// sent, a change made; a live map only watching does not count).
    #[arg(long, env = "WHEELGRID_IDLE_MINUTES", value_name = "MINUTES",
          default_value_t = crate::state::DEFAULT_OFFICE_IDLE.as_secs_f64() / 60.0,
          value_parser = positive_number)]
    pub idle_minutes: f64,
    /// A session used on a cab page (the page, its keys) lasts this many minutes without
    /// use instead.
    #[arg(long, env = "WHEELGRID_CAB_IDLE_MINUTES", value_name = "MINUTES",
          default_value_t = crate::state::DEFAULT_CAB_IDLE.as_secs_f64() / 60.0,
          value_parser = positive_number)]
    pub cab_idle_minutes: f64,
    /// A one-time password (a new user's, or after a reset) works for this many hours.
    #[arg(long, env = "WHEELGRID_ONE_TIME_HOURS", value_name = "HOURS",
          default_value_t = crate::state::DEFAULT_ONE_TIME_PASSWORD.as_secs_f64() / 3600.0,
          value_parser = one_time_hours)]
    pub one_time_hours: f64,
    /// The most connections served at once (also bounded by the open-files limit); the
    /// last eighth only take bridges' WebSockets.
    #[arg(long, env = "WHEELGRID_MAX_CONNECTIONS", default_value_t = crate::conn::DEFAULT_MAX_CONNECTIONS,
          value_parser = at_least_two)]
    pub max_connections: usize,
    /// The most connections one client address holds at once (not applied behind a TLS
    /// proxy, where every connection is the proxy's: limit them there).
    #[arg(long, env = "WHEELGRID_CONNECTIONS_PER_ADDRESS", default_value_t = crate::conn::DEFAULT_PER_ADDRESS,
          value_parser = positive_count)]
    pub connections_per_address: usize,
    /// A connection is closed after this many seconds, once its answers under way are sent.
    #[arg(long, env = "WHEELGRID_CONNECTION_LIFETIME_SECS", value_name = "SECONDS",
          default_value_t = crate::conn::DEFAULT_LIFETIME.as_secs_f64(), value_parser = positive_number)]
    pub connection_lifetime_secs: f64,
    /// A client that has not taken an answer this many seconds after it was ready is cut off.
    #[arg(long, env = "WHEELGRID_SEND_DEADLINE_SECS", value_name = "SECONDS",
          default_value_t = crate::conn::DEFAULT_SEND_DEADLINE.as_secs_f64(), value_parser = positive_number)]
    pub send_deadline_secs: f64,
    /// The most live feeds (a job's live map) one user holds open at once; past it, 429.
    #[arg(long, env = "WHEELGRID_FEEDS_PER_USER", default_value_t = crate::conn::DEFAULT_FEEDS_PER_USER,
          value_parser = positive_count)]
    pub feeds_per_user: usize,
    /// Frames a second one device is read at once past its burst (a KiB a frame; a
    /// bridge sends about 10 readings a second): a device past it is read more slowly.
    #[arg(long, env = "WHEELGRID_DEVICE_FRAMES_PER_S", default_value_t = crate::conn::DEFAULT_DEVICE_FRAMES_PER_S,
          value_parser = positive_number)]
    pub device_frames_per_s: f64,
    /// Frames one device may send ahead of --device-frames-per-s.
    #[arg(long, env = "WHEELGRID_DEVICE_BURST_FRAMES", default_value_t = crate::conn::DEFAULT_DEVICE_BURST,
          value_parser = positive_number)]
    pub device_burst_frames: f64,
}

/// A positive number of seconds as a duration; a huge one is as good as forever.
fn seconds(s: f64) -> std::time::Duration {
    std::time::Duration::try_from_secs_f64(s).unwrap_or(std::time::Duration::MAX)
}

/// The longest a one-time password may work, hours: a month. It is a password someone
/// else chose and sent along; one that works for years is a standing key.
pub const MAX_ONE_TIME_HOURS: f64 = 720.0;

fn one_time_hours(text: &str) -> Result<f64, String> {
    let hours = positive_number(text)?;
    if hours > MAX_ONE_TIME_HOURS {
        return Err(format!(
            "must be at most {MAX_ONE_TIME_HOURS} hours (30 days), got '{text}'"
        ));
    }
    Ok(hours)
}

fn positive_number(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("must be a positive number, got '{text}'")),
    }
}

/// An off-rate fraction: more than 0, at most 1 (100 %).
fn off_rate_fraction(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 1.0 => Ok(v),
        _ => Err(format!(
            "must be a fraction above 0 and at most 1 (0.10 for 10 %), got '{text}'"
        )),
    }
}

/// A whole number of at least one.
fn positive_count(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(v) if v > 0 => Ok(v),
        _ => Err(format!(
            "must be a whole number of at least 1, got '{text}'"
        )),
    }
}

/// A whole number of at least two (one slot for the office, one kept for bridges).
fn at_least_two(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(v) if v > 1 => Ok(v),
        _ => Err(format!(
            "must be a whole number of at least 2, got '{text}'"
        )),
    }
}

/// `wheelgrid token ...`
#[derive(Debug, Subcommand)]
pub enum TokenCommand {
    /// Create an API token for a user and print it (shown this once).
    Create {
        /// The user the token acts for.
        #[arg(long)]
        user: String,
        /// What the token is for.
        #[arg(long, default_value = "command line")]
        name: String,
        /// Where the database is.
        #[command(flatten)]
        database: DatabaseArgs,
    },
}

/// `wheelgrid user ...`
#[derive(Debug, Subcommand)]
pub enum UserCommand {
    /// Give a user a new one-time password and print it (for a forgotten or expired one):
    /// their sessions end and their API tokens are revoked; it must be changed at sign-in.
    ResetPassword {
        /// The user's name.
        name: String,
        /// How many hours the one-time password works.
        #[arg(long, default_value_t = crate::state::DEFAULT_ONE_TIME_PASSWORD.as_secs_f64() / 3600.0,
              value_parser = one_time_hours)]
        hours: f64,
        /// Where the database is.
        #[command(flatten)]
        database: DatabaseArgs,
    },
    /// Make a user an administrator (the way back when none is left).
    Promote {
        /// The user's name.
        name: String,
        /// Where the database is.
        #[command(flatten)]
        database: DatabaseArgs,
    },
}

/// Flags of `wheelgrid calibrate`.
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// The CSV file of pole readings (`-` for standard input).
    pub file: PathBuf,
    /// Distance between neighbouring poles, metres.
    #[arg(long, value_name = "METRES")]
    pub spacing: f64,
    /// Cell length l1 for the supported row length, metres.
    #[arg(long, value_name = "METRES", default_value_t = 40.0)]
    pub cell_length: f64,
    /// Largest positioning error allowed, as a fraction of a cell (0.06 for 6 %).
    #[arg(long, value_name = "FRACTION", default_value_t = 0.06)]
    pub tolerance: f64,
    /// Judge each pole by the mean or the worst error over runs.
    #[arg(long, value_enum, default_value_t = StatisticArg::Mean)]
    pub statistic: StatisticArg,
    /// Print the results as JSON (the API's shapes) instead of tables.
    #[arg(long)]
    pub json: bool,
}

/// `--statistic` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StatisticArg {
    /// The mean error over runs.
    Mean,
    /// The worst error over runs.
    Max,
}

impl From<StatisticArg> for Statistic {
    fn from(s: StatisticArg) -> Statistic {
        match s {
            StatisticArg::Mean => Statistic::Mean,
            StatisticArg::Max => Statistic::Max,
        }
    }
}

/// Runs a parsed command line; errors are printed to stderr and give exit code 1.
pub fn run(cli: Cli) -> ExitCode {
    let result = match cli.command {
        Command::Serve(args) => match runtime() {
            Ok(rt) => {
                let served = rt.block_on(serve(*args));
                // Nothing is left to wait for: a server that lost its claim stops at once.
                rt.shutdown_background();
                match served {
                    Err(e) if e.is::<ClaimLost>() => return ExitCode::from(3),
                    other => other,
                }
            }
            Err(e) => Err(e),
        },
        Command::Backup { path, database } => {
            runtime().and_then(|rt| rt.block_on(backup(&path, &database)))
        }
        Command::Token {
            command:
                TokenCommand::Create {
                    user,
                    name,
                    database,
                },
        } => runtime().and_then(|rt| rt.block_on(create_token(&user, &name, &database))),
        Command::User {
            command: UserCommand::Promote { name, database },
        } => runtime().and_then(|rt| rt.block_on(promote(&name, &database))),
        Command::User {
            command:
                UserCommand::ResetPassword {
                    name,
                    hours,
                    database,
                },
        } => runtime().and_then(|rt| rt.block_on(reset_password(&name, hours, &database))),
        Command::Calibrate(args) => calibrate::run(&args),
        Command::Verify { database } => {
            match runtime().and_then(|rt| rt.block_on(verify(&database))) {
                Ok(true) => Ok(()),
                Ok(false) => return ExitCode::FAILURE,
                Err(e) => Err(e),
            }
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("wheelgrid: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The live world's runtime (`worlds`): the bridges' sessions and the accept loop.
fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .thread_name("live")
        .enable_all()
        .build()?)
}

fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_env("WHEELGRID_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,sqlx=warn,tower_http=warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

async fn serve(args: ServeArgs) -> anyhow::Result<()> {
    init_logging();
    let listen_host = args
        .listen
        .rsplit_once(':')
        .map_or(args.listen.as_str(), |(h, _)| h)
        .to_string();
    let config = crate::ServerConfig {
        bootstrap_token: args.bootstrap_token,
        max_rate: args.max_rate,
        off_rate: args.off_rate,
        min_free_mb: args.min_free_mb,
        unchained_log: args.unchained_log,
        live_priority: args.live_priority,
        allowed_hosts: crate::edge::AllowedHosts::new(
            args.allowed_hosts
                .split(',')
                .map(str::to_string)
                .chain([listen_host]),
        ),
        behind_tls_proxy: args.behind_tls_proxy,
        trusted_proxies: crate::edge::TrustedProxies::new(
            args.trusted_proxies
                .split(',')
                .map(str::trim)
                .filter(|a| !a.is_empty())
                .map(|a| {
                    a.parse()
                        .map_err(|e| anyhow::anyhow!("WHEELGRID_TRUSTED_PROXIES: '{a}': {e}"))
                })
                .collect::<anyhow::Result<Vec<_>>>()?,
        ),
        office_idle: seconds(args.idle_minutes * 60.0),
        cab_idle: seconds(args.cab_idle_minutes * 60.0),
        one_time_password: seconds(args.one_time_hours * 3600.0),
        standby: args.standby,
        connections: crate::conn::Limits {
            max_connections: args.max_connections,
            per_address: args.connections_per_address,
            lifetime: seconds(args.connection_lifetime_secs),
            send_deadline: seconds(args.send_deadline_secs),
            feeds_per_user: args.feeds_per_user,
            device: crate::conn::DeviceQuota {
                per_second: args.device_frames_per_s,
                burst: args.device_burst_frames.max(1.0),
            },
            ..crate::conn::Limits::default()
        },
        tls: match (&args.tls_cert, &args.tls_key) {
            (Some(cert), Some(key)) => Some(crate::tls::load(cert, key)?),
            _ => None,
        },
    };
    anyhow::ensure!(
        !(config.tls.is_some() && config.behind_tls_proxy),
        "give either --tls-cert/--tls-key or --behind-tls-proxy, not both"
    );
    let scheme = if config.tls.is_some() {
        "https"
    } else {
        "http"
    };
    let (state, first_password) = crate::start(&args.database.database_url, config).await?;
    let listener = tokio::net::TcpListener::bind(&args.listen)
        .await
        .with_context(|| format!("listening on {}", args.listen))?;
    let address = listener.local_addr()?;
    if let Some(password) = first_password {
        println!("created the administrator 'admin' with the one-time password: {password}");
        println!("(shown this once; it must be changed at first sign-in)");
    }
    println!("wheelgrid listening on {scheme}://{address}");
    tracing::info!(%address, database = %crate::db::redacted(&args.database.database_url), "serving");
    let lost = state.db.claim_lost.clone();
    tokio::select! {
        served = crate::serve(listener, state, crate::shutdown_signal()) => served,
        () = lost.cancelled() => Err(ClaimLost.into()),
    }
}

/// The server lost its claim on a PostgreSQL database (docs/deploy.md): another server
/// may already serve its devices, so it stops at once, with exit code 3, for its
/// supervisor to start it again.
#[derive(Debug, thiserror::Error)]
#[error("lost the connection that claims the database")]
struct ClaimLost;

async fn backup(path: &std::path::Path, database: &DatabaseArgs) -> anyhow::Result<()> {
    if path.exists() {
        anyhow::bail!(
            "{} already exists; choose a new file for the backup",
            path.display()
        );
    }
    if crate::db::is_postgres(&database.database_url) {
        anyhow::bail!(crate::db::POSTGRES_BACKUP);
    }
    let text = path.to_str().context("the backup path must be UTF-8")?;
    let db = crate::db::Db::open_existing(&database.database_url).await?;
    db.backup(text).await?;
    db.close().await;
    println!(
        "backed up {} to {}",
        crate::db::redacted(&database.database_url),
        path.display()
    );
    Ok(())
}

/// `wheelgrid verify`: answers whether every chain holds, having printed each break.
async fn verify(database: &DatabaseArgs) -> anyhow::Result<bool> {
    let db = crate::db::Db::open_existing(&database.database_url).await?;
    let report = crate::verify::verify(&db).await;
    db.close().await;
    let report = report?;
    for b in &report.breaks {
        println!("break: {b}");
    }
    println!("{report}");
    Ok(report.breaks.is_empty())
}

async fn promote(name: &str, database: &DatabaseArgs) -> anyhow::Result<()> {
    let db = crate::db::Db::open_existing(&database.database_url).await?;
    let found = crate::db::users::promote(&db.write, name).await?;
    db.close().await;
    anyhow::ensure!(found, "no user named '{name}'");
    println!("{name} is an administrator");
    Ok(())
}

async fn reset_password(name: &str, hours: f64, database: &DatabaseArgs) -> anyhow::Result<()> {
    let db = crate::db::Db::open_existing(&database.database_url).await?;
    let user = crate::db::users::by_username(&db.read, name)
        .await?
        .with_context(|| format!("no user named '{name}'"))?;
    let password = crate::auth::new_one_time_password()?;
    let hash = crate::auth::hash_password(password.clone()).await?;
    let lifetime = crate::state::duration_ms(seconds(hours * 3600.0));
    let until = crate::db::now_ms().saturating_add(lifetime);
    crate::service::users::set_one_time_password(&db, user.id, &hash, until).await?;
    db.close().await;
    println!("{name}'s one-time password: {password}");
    println!(
        "(works for {hours} hours; it must be changed at sign-in; their sessions and tokens ended)"
    );
    Ok(())
}

async fn create_token(user: &str, name: &str, database: &DatabaseArgs) -> anyhow::Result<()> {
    let db = crate::db::Db::open_existing(&database.database_url).await?;
    let row = crate::db::users::by_username(&db.read, user)
        .await?
        .with_context(|| format!("no user named '{user}'"))?;
    let (_, token) = crate::service::users::issue_token(&db, row.id, name).await?;
    db.close().await;
    println!("{token}");
    Ok(())
}
