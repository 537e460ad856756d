//! `wheelgrid-bridge load`: many bridges at once against a server, with baselines.
//!
//! Sets up (through the REST API, with an administrator's token) one field with a
//! prescription, the study's implement, and for each simulated bridge a device and a
//! running job; connects them all; measures the server's memory per idle connection
//! (from `/proc/<pid>/status` when `--server-pid` is given); then streams samples from
//! every bridge at `--hz` for `--duration` seconds (`--hz 0`: as fast as acks allow, 64
//! in flight per bridge) and reports throughput, ack latency, command latency and error
//! frames. With `--baselines`, the same client then loads a bare tokio-tungstenite echo
//! server on loopback, and the same rows are inserted into a scratch SQLite database in
//! batches, so every figure can also be read as a ratio.

use anyhow::{Context, bail};
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tokio::sync::Mutex;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// What to load.
#[derive(Debug, Clone)]
pub struct LoadConfig {
    /// The server's base URL.
    pub server: String,
    /// An administrator's API token.
    pub admin_token: String,
    /// How many bridges.
    pub devices: usize,
    /// Samples a second per bridge; 0 for as fast as acks allow.
    pub hz: f64,
    /// How long to stream.
    pub duration: Duration,
    /// The server's process id, to read its memory.
    pub server_pid: Option<u32>,
    /// Also measure the echo and SQLite baselines.
    pub baselines: bool,
    /// Afterwards, time recomputing the first job from its log.
    pub recompute: bool,
}

/// Latencies, in microseconds.
#[derive(Debug, Default)]
struct Samples(Vec<u64>);

impl Samples {
    fn quantile(&mut self, q: f64) -> f64 {
        if self.0.is_empty() {
            return f64::NAN;
        }
        self.0.sort_unstable();
        let i = ((self.0.len() - 1) as f64 * q).round() as usize;
        self.0[i] as f64 / 1000.0
    }
}

/// One run's figures.
#[derive(Debug, Default)]
struct Figures {
    sent: u64,
    acked: u64,
    errors: u64,
    seconds: f64,
    ack: Samples,
    command: Samples,
}

impl Figures {
    fn report(&mut self, name: &str) -> String {
        format!(
            "{name}: {} sent, {} acked in {:.1} s = {:.0} msg/s; ack latency p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; \
             command latency p50 {:.2} ms, p99 {:.2} ms ({} commands); {} error frames",
            self.sent,
            self.acked,
            self.seconds,
            self.acked as f64 / self.seconds.max(1e-9),
            self.ack.quantile(0.5),
            self.ack.quantile(0.99),
            self.ack.quantile(1.0),
            self.command.quantile(0.5),
            self.command.quantile(0.99),
            self.command.0.len(),
            self.errors
        )
    }
}

fn rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

async fn call(
    http: &reqwest::Client,
    config: &LoadConfig,
    method: reqwest::Method,
    path: &str,
    body: Value,
) -> anyhow::Result<Value> {
    let response = http
        .request(
            method,
            format!("{}{path}", config.server.trim_end_matches('/')),
        )
        .bearer_auth(&config.admin_token)
        .json(&body)
        .send()
        .await?;
    let status = response.status();
    let text = response.text().await?;
    if !status.is_success() {
        bail!("{path}: {status}: {text}");
    }
    Ok(serde_json::from_str(&text)?)
}

