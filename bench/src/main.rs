//! `wheelgrid-load`: measures a wheelgrid server under load, beside its baselines
//! (docs/benchmarks.md; `bash bench/load.sh` runs every part on release builds).
//!
//! - `fleet`: many bridges, each a device attached to a running job, so every sample
//!   goes the whole way (frame, log commit, job, command); with `--baselines`, the same
//!   client against a bare WebSocket echo server, and the same rows inserted raw and
//!   through the server's log writer code (`storage`).
//! - `office`: bridges at 10 Hz alone, then beside the heaviest office work (`office`).
//! - `recompute`: a ten-hour job recomputed through the API (`recompute`).
//! - `pages`: a 400 ha job's field page, live map and report opened in a browser (`pages`).
//! - `edge`: the real bridge's own command latency, read to sink, with the server idle,
//!   under office load and out of reach (`edge`).
#![warn(missing_docs)]

mod api;
mod edge;
mod fleet;
mod office;
mod pages;
mod recompute;
mod storage;

use clap::{Parser, Subcommand};
use std::time::Duration;

/// Measures a wheelgrid server under load.
#[derive(Debug, Parser)]
#[command(name = "wheelgrid-load", version, about)]
struct Cli {
    /// The server, e.g. http://127.0.0.1:8080 (not needed for `recompute`); or several
    /// servers on one database, comma-separated: the office talks to the first, and the
    /// bridges of `fleet` connect to each in turn.
    #[arg(long, global = true, env = "WHEELGRID_SERVER")]
    server: Option<String>,
    /// An administrator's API token (or the server's bootstrap token).
    #[arg(long, global = true, env = "WHEELGRID_TOKEN", hide_env_values = true)]
    admin_token: Option<String>,
    /// The server's process id, to measure its memory per connection.
    #[arg(long, global = true)]
    server_pid: Option<u32>,
    #[command(subcommand)]
    run: Run,
}

#[derive(Debug, Subcommand)]
enum Run {
    /// Many bridges streaming at once.
    Fleet {
        /// How many bridges.
        #[arg(long, default_value_t = 100)]
        devices: usize,
        /// Samples a second per bridge (0: as fast as acks allow, 64 in flight each).
        #[arg(long, default_value_t = 10.0)]
        hz: f64,
        /// Seconds to stream.
        #[arg(long, default_value_t = 10)]
        duration: u64,
        /// Also run the echo and storage baselines.
        #[arg(long)]
        baselines: bool,
    },
    /// Bridges at 10 Hz alone, then beside parallel big pages, a million-cell
    /// prescription download and a 12,000-vertex GeoJSON upload.
    Office {
        /// How many bridges.
        #[arg(long, default_value_t = 10)]
        bridges: usize,
        /// Seconds of each half.
        #[arg(long, default_value_t = 20)]
        duration: u64,
        /// How many times to measure alone, then with office work.
        #[arg(long, default_value_t = 1)]
        rounds: usize,
        /// The office work, comma-separated: map (six viewers of the live map page),
        /// report (two of the report page), download (the prescription), upload (the
        /// polygon placed again).
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "map,report,download,upload"
        )]
        work: Vec<String>,
    },
    /// The real bridge program's command latency, from reading a sample to handing the
    /// controller its command, with the server idle, under office load, and the link
    /// down (a release `wheelgrid-bridge` beside this program).
    Edge {
        /// Seconds of each of the three stretches.
        #[arg(long, default_value_t = 30)]
        duration: u64,
    },
    /// A ten-hour job (360,000 samples) recomputed through the API, on a server this
    /// command starts itself on a scratch database.
    Recompute {
        /// Samples in the job.
        #[arg(long, default_value_t = 360_000)]
        samples: usize,
        /// Recomputations timed.
        #[arg(long, default_value_t = 7)]
        repeats: usize,
    },
    /// A finished 400 ha job on a 1,000 x 1,000-cell field: its field page, live map and
    /// report opened in headless Chromium, on a server this process starts.
    Pages {
        /// Times each page is opened.
        #[arg(long, default_value_t = 5)]
        repeats: usize,
    },
}

