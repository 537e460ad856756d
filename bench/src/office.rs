//! Office work against bridges: does anything a browser or an API client asks for delay
//! a bridge's acks?
//!
//! Sets up a 1,000 x 1,000-cell field placed on Earth, uploads a GeoJSON prescription of
//! one 12,000-vertex polygon to it (a million cells), and starts a job on it. Then
//! streams bridges at 10 Hz twice for the same time: first alone, then while office
//! workers loop over the heaviest office requests there are — six viewers opening the
//! big job's live map page, two opening its report page, one downloading the million-cell
//! prescription, one uploading the polygon again — and reports the bridges' ack latency
//! each time. The bridges send at the same moments of their period in both halves of a
//! round, so the two are compared on the same coincidences of bridges sending together.

use crate::api::Api;
use crate::fleet::{Bridges, Figures};
use anyhow::Context;
use reqwest::Method;
use serde_json::{Value, json};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use wheelgrid_core::grid::{LocalPoint, Origin};

/// Vertices of the uploaded polygon.
pub const VERTICES: usize = 12_000;

const ORIGIN: Origin = Origin {
    lat: 43.83,
    lon: 125.35,
    bearing_deg: 12.5,
};

/// The polygon: a wobbly circle over most of a field `width` by `length` metres.
fn polygon(width: f64, length: f64) -> String {
    let (cx, cy) = (width / 2.0, length / 2.0);
    let r = 0.45 * width.min(length);
    let mut ring: Vec<Value> = (0..VERTICES)
        .map(|i| {
            let a = i as f64 / VERTICES as f64 * std::f64::consts::TAU;
            let wobble = 1.0 + 0.05 * (a * 37.0).sin();
            let p = ORIGIN.to_lat_lon(LocalPoint {
                x: cx + r * wobble * a.cos(),
                y: cy + r * wobble * a.sin(),
            });
            json!([p.lon, p.lat])
        })
        .collect();
    ring.push(ring[0].clone());
    json!({"type": "FeatureCollection", "features": [{"type": "Feature",
        "properties": {"rate": 180}, "geometry": {"type": "Polygon", "coordinates": [ring]}}]})
    .to_string()
}

/// A signed-in browser: the cookie jar holding an operator's session.
pub(crate) async fn browser(api: &Api) -> anyhow::Result<Arc<reqwest::cookie::Jar>> {
    let (user, first, second) = (
        "office-load",
        "load-one-time-password",
        "load-test-password-2",
    );
    api.call(
        Method::POST,
        "/api/v1/users",
        json!({"username": user, "password": first, "role": "operator"}),
    )
    .await?;
    let jar = Arc::new(reqwest::cookie::Jar::default());
    let client = reqwest::Client::builder()
        .cookie_provider(jar.clone())
        .build()?;
    let session: Value = client
        .post(format!("{}/api/v1/session", api.base()))
        .json(&json!({"username": user, "password": first}))
        .send()
        .await?
        .json()
        .await?;
    let csrf = session["csrf_token"].as_str().context("csrf token")?;
    client
        .post(format!("{}/api/v1/session/password", api.base()))
        .header("x-csrf-token", csrf)
        .json(&json!({"current_password": first, "new_password": second}))
        .send()
        .await?
        .error_for_status()?;
    Ok(jar)
}

/// The office's browsers and API clients are on other machines, the farm office's PC
/// and the agronomist's: here they share this machine's two cores with the server and
/// the bridges, so they run at the lowest CPU priority, as if elsewhere, and what they
/// take from the server's bridges is what the server gives them. (Reading their big
/// answers still costs the kernel's loopback copies, which no priority governs.)
/// `WHEELGRID_LOAD_OFFICE_PRIORITY=normal` runs them at the bridges' priority instead.
fn office_priority() {
    use thread_priority::{
        NormalThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy,
        set_thread_priority_and_policy, thread_native_id,
    };
    if std::env::var("WHEELGRID_LOAD_OFFICE_PRIORITY").is_ok_and(|p| p == "normal") {
        return;
    }
    let policy = ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Idle);
    let _ = set_thread_priority_and_policy(thread_native_id(), ThreadPriority::Min, policy);
}

/// The bridges of the office part are machines of their own too, the implements': this
/// process's runtime workers, which run them, are raised to the real-time priority of the
/// server's log writer the first time each goes idle (through `on_thread_park`), so a
/// bridge woken here does not wait behind this process's own office workers for the core.
/// `WHEELGRID_LOAD_BRIDGE_PRIORITY=normal` leaves them at normal priority.
pub fn bridges_priority() -> impl Fn() + Send + Sync + 'static {
    let raise = std::env::var("WHEELGRID_LOAD_BRIDGE_PRIORITY").map_or(true, |p| p != "normal");
    move || {
        thread_local! {
            static RAISED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
        }
        if raise && !RAISED.replace(true) {
            // Refused without the privilege: the bridges then run at normal priority.
            let _ = wheelgrid_server::realtime(wheelgrid_server::REALTIME_PRIORITY);
        }
    }
}

