//! `GET /metrics`: what whoever runs a fleet scrapes, in the Prometheus text format
//! (OpenMetrics 1.0), for any signed-in viewer or API token (docs/deploy.md).
//!
//! The live path only counts: [`Metrics`] is atomics, written by the log writer and the
//! bridges' connections without a lock, so a scrape (on an office thread, at the lowest
//! priority) can never hold up an ack. Everything else (connections, jobs, queues, the
//! database's size, the disk's free space) is read when scraped.

use crate::error::AppResult;
use crate::state::AppState;
use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use prometheus_client::encoding::{EncodeMetric, MetricEncoder, NoLabelSet};
use prometheus_client::metrics::counter::{ConstCounter, Counter};
use prometheus_client::metrics::gauge::ConstGauge;
use prometheus_client::metrics::{MetricType, TypedMetric};
use prometheus_client::registry::{Registry, Unit};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// What the live path counts. Cheap to clone: every field is shared.
#[derive(Debug, Clone, Default)]
pub(crate) struct Metrics {
    /// Bridge messages stored in the log.
    pub(crate) stored: Counter,
    /// Messages acked without being stored again: resends of what was stored.
    pub(crate) resent: Counter,
    /// Acks sent to bridges.
    pub(crate) acks: Counter,
    /// Transactions of the log that failed (their bridges are told `store_failed`).
    pub(crate) failed_commits: Counter,
    /// From a message queued for the log writer to its ack handed to its connection.
    pub(crate) ack_latency: Latency,
    /// One transaction of the log, fsync included.
    pub(crate) commit: Latency,
}

/// The upper bounds of the latency buckets, in seconds.
const BOUNDS: [f64; 14] = [
    0.0005, 0.001, 0.002, 0.003, 0.005, 0.0075, 0.01, 0.02, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5,
];

/// A histogram of durations that records with a few relaxed atomic additions and no
/// lock (the crate's own histogram takes a mutex, which a scrape would share with the
/// log writer).
#[derive(Debug, Clone, Default)]
pub(crate) struct Latency(Arc<LatencyCounts>);

#[derive(Debug, Default)]
struct LatencyCounts {
    /// One count per bucket of [`BOUNDS`], and one past the last.
    buckets: [AtomicU64; BOUNDS.len() + 1],
    sum_ns: AtomicU64,
}

impl Latency {
    /// Counts one duration.
    pub(crate) fn observe(&self, d: Duration) {
        let seconds = d.as_secs_f64();
        let i = BOUNDS.partition_point(|&bound| bound < seconds);
        self.0.buckets[i].fetch_add(1, Ordering::Relaxed);
        let ns = u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
        self.0.sum_ns.fetch_add(ns, Ordering::Relaxed);
    }
}

impl TypedMetric for Latency {
    const TYPE: MetricType = MetricType::Histogram;
}

impl EncodeMetric for Latency {
    fn encode(&self, mut encoder: MetricEncoder) -> Result<(), std::fmt::Error> {
        let counts: Vec<u64> = self
            .0
            .buckets
            .iter()
            .map(|b| b.load(Ordering::Relaxed))
            .collect();
        let buckets: Vec<(f64, u64)> = BOUNDS
            .iter()
            .copied()
            .chain([f64::INFINITY])
            .zip(counts.iter().copied())
            .collect();
        let sum = self.0.sum_ns.load(Ordering::Relaxed) as f64 / 1e9;
        encoder.encode_histogram::<NoLabelSet>(sum, counts.iter().sum(), &buckets, None)
    }

    fn metric_type(&self) -> MetricType {
        MetricType::Histogram
    }
}

/// The content type of the OpenMetrics text format, which Prometheus asks for first.
const CONTENT_TYPE: &str = "application/openmetrics-text; version=1.0.0; charset=utf-8";

/// `GET /metrics`.
pub(crate) async fn serve(State(state): State<AppState>) -> AppResult<Response> {
    let database_bytes = state.db.size_bytes().await?;
    let text = render(&state, database_bytes);
    Ok(([(header::CONTENT_TYPE, CONTENT_TYPE)], text).into_response())
}

