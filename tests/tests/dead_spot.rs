//! A dead spot in the field, as a farm meets it: the real bridge program, fed a tractor's
//! counter on its standard input in real time (10 Hz, one 280 m pass over 40 m cells whose
//! rates differ), its link to the server through a relay that goes silent from 30 s to
//! 70 s of the pass (open connections stall, new ones are refused), or refuses every
//! connection for a minute, or goes silent while the bridge is killed -9 and started
//! again in the middle of it.
//!
//! What the controller was given is what the bridge writes on its standard output, as it
//! writes it. For each tenth of a second of the drive, the rate the controller had is
//! compared with the rate the method commands there (the same drive through the core,
//! no outage): the metres driven under another rate are counted. And every stay of the
//! record is compared with what the controller had over its ground.
//!
//! A protocol-2 bridge runs the job itself: the dip changes nothing but the server's
//! view. A protocol-1 bridge (the old behaviour, kept) holds the rate it last heard
//! through the dip, and its record says so: those stays are not commanded, in every
//! export. These run in real time (about two minutes each), on SQLite only: they test the
//! bridge and the record, not the database. Their four drives run at once (see [`run`]):
//! each waits on the clock, not on the machine. The last drives the simulator's own dead
//! spot (`simulate --link-dip`, as the demo does), 20 times faster.

use reqwest::Method;
use serde_json::Value;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::JoinHandle;
use std::time::Duration;
use tokio::time::Instant;
use wheelgrid_core::job::Job;
use wheelgrid_core::simulate::{Drive, Emitted, Simulator, Step};
use wheelgrid_core::units::Key;
use wheelgrid_tests::relay::{Link, Relay, until};
use wheelgrid_tests::tractor::{Commands, holds, start_bridge};
use wheelgrid_tests::{Seeded, Server, isoxml_read, on_postgres, pyshp_read, send, strip_job};

/// When the dead spot begins and ends, seconds into the pass.
const DIP: (u64, u64) = (30, 70);
/// How long connections are refused, from 30 s into the pass.
const REFUSED_S: u64 = 60;
/// When the bridge is killed in the dip, seconds into the pass.
const KILL_AT_S: u64 = 50;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Outage {
    /// Silent from 30 s to 70 s.
    Silent,
    /// Every connection closed and refused for a minute from 30 s.
    Refused,
    /// Silent from 30 s to 70 s, the bridge killed -9 at 50 s and started again.
    SilentAndKilled,
}

/// The tractor: the simulated drive, one pass.
fn tractor() -> Vec<Step> {
    let (_, implement) = strip_job(0.038);
    let drive = Drive {
        passes: 1,
        pass_length_m: 279.0,
        seed: 3,
        ..Drive::default()
    };
    Simulator::new(&implement, drive).collect()
}

/// What a drive through the dead spot came to.
struct Drove {
    steps: Vec<Step>,
    /// When the drive began: step `i` happens at `start + t_ms` (its line goes to the
    /// bridge then, or, while the bridge restarts, as soon as it can read).
    start: Instant,
    commands: Vec<(Instant, Value)>,
    /// When the bridge was killed, if it was.
    killed: Option<Instant>,
}