/// One office worker's loop; answers the requests it completed and the 503s among them.
async fn work(
    until: Instant,
    done: Arc<AtomicU64>,
    busy: Arc<AtomicU64>,
    mut request: impl FnMut() -> reqwest::RequestBuilder,
) -> anyhow::Result<()> {
    while Instant::now() < until {
        let response = request().send().await?;
        let status = response.status();
        // Read the whole answer, as a browser would.
        let _ = response.bytes().await?;
        if status.as_u16() == 503 {
            busy.fetch_add(1, Ordering::Relaxed);
            tokio::time::sleep(Duration::from_millis(200)).await;
        } else if !status.is_success() {
            anyhow::bail!("office request failed: {status}");
        }
        done.fetch_add(1, Ordering::Relaxed);
    }
    Ok(())
}

/// The heaviest office work there is, ready to run against a server: a million-cell
/// field placed on Earth with a 12,000-vertex prescription and a running job on it, and a
/// signed-in browser.
pub struct OfficeLoad {
    api: Api,
    field: i64,
    big_job: i64,
    page: Arc<reqwest::cookie::Jar>,
    upload_path: String,
    geojson: String,
}

/// The four kinds of office work, in the order of [`OfficeLoad::start`]'s counters.
pub const KINDS: [&str; 4] = ["map", "report", "download", "upload"];

/// Every kind of office work.
pub fn all_work() -> Vec<String> {
    KINDS.iter().map(|k| k.to_string()).collect()
}