/// Every metric, as text.
fn render(state: &AppState, database_bytes: u64) -> String {
    let m = &state.hub.metrics;
    let live = state.hub.counts();
    let office = state.offload.depth();
    let mut r = Registry::with_prefix("wheelgrid");
    r.register(
        "bridges_connected",
        "Bridge connections open to this server",
        gauge(live.connected),
    );
    r.register(
        "jobs_running",
        "Jobs running on this server",
        gauge(live.jobs),
    );
    r.register(
        "messages_stored",
        "Bridge messages stored in the log",
        m.stored.clone(),
    );
    r.register(
        "messages_resent",
        "Bridge messages acked again without being stored twice (resends)",
        m.resent.clone(),
    );
    r.register("acks", "Acks sent to bridges", m.acks.clone());
    r.register_with_unit(
        "ack_latency",
        "From a bridge message queued for the log writer to its ack handed to its connection: the commit, the job and the command included",
        Unit::Seconds,
        m.ack_latency.clone(),
    );
    r.register_with_unit(
        "commit",
        "One transaction of the device log, fsync included",
        Unit::Seconds,
        m.commit.clone(),
    );
    r.register(
        "commits_failed",
        "Transactions of the device log that failed",
        m.failed_commits.clone(),
    );
    r.register(
        "log_queue_depth",
        "Requests waiting for the log writer",
        gauge(state.hub.requests().len()),
    );
    r.register(
        "office_queue_depth",
        "Office work (big pages, uploads, exports) waiting for an office thread",
        gauge(office.waiting),
    );
    r.register(
        "office_running",
        "Office work running on an office thread",
        gauge(office.running),
    );
    r.register(
        "office_busy",
        "Office requests answered 503 because too much office work waited",
        ConstCounter::new(office.refused),
    );
    r.register_with_unit(
        "database_size",
        "The database's size on disk (SQLite: the file and its WAL)",
        Unit::Bytes,
        gauge(database_bytes),
    );
    if let Some(file) = state.db.file() {
        let dir = file.parent().unwrap_or(std::path::Path::new("."));
        if let Ok(free) = fs4::available_space(dir) {
            r.register_with_unit(
                "storage_free",
                "Free space on the database's disk",
                Unit::Bytes,
                gauge(free),
            );
        }
    }
    r.register_with_unit(
        "storage_floor",
        "Below this much free space bridge messages are refused (WHEELGRID_MIN_FREE_MB)",
        Unit::Bytes,
        gauge(state.config.min_free_mb.saturating_mul(1024 * 1024)),
    );
    r.register(
        "storage_full",
        "1 while bridge messages are refused for want of disk space",
        gauge(u64::from(state.hub.storage_full())),
    );
    let mut text = String::new();
    // Writing to a String does not fail.
    let _ = prometheus_client::encoding::text::encode(&mut text, &r);
    text
}

/// A value read when scraped.
fn gauge(value: impl TryInto<i64>) -> ConstGauge<i64> {
    ConstGauge::new(value.try_into().unwrap_or(i64::MAX))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_duration_falls_in_the_first_bucket_at_or_above_it() {
        let l = Latency::default();
        l.observe(Duration::from_micros(400));
        l.observe(Duration::from_millis(1));
        l.observe(Duration::from_micros(1500));
        l.observe(Duration::from_secs(10));
        let mut r = Registry::default();
        r.register_with_unit("t", "t", Unit::Seconds, l);
        let mut text = String::new();
        prometheus_client::encoding::text::encode(&mut text, &r).unwrap();
        for line in [
            "t_seconds_count 4",
            "t_seconds_bucket{le=\"0.0005\"} 1",
            "t_seconds_bucket{le=\"0.001\"} 2",
            "t_seconds_bucket{le=\"0.002\"} 3",
            "t_seconds_bucket{le=\"2.5\"} 3",
            "t_seconds_bucket{le=\"+Inf\"} 4",
            "t_seconds_sum 10.0029",
        ] {
            assert!(text.lines().any(|l| l == line), "no {line:?} in\n{text}");
        }
    }
}
