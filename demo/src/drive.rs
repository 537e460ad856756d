//! The drive: a simulated tractor working the demo field through a bridge run in this
//! process, over the real protocol on loopback, and the demo following the job from the
//! server's side as it goes.

use crate::DemoArgs;
use crate::api::Api;
use crate::farm::{ACROSS, Farm, MARKS_M, ROW_M};
use reqwest::Method;
use serde_json::Value;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use wheelgrid_bridge::client::{ClientConfig, CommandSink, Dip};
use wheelgrid_bridge::edge::ToEdge;
use wheelgrid_bridge::spool::Spool;
use wheelgrid_core::odometry::{Implement, ImplementSpec};
use wheelgrid_core::simulate;
use wheelgrid_core::simulate::meter::{MeterDrive, MeterSpec};
use wheelgrid_core::wire::Command;

/// Counts the commands the simulated rate controller is given.
#[derive(Default, Clone)]
struct Controller {
    commands: Arc<AtomicU64>,
}

impl Controller {
    fn commands(&self) -> u64 {
        self.commands.load(Ordering::Relaxed)
    }
}

impl CommandSink for Controller {
    fn command(&mut self, _: &Command) {
        self.commands.fetch_add(1, Ordering::Relaxed);
    }
}

/// The bridge under way, and what the demo watches of it.
pub(crate) struct Drive {
    bridge: tokio::task::JoinHandle<anyhow::Result<()>>,
    controller: Controller,
    /// How many times faster than real time the drive goes (1 for "as fast as it can",
    /// whose clock the demo cannot know).
    scale: f64,
}

