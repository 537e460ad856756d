//! Two copies of one job, which must agree: the one a protocol-2 bridge runs (and
//! commands the controller from) and the server's, computed from the stored stream.
//! Long seeded random drives over a field with reference marks, on an implement with
//! three sections and a metering delay, the driver pressing cab keys that reach the job
//! late, through random link cuts, bridge kills (-9, then started again on its spool)
//! and server kills (-9, then started again on its database). Every message the bridge
//! sent carries what it commanded; the server checks each against its own copy. At the
//! end: every stored message was checked, and none differed (no `command_diverged`).
//!
//! CI runs one drive. For more:
//!
//!     WHEELGRID_COPY_RUNS=20 cargo test --release -p wheelgrid-tests --test two_copies -- --nocapture
//!
//! `WHEELGRID_COPY_SEED` repeats a run (each run prints its seed).

use reqwest::Method;
use serde_json::{Value, json};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::time::Instant;
use wheelgrid_core::odometry::{Implement, ImplementSpec};
use wheelgrid_core::simulate::{Drive, Simulator};
use wheelgrid_tests::relay::{Link, Relay, until};
use wheelgrid_tests::tractor::{Commands, holds, start_bridge};
use wheelgrid_tests::{Server, send};

/// A small seeded generator (xorshift), so a failing run can be repeated.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
}

/// How many times faster than real time the tractor drives.
const SPEEDUP: u64 = 8;

/// The field: 12 cells of 25 m along 300 m rows with marks at 100 m and 200 m, 8 columns
/// of 1.8 m across (four passes of the 3.6 m boom), each cell its own rate.
fn field() -> (Value, Value) {
    let field = json!({"name": "Marked strip", "cell_length_m": 25, "cell_width_m": 1.8,
        "cells_along": 12, "cells_across": 8, "marks_m": [100, 200]});
    let cells: Vec<Value> = (1..=12)
        .flat_map(|m| (1..=8).map(move |n| json!({"m": m, "n": n, "rate": 100 + 10 * m + n})))
        .collect();
    (
        field,
        json!({"unit": "kg/ha", "default_rate": 0, "cells": cells}),
    )
}

fn implement(delay_s: f64) -> Value {
    json!({"name": "Boom", "working_width_m": 3.6, "wheel_diameter_m": 0.62,
        "sensors": [{"name": "encoder", "pulses_per_rev": 360}, {"name": "proximity", "pulses_per_rev": 30}],
        "primary_sensor": "proximity", "metering_delay_s": delay_s,
        "sections": [{"width_m": 1.2}, {"width_m": 1.2}, {"width_m": 1.2}]})
}

/// A press on the cab page, pressed `late_ms` before it is sent; tried again (with the
/// same id) while the bridge cannot be reached, as the page does.
async fn press(base: String, token: String, job_id: i64, key: &str, id: String, late_ms: i64) {
    let pressed_at = wheelgrid_server_now_ms() - late_ms;
    let http = reqwest::Client::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    while Instant::now() < deadline {
        let answer = http
            .post(format!("{base}/api/v1/jobs/{job_id}/keys"))
            .bearer_auth(&token)
            .json(&json!({"key": key, "id": id, "pressed_at_ms": pressed_at}))
            .send()
            .await;
        if answer.is_ok_and(|a| a.status().is_success()) {
            return;
        }
        tokio::time::sleep(Duration::from_millis(300)).await;
    }
    panic!("the press {id} was never taken");
}

fn wheelgrid_server_now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

