//! The meter sensor end to end: a bridge over the real protocol whose metering drive
//! follows the server's commands after a dead time and a first-order lag, against the
//! real server: every stay measured as the meter gave, the T50 measured, a hopper running
//! empty raised as `meter_stopped` and said loudly on the cab page in a real browser.

use futures_util::StreamExt;
use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use std::process::Stdio;
use std::time::{Duration, SystemTime, UNIX_EPOCH};
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio_tungstenite::tungstenite::Message;
use wheelgrid_core::simulate::meter::{Flow, MeterDrive, MeterSpec};
use wheelgrid_tests::ws::{hear_type, say};
use wheelgrid_tests::{Server, Ws, send, workspace_root};

/// The drive's true product per pulse, and the catch test that finds it.
const KG_PER_PULSE: f64 = 0.001;
const STEP_MS: u64 = 100;
const SPEED_M_S: f64 = 2.5;
const WHEEL_M: f64 = 0.62;
const DEAD_S: f64 = 1.5;
const LAG_S: f64 = 0.8;

/// The simulated metering drive (the core's own, without its wander): the flow it was
/// told, `DEAD_S` later, approached with time constant `LAG_S`; nothing once the hopper
/// is empty.
struct Meter {
    drive: MeterDrive,
}

impl Meter {
    fn new(hopper_kg: Option<f64>) -> Meter {
        let spec = MeterSpec {
            kg_per_pulse: KG_PER_PULSE,
            delay_s: DEAD_S,
            lag_s: LAG_S,
            noise: 0.0,
            hopper_kg,
            seed: 1,
        };
        Meter {
            drive: MeterDrive::new(spec).expect("a drive"),
        }
    }

    /// A command answering the sample of `t_ms`.
    fn tell(&mut self, t_ms: u64, command: &Value) {
        let kg_min = if command["applying"].as_bool().unwrap_or(false) {
            command["flow_kg_min"].as_f64().unwrap_or(0.0)
        } else {
            0.0
        };
        self.drive.command(t_ms, Flow::kg_per_min(kg_min));
    }

    fn pulses(&self) -> u32 {
        self.drive.count().0
    }

    fn empty(&self) -> bool {
        self.drive.is_empty()
    }
}

/// An implement with the study's wheel and encoder and a meter on its feed roller.
fn metered_implement() -> Value {
    json!({"name": "Spreader with a meter", "working_width_m": 3.6, "wheel_diameter_m": WHEEL_M,
        "sensors": [{"name": "encoder", "pulses_per_rev": 360}, {"name": "meter", "kind": "meter"}],
        "primary_sensor": "encoder"})
}

/// 10 m cells, `along` of them, two passes wide, the rate alternating 200 and 100 kg/ha.
fn field_and_rates(along: u32) -> (Value, Value) {
    let field = json!({"name": "Metered strip", "cell_length_m": 10, "cell_width_m": 3.6,
        "cells_along": along, "cells_across": 2});
    let cells: Vec<_> = (1..=along)
        .flat_map(|m| {
            (1..=2)
                .map(move |n| json!({"m": m, "n": n, "rate": if m % 2 == 1 { 200 } else { 100 }}))
        })
        .collect();
    (
        field,
        json!({"unit": "kg/ha", "default_rate": 0, "cells": cells}),
    )
}