/// What one run of the office load did: requests answered (and 503s among them) by kind.
pub struct OfficeDone(Vec<(&'static str, Arc<AtomicU64>, Arc<AtomicU64>)>);

impl OfficeDone {
    /// In words.
    pub fn words(&self) -> String {
        self.0
            .iter()
            .map(|(name, done, busy)| {
                format!(
                    "{} {name} ({} answered 503)",
                    done.load(Ordering::Relaxed),
                    busy.load(Ordering::Relaxed)
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}

impl OfficeLoad {
    /// Sets the field, prescription, job and browser up.
    pub async fn setup(api: &Api) -> anyhow::Result<OfficeLoad> {
        let (cells_along, cells_across, l1, l2) = (1_000u32, 1_000u32, 5.0, 3.6);
        let field = api
            .call(
                Method::POST,
                "/api/v1/fields",
                json!({"name": "office load", "cell_length_m": l1, "cell_width_m": l2,
                "cells_along": cells_along, "cells_across": cells_across,
                "origin": {"lat": ORIGIN.lat, "lon": ORIGIN.lon, "bearing_deg": ORIGIN.bearing_deg}}),
            )
            .await?;
        let field = field["id"].as_i64().context("field id")?;
        let geojson = polygon(f64::from(cells_across) * l2, f64::from(cells_along) * l1);
        let upload_path = format!("/api/v1/fields/{field}/prescription?default_rate=150");
        let started = Instant::now();
        let answer = api
            .put_raw(
                &upload_path,
                "application/geo+json",
                geojson.clone().into_bytes(),
            )
            .await?;
        println!(
            "office setup: a {}-vertex GeoJSON polygon ({:.2} MB) placed on a {cells_along} x {cells_across}-cell field in {:.0} ms: \
             {} cells, {} under the polygon",
            VERTICES,
            geojson.len() as f64 / 1e6,
            started.elapsed().as_secs_f64() * 1000.0,
            answer["summary"]["cells"],
            answer["summary"]["explicit_cells"],
        );
        let implement = api.implement().await?;
        let (device, _) = api.device("office load").await?;
        let big_job = api.job("office load", field, implement, device).await?;
        let page = browser(api).await?;
        Ok(OfficeLoad {
            api: api.clone(),
            field,
            big_job,
            page,
            upload_path,
            geojson,
        })
    }

    /// Starts the office workers for `duration`, on a runtime and threads of their own, so
    /// reading their big answers never delays this process's own work; join the handle
    /// for what they did. Only the kinds of work named in `kinds` (of [`KINDS`]) run.
    pub fn start(
        &self,
        duration: Duration,
        kinds: &[String],
    ) -> std::thread::JoinHandle<anyhow::Result<OfficeDone>> {
        let wanted: Vec<bool> = KINDS.iter().map(|k| kinds.iter().any(|w| w == k)).collect();
        let counters: Vec<(&'static str, Arc<AtomicU64>, Arc<AtomicU64>)> = [
            "live map pages",
            "report pages",
            "prescription downloads",
            "uploads",
        ]
        .into_iter()
        .map(|name| {
            (
                name,
                Arc::new(AtomicU64::new(0)),
                Arc::new(AtomicU64::new(0)),
            )
        })
        .collect();
        let until = Instant::now() + duration;
        let base = self.api.base().to_string();
        let office_api = self.api.clone();
        let (field, big_job) = (self.field, self.big_job);
        let (page, upload_path, geojson) = (
            self.page.clone(),
            self.upload_path.clone(),
            self.geojson.clone(),
        );
        std::thread::spawn(move || -> anyhow::Result<OfficeDone> {
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .on_thread_start(office_priority)
                .enable_all()
                .build()?;
            let jobs = counters
                .iter()
                .map(|(_, done, busy)| (done.clone(), busy.clone()))
                .collect::<Vec<_>>();
            runtime.block_on(async move {
                let page = reqwest::Client::builder().cookie_provider(page).build()?;
                let api = Api::new(office_api.base(), office_api.token());
                let mut workers = tokio::task::JoinSet::new();
                for i in 0..10usize {
                    let kind = match i {
                        0..6 => 0,
                        6..8 => 1,
                        8 => 2,
                        _ => 3,
                    };
                    if !wanted[kind] {
                        continue;
                    }
                    let (done, busy) = jobs[kind].clone();
                    let (page, api, base, upload_path, geojson) = (
                        page.clone(),
                        api.clone(),
                        base.clone(),
                        upload_path.clone(),
                        geojson.clone(),
                    );
                    workers.spawn(async move {
                        match kind {
                            0 => {
                                work(until, done, busy, || {
                                    page.get(format!("{base}/jobs/{big_job}"))
                                })
                                .await
                            }
                            1 => {
                                work(until, done, busy, || {
                                    page.get(format!("{base}/jobs/{big_job}/report"))
                                })
                                .await
                            }
                            2 => {
                                work(until, done, busy, || {
                                    api.request(
                                        Method::GET,
                                        &format!("/api/v1/fields/{field}/prescription"),
                                    )
                                })
                                .await
                            }
                            _ => {
                                work(until, done, busy, || {
                                    api.request(Method::PUT, &upload_path)
                                        .header("content-type", "application/geo+json")
                                        .body(geojson.clone())
                                })
                                .await
                            }
                        }
                    });
                }
                while let Some(done) = workers.join_next().await {
                    done??;
                }
                anyhow::Ok(())
            })?;
            Ok(OfficeDone(counters))
        })
    }
}

/// Runs it and prints the report: `rounds` times the bridges alone, then beside the
/// office work named in `kinds`, each for `duration`, on the same connections' devices.
pub async fn run(
    api: &Api,
    bridges: usize,
    duration: Duration,
    rounds: usize,
    kinds: &[String],
) -> anyhow::Result<()> {
    if let Some(unknown) = kinds.iter().find(|w| !KINDS.contains(&w.as_str())) {
        anyhow::bail!(
            "--work {unknown}: the office work is one of {}",
            KINDS.join(", ")
        );
    }
    let load = OfficeLoad::setup(api).await?;
    let (tokens, _) = api.fleet(bridges).await?;
    let tokens: Vec<Option<String>> = tokens.into_iter().map(Some).collect();
    let url = api.bridge_url();
    println!("office work: {}", kinds.join(", "));
    let mut ratios = Vec::new();
    for round in 1..=rounds {
        // A boot of its own each time: the same boot's seqs from 1 again would be acked
        // as resends, without being stored.
        let alone_connected = Bridges::connect(&url, &tokens, &format!("alone-{round}")).await?;
        // The two halves send at the same moments: which bridges happen to send in the
        // same millisecond, and so wait for one another's commit, is the same on both
        // sides of the ratio (each round draws them anew).
        let phases = alone_connected.phases();
        let mut alone = alone_connected.stream(10.0, duration).await?;
        let bridges_connected = Bridges::connect(&url, &tokens, &format!("office-{round}"))
            .await?
            .with_phases(phases);
        let office = load.start(duration, kinds);
        let mut with: Figures = bridges_connected.stream(10.0, duration).await?;
        let office = office
            .join()
            .map_err(|_| anyhow::anyhow!("the office workers panicked"))??;
        println!(
            "round {round}: office work in {:.0} s: {}",
            duration.as_secs_f64(),
            office.words()
        );
        let (p99_alone, p99_with) = (alone.ack.quantile(0.99), with.ack.quantile(0.99));
        println!(
            "{}",
            alone.report(&format!("{bridges} bridges at 10 Hz, alone"))
        );
        println!(
            "{}",
            with.report(&format!("{bridges} bridges at 10 Hz, with office work"))
        );
        let ratio = p99_with / p99_alone.max(1e-9);
        println!(
            "round {round}: ack p99 with office work / without: {p99_with:.2} ms / {p99_alone:.2} ms = {ratio:.2}x"
        );
        ratios.push((ratio, p99_with));
    }
    if rounds > 1 {
        let worst = ratios.iter().map(|r| r.0).fold(0.0, f64::max);
        let worst_p99 = ratios.iter().map(|r| r.1).fold(0.0, f64::max);
        println!(
            "over {rounds} rounds: worst ratio {worst:.2}x, worst p99 with office work {worst_p99:.2} ms"
        );
    }
    Ok(())
}