/// Makes the devices and their running jobs; answers the device tokens and job ids.
async fn set_up(config: &LoadConfig) -> anyhow::Result<(Vec<String>, Vec<i64>)> {
    let http = reqwest::Client::new();
    use reqwest::Method;
    let field = call(
        &http,
        config,
        Method::POST,
        "/api/v1/fields",
        json!({"name": "load test", "cell_length_m": 40,
        "cell_width_m": 3.6, "cells_along": 7, "cells_across": 10}),
    )
    .await?;
    let id = field["id"].as_i64().context("field id")?;
    call(
        &http,
        config,
        Method::PUT,
        &format!("/api/v1/fields/{id}/prescription"),
        json!({"default_rate": 150, "cells": []}),
    )
    .await?;
    let implement = call(&http, config, Method::POST, "/api/v1/implements", json!({"name": "load test", "working_width_m": 3.6,
        "wheel_diameter_m": 0.62, "sensors": [{"name": "encoder", "pulses_per_rev": 360}, {"name": "proximity", "pulses_per_rev": 30}],
        "primary_sensor": "proximity"})).await?;
    let implement_id = implement["id"].as_i64().context("implement id")?;
    let mut tokens = Vec::with_capacity(config.devices);
    let mut jobs = Vec::with_capacity(config.devices);
    for i in 0..config.devices {
        let device = call(
            &http,
            config,
            Method::POST,
            "/api/v1/devices",
            json!({"name": format!("load {i}")}),
        )
        .await?;
        let device_id = device["id"].as_i64().context("device id")?;
        let job = call(
            &http,
            config,
            Method::POST,
            "/api/v1/jobs",
            json!({"name": format!("load {i}"), "field_id": id,
            "implement_id": implement_id, "device_id": device_id, "coefficient": 0.038}),
        )
        .await?;
        jobs.push(job["id"].as_i64().context("job id")?);
        tokens.push(device["token"].as_str().context("token")?.to_string());
    }
    Ok((tokens, jobs))
}

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn connect(url: &str, token: Option<&str>, boot: &str) -> anyhow::Result<Socket> {
    let mut request = url.into_client_request()?;
    if let Some(token) = token {
        request
            .headers_mut()
            .insert("authorization", format!("Bearer {token}").parse()?);
    }
    let (mut ws, _) = tokio_tungstenite::connect_async(request).await?;
    let hello =
        json!({"type": "hello", "protocol": 1, "boot": boot, "sensors": ["encoder", "proximity"]});
    ws.send(Message::text(hello.to_string())).await?;
    // The server answers welcome; the echo baseline echoes the hello.
    ws.next().await.context("no answer to hello")??;
    Ok(ws)
}

/// Streams from one bridge until `until`, recording latencies into `figures`.
async fn stream(
    mut ws: Socket,
    hz: f64,
    until: Instant,
    figures: Arc<Mutex<Figures>>,
    in_flight: Arc<AtomicU64>,
) -> anyhow::Result<()> {
    let mut sent_at: VecDeque<(u64, Instant)> = VecDeque::new();
    let mut send_times: BTreeMap<u64, Instant> = BTreeMap::new();
    let mut seq = 0u64;
    let mut local = Figures::default();
    let period = if hz > 0.0 {
        Some(Duration::from_secs_f64(1.0 / hz))
    } else {
        None
    };
    let mut next_send = Instant::now();
    let window = 64usize;
    loop {
        let now = Instant::now();
        let may_send = now < until
            && match period {
                Some(_) => now >= next_send,
                None => sent_at.len() < window,
            };
        if may_send {
            seq += 1;
            // About 2.5 m/s at any rate: 0.25 m of wheel a sample at 10 Hz.
            let metres = seq as f64 * 2.5 / hz.max(10.0);
            let revs = metres / (std::f64::consts::PI * 0.62);
            let frame = json!({"type": "sample", "seq": seq, "t_ms": (seq as f64 * 1000.0 / hz.max(10.0)) as u64,
                "counts": {"encoder": (revs * 360.0) as u32, "proximity": (revs * 30.0) as u32}});
            let at = Instant::now();
            ws.send(Message::text(frame.to_string())).await?;
            sent_at.push_back((seq, at));
            send_times.insert(seq, at);
            local.sent += 1;
            in_flight.fetch_add(1, Ordering::Relaxed);
            if let Some(p) = period {
                next_send += p;
            }
            continue;
        }
        if now >= until && sent_at.is_empty() {
            break;
        }
        let wait = match (period, now < until) {
            (Some(_), true) => next_send.saturating_duration_since(now),
            _ => Duration::from_secs(5),
        };
        let frame = match tokio::time::timeout(wait, ws.next()).await {
            Err(_) if now >= until => break,
            Err(_) => continue,
            Ok(None) => break,
            Ok(Some(frame)) => frame?,
        };
        let Message::Text(text) = frame else { continue };
        let value: Value = serde_json::from_str(&text).unwrap_or(Value::Null);
        let received = Instant::now();
        match value["type"].as_str() {
            // The server's ack covers everything up to seq; the echo answers each frame.
            Some("ack") | Some("sample") => {
                let upto = value["seq"].as_u64().unwrap_or(0);
                while let Some(&(s, at)) = sent_at.front() {
                    if s > upto {
                        break;
                    }
                    sent_at.pop_front();
                    local.acked += 1;
                    in_flight.fetch_sub(1, Ordering::Relaxed);
                    local
                        .ack
                        .0
                        .push(received.duration_since(at).as_micros() as u64);
                }
            }
            Some("command") => {
                if let Some(at) = value["seq"].as_u64().and_then(|s| send_times.get(&s)) {
                    local
                        .command
                        .0
                        .push(received.duration_since(*at).as_micros() as u64);
                }
            }
            Some("error") => local.errors += 1,
            _ => {}
        }
        // Keep only what a later command could still answer.
        while send_times.len() > 4096 {
            send_times.pop_first();
        }
    }
    let _ = ws.close(None).await;
    let mut all = figures.lock().await;
    all.sent += local.sent;
    all.acked += local.acked;
    all.errors += local.errors;
    all.ack.0.extend(local.ack.0);
    all.command.0.extend(local.command.0);
    Ok(())
}