/// A running job on the metered implement, with its catch test.
async fn metered_job(server: &Server, along: u32) -> wheelgrid_tests::Seeded {
    let (field, rates) = field_and_rates(along);
    let seeded = server
        .seed_job_on(field, rates, metered_implement(), 0.0)
        .await;
    let (status, test) = send(
        server
            .admin(
                Method::POST,
                &format!("/api/v1/implements/{}/catch-tests", seeded.implement_id),
            )
            .json(&json!({"pulses": 10_000, "kg": 10_000.0 * KG_PER_PULSE})),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{test}");
    // The job was started before the test: start it again so it takes the figure.
    let (status, finished) = send(server.admin(
        Method::POST,
        &format!("/api/v1/jobs/{}/finish", seeded.job_id),
    ))
    .await;
    assert_eq!(status, StatusCode::OK, "{finished}");
    let (status, job) = send(server.admin(Method::POST, "/api/v1/jobs").json(&json!({
        "name": "Metered", "field_id": seeded.field_id, "implement_id": seeded.implement_id,
        "device_id": seeded.device_id, "coefficient": 0.0, "start_direction": "forward"})))
    .await;
    assert_eq!(status, StatusCode::CREATED, "{job}");
    wheelgrid_tests::Seeded {
        job_id: job["id"].as_i64().expect("job id"),
        ..seeded
    }
}

/// What the bridge sent: `(t_s, pass, metres into the pass, meter pulses)` at each sample
/// in a pass.
type Trace = Vec<(f64, u32, f64, u32)>;

/// The bridge's side of the drive.
struct Bridge {
    ws: Ws,
    meter: Meter,
    seq: u64,
    t_ms: u64,
    ground_m: f64,
    /// The bridge clock of each seq, to place a command at the sample it answers.
    sent_at: Vec<(u64, u64)>,
    trace: Trace,
    /// Whether the drive keeps the bridge's clock (for a page to watch) or runs as fast
    /// as the commands come back.
    real_time: bool,
}

impl Bridge {
    async fn connect(
        server: &Server,
        token: &str,
        hopper_kg: Option<f64>,
        real_time: bool,
    ) -> Bridge {
        let mut ws = server.ws(Some(token)).await.expect("connects");
        say(
            &mut ws,
            json!({"type": "hello", "protocol": 1, "boot": "meter-boot",
            "sensors": ["encoder", "meter"]}),
        )
        .await;
        hear_type(&mut ws, "welcome").await;
        Bridge {
            ws,
            meter: Meter::new(hopper_kg),
            seq: 0,
            t_ms: 0,
            ground_m: 0.0,
            sent_at: Vec::new(),
            trace: Vec::new(),
            real_time,
        }
    }

    fn encoder(&self) -> u32 {
        (self.ground_m / (std::f64::consts::PI * WHEEL_M / 360.0)) as u32
    }

    /// Reads the commands that came, within `wait`, telling the meter each at the moment
    /// of the sample it answers.
    async fn commands(&mut self, wait: Duration) {
        let until = tokio::time::Instant::now() + wait;
        while let Ok(Some(Ok(message))) = tokio::time::timeout_at(until, self.ws.next()).await {
            let Message::Text(text) = message else {
                continue;
            };
            let frame: Value = serde_json::from_str(&text).expect("JSON");
            if frame["type"] != "command" {
                continue;
            }
            let seq = frame["seq"].as_u64().unwrap_or(0);
            let at = self
                .sent_at
                .iter()
                .rev()
                .find(|&&(s, _)| s <= seq)
                .map_or(self.t_ms, |&(_, t)| t);
            self.meter.tell(at, &frame);
        }
    }

    /// One sample's step: the meter runs, the implement moves on, the sample goes.
    async fn step(&mut self, pass: Option<(u32, f64)>, speed_m_s: f64) {
        self.t_ms += STEP_MS;
        self.meter.drive.advance(self.t_ms);
        self.ground_m += speed_m_s * STEP_MS as f64 / 1000.0;
        self.seq += 1;
        self.sent_at.push((self.seq, self.t_ms));
        let (meter, encoder) = (self.meter.pulses(), self.encoder());
        say(
            &mut self.ws,
            json!({"type": "sample", "seq": self.seq, "t_ms": self.t_ms,
            "counts": {"encoder": encoder, "meter": meter}}),
        )
        .await;
        if let Some((pass, start_m)) = pass {
            self.trace.push((
                self.t_ms as f64 / 1000.0,
                pass,
                self.ground_m - start_m,
                meter,
            ));
        }
        let wait = if self.real_time { STEP_MS } else { 25 };
        self.commands(Duration::from_millis(wait)).await;
    }

    async fn key(&mut self, key: &str) {
        self.seq += 1;
        self.sent_at.push((self.seq, self.t_ms));
        say(
            &mut self.ws,
            json!({"type": "key", "seq": self.seq, "t_ms": self.t_ms, "key": key}),
        )
        .await;
        self.commands(Duration::from_millis(50)).await;
    }

    /// A pass of `length_m` and a 10 m headland turn; `each` is called after every
    /// sample in the pass with the metres into it.
    async fn pass(
        &mut self,
        pass: u32,
        length_m: f64,
        mut each: impl AsyncFnMut(&mut Bridge, f64),
    ) {
        self.key("pass_start").await;
        let start_m = self.ground_m;
        while self.ground_m - start_m < length_m {
            self.step(Some((pass, start_m)), SPEED_M_S).await;
            let into = self.ground_m - start_m;
            each(self, into).await;
        }
        self.key("pass_end").await;
        for _ in 0..40 {
            self.step(None, 2.5).await;
        }
    }
}

/// The meter's pulses when the implement was `s` metres into `pass`, between samples.
fn pulses_at(trace: &Trace, pass: u32, s: f64) -> f64 {
    let points: Vec<_> = trace.iter().filter(|p| p.1 == pass).collect();
    let i = points.partition_point(|p| p.2 <= s);
    match (i.checked_sub(1).map(|j| points[j]), points.get(i)) {
        (Some(a), Some(b)) => f64::from(a.3) + f64::from(b.3 - a.3) * ((s - a.2) / (b.2 - a.2)),
        (Some(a), None) => f64::from(a.3),
        (None, Some(b)) => f64::from(b.3),
        (None, None) => 0.0,
    }
}

async fn get(server: &Server, path: &str) -> Value {
    let (status, body) = send(server.admin(Method::GET, path)).await;
    assert_eq!(status, StatusCode::OK, "{path}: {body}");
    body
}

fn stopped_warning(job: &Value) -> Option<Value> {
    job["warnings"]
        .as_array()?
        .iter()
        .find(|w| {
            w["code"] == "off_rate"
                && w["active"] == true
                && w["latest"]["cause"] == "meter_stopped"
        })
        .cloned()
}

#[tokio::test]
async fn a_meter_behind_the_commands_is_measured_stay_by_stay_and_its_delay_and_a_dry_hopper_are_found()
 {
    let server = Server::start().await;
    let seeded = metered_job(&server, 12).await;
    let job_path = format!("/api/v1/jobs/{}", seeded.job_id);
    // A pass of 120 m takes about 6.5 kg at these rates: the hopper runs dry half way
    // down the second.
    let mut bridge = Bridge::connect(&server, &seeded.device_token, Some(9.5), false).await;
    bridge.pass(0, 120.0, async |_, _| {}).await;
    let mut stopped_at: Option<u64> = None;
    let mut raised_at: Option<u64> = None;
    bridge
        .pass(1, 120.0, async |b, _| {
            if b.meter.empty() && stopped_at.is_none() {
                stopped_at = Some(b.t_ms);
            }
            if let (Some(_), None) = (stopped_at, raised_at) {
                // The state that includes this sample, and no later one: the sample that
                // raised the warning is the first whose state has it.
                let job = loop {
                    let job = get(&server, &job_path).await;
                    if job["seq"].as_u64().unwrap_or(0) >= b.seq {
                        break job;
                    }
                    tokio::time::sleep(Duration::from_millis(10)).await;
                };
                if stopped_warning(&job).is_some() {
                    raised_at = Some(b.t_ms);
                }
            }
        })
        .await;
    let (stopped_at, raised_at) = (
        stopped_at.expect("the hopper ran dry"),
        raised_at.expect("meter_stopped raised"),
    );
    // The meter's last pulse came at or a little before the hopper ran dry; the warning
    // at the first sample a second after it.
    assert!(
        raised_at > stopped_at && raised_at - stopped_at <= 1_000 + STEP_MS,
        "dry at {stopped_at} ms, raised at {raised_at} ms of the bridge's clock"
    );
    let job = get(&server, &job_path).await;
    assert!(
        stopped_warning(&job).is_none(),
        "cleared at the headland: {job}"
    );

    let stays = get(&server, &format!("{job_path}/as-applied")).await;
    let stays = stays.as_array().expect("stays");
    assert_eq!(stays.len(), 24, "two passes of 12 cells");
    let mut worst: f64 = 0.0;
    for stay in stays {
        let pass = stay["pass"].as_u64().expect("pass") as u32;
        let (from, to) = (
            stay["from_m"].as_f64().unwrap(),
            stay["to_m"].as_f64().unwrap(),
        );
        let truth = (pulses_at(&bridge.trace, pass, to) - pulses_at(&bridge.trace, pass, from))
            * KG_PER_PULSE;
        let kg = stay["measured_kg"].as_f64().expect("measured_kg");
        assert!(
            (kg - truth).abs() <= (0.02 * truth).max(0.03),
            "{stay}: the meter gave {truth} kg"
        );
        worst = worst.max((kg - truth).abs());
        let area = stay["area_ha"].as_f64().unwrap();
        let rate = stay["measured_rate"].as_f64().expect("measured_rate");
        assert!((rate - kg / area).abs() <= 1e-6 * rate.max(1.0), "{stay}");
    }
    // After the hopper ran dry the meter measured nothing, where the job commanded.
    let last = stays.last().expect("a stay");
    assert!(
        last["measured_kg"].as_f64().unwrap() < 0.03 && last["amount_kg"].as_f64().unwrap() > 0.1,
        "{last}"
    );

    // The delay: 1.5 s dead time and 0.8 s lag cover half a change at 2.05 s.
    let truth = DEAD_S + LAG_S * std::f64::consts::LN_2;
    let t50 = job["measured_delay_s"].as_f64().expect("measured_delay_s");
    assert!(
        (t50 - truth).abs() <= 0.25,
        "T50 {t50} s against {truth} s: {job}"
    );
    assert!(
        job["measured_delay_changes"].as_u64().expect("changes") >= 10,
        "{job}"
    );
    println!(
        "measured: worst stay {worst:.4} kg off the meter's pulses; T50 {t50:.3} s of {} changes (true {truth:.3} s); meter_stopped {} ms after the hopper ran dry",
        job["measured_delay_changes"],
        raised_at - stopped_at
    );
    let off = job["off_rates"].as_array().expect("off_rates");
    let stopped: Vec<_> = off
        .iter()
        .filter(|o| o["cause"] == "meter_stopped")
        .collect();
    assert!(stopped.len() == 1 && stopped[0]["pass"] == 1, "{off:?}");
    assert!(off.iter().any(|o| o["cause"] == "meter_lag"), "{off:?}");

    // The implement offers the median of its jobs' T50s once the job is finished.
    let (status, _) = send(server.admin(Method::POST, &format!("{job_path}/finish"))).await;
    assert_eq!(status, StatusCode::OK);
    let implement = get(
        &server,
        &format!("/api/v1/implements/{}", seeded.implement_id),
    )
    .await;
    let offered = implement["measured_delay_s"]
        .as_f64()
        .expect("measured_delay_s on the implement");
    assert!((offered - truth).abs() <= 0.25, "{implement}");
    assert!(
        implement["measured_delay_changes"]
            .as_u64()
            .expect("changes")
            >= 5,
        "{implement}"
    );
}

#[tokio::test]
async fn a_job_without_a_catch_test_measures_nothing() {
    let server = Server::start().await;
    let (field, rates) = field_and_rates(4);
    let seeded = server
        .seed_job_on(field, rates, metered_implement(), 0.0)
        .await;
    let mut bridge = Bridge::connect(&server, &seeded.device_token, None, false).await;
    bridge.pass(0, 40.0, async |_, _| {}).await;
    let job_path = format!("/api/v1/jobs/{}", seeded.job_id);
    let job = get(&server, &job_path).await;
    for field in [
        "measured_kg",
        "measured_rate",
        "off_rates",
        "measured_delay_s",
    ] {
        assert!(job.get(field).is_none(), "{field}: {job}");
    }
    let stays = get(&server, &format!("{job_path}/as-applied")).await;
    for stay in stays.as_array().expect("stays") {
        assert!(
            stay.get("measured_kg").is_none() && stay.get("measured_rate").is_none(),
            "{stay}"
        );
    }
}

#[tokio::test]
async fn a_stopped_meter_is_said_loudly_on_the_cab_page() {
    let browser_dir = workspace_root().join("tests/browser");
    assert!(
        browser_dir.join("node_modules/playwright-core").exists()
            && std::path::Path::new("/usr/bin/chromium").exists(),
        "the browser tests need Chromium and playwright-core: run `bash .ci/test`"
    );
    let server = Server::start().await;
    let seeded = metered_job(&server, 12).await;
    server.signed_in("driver", "operator").await;
    let mut page = tokio::process::Command::new("node")
        .arg("meter.mjs")
        .current_dir(&browser_dir)
        .env("WG_BASE", &server.base)
        .env("WG_USER", "driver")
        .env("WG_PASS", "another-long-password")
        .env("WG_JOB", seeded.job_id.to_string())
        .stdout(Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .expect("node runs");
    let mut lines = BufReader::new(page.stdout.take().expect("stdout")).lines();
    // The bridge keeps its clock while the page watches: applying at once, then the
    // hopper (1.2 kg, about 9 s of product) runs dry.
    let mut bridge = Bridge::connect(&server, &seeded.device_token, Some(1.2), true).await;
    let ready = tokio::time::timeout(Duration::from_secs(60), lines.next_line())
        .await
        .expect("the page within a minute")
        .expect("reads")
        .expect("a line");
    assert!(ready.contains("ready_ms"), "{ready}");
    let mut dry_ms: Option<u128> = None;
    bridge
        .pass(0, 60.0, async |b, _| {
            if b.meter.empty() && dry_ms.is_none() {
                dry_ms = Some(
                    SystemTime::now()
                        .duration_since(UNIX_EPOCH)
                        .expect("clock")
                        .as_millis(),
                );
            }
        })
        .await;
    let dry_ms = dry_ms.expect("the hopper ran dry");
    let seen = tokio::time::timeout(Duration::from_secs(30), lines.next_line())
        .await
        .expect("the alarm")
        .expect("reads")
        .expect("a line");
    let seen: Value = serde_json::from_str(&seen).expect("JSON");
    let alarm_ms = seen["alarm_ms"].as_u64().expect("alarm_ms") as u128;
    // A second without a pulse, a sample's wait, then at most a second to the page.
    assert!(
        alarm_ms > dry_ms && alarm_ms - dry_ms <= 2_100,
        "dry at {dry_ms}, the alarm at {alarm_ms}: {seen}"
    );
    assert!(
        seen["text"]
            .as_str()
            .unwrap_or("")
            .contains("Meter stopped"),
        "{seen}"
    );
    assert_eq!(
        seen["first"], "meter-alarm",
        "first among the warnings: {seen}"
    );
    assert_eq!(
        (seen["loud"].as_str(), seen["role"].as_str()),
        (Some("700"), Some("alert")),
        "{seen}"
    );
    println!(
        "the cab page showed the alarm {} ms after the hopper ran dry",
        alarm_ms - dry_ms
    );
    let status = page.wait().await.expect("node ends");
    assert!(status.success());
}