fn api(cli: &Cli) -> anyhow::Result<api::Api> {
    let server = cli
        .server
        .as_deref()
        .ok_or_else(|| anyhow::anyhow!("--server is needed"))?;
    let token = cli
        .admin_token
        .as_deref()
        .ok_or_else(|| anyhow::anyhow!("--admin-token (or WHEELGRID_TOKEN) is needed"))?;
    let servers: Vec<&str> = server.split(',').map(str::trim).collect();
    Ok(api::Api::new(servers[0], token).with_bridges(&servers))
}

async fn fleet_run(
    api: &api::Api,
    pid: Option<u32>,
    devices: usize,
    hz: f64,
    duration: Duration,
    baselines: bool,
) -> anyhow::Result<()> {
    let (tokens, _) = api.fleet(devices).await?;
    let tokens: Vec<Option<String>> = tokens.into_iter().map(Some).collect();
    let before = pid.and_then(fleet::rss_kib);
    let bridges = fleet::Bridges::connect_to(&api.bridge_urls(), &tokens, "load").await?;
    tokio::time::sleep(Duration::from_millis(500)).await;
    let per_connection = match (before, pid.and_then(fleet::rss_kib)) {
        (Some(a), Some(b)) => Some((b as f64 - a as f64) / devices as f64),
        _ => None,
    };
    let cpu_before = pid.and_then(fleet::cpu_seconds);
    let mut server = bridges.stream(hz, duration).await?;
    let cpu = match (cpu_before, pid.and_then(fleet::cpu_seconds)) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    println!(
        "load: {devices} bridges at {hz} Hz for {} s",
        duration.as_secs()
    );
    println!("{}", server.report("wheelgrid"));
    if let Some(cpu) = cpu {
        println!(
            "server CPU: {cpu:.2} s (user and system) over the run: {:.2} us a message acked",
            1e6 * cpu / server.acked.max(1) as f64
        );
    }
    if hz > 0.0 {
        let offered = devices as f64 * hz * duration.as_secs_f64();
        println!(
            "kept up with {:.2} % of the offered {:.0} msg/s",
            100.0 * server.acked as f64 / offered,
            devices as f64 * hz
        );
    }
    if let Some(kib) = per_connection {
        println!(
            "server memory per idle bridge connection: {kib:.1} KiB (RSS growth over {devices} connections)"
        );
    }
    if baselines {
        let echo = fleet::echo_server().await?;
        let none: Vec<Option<String>> = vec![None; devices];
        let mut baseline = fleet::Bridges::connect(&echo, &none, "echo")
            .await?
            .stream(hz, duration)
            .await?;
        println!("{}", baseline.report("echo baseline"));
        println!(
            "ingest ratio, wheelgrid / echo: {:.2}",
            server.rate() / baseline.rate().max(1e-9)
        );
        let rows = server.acked.max(100_000);
        let storage = storage::measure(rows, 1024).await?;
        println!(
            "storage baseline ({rows} rows in transactions of 1024, the server's schema, WAL, synchronous=FULL): \
             raw prepared inserts {:.0} rows/s; the server's log writer code {:.0} rows/s ({:.2} of raw); \
             the same without the chain {:.0} rows/s (the chain costs {:.1} %)",
            storage.raw,
            storage.server,
            storage.server / storage.raw,
            storage.unchained,
            100.0 * (1.0 - storage.server / storage.unchained)
        );
        println!(
            "stored rows ratio, wheelgrid at this load / raw inserts: {:.2}",
            server.rate() / storage.raw
        );
    }
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    let mut runtime = tokio::runtime::Builder::new_multi_thread();
    runtime.enable_all();
    if matches!(cli.run, Run::Office { .. }) {
        runtime.on_thread_park(office::bridges_priority());
    }
    runtime.build()?.block_on(run(cli))
}

async fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.run {
        Run::Fleet {
            devices,
            hz,
            duration,
            baselines,
        } => {
            let api = api(&cli)?;
            fleet_run(
                &api,
                cli.server_pid,
                devices,
                hz,
                Duration::from_secs(duration),
                baselines,
            )
            .await
        }
        Run::Office {
            bridges,
            duration,
            rounds,
            ref work,
        } => {
            office::run(
                &api(&cli)?,
                bridges,
                Duration::from_secs(duration),
                rounds.max(1),
                work,
            )
            .await
        }
        Run::Edge { duration } => edge::run(&api(&cli)?, Duration::from_secs(duration)).await,
        Run::Recompute { samples, repeats } => recompute::run(samples, repeats.max(1)).await,
        Run::Pages { repeats } => pages::run(repeats.max(1)).await,
    }
}