/// Drives the pass through `outage` with a bridge speaking `protocol`, in real time.
async fn drive(server: &Server, seeded: &Seeded, protocol: &str, outage: Outage) -> Drove {
    let relay = Relay::start(&server.base).await;
    let spool = tempfile::tempdir().expect("spool");
    let commands: Commands = Arc::new(Mutex::new(Vec::new()));
    let token = seeded.device_token.as_str();
    let mut bridge = start_bridge(token, &relay.url, spool.path(), protocol, &commands);
    // The driver waits at the headland until the cab says the bridge has the job.
    let job_id = seeded.job_id;
    assert!(
        until(Duration::from_secs(20), || holds(&commands, job_id)).await,
        "the bridge never had job {job_id}"
    );
    let steps = tractor();
    let pass_start = steps
        .iter()
        .find(|s| s.emitted == Emitted::Key(Key::PassStart))
        .expect("pass start")
        .t_ms;
    let at = |s: u64| pass_start + s * 1000;
    let (from, to, kill) = match outage {
        Outage::Silent => (at(DIP.0), at(DIP.1), None),
        Outage::Refused => (at(DIP.0), at(DIP.0 + REFUSED_S), None),
        Outage::SilentAndKilled => (at(DIP.0), at(DIP.1), Some(at(KILL_AT_S))),
    };
    let cut = match outage {
        Outage::Refused => Link::Down,
        _ => Link::Silent,
    };
    let start = Instant::now();
    let mut killed = None;
    for step in &steps {
        tokio::time::sleep_until(start + Duration::from_millis(step.t_ms)).await;
        if step.t_ms >= from && step.t_ms < to {
            relay.set(cut);
        } else if step.t_ms >= to {
            relay.set(Link::Open);
        }
        if kill.is_some_and(|k| step.t_ms >= k) && killed.is_none() {
            killed = Some(Instant::now());
            bridge.child.start_kill().expect("kill -9");
            let _ = bridge.child.wait().await;
            bridge = start_bridge(token, &relay.url, spool.path(), protocol, &commands);
        }
        bridge.feed(step).await;
    }
    relay.set(Link::Open);
    // The counter stops: the bridge drains its spool and exits.
    bridge.drain().await;
    let commands = commands.lock().expect("commands").clone();
    Drove {
        steps,
        start,
        commands,
        killed,
    }
}

impl Drove {
    /// From the kill to the restarted bridge's first command: how long the controller
    /// heard nothing.
    fn restart(&self) -> Option<Duration> {
        let killed = self.killed?;
        let back = self.commands.iter().find(|(t, _)| *t > killed)?.0;
        Some(back - killed)
    }
}

/// The rate a command meters on the whole implement (0 when it does not meter).
fn metered(command: &Value) -> f64 {
    if command["applying"] == true {
        command["rate"].as_f64().unwrap_or(0.0)
    } else {
        0.0
    }
}

/// The drive, step by step: the true ground covered until the next step, the pass and
/// the method's corrected distance at the step (the server's view), what the method
/// commands there, and what the controller had until the next step.
struct Tenths {
    rows: Vec<Tenth>,
}

struct Tenth {
    true_m: f64,
    next_true_m: f64,
    pass: u32,
    applying: bool,
    s_m: f64,
    next_s_m: f64,
    method: f64,
    controller: f64,
}

fn tenths(drove: &Drove) -> Tenths {
    let (config, _) = strip_job(0.038);
    let mut method = Job::new(config);
    let mut states = Vec::with_capacity(drove.steps.len());
    for step in &drove.steps {
        method.feed(step.input());
        let state = method.state();
        states.push((
            state.pass,
            state.phase == wheelgrid_core::job::Phase::Applying,
            state.distance_m,
            method.commanded().channel_value(0),
        ));
    }
    // What the controller had at a moment: the last command it was given by then.
    let had = |at: Instant| {
        drove
            .commands
            .iter()
            .rev()
            .find(|(t, _)| *t <= at)
            .map_or(0.0, |(_, c)| metered(c))
    };
    let mut rows = Vec::new();
    for i in 0..drove.steps.len().saturating_sub(1) {
        // Until the next step happens on the drive's clock (while a killed bridge
        // restarts, the controller keeps what it had).
        let next = drove.start + Duration::from_millis(drove.steps[i + 1].t_ms);
        let (pass, applying, s_m, method) = states[i];
        rows.push(Tenth {
            true_m: drove.steps[i].true_distance_m,
            next_true_m: drove.steps[i + 1].true_distance_m,
            pass,
            applying,
            s_m,
            next_s_m: states[i + 1].2,
            method,
            controller: had(next - Duration::from_millis(1)),
        });
    }
    Tenths { rows }
}

impl Tenths {
    /// Metres of ground driven under another rate than the method's.
    fn wrong_m(&self) -> f64 {
        self.rows
            .iter()
            .filter(|r| (r.controller - r.method).abs() > 1e-9)
            .map(|r| (r.next_true_m - r.true_m).max(0.0))
            .sum()
    }

