//! `wheelgrid demo`: the whole product on one machine.
//!
//! Starts the server on its embedded SQLite, seeds what a farm sets up first — a field
//! with a prescription, the study's implement, the study's calibration run, a bridge
//! device and a running job — through the real REST API, then drives the job with the
//! simulated bridge over the real protocol on loopback: a tractor whose wheel slips
//! about 3.8 % works the field pass by pass. It prints the address and how to sign in,
//! follows the job as it goes, and prints the as-applied totals at the end.

use crate::cli::DemoArgs;
use anyhow::{Context, bail};
use serde_json::{Value, json};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use wheelgrid_bridge::client::{ClientConfig, CommandSink, Dip};
use wheelgrid_bridge::edge::ToEdge;
use wheelgrid_bridge::spool::Spool;
use wheelgrid_core::odometry::{Implement, ImplementSpec};
use wheelgrid_core::simulate::Drive;
use wheelgrid_core::wire::Command;

/// The study's calibration run, built in so the demo runs from anywhere.
pub(crate) const PAPER_RUN_CSV: &str = include_str!("../../examples/paper-calibration.csv");

/// Cells along the demo field's 280 m rows.
const ALONG: u32 = 7;
/// Columns across the demo field, each five passes of the 3.6 m implement.
const ACROSS: u32 = 4;
/// The demo field's reference marks: the driver presses marker level with each, and the
/// live map shows the job re-anchoring there.
const MARKS_M: [f64; 2] = [100.0, 200.0];

struct Api {
    http: reqwest::Client,
    base: String,
    token: String,
}

impl Api {
    async fn call(
        &self,
        method: reqwest::Method,
        path: &str,
        body: Option<Value>,
    ) -> anyhow::Result<Value> {
        let mut request = self
            .http
            .request(method.clone(), format!("{}{path}", self.base))
            .bearer_auth(&self.token);
        if let Some(body) = body {
            request = request.json(&body);
        }
        let response = request
            .send()
            .await
            .with_context(|| format!("{method} {path}"))?;
        let status = response.status();
        let text = response.text().await?;
        if !status.is_success() {
            bail!("{method} {path}: {status}: {text}");
        }
        Ok(if text.is_empty() {
            Value::Null
        } else {
            serde_json::from_str(&text)?
        })
    }
}

/// Counts the commands the simulated rate controller is given.
#[derive(Default, Clone)]
struct Controller {
    commands: Arc<AtomicU64>,
}

impl CommandSink for Controller {
    fn command(&mut self, _: &Command) {
        self.commands.fetch_add(1, Ordering::Relaxed);
    }
}

/// What the demo says of the link: the server's view standing still while the bridge's
/// controller is still commanded, and the view catching up.
#[derive(Debug, Default)]
struct Quiet {
    /// The last seq the server's view included, when it changed, and the controller's
    /// commands then.
    seq: u64,
    since: Option<(std::time::Instant, u64)>,
    said: bool,
}

impl Quiet {
    /// The view's seq now and the commands the controller has had; a line to print when
    /// the view stood still for a second once the drive began while the controller was
    /// commanded, or moved again after that.
    fn heard(&mut self, seq: u64, commands: u64, scale: f64) -> Option<String> {
        let now = std::time::Instant::now();
        let Some((since, commands_then)) = self.since else {
            self.since = Some((now, commands));
            self.seq = seq;
            return None;
        };
        let drive_s = (now - since).as_secs_f64() * scale;
        if seq != self.seq {
            self.seq = seq;
            self.since = Some((now, commands));
            return std::mem::take(&mut self.said).then(|| {
                format!("the link is back after {drive_s:.0} s: the backlog brings the server's view up to date")
            });
        }
        let more = commands - commands_then;
        let stood = now - since >= Duration::from_secs(1);
        (!self.said && seq > 0 && stood && more > 0).then(|| {
            self.said = true;
            format!(
                "the server has heard nothing for {drive_s:.0} s; the bridge meters on from its copy of the job ({more} commands to the controller meanwhile)"
            )
        })
    }
}

