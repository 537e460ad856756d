//! A ten-hour job recomputed through the API.
//!
//! A server reads a device at most 1,000 frames a second, so streaming ten hours of
//! samples in would take six minutes; instead this starts a server (in this process, on
//! a scratch database), makes the job through the REST API, stops the server, writes the
//! simulated tractor's ten hours into the job's device log with the server's own log
//! writer code, starts the server again (which replays the job: the restart time is
//! reported too) and times `POST /api/v1/jobs/{id}/recompute` over HTTP.

use crate::api::Api;
use reqwest::Method;
use serde_json::json;
use std::time::Instant;
use tokio_util::sync::CancellationToken;
use wheelgrid_core::odometry::{Implement, ImplementSpec};
use wheelgrid_core::simulate::{Drive, Simulator};
use wheelgrid_core::wire::BridgeMessage;
use wheelgrid_server::db::log::{Kind, LogDb, NewEntry, SLOTS};
use wheelgrid_server::{AppState, ServerConfig};

const TOKEN: &str = "bench-bootstrap-token-0123456789abcdef";

/// A server in this process.
pub(crate) struct Running {
    /// Its API, as the bootstrap administrator.
    pub api: Api,
    stop: CancellationToken,
    served: tokio::task::JoinHandle<anyhow::Result<()>>,
}

/// Starts a server on the database at `url`; answers it and how long its start took, ms.
pub(crate) async fn serve(url: &str) -> anyhow::Result<(Running, f64)> {
    let config = ServerConfig {
        bootstrap_token: Some(TOKEN.into()),
        ..ServerConfig::default()
    };
    let started = Instant::now();
    let (state, _): (AppState, _) = wheelgrid_server::start(url, config).await?;
    let restored_ms = started.elapsed().as_secs_f64() * 1000.0;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let base = format!("http://{}", listener.local_addr()?);
    let stop = CancellationToken::new();
    let served = tokio::spawn(wheelgrid_server::serve(
        listener,
        state,
        stop.clone().cancelled_owned(),
    ));
    Ok((
        Running {
            api: Api::new(&base, TOKEN),
            stop,
            served,
        },
        restored_ms,
    ))
}

impl Running {
    /// Stops it.
    pub(crate) async fn stop(self) -> anyhow::Result<()> {
        self.stop.cancel();
        self.served.await??;
        Ok(())
    }
}

/// Runs it and prints the report.
pub async fn run(samples: usize, repeats: usize) -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("recompute.db");
    let url = format!("sqlite://{}", path.display());
    let (server, _) = serve(&url).await?;
    let api = &server.api;
    // The core benchmark's field: 50 x 200 cells of 10 m, a rate in every cell.
    let field = api
        .call(
            Method::POST,
            "/api/v1/fields",
            json!({"name": "ten hours", "cell_length_m": 10, "cell_width_m": 3.6,
            "cells_along": 50, "cells_across": 200}),
        )
        .await?;
    let field = field["id"].as_i64().unwrap_or(0);
    let cells: Vec<_> = (1..=50u32)
        .flat_map(|m| {
            (1..=200u32).map(move |n| json!({"m": m, "n": n, "rate": 100 + (m * 7 + n * 13) % 90}))
        })
        .collect();
    api.call(
        Method::PUT,
        &format!("/api/v1/fields/{field}/prescription"),
        json!({"unit": "kg/ha", "default_rate": 150, "cells": cells}),
    )
    .await?;
    let implement = api.implement().await?;
    let (device, _) = api.device("ten hours").await?;
    let job = api.job("ten hours", field, implement, device).await?;
    server.stop().await?;

    // Ten hours of the simulated tractor, stored as the log writer stores a bridge's.
    let drive = Drive {
        passes: 200,
        pass_length_m: 495.0,
        ..Drive::default()
    };
    let written = write_drive(path, device, drive, samples).await?;

    let (server, restored_ms) = serve(&url).await?;
    let mut times = Vec::new();
    for i in 0..repeats {
        let coefficient = if i % 2 == 0 { 0.0 } else { 0.038 };
        let started = Instant::now();
        server
            .api
            .call(
                Method::POST,
                &format!("/api/v1/jobs/{job}/recompute"),
                json!({ "coefficient": coefficient }),
            )
            .await?;
        times.push(started.elapsed().as_secs_f64() * 1000.0);
    }
    let state = server
        .api
        .call(
            Method::GET,
            &format!("/api/v1/jobs/{job}"),
            serde_json::Value::Null,
        )
        .await?;
    server.stop().await?;
    times.sort_by(f64::total_cmp);
    println!(
        "recompute of a {}-sample job ({} messages, {} stays) through the API: median {:.1} ms, best {:.1} ms, worst {:.1} ms over {repeats}; \
         the server's start with the job replayed: {restored_ms:.0} ms",
        written.1,
        written.0,
        state["stays"],
        times[times.len() / 2],
        times[0],
        times[times.len() - 1],
    );
    Ok(())
}

/// Writes the simulated tractor's `drive` (at most `samples` samples) into `device`'s
/// log in the database at `path`, with the server's own log writer code, as a bridge's
/// would be stored; answers the messages and samples written.
pub(crate) async fn write_drive(
    path: std::path::PathBuf,
    device: i64,
    drive: Drive,
    samples: usize,
) -> anyhow::Result<(usize, usize)> {
    tokio::task::spawn_blocking(move || -> anyhow::Result<(usize, usize)> {
        let study = Implement::new(&ImplementSpec::study())?;
        let mut log = LogDb::writer(&path)?;
        let sensors = vec!["encoder".to_string(), "proximity".to_string()];
        let boot = log.open_boot(device, "ten-hours", &sensors)?.id;
        let (mut batch, mut messages, mut sampled) = (Vec::with_capacity(1024), 0, 0);
        for step in Simulator::new(&study, drive) {
            let entry = match step.to_frame(&study) {
                BridgeMessage::Sample(s) => {
                    sampled += 1;
                    let mut counts = [None; SLOTS];
                    for (slot, name) in counts.iter_mut().zip(&sensors) {
                        *slot = s.counts.get(name).copied();
                    }
                    NewEntry::sample(device, boot, s.seq, s.t_ms, counts)
                }
                BridgeMessage::Key(k) => NewEntry {
                    device_id: device,
                    boot_id: Some(boot),
                    seq: Some(k.seq),
                    t_ms: k.t_ms,
                    kind: Kind::Key,
                    key: Some(k.key),
                    counts: [None; SLOTS],
                    note: None,
                    controller: None,
                },
                BridgeMessage::Hello(_) => continue,
            };
            batch.push(entry);
            messages += 1;
            if batch.len() == 1024 {
                log.append(&batch, &[])?;
                batch.clear();
            }
            if sampled >= samples {
                break;
            }
        }
        log.append(&batch, &[])?;
        log.checkpoint()?;
        let chunks = log.chunk_stats()?;
        let file = std::fs::metadata(&path)?.len();
        println!(
            "the log: {messages} messages in a {:.1} MB database ({:.1} bytes a message); \
             {} chunks hold {} of them in {:.1} MB ({:.2} bytes an entry)",
            file as f64 / 1e6,
            file as f64 / messages as f64,
            chunks.chunks,
            chunks.entries,
            chunks.bytes as f64 / 1e6,
            chunks.bytes as f64 / chunks.entries.max(1) as f64,
        );
        Ok((messages, sampled))
    })
    .await?
}