    /// For each stay of the record, the metres of it over which the controller had
    /// another rate than the stay says.
    fn claimed_m(&self, stay: &Value) -> f64 {
        let (pass, from, to, rate) = (
            stay["pass"].as_u64().expect("pass") as u32,
            stay["from_m"].as_f64().expect("from"),
            stay["to_m"].as_f64().expect("to"),
            stay["rate"].as_f64().expect("rate"),
        );
        self.rows
            .iter()
            .filter(|r| r.pass == pass && r.applying && (r.controller - rate).abs() > 1e-9)
            .map(|r| (r.next_s_m.min(to) - r.s_m.max(from)).max(0.0))
            .sum()
    }
}

async fn record(server: &Server, seeded: &Seeded) -> (Value, Vec<Value>) {
    let job = format!("/api/v1/jobs/{}", seeded.job_id);
    let (status, view) = send(server.admin(Method::POST, &format!("{job}/finish"))).await;
    assert!(status.is_success(), "{view}");
    let (_, stays) = send(server.admin(Method::GET, &format!("{job}/as-applied"))).await;
    (view, stays.as_array().expect("stays").clone())
}

fn diverged(view: &Value) -> u64 {
    view["warnings"]
        .as_array()
        .expect("warnings")
        .iter()
        .filter(|w| w["code"] == "command_diverged")
        .map(|w| w["count"].as_u64().unwrap_or(0))
        .sum()
}

/// The four real-time drives, each a test's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Case {
    Protocol2(Outage),
    Protocol1,
}

const CASES: [Case; 4] = [
    Case::Protocol2(Outage::Silent),
    Case::Protocol2(Outage::Refused),
    Case::Protocol2(Outage::SilentAndKilled),
    Case::Protocol1,
];

/// Drives `case` and checks it. The four cases' drives spend their two minutes each
/// waiting on the clock, and the harness runs two tests at a time: so the first of them
/// to start starts all four, each on its own thread, runtime, server and bridge (as a
/// test of its own would be), and each test waits for its own and fails with its
/// failure. (A case run alone still drives all four, in the same time.)
async fn run(case: Case) {
    if on_postgres() {
        return;
    }
    static STARTED: OnceLock<Mutex<HashMap<Case, JoinHandle<()>>>> = OnceLock::new();
    let drives = STARTED.get_or_init(|| {
        Mutex::new(HashMap::from(CASES.map(|c| {
            let drive = std::thread::Builder::new()
                .name(format!("{c:?}"))
                .spawn(move || {
                    tokio::runtime::Builder::new_current_thread()
                        .enable_all()
                        .build()
                        .expect("a runtime")
                        .block_on(check(c))
                });
            (c, drive.expect("a thread"))
        })))
    });
    let drive = drives
        .lock()
        .expect("the drives")
        .remove(&case)
        .expect("each case is checked once");
    let joined = tokio::task::spawn_blocking(move || drive.join());
    if let Err(e) = joined.await.expect("joined") {
        let said = e
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| e.downcast_ref::<&str>().copied())
            .unwrap_or("a panic");
        panic!("{case:?}: {said}");
    }
}

async fn check(case: Case) {
    let began = Instant::now();
    match case {
        Case::Protocol2(outage) => protocol_2_through(outage).await,
        Case::Protocol1 => protocol_1_through_silence().await,
    }
    println!("{case:?}: driven and checked in {:.1?}", began.elapsed());
}

/// Drives the dead spot with a protocol-2 bridge and checks: the controller had the
/// method's rate all along (a sample's travel at a boundary aside; with a kill, what the
/// bridge's restart takes), and no stay claims a rate the controller did not have.
async fn protocol_2_through(outage: Outage) {
    let server = Server::start().await;
    let seeded = server.seed_job(0.038).await;
    let drove = drive(&server, &seeded, "2", outage).await;
    let tenths = tenths(&drove);
    let wrong = tenths.wrong_m() + 0.0;
    let (view, stays) = record(&server, &seeded).await;
    let claimed: Vec<f64> = stays.iter().map(|s| tenths.claimed_m(s)).collect();
    let worst = claimed.iter().copied().fold(0.0, f64::max);
    println!(
        "{outage:?}, protocol 2: {wrong:.2} m driven under another rate than the method's; \
         {} stays, the worst claims {worst:.2} m the controller did not have; the controller \
         heard nothing for {:?} while the bridge restarted",
        stays.len(),
        drove.restart()
    );
    // A killed bridge is away while it restarts: a boundary crossed then is late by that.
    let allowed = 0.3 + drove.restart().map_or(0.0, |d| d.as_secs_f64() * 2.75);
    assert!(wrong <= allowed, "{wrong:.2} m under a wrong rate");
    assert!(worst <= 0.3 + allowed, "a stay claims {worst:.2} m");
    assert!(
        stays.iter().all(|s| s["commanded"] == true),
        "every stay was commanded"
    );
    assert_eq!(diverged(&view), 0, "{view}");
    assert!(stays.len() >= 7, "{stays:?}");
}