/// Starts the simulated tractor and the bridge it feeds, against the server at `base`:
/// the tractor waits for the bridge to hold the job.
pub(crate) fn start(args: &DemoArgs, base: &str, farm: &Farm) -> anyhow::Result<Drive> {
    let implement = Implement::new(&ImplementSpec::study()).map_err(|e| anyhow::anyhow!("{e}"))?;
    let drive = simulate::Drive {
        passes: ACROSS * 5,
        pass_length_m: ROW_M,
        seed: args.seed,
        // The driver presses marker at the field's reference marks, as on a long row.
        marks_m: MARKS_M.to_vec(),
        mark_error_m: 0.3,
        pass_end_error_m: 0.3,
        row_length_m: Some(ROW_M),
        ..simulate::Drive::default()
    };
    let (tx, rx) = wheelgrid_bridge::edge::inlet();
    let speedup = args.speedup;
    let source = tx.clone();
    let (known, waits) = tokio::sync::watch::channel(false);
    // The metering drive follows every command the controller gets, 1.5 s late and with
    // a 0.8 s lag, and its meter counts into each sample.
    let controller = Controller::default();
    let (tap, commands) = wheelgrid_bridge::source::MeterTap::new(Box::new(controller.clone()));
    let meter = wheelgrid_bridge::source::SimMeter {
        name: "meter".into(),
        drive: MeterDrive::new(MeterSpec {
            seed: args.seed,
            ..MeterSpec::default()
        })?,
        commands,
    };
    tokio::spawn(async move {
        wheelgrid_bridge::source::wait_for_job(Some(waits)).await;
        let _ = wheelgrid_bridge::source::simulate_metered(
            implement,
            drive,
            speedup,
            source.clone(),
            Some(meter),
        )
        .await;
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
        server: base.to_string(),
        token: farm.device_token.clone(),
        sensors: vec!["encoder".into(), "proximity".into(), "meter".into()],
        drain_timeout: Duration::from_secs(60),
        max_backoff: Duration::from_secs(2),
        trusted_link: false,
        tls: wheelgrid_bridge::link::tls_config(None)?,
        protocol: wheelgrid_core::wire::PROTOCOL_EDGE,
        dip,
    };
    let mut spool = Spool::in_memory();
    spool.new_boot()?;
    let bridge = tokio::spawn(wheelgrid_bridge::run(wheelgrid_bridge::Bridge {
        config,
        spool,
        dir: None,
        sink: Box::new(tap),
        latency_log: None,
        to_edge: tx,
        events: rx,
        known: Some(known),
    }));
    Ok(Drive {
        bridge,
        controller,
        scale,
    })
}

/// Follows the job from the server's side until the bridge is done: a line for each new
/// pass, and what the link is doing when the server's view stands still.
pub(crate) async fn follow(api: &Api, job_id: i64, drive: &Drive) -> anyhow::Result<()> {
    let mut last_pass = u64::MAX;
    let mut quiet = Quiet::default();
    loop {
        tokio::time::sleep(Duration::from_millis(250)).await;
        let state = api
            .call(Method::GET, &format!("/api/v1/jobs/{job_id}"), None)
            .await?;
        let seq = state["seq"].as_u64().unwrap_or(0);
        if let Some(said) = quiet.heard(seq, drive.controller.commands(), drive.scale) {
            println!("  {said}");
        }
        let pass = state["pass"].as_u64().unwrap_or(0);
        if pass != last_pass && state["phase"] == "applying" {
            last_pass = pass;
            // Counted from 1, as the pages count passes (the API counts from 0).
            println!(
                "  pass {:>2} {:<7} column {}: {:.2} ha, {:.1} kg so far",
                pass + 1,
                state["direction"].as_str().unwrap_or(""),
                state["n"].as_u64().unwrap_or(0),
                state["area_ha"].as_f64().unwrap_or(0.0),
                state["amount_kg"].as_f64().unwrap_or(0.0)
            );
        }
        if drive.bridge.is_finished() {
            return Ok(());
        }
    }
}

impl Drive {
    /// Waits for the bridge's end (everything acked); answers the commands the
    /// controller was given.
    pub(crate) async fn finish(self) -> anyhow::Result<u64> {
        self.bridge.await??;
        Ok(self.controller.commands())
    }
}

/// Finishes the job and prints its as-applied totals, and its warnings if any.
pub(crate) async fn report(api: &Api, job_id: i64, commands: u64) -> anyhow::Result<()> {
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
        "finished: {} stays, {:.3} ha worked, {:.1} kg applied; the controller got {commands} rate commands",
        stays.as_array().map_or(0, Vec::len),
        done["area_ha"].as_f64().unwrap_or(0.0),
        done["amount_kg"].as_f64().unwrap_or(0.0),
    );
    if let Some(n) = done["nutrients"].as_object() {
        println!(
            "nitrogen applied: {:.1} kg N, {:.1} kg N/ha ({}); the application record: GET /api/v1/records, /records",
            n["n_kg"].as_f64().unwrap_or(0.0),
            n["n_kg_ha"].as_f64().unwrap_or(0.0),
            n["from"].as_str().unwrap_or("?"),
        );
    }
    if let Some(measured) = done["measured_kg"].as_f64() {
        let commanded = done["amount_kg"].as_f64().unwrap_or(0.0);
        println!(
            "the meter measured {measured:.1} kg against {commanded:.1} kg commanded ({:+.1} %); its response time (T50) {}",
            (measured / commanded - 1.0) * 100.0,
            done["measured_delay_s"]
                .as_f64()
                .map_or("not measured".into(), |t| format!(
                    "{t:.2} s over {} rate changes",
                    done["measured_delay_changes"]
                ))
        );
    }
    if let Some(profile) = done["slip_profile"].as_object() {
        let slips: Vec<f64> = profile["slip"]
            .as_array()
            .map(|s| s.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default();
        let (lo, hi) = slips
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), &u| (l.min(u), h.max(u)));
        let passes = profile["passes"].as_array().map_or(0, Vec::len);
        if !slips.is_empty() {
            println!(
                "the field's slip, learned from its last {passes} passes: {:.2} % to {:.2} % along the row",
                lo * 100.0,
                hi * 100.0
            );
        }
    }
    let moved: Vec<f64> = stays
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|s| Some((s["placed_to_m"].as_f64()? - s["to_m"].as_f64()?).abs()))
        .collect();
    if !moved.is_empty() {
        println!(
            "the record was placed after the fact: {} stays' ends moved {:.2} m on average, {:.2} m at most",
            moved.len(),
            moved.iter().sum::<f64>() / moved.len() as f64,
            moved.iter().copied().fold(0.0, f64::max)
        );
    }
    if done["warnings"].as_array().is_some_and(|w| !w.is_empty()) {
        println!("warnings: {}", done["warnings"]);
    }
    Ok(())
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