async fn run_clients(
    url: &str,
    tokens: &[Option<String>],
    hz: f64,
    duration: Duration,
    pid: Option<u32>,
) -> anyhow::Result<(Figures, Option<f64>)> {
    let before = pid.and_then(rss_kib);
    let mut sockets = Vec::with_capacity(tokens.len());
    for (i, token) in tokens.iter().enumerate() {
        sockets.push(
            connect(url, token.as_deref(), &format!("load-{i}"))
                .await
                .with_context(|| format!("bridge {i}"))?,
        );
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    let per_connection = match (before, pid.and_then(rss_kib)) {
        (Some(a), Some(b)) => Some((b as f64 - a as f64) / tokens.len() as f64),
        _ => None,
    };
    let figures = Arc::new(Mutex::new(Figures::default()));
    let in_flight = Arc::new(AtomicU64::new(0));
    let start = Instant::now();
    let until = start + duration;
    let mut tasks = tokio::task::JoinSet::new();
    for ws in sockets {
        tasks.spawn(stream(ws, hz, until, figures.clone(), in_flight.clone()));
    }
    while let Some(done) = tasks.join_next().await {
        done??;
    }
    let mut figures = Arc::try_unwrap(figures)
        .map_err(|_| anyhow::anyhow!("figures still shared"))?
        .into_inner();
    figures.seconds = start.elapsed().as_secs_f64();
    Ok((figures, per_connection))
}

/// A bare WebSocket echo server on loopback: the ceiling of the socket layer alone.
async fn echo_server() -> anyhow::Result<String> {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let address = listener.local_addr()?;
    tokio::spawn(async move {
        while let Ok((tcp, _)) = listener.accept().await {
            let _ = tcp.set_nodelay(true);
            tokio::spawn(async move {
                let Ok(mut ws) = tokio_tungstenite::accept_async(tcp).await else {
                    return;
                };
                while let Some(Ok(message)) = ws.next().await {
                    if message.is_text() && ws.send(message).await.is_err() {
                        break;
                    }
                }
            });
        }
    });
    Ok(format!("ws://{address}"))
}

/// The same rows as the server stores, inserted in batches into a scratch database with
/// the server's settings (WAL, synchronous=FULL): the ceiling of SQLite alone.
async fn sqlite_baseline(rows: u64, batch: usize) -> anyhow::Result<f64> {
    use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqliteSynchronous};
    let dir = std::env::temp_dir().join(format!("wheelgrid-load-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("baseline.db");
    let _ = std::fs::remove_file(&path);
    let options = SqliteConnectOptions::new()
        .filename(&path)
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Full);
    let pool = sqlx::sqlite::SqlitePoolOptions::new()
        .max_connections(1)
        .connect_with(options)
        .await?;
    sqlx::query(
        "CREATE TABLE device_log (id INTEGER PRIMARY KEY, device_id INTEGER NOT NULL, boot TEXT NOT NULL, seq BIGINT, \
         t_ms BIGINT NOT NULL, kind TEXT NOT NULL, body TEXT NOT NULL, received_ms BIGINT NOT NULL)",
    )
    .execute(&pool)
    .await?;
    sqlx::query("CREATE UNIQUE INDEX device_log_by_seq ON device_log (device_id, boot, seq)")
        .execute(&pool)
        .await?;
    sqlx::query("CREATE INDEX device_log_by_device ON device_log (device_id, id)")
        .execute(&pool)
        .await?;
    let start = Instant::now();
    let mut seq = 0i64;
    let rows_per_statement = 128;
    while (seq as u64) < rows {
        let mut tx = pool.begin().await?;
        for _ in 0..batch / rows_per_statement {
            let values: Vec<String> = (0..rows_per_statement)
                .map(|r| {
                    let b = r * 6;
                    format!(
                        "(${}, ${}, ${}, ${}, 'sample', ${}, ${})",
                        b + 1,
                        b + 2,
                        b + 3,
                        b + 4,
                        b + 5,
                        b + 6
                    )
                })
                .collect();
            let sql = format!(
                "INSERT INTO device_log (device_id, boot, seq, t_ms, kind, body, received_ms) VALUES {} \
                 ON CONFLICT (device_id, boot, seq) DO NOTHING RETURNING id",
                values.join(", ")
            );
            let mut query = sqlx::query(&sql);
            for _ in 0..rows_per_statement {
                seq += 1;
                query = query
                    .bind(seq % 100)
                    .bind("load")
                    .bind(seq)
                    .bind(seq * 100)
                    .bind(r#"{"encoder":123456,"proximity":10288}"#)
                    .bind(seq);
            }
            query.fetch_all(&mut *tx).await?;
        }
        tx.commit().await?;
    }
    let rate = seq as f64 / start.elapsed().as_secs_f64();
    pool.close().await;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(rate)
}

/// Runs the load and prints the report.
pub async fn run(config: LoadConfig) -> anyhow::Result<()> {
    let (tokens, jobs) = set_up(&config).await?;
    let url = format!(
        "{}/api/v1/bridge",
        config
            .server
            .trim_end_matches('/')
            .replacen("http", "ws", 1)
    );
    let tokens: Vec<Option<String>> = tokens.into_iter().map(Some).collect();
    let (mut server, per_connection) =
        run_clients(&url, &tokens, config.hz, config.duration, config.server_pid).await?;
    println!(
        "load: {} bridges at {} Hz for {} s",
        config.devices,
        config.hz,
        config.duration.as_secs_f64()
    );
    println!("{}", server.report("wheelgrid"));
    if let Some(kib) = per_connection {
        println!(
            "server memory per idle bridge connection: {kib:.1} KiB (RSS growth over {} connections)",
            config.devices
        );
    }
    if config.recompute
        && let Some(job) = jobs.first()
    {
        let http = reqwest::Client::new();
        let started = Instant::now();
        call(
            &http,
            &config,
            reqwest::Method::POST,
            &format!("/api/v1/jobs/{job}/recompute"),
            json!({"coefficient": 0.0}),
        )
        .await?;
        let elapsed = started.elapsed();
        let per_bridge = server.acked / config.devices.max(1) as u64;
        println!(
            "recompute of job {job} ({per_bridge} messages) through the API: {:.1} ms",
            elapsed.as_secs_f64() * 1000.0
        );
    }
    if config.baselines {
        let echo = echo_server().await?;
        let none: Vec<Option<String>> = vec![None; config.devices];
        let (mut baseline, _) = run_clients(&echo, &none, config.hz, config.duration, None).await?;
        println!("{}", baseline.report("echo baseline"));
        let ours = server.acked as f64 / server.seconds;
        let theirs = baseline.acked as f64 / baseline.seconds;
        println!(
            "ingest ratio, wheelgrid / echo: {:.2}",
            ours / theirs.max(1e-9)
        );
        let raw = sqlite_baseline(server.acked.max(10_000), 1024).await?;
        println!("sqlite baseline: {raw:.0} rows/s in transactions of 1024 rows, 128 a statement");
        println!(
            "stored rows ratio, wheelgrid / raw sqlite: {:.2}",
            ours / raw.max(1e-9)
        );
    }
    Ok(())
}