#[tokio::test]
async fn a_protocol_2_bridge_meters_the_cells_rates_through_a_40_s_dead_spot() {
    run(Case::Protocol2(Outage::Silent)).await;
}

#[tokio::test]
async fn a_protocol_2_bridge_meters_on_through_a_minute_of_refused_connections() {
    run(Case::Protocol2(Outage::Refused)).await;
}

#[tokio::test]
async fn a_protocol_2_bridge_killed_and_restarted_in_the_dead_spot_meters_on_from_its_disk() {
    run(Case::Protocol2(Outage::SilentAndKilled)).await;
}

#[tokio::test]
async fn a_protocol_1_bridge_in_the_dead_spot_is_recorded_as_not_commanded_in_every_export() {
    run(Case::Protocol1).await;
}

/// A protocol-1 bridge holds the last rate it heard through the dip: the record says so.
async fn protocol_1_through_silence() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.038).await;
    let drove = drive(&server, &seeded, "1", Outage::Silent).await;
    let tenths = tenths(&drove);
    let wrong = tenths.wrong_m();
    let (_, stays) = record(&server, &seeded).await;
    let claimed: Vec<f64> = stays.iter().map(|s| tenths.claimed_m(s)).collect();
    let worst = claimed.iter().copied().fold(0.0, f64::max);
    let held: Vec<&Value> = stays.iter().filter(|s| s["commanded"] == false).collect();
    println!(
        "protocol 1: {wrong:.2} m driven under another rate than the method's; {} stays, \
         {} not commanded; the worst claims {worst:.2} m the controller did not have",
        stays.len(),
        held.len()
    );
    // The old behaviour: the controller held its rate through the dip.
    assert!(wrong > 40.0, "{wrong:.2} m");
    // The record says what it held, and where: no stay claims what did not happen, but
    // for what the server cannot know of a protocol-1 bridge: a message up to 0.5 s late
    // is taken as in time (the link's ordinary jitter), and its command reached the
    // controller that much later (at 2.6 m/s, 1.3 m).
    assert!(worst <= 1.5, "a stay claims {worst:.2} m");
    assert!(!held.is_empty(), "{stays:?}");
    let held_m: f64 = held
        .iter()
        .map(|s| s["to_m"].as_f64().unwrap_or(0.0) - s["from_m"].as_f64().unwrap_or(0.0))
        .sum();
    assert!(
        (held_m - wrong * 1.038 * (1.0 - 0.038)).abs() < 12.0,
        "{held_m:.1} m not commanded against {wrong:.1} m held"
    );
    // Every export says so.
    let path = format!("/api/v1/jobs/{}/as-applied", seeded.job_id);
    let get = async |format: &str| {
        server
            .admin(Method::GET, &format!("{path}?format={format}"))
            .send()
            .await
            .expect("download")
            .bytes()
            .await
            .expect("bytes")
    };
    let csv = String::from_utf8(get("csv").await.to_vec()).expect("utf-8");
    let not_in_csv = csv
        .lines()
        .skip(1)
        .filter(|l| l.ends_with(",false"))
        .count();
    assert_eq!(not_in_csv, held.len(), "{csv}");
    let geojson: Value = serde_json::from_slice(&get("geojson").await).expect("geojson");
    let not_in_geojson = geojson["features"]
        .as_array()
        .expect("features")
        .iter()
        .filter(|f| f["properties"]["commanded"] == false)
        .count();
    assert_eq!(not_in_geojson, held.len());
    let shapefile = pyshp_read(server.dir.path(), &get("shapefile").await);
    assert_eq!(shapefile["not_commanded"], held.len(), "{shapefile}");
    let taskdata = isoxml_read(server.dir.path(), &get("isoxml").await);
    let states = taskdata["control_states"].as_array().expect("states");
    let zeros = states.iter().filter(|s| s.as_i64() == Some(0)).count();
    assert_eq!(zeros, held.len(), "{taskdata}");
}

