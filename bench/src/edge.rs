//! The bridge's own command latency: from reading a sample to handing its command to the
//! controller's sink, in the real bridge program running its job itself (protocol 2).
//!
//! The bridge (`wheelgrid-bridge ... stdin`, a release build beside this one) reads a
//! tractor's counter that this tool prints on its standard input at 10 Hz in real time,
//! and writes each sample's latency, read to sink in microseconds, to its
//! `--latency-log`. Three stretches of the same length: the server idle; the server under
//! the office load of the `office` part (big pages, a million-cell download, a
//! 12,000-vertex upload); and the link down (the bridge's connection through a relay that
//! refuses every connection). Beside the bridge's own figure, the same latency seen from
//! outside: from writing the line to reading the command on its standard output.

use crate::api::Api;
use crate::fleet::Samples;
use crate::office::OfficeLoad;
use anyhow::Context;
use serde_json::json;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use wheelgrid_core::odometry::{Implement, ImplementSpec};
use wheelgrid_core::simulate::{Drive, Emitted, Simulator};
use wheelgrid_tests::relay::{Link, Relay};
use wheelgrid_tests::tractor::line;

/// The `wheelgrid-bridge` program beside this one.
fn bridge_program() -> anyhow::Result<PathBuf> {
    let me = std::env::current_exe()?;
    let dir = me.parent().context("this program's folder")?;
    let bridge = dir.join("wheelgrid-bridge");
    anyhow::ensure!(
        bridge.exists(),
        "{} is missing: build it with cargo build --release -p wheelgrid-bridge",
        bridge.display()
    );
    Ok(bridge)
}

fn quantiles(mut s: Samples) -> String {
    format!(
        "n {}, p50 {:.3} ms, p99 {:.3} ms, p99.9 {:.3} ms, max {:.3} ms",
        s.0.len(),
        s.quantile(0.5),
        s.quantile(0.99),
        s.quantile(0.999),
        s.quantile(1.0)
    )
}

