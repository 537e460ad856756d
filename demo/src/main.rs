//! `wheelgrid-demo`: the whole product on one machine.
//!
//! Starts the server on its embedded SQLite, seeds what a farm sets up first — a field
//! with a prescription, the study's implement, the study's calibration run, a bridge
//! device and a running job — through the real REST API, then drives the job with the
//! simulated bridge over the real protocol on loopback: a tractor whose wheel slips
//! about 3.8 % works the field pass by pass. It prints the address and how to sign in,
//! follows the job as it goes, and prints the as-applied totals at the end.
//!
//! It sits above both programs, running the server's library and the bridge's in this
//! one process, so that the server and the bridge depend on the core and not on each
//! other: [`farm`] seeds through the API, [`drive`] runs the bridge and follows the job.

mod api;
mod drive;
mod farm;

use anyhow::Context as _;
use api::Api;
use clap::Parser;
use rand::TryRngCore as _;
use std::process::ExitCode;
use wheelgrid_server::db;

/// Run the demo job: the server with a seeded farm, and a simulated tractor working the
/// field through a bridge over the real protocol on loopback.
#[derive(Debug, Parser)]
#[command(name = "wheelgrid-demo", version, about)]
struct DemoArgs {
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:8080")]
    listen: String,
    /// The database (as `wheelgrid serve` takes it); a fresh SQLite file in a temporary
    /// folder when not given. What the demo makes there (user, field, implement, bridge,
    /// job) is named with the run's own tag, so it may run again on one database.
    #[arg(long, env = "WHEELGRID_DATABASE_URL", hide_env_values = true)]
    database_url: Option<String>,
    /// How many times faster than real time the tractor drives (0: as fast as it can).
    #[arg(long, default_value_t = 25.0)]
    speedup: f64,
    /// Random seed of the simulated tractor.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Stop the server when the job is done instead of serving on.
    #[arg(long)]
    exit: bool,
    /// Drive through a dead spot: the bridge's link goes silent for this many seconds of
    /// the drive's clock, 30 s into it (the second pass), while the bridge goes on
    /// applying from its own copy of the job; the live map says so.
    #[arg(long, value_name = "SECONDS")]
    link_dip: Option<f64>,
}

fn main() -> ExitCode {
    let args = DemoArgs::parse();
    init_logging();
    let result = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(anyhow::Error::from)
        .and_then(|rt| rt.block_on(run(args)));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("wheelgrid-demo: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Warnings only, unless `WHEELGRID_LOG` says otherwise: the demo's own lines are what
/// it is for.
fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_env("WHEELGRID_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Runs the demo: the server, the farm, the drive, and then either the server serving on
/// or, with `--exit`, its graceful stop.
async fn run(args: DemoArgs) -> anyhow::Result<()> {
    let served = serve(&args).await?;
    let farm = farm::seed(&served.api, &served.tag).await?;
    println!(
        "watch it live: {base}/jobs/{job} (the driver's cab page: {base}/jobs/{job}/cab; the API: {base}/api/v1/jobs/{job})",
        base = served.api.base,
        job = farm.job_id
    );
    let drive = drive::start(&args, &served.api.base, &farm)?;
    drive::follow(&served.api, farm.job_id, &drive).await?;
    let commands = drive.finish().await?;
    drive::report(&served.api, farm.job_id, commands).await?;
    println!(
        "the report: {}/jobs/{}/report",
        served.api.base, farm.job_id
    );
    if args.exit {
        let _ = served.stop.send(());
    } else {
        println!(
            "the server keeps running at {}; Ctrl-C stops it",
            served.api.base
        );
    }
    served.server.await??;
    Ok(())
}

/// The server this process runs, and its way in.
struct Served {
    /// The API, as the demo's administrator.
    api: Api,
    /// The run's tag, which names everything the demo makes.
    tag: String,
    /// Stops the server (as Ctrl-C does).
    stop: tokio::sync::oneshot::Sender<()>,
    /// The server, until it has shut down.
    server: tokio::task::JoinHandle<anyhow::Result<()>>,
}

/// Opens the database, makes the demo's administrator and serves on `--listen`; prints
/// the address and how to sign in.
async fn serve(args: &DemoArgs) -> anyhow::Result<Served> {
    let database_url = match &args.database_url {
        Some(url) => url.clone(),
        None => format!(
            "sqlite://{}",
            tempfile_dir()?.join("wheelgrid-demo.db").display()
        ),
    };
    // Claimed as a server's first, so a demo never writes into a database another server
    // is serving.
    let opening = db::Opening::Server { standby: false };
    let db = db::Db::open_as(&database_url, opening).await?;
    let password = new_password()?;
    let tag = password[..4].to_ascii_lowercase();
    let username = format!("demo-{tag}");
    let token = wheelgrid_server::create_administrator(&db, &username, &password, "demo")
        .await
        .context("creating the demo user")?;
    let (state, _) =
        wheelgrid_server::start_on(db, wheelgrid_server::ServerConfig::default()).await?;
    let listener = tokio::net::TcpListener::bind(&args.listen)
        .await
        .with_context(|| format!("listening on {}", args.listen))?;
    let base = format!("http://{}", listener.local_addr()?);
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(wheelgrid_server::serve(listener, state, async move {
        tokio::select! {
            () = wheelgrid_server::shutdown_signal() => {},
            _ = stopped => {},
        }
    }));
    println!("wheelgrid demo listening on {base}");
    println!("sign in as {username} with the password {password}");
    println!("database: {}", db::redacted(&database_url));
    Ok(Served {
        api: Api::new(base, token),
        tag,
        stop,
        server,
    })
}

/// A password of 12 random characters from the URL-safe base64 alphabet, as the server
/// makes its secrets.
fn new_password() -> anyhow::Result<String> {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
    let mut bytes = [0u8; 12];
    rand::rngs::OsRng
        .try_fill_bytes(&mut bytes)
        .map_err(|e| anyhow::anyhow!("no randomness from the OS: {e}"))?;
    Ok(bytes
        .iter()
        .map(|b| char::from(ALPHABET[usize::from(b & 63)]))
        .collect())
}

fn tempfile_dir() -> anyhow::Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!("wheelgrid-demo-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}