/// The simulator's own dead spot (`simulate --link-dip`, what `wheelgrid-demo
/// --link-dip` drives): the server hears nothing for the length of it, while the
/// controller goes on being commanded from readings the server has not heard, and the
/// record comes in whole once the link is back.
#[tokio::test]
async fn the_simulators_link_dip_silences_the_link_while_the_controller_is_commanded() {
    if on_postgres() {
        return;
    }
    let server = Server::start().await;
    let seeded = server.seed_job(0.038).await;
    // 20 times real time: the dip is 3 s, from 1 s after the drive's first reading.
    let spool = tempfile::tempdir().expect("spool");
    let mut args = wheelgrid_tests::strip_bridge_args(&server.base, spool.path(), 7, 20.0);
    args.extend(["--link-dip", "60", "--link-dip-at", "20"].map(String::from));
    let mut bridge = wheelgrid_tests::bridge_command(&seeded.device_token, &args)
        .spawn()
        .expect("the bridge starts");
    let commands: Commands = Arc::default();
    let stdout = bridge.stdout.take().expect("stdout");
    let heard = commands.clone();
    tokio::spawn(async move {
        use tokio::io::AsyncBufReadExt as _;
        let mut lines = tokio::io::BufReader::new(stdout).lines();
        while let Ok(Some(line)) = lines.next_line().await {
            if let Ok(command) = serde_json::from_str::<Value>(&line) {
                heard
                    .lock()
                    .expect("commands")
                    .push((Instant::now(), command));
            }
        }
    });
    // What the server has heard, as the job's `seq`, polled.
    let path = format!("/api/v1/jobs/{}", seeded.job_id);
    let mut seen: Vec<(Instant, u64)> = Vec::new();
    let status = loop {
        if let Some(status) = bridge.try_wait().expect("the bridge") {
            break status;
        }
        let (_, state) = send(server.admin(Method::GET, &path)).await;
        seen.push((Instant::now(), state["seq"].as_u64().unwrap_or(0)));
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert!(status.success(), "the bridge exited with {status}");
    // The longest the server's seq stood still while messages were still to come, from
    // the first poll that saw it to the last (so polling makes it look shorter, not
    // longer).
    let last = seen.last().expect("polled").1;
    let (mut from, mut to, mut seq_then) = (seen[0].0, seen[0].0, 0);
    let mut run = seen[0];
    for &(at, seq) in &seen[1..] {
        if seq != run.1 {
            run = (at, seq);
        } else if seq < last && at - run.0 > to - from {
            (from, to, seq_then) = (run.0, at, seq);
        }
    }
    let silent = to - from;
    let commands = commands.lock().expect("commands").clone();
    let during: Vec<&Value> = commands
        .iter()
        .filter(|(at, _)| *at > from && *at < to)
        .map(|(_, c)| c)
        .collect();
    let ahead = during
        .iter()
        .filter(|c| c["seq"].as_u64().is_some_and(|s| s > seq_then))
        .count();
    println!(
        "the server heard nothing for {:.1} s (at seq {seq_then}); meanwhile the controller \
         got {} commands, {ahead} for readings the server had not heard",
        silent.as_secs_f64(),
        during.len()
    );
    // The dip is 3 s.
    assert!(silent >= Duration::from_millis(2_000), "{silent:?}");
    assert!(ahead >= 2, "{during:?}");
    // Once the link was back the whole drive arrived: the record is the method's, all
    // of it commanded.
    let (_, stays) = record(&server, &seeded).await;
    wheelgrid_tests::assert_same_stays(
        &Value::Array(stays.clone()),
        &wheelgrid_tests::expected_stays(wheelgrid_tests::strip_drive(7), 0.038),
    );
    assert!(stays.iter().all(|s| s["commanded"] == true), "{stays:?}");
}