/// Runs the demo.
pub(crate) async fn run(args: DemoArgs) -> anyhow::Result<()> {
    let dir = match &args.database_url {
        Some(_) => None,
        None => Some(tempfile_dir()?),
    };
    let database_url = match (&args.database_url, &dir) {
        (Some(url), _) => url.clone(),
        (None, Some(dir)) => format!("sqlite://{}", dir.join("wheelgrid-demo.db").display()),
        (None, None) => unreachable!("a folder is made when no URL is given"),
    };
    // Claimed as a server's first, so a demo never writes into a database another server
    // is serving.
    let opening = crate::db::Opening::Server { standby: false };
    let db = crate::db::Db::open_as(&database_url, opening).await?;
    let password = crate::auth::new_secret("")?
        .chars()
        .take(12)
        .collect::<String>();
    let tag = password[..4].to_ascii_lowercase();
    let username = format!("demo-{tag}");
    let hash = crate::auth::hash_password(password.clone()).await?;
    crate::db::users::insert(&db.write, &username, &hash, crate::auth::Role::Admin, None)
        .await?
        .context("creating the demo user")?;
    let user = crate::db::users::by_username(&db.read, &username)
        .await?
        .context("the demo user")?;
    let (_, token) = crate::service::users::issue_token(&db, user.id, "demo").await?;
    let (state, _) = crate::start_on(db, crate::ServerConfig::default()).await?;
    let listener = tokio::net::TcpListener::bind(&args.listen)
        .await
        .with_context(|| format!("listening on {}", args.listen))?;
    let address = listener.local_addr()?;
    let base = format!("http://{address}");
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(crate::serve(listener, state, async move {
        tokio::select! {
            () = crate::shutdown_signal() => {},
            _ = stop_rx => {},
        }
    }));
    println!("wheelgrid demo listening on {base}");
    println!("sign in as {username} with the password {password}");
    println!("database: {}", crate::db::redacted(&database_url));

    let api = Api {
        http: reqwest::Client::new(),
        base: base.clone(),
        token,
    };
    use reqwest::Method;
    let field = api
        .call(
            Method::POST,
            "/api/v1/fields",
            Some(
                json!({"name": format!("Demo field {tag}"), "cell_length_m": 40, "cell_width_m": 18, "lean_deg": 0,
                "cells_along": ALONG, "cells_across": ACROSS, "marks_m": MARKS_M,
                "origin": {"lat": 43.83, "lon": 125.35, "bearing_deg": 12.5}}),
            ),
        )
        .await?;
    let field_id = field["id"].as_i64().context("field id")?;
    // Rates rising towards the far corner, 120 to 210 kg/ha.
    let cells: Vec<Value> = (1..=ALONG)
        .flat_map(|m| {
            (1..=ACROSS).map(move |n| json!({"m": m, "n": n, "rate": 100 + 10 * (m + n)}))
        })
        .collect();
    let summary = api
        .call(
            Method::PUT,
            &format!("/api/v1/fields/{field_id}/prescription"),
            Some(json!({"unit": "kg/ha", "default_rate": 150, "cells": cells})),
        )
        .await?;
    let implement = api.call(Method::POST, "/api/v1/implements", Some(json!({"name": format!("2BFJ-6 (the study's) {tag}"),
        "working_width_m": 3.6, "wheel_diameter_m": 0.62,
        "sensors": [{"name": "encoder", "pulses_per_rev": 360}, {"name": "proximity", "pulses_per_rev": 30}],
        "primary_sensor": "proximity"}))).await?;
    let implement_id = implement["id"].as_i64().context("implement id")?;
    let calibration = api
        .call(
            Method::POST,
            "/api/v1/calibrations",
            Some(
                json!({"name": format!("The study's run, poles every 25 m {tag}"), "implement_id": implement_id,
                "pole_spacing_m": 25, "kind": "calibration"}),
            ),
        )
        .await?;
    let calibration_id = calibration["id"].as_i64().context("calibration id")?;
    let runs = wheelgrid_core::calibration::parse_runs_csv(PAPER_RUN_CSV, 25.0)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    for run in &runs {
        api.call(
            Method::POST,
            &format!("/api/v1/calibrations/{calibration_id}/runs"),
            Some(serde_json::to_value(run)?),
        )
        .await?;
    }
    let device = api
        .call(
            Method::POST,
            "/api/v1/devices",
            Some(json!({"name": format!("demo bridge {tag}")})),
        )
        .await?;
    let device_id = device["id"].as_i64().context("device id")?;
    let device_token = device["token"]
        .as_str()
        .context("device token")?
        .to_string();
    let job = api
        .call(
            Method::POST,
            "/api/v1/jobs",
            Some(json!({"name": format!("Demo field {tag}, urea"), "field_id": field_id, "implement_id": implement_id,
                "device_id": device_id, "calibration_id": calibration_id, "start_direction": "forward"})),
        )
        .await?;
    let job_id = job["id"].as_i64().context("job id")?;
    println!(
        "seeded: field {field_id} ({ALONG} x {ACROSS} cells, {:.1} kg prescribed), implement {implement_id}, \
         calibration {calibration_id} (u = {:.4} % proximity), device {device_id}, job {job_id}",
        summary["summary"]["total_product"].as_f64().unwrap_or(0.0),
        job["coefficients"]["proximity"].as_f64().unwrap_or(0.0) * 100.0
    );
    println!("follow it: {base}/api/v1/jobs/{job_id} (live: {base}/api/v1/jobs/{job_id}/live)");

    let sim_implement =
        Implement::new(&ImplementSpec::study()).map_err(|e| anyhow::anyhow!("{e}"))?;
    let drive = Drive {
        passes: ACROSS * 5,
        pass_length_m: 279.0,
        seed: args.seed,
        // The driver presses marker at the field's reference marks, as on a long row.
        marks_m: MARKS_M.to_vec(),
        mark_error_m: 0.3,
        row_length_m: Some(f64::from(ALONG) * 40.0),
        ..Drive::default()
    };
    let (tx, rx) = wheelgrid_bridge::edge::inlet();
    let speedup = args.speedup;
    let source = tx.clone();
    let (known, waits) = tokio::sync::watch::channel(false);
    tokio::spawn(async move {
        wheelgrid_bridge::source::wait_for_job(Some(waits)).await;
        let _ =
            wheelgrid_bridge::source::simulate(sim_implement, drive, speedup, source.clone()).await;
        let _ = source.send(ToEdge::SourceEnded);
    });
    let scale = if speedup > 0.0 { speedup } else { 1.0 };
    let dip = args.link_dip.map(|seconds| Dip {
        at: Duration::from_secs_f64(30.0 / scale),
        length: Duration::from_secs_f64(seconds / scale),
    });
    if let Some(seconds) = args.link_dip {
        println!(
            "the bridge's link goes silent for {seconds} s, 30 s into the drive; it applies on from its own copy of the job"
        );
    }
    let config = ClientConfig {
        server: base.clone(),
        token: device_token,
        sensors: vec!["encoder".into(), "proximity".into()],
        drain_timeout: Duration::from_secs(60),
        max_backoff: Duration::from_secs(2),
        trusted_link: false,
        tls: wheelgrid_bridge::link::tls_config(None)?,
        protocol: wheelgrid_core::wire::PROTOCOL_EDGE,
        dip,
    };
    let mut spool = Spool::in_memory();
    spool.new_boot()?;
    let controller = Controller::default();
    let bridge = tokio::spawn(wheelgrid_bridge::run(wheelgrid_bridge::Bridge {
        config,
        spool,
        dir: None,
        sink: Box::new(controller.clone()),
        latency_log: None,
        to_edge: tx,
        events: rx,
        known: Some(known),
    }));
    let mut last_pass = u64::MAX;
    let mut quiet = Quiet::default();
    loop {
        tokio::time::sleep(Duration::from_millis(250)).await;
        let state = api
            .call(Method::GET, &format!("/api/v1/jobs/{job_id}"), None)
            .await?;
        let commands = controller.commands.load(Ordering::Relaxed);
        if let Some(said) = quiet.heard(state["seq"].as_u64().unwrap_or(0), commands, scale) {
            println!("  {said}");
        }
        let pass = state["pass"].as_u64().unwrap_or(0);
        if pass != last_pass && state["phase"] == "applying" {
            last_pass = pass;
            println!(
                "  pass {pass:>2} {:<7} column {}: {:.2} ha, {:.1} kg so far",
                state["direction"].as_str().unwrap_or(""),
                state["n"].as_u64().unwrap_or(0),
                state["area_ha"].as_f64().unwrap_or(0.0),
                state["amount_kg"].as_f64().unwrap_or(0.0)
            );
        }
        if bridge.is_finished() {
            break;
        }
    }
    bridge.await??;
    let done = api
        .call(Method::POST, &format!("/api/v1/jobs/{job_id}/finish"), None)
        .await?;
    let stays = api
        .call(
            Method::GET,
            &format!("/api/v1/jobs/{job_id}/as-applied"),
            None,
        )
        .await?;
    println!(
        "finished: {} stays, {:.3} ha worked, {:.1} kg applied; the controller got {} rate commands",
        stays.as_array().map_or(0, Vec::len),
        done["area_ha"].as_f64().unwrap_or(0.0),
        done["amount_kg"].as_f64().unwrap_or(0.0),
        controller.commands.load(Ordering::Relaxed),
    );
    let warnings = done["warnings"].as_array().map_or(0, Vec::len);
    if warnings > 0 {
        println!("warnings: {}", done["warnings"]);
    }
    if args.exit {
        let _ = stop_tx.send(());
    } else {
        println!("the server keeps running at {base}; Ctrl-C stops it");
    }
    server.await??;
    Ok(())
}

fn tempfile_dir() -> anyhow::Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!("wheelgrid-demo-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}