async fn one_drive(seed: u64) {
    let mut rng = Rng(seed.max(1));
    let delay_s = [0.0, 1.5][rng.below(2) as usize];
    let mut server = Server::start().await;
    let (field, prescription) = field();
    let seeded = server
        .seed_job_with("cab-pi", field, prescription, implement(delay_s), 0.038)
        .await;
    let admin = wheelgrid_tests::BOOTSTRAP.to_string();
    let relay = Relay::start(&server.base).await;
    let spool = tempfile::tempdir().expect("spool");
    let commands: Commands = Arc::new(Mutex::new(Vec::new()));
    let token = seeded.device_token.clone();
    let mut bridge = start_bridge(&token, &relay.url, spool.path(), "2", &commands);
    assert!(
        until(Duration::from_secs(20), || holds(&commands, seeded.job_id)).await,
        "the bridge never had its job"
    );
    let spec: ImplementSpec = serde_json::from_value(implement(delay_s)).expect("spec");
    let tractor = Implement::new(&spec).expect("implement");
    let drive = Drive {
        passes: 4,
        pass_length_m: 299.0,
        marks_m: vec![100.0, 200.0],
        mark_error_m: 0.3,
        row_length_m: Some(300.0),
        seed,
        ..Drive::default()
    };
    let steps: Vec<_> = Simulator::new(&tractor, drive).collect();
    let last_ms = steps.last().map_or(0, |s| s.t_ms);
    // What happens when, on the drive's clock: a fault or a press every 6 to 20 s.
    let mut at = 5_000 + rng.below(10_000);
    let mut events = Vec::new();
    while at < last_ms {
        events.push((at, rng.below(6)));
        at += 6_000 + rng.below(14_000);
    }
    println!(
        "seed {seed}: {} steps, delay {delay_s} s, {} events",
        steps.len(),
        events.len()
    );
    let start = Instant::now();
    let mut next = 0;
    let mut presses = tokio::task::JoinSet::new();
    let mut restore_link: Option<u64> = None;
    for step in &steps {
        tokio::time::sleep_until(start + Duration::from_millis(step.t_ms / SPEEDUP)).await;
        if restore_link.is_some_and(|t| step.t_ms >= t) {
            relay.set(Link::Open);
            restore_link = None;
        }
        while next < events.len() && events[next].0 <= step.t_ms {
            let (t, what) = events[next];
            next += 1;
            match what {
                0 => {
                    println!("  {:>6.1} s: the link goes down", t as f64 / 1000.0);
                    relay.set(Link::Down);
                    restore_link = Some(t + 1_000 + rng.below(8_000));
                }
                1 => {
                    println!("  {:>6.1} s: the link goes silent", t as f64 / 1000.0);
                    relay.set(Link::Silent);
                    restore_link = Some(t + 1_000 + rng.below(8_000));
                }
                2 => {
                    println!("  {:>6.1} s: the bridge is killed -9", t as f64 / 1000.0);
                    bridge.child.start_kill().expect("kill");
                    let _ = bridge.child.wait().await;
                    bridge = start_bridge(&token, &relay.url, spool.path(), "2", &commands);
                }
                3 => {
                    println!("  {:>6.1} s: the server is killed -9", t as f64 / 1000.0);
                    server = server.restart_same_port().await;
                }
                key => {
                    // A marker, or a pause and a resume, pressed on the cab page a moment
                    // before they are sent.
                    let keys: &[&str] = if key == 4 {
                        &["marker"]
                    } else {
                        &["pause", "resume"]
                    };
                    // The resume a second after the pause, both sent at once.
                    let first_late = 1_000 + rng.below(3_000) as i64;
                    for (i, k) in keys.iter().enumerate() {
                        let late = first_late - 1_000 * i as i64;
                        println!(
                            "  {:>6.1} s: {k} pressed on the cab page, sent {late} ms later",
                            t as f64 / 1000.0
                        );
                        let id = format!("press-{seed}-{t}-{i}");
                        presses.spawn(press(
                            server.base.clone(),
                            admin.clone(),
                            seeded.job_id,
                            k,
                            id,
                            late,
                        ));
                    }
                }
            }
        }
        bridge.feed(step).await;
    }
    relay.set(Link::Open);
    while let Some(done) = presses.join_next().await {
        done.expect("a press");
    }
    bridge.drain().await;
    let (_, device) = send(server.admin(
        Method::GET,
        &format!("/api/v1/devices/{}", seeded.device_id),
    ))
    .await;
    let messages = device["messages"].as_u64().expect("messages");
    let job = format!("/api/v1/jobs/{}", seeded.job_id);
    let (status, view) = send(server.admin(Method::POST, &format!("{job}/finish"))).await;
    assert!(status.is_success(), "{view}");
    let checked = view["commands_checked"].as_u64().unwrap_or(0);
    let diverged = view["commands_diverged"].as_u64().unwrap_or(0);
    let late = view["late_keys"].as_array().map_or(0, Vec::len);
    println!(
        "seed {seed}: {messages} messages stored, {checked} of the bridge's commands checked, \
         {diverged} differed; {late} keys placed late"
    );
    assert_eq!(diverged, 0, "{view}");
    assert!(
        !view["warnings"]
            .as_array()
            .expect("warnings")
            .iter()
            .any(|w| w["code"] == "command_diverged"),
        "{view}"
    );
    assert_eq!(checked, messages, "every message was checked: {view}");
    let (_, stays) = send(server.admin(Method::GET, &format!("{job}/as-applied"))).await;
    assert!(stays.as_array().is_some_and(|s| s.len() > 20), "{stays}");
}

#[tokio::test]
async fn a_bridges_commands_and_the_servers_agree_through_cuts_kills_and_late_keys() {
    let runs: u64 = std::env::var("WHEELGRID_COPY_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    let first: u64 = std::env::var("WHEELGRID_COPY_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| wheelgrid_server_now_ms() as u64);
    for run in 0..runs {
        let seed = first.wrapping_add(run);
        println!("WHEELGRID_COPY_SEED={seed} repeats this run");
        one_drive(seed).await;
    }
}