/// Runs it and prints the report.
pub async fn run(api: &Api, duration: Duration) -> anyhow::Result<()> {
    let office = OfficeLoad::setup(api).await?;
    let field = api
        .call(
            reqwest::Method::POST,
            "/api/v1/fields",
            json!({"name": "edge strip", "cell_length_m": 25, "cell_width_m": 3.6,
                "cells_along": 12, "cells_across": 100}),
        )
        .await?;
    let field = field["id"].as_i64().context("field id")?;
    let cells: Vec<_> = (1..=12)
        .flat_map(|m| (1..=100).map(move |n| json!({"m": m, "n": n, "rate": 100 + 10 * m + n % 7})))
        .collect();
    api.call(
        reqwest::Method::PUT,
        &format!("/api/v1/fields/{field}/prescription"),
        json!({"unit": "kg/ha", "default_rate": 0, "cells": cells}),
    )
    .await?;
    let implement = api.implement().await?;
    let (device, token) = api.device("edge latency").await?;
    api.job("edge latency", field, implement, device).await?;

    let relay = Relay::start(api.base()).await;
    let spool = tempfile::tempdir()?;
    let log = spool.path().join("latency.log");
    let mut child = tokio::process::Command::new(bridge_program()?)
        .args(["--server", relay.url.as_str(), "--max-backoff", "1"])
        .arg("--spool")
        .arg(spool.path().join("spool"))
        .arg("--latency-log")
        .arg(&log)
        .arg("stdin")
        .env("WHEELGRID_DEVICE_TOKEN", &token)
        .env("WHEELGRID_LOG", "error")
        .stderr(std::process::Stdio::null())
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .kill_on_drop(true)
        .spawn()?;
    let mut stdin = child.stdin.take().context("stdin")?;
    let stdout = child.stdout.take().context("stdout")?;
    // When each command came out, by the seq it answers.
    let came: Arc<Mutex<Vec<(u64, Instant)>>> = Arc::default();
    let holds = Arc::new(std::sync::atomic::AtomicBool::new(false));
    {
        let (came, holds) = (came.clone(), holds.clone());
        tokio::spawn(async move {
            let mut lines = BufReader::new(stdout).lines();
            while let Ok(Some(line)) = lines.next_line().await {
                let at = Instant::now();
                if let Ok(c) = serde_json::from_str::<serde_json::Value>(&line) {
                    if c["job_id"].as_i64().is_some_and(|id| id > 0) {
                        holds.store(true, std::sync::atomic::Ordering::Relaxed);
                    }
                    if let Some(seq) = c["seq"].as_u64() {
                        came.lock().expect("came").push((seq, at));
                    }
                }
            }
        });
    }
    let deadline = Instant::now() + Duration::from_secs(20);
    while !holds.load(std::sync::atomic::Ordering::Relaxed) {
        anyhow::ensure!(Instant::now() < deadline, "the bridge never had its job");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // A tractor working passes of 299 m, long enough for the three stretches.
    let spec = ImplementSpec::study();
    let tractor = Implement::new(&spec).map_err(|e| anyhow::anyhow!("{e}"))?;
    let passes = (3.0 * duration.as_secs_f64() * 2.5 / 311.0).ceil() as u32 + 1;
    let drive = Drive {
        passes,
        pass_length_m: 299.0,
        ..Drive::default()
    };
    let steps: Vec<_> = Simulator::new(&tractor, drive).collect();
    let phases = [
        "the server idle",
        "the server under office load",
        "the link down",
    ];
    let start = Instant::now();
    let mut written: Vec<Instant> = Vec::new();
    // Each stretch's lines written, and its samples (the bridge logs samples, not keys).
    let mut outside: Vec<(usize, usize)> = Vec::new();
    let mut sampled: Vec<(usize, usize)> = Vec::new();
    let mut samples = 0;
    for i in 0..phases.len() {
        let (from_step, from_sample) = (written.len(), samples);
        let office_run = match i {
            1 => Some(office.start(duration, &crate::office::all_work())),
            _ => None,
        };
        if i == 2 {
            relay.set(Link::Down);
        }
        let until = start + duration * (i as u32 + 1);
        while Instant::now() < until && written.len() < steps.len() {
            let step = &steps[written.len()];
            tokio::time::sleep_until((start + Duration::from_millis(step.t_ms)).into()).await;
            stdin.write_all(line(step, 1_000).as_bytes()).await?;
            written.push(Instant::now());
            samples += usize::from(matches!(step.emitted, Emitted::Sample(_)));
        }
        if let Some(run) = office_run {
            let done = run
                .join()
                .map_err(|_| anyhow::anyhow!("the office workers panicked"))??;
            println!("  office work meanwhile: {}", done.words());
        }
        outside.push((from_step, written.len()));
        sampled.push((from_sample, samples));
    }
    relay.set(Link::Open);
    drop(stdin);
    let _ = tokio::time::timeout(Duration::from_secs(60), child.wait()).await;
    // The bridge logged one latency a line read, in order: the lines of each stretch are
    // the samples written in it.
    let text = std::fs::read_to_string(&log).context("the bridge's latency log")?;
    let inside: Vec<u64> = text.lines().filter_map(|l| l.trim().parse().ok()).collect();
    anyhow::ensure!(
        inside.len() == samples,
        "the bridge logged {} latencies for {samples} samples",
        inside.len()
    );
    // From outside: a line written to the first command that answers it (the seq of a
    // line is its place in the bridge's stream, from 1; a command repeated each second
    // carries the seq of the line it first answered).
    let came = came.lock().expect("came").clone();
    let mut first: HashMap<u64, Instant> = HashMap::new();
    for (seq, at) in came {
        first.entry(seq).or_insert(at);
    }
    for ((name, (from, to)), (first_sample, last_sample)) in phases.iter().zip(outside).zip(sampled)
    {
        println!(
            "edge: {name}: read to sink, in the bridge: {}",
            quantiles(Samples(inside[first_sample..last_sample].to_vec()))
        );
        let mut s = Samples::default();
        for (i, w) in written.iter().enumerate().take(to).skip(from) {
            if let Some(at) = first.get(&(i as u64 + 1)) {
                s.0.push(at.duration_since(*w).as_micros() as u64);
            }
        }
        println!(
            "edge: {name}: line written to command read, from outside (pipes and scheduling included): {}",
            quantiles(s)
        );
    }
    Ok(())
}
