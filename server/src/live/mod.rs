//! Live operation: bridges streaming in, jobs and calibration runs computed from the log,
//! rate commands going back.
//!
//! - [`engine`] is the one task that writes the device log. It commits messages in
//!   groups and, in commit order, feeds each new entry to whatever its device is attached
//!   to. Attaching, finishing and recomputing go through it too, so the live state is
//!   always exactly the log replayed in order.
//! - [`connection`] speaks the bridge protocol on one WebSocket.
//! - [`replay`] turns log entries into the core's inputs, for the live path and for every
//!   recomputation alike.
//! - [`Hub`] holds what is live — connections, attachments, running jobs and runs — for
//!   the handlers to read.

pub mod connection;
pub mod engine;
pub mod replay;

use crate::db::{self, Db, jobs::JobRow, log::LogEntry};
use crate::error::{AppError, AppResult};
use replay::{JobSetup, LogReader};
use serde::Serialize;
use serde_json::{Value, json};
use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use wheelgrid_core::calibration::Run;
use wheelgrid_core::calibration_live::LiveRun;
use wheelgrid_core::grid::ColumnShare;
use wheelgrid_core::job::{Job, JobState, Phase, Stay};
use wheelgrid_core::odometry::Implement;
use wheelgrid_core::wire::{Command, ServerMessage};

/// A bridge silent for longer than this is offline.
pub const OFFLINE_AFTER: Duration = Duration::from_secs(5);

/// What the writer half of a connection sends.
#[derive(Debug, Clone)]
pub enum Outbound {
    /// A protocol message.
    Message(ServerMessage),
    /// A WebSocket ping.
    Ping,
    /// Close the connection with a code and reason.
    Close(u16, &'static str),
}

/// The live connection of one device.
#[derive(Debug)]
pub struct ConnInfo {
    /// Tells this connection apart from the device's next one.
    pub conn_id: u64,
    /// To the connection's writer; bounded, never awaited by the engine.
    pub outbound: mpsc::Sender<Outbound>,
    /// Cancelled to close the connection (replaced, revoked, shutting down).
    pub close: CancellationToken,
    /// Changes (its sender drops) when the connection's task has ended.
    pub finished: watch::Receiver<()>,
    /// The boot its hello named.
    pub boot: Option<String>,
    /// The sensors its hello named.
    pub sensors: Vec<String>,
}

/// What a device's messages drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Attached {
    /// A running job.
    Job(i64),
    /// A calibration run being recorded.
    Calibration(i64),
}

/// A running job: the core's state machine and where it is in the log.
#[derive(Debug)]
pub struct LiveJob {
    /// The stored row.
    pub row: JobRow,
    /// What it is computed with.
    pub setup: JobSetup,
    /// The state machine.
    pub job: Job,
    /// Where the log reader is.
    pub reader: LogReader,
    /// The last command sent, to send the next only on a change.
    pub last_command: Option<Command>,
    /// When a command was last sent.
    pub last_command_at: Option<Instant>,
    /// The last bridge seq fed.
    pub last_seq: u64,
    /// Bumped on every change, for live viewers.
    pub feed: watch::Sender<u64>,
}

/// A finished job's final state and record.
#[derive(Debug, Clone)]
pub struct FinishedJob {
    /// The stored row.
    pub row: JobRow,
    /// What it was computed with.
    pub setup: JobSetup,
    /// Its final state.
    pub state: JobState,
    /// Its as-applied record.
    pub stays: Vec<Stay>,
}

/// A calibration run being recorded live.
#[derive(Debug)]
pub struct LiveCalibration {
    /// The calibration.
    pub calibration_id: i64,
    /// The device.
    pub device_id: i64,
    /// The implement whose sensors are read.
    pub implement: Implement,
    /// The run so far.
    pub run: LiveRun,
    /// Where the log reader is.
    pub reader: LogReader,
    /// Bumped on every pole, for live viewers.
    pub feed: watch::Sender<u64>,
}

/// Everything live, behind one lock held only for short, non-async sections.
#[derive(Debug, Default)]
pub struct HubState {
    /// Device → its live connection.
    pub connections: HashMap<i64, ConnInfo>,
    /// Device → what it drives.
    pub attached: HashMap<i64, Attached>,
    /// Running jobs by id.
    pub jobs: HashMap<i64, LiveJob>,
    /// Finished jobs computed since start, by id.
    pub finished: HashMap<i64, Arc<FinishedJob>>,
    /// Runs being recorded, by calibration id.
    pub calibrations: HashMap<i64, LiveCalibration>,
    /// Device → when its last frame arrived (monotonic, and ms since the epoch).
    pub last_seen: HashMap<i64, (Instant, i64)>,
}

/// The live side of the server, shared by handlers, connections and the engine.
#[derive(Debug)]
pub struct Hub {
    /// The database.
    pub db: Db,
    engine: mpsc::Sender<engine::Request>,
    state: Mutex<HubState>,
    /// Cancelled when the server shuts down.
    pub shutdown: CancellationToken,
    /// Every bridge connection's task, to wait for at shutdown.
    pub connections: TaskTracker,
    next_conn: AtomicU64,
}

/// A device's connection status.
#[derive(Debug, Clone, Serialize)]
pub struct BridgeStatus {
    /// Whether a connection is open and a frame came within the last 5 s.
    pub online: bool,
    /// Whether a connection is open at all.
    pub connected: bool,
    /// When the last frame arrived, ms since the epoch.
    pub last_seen_ms: Option<i64>,
}

/// A job as the API answers it: the contract's live state plus what a page needs.
#[derive(Debug, Clone, Serialize)]
pub struct JobView {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// `running` or `finished`.
    pub state: String,
    /// Field.
    pub field_id: i64,
    /// Implement.
    pub implement_id: i64,
    /// Device.
    pub device_id: i64,
    /// The calibration its coefficients came from.
    pub calibration_id: Option<i64>,
    /// The coefficient `u` applied to each sensor.
    pub coefficients: BTreeMap<String, f64>,
    /// `waiting`, `applying`, `paused`, `turning` or `finished`.
    pub phase: Phase,
    /// The pass `L`.
    pub pass: u32,
    /// `forward` or `reverse`.
    pub direction: wheelgrid_core::units::Direction,
    /// Whether product is metered now.
    pub applying: bool,
    /// Raw distance of the primary sensor in this pass.
    pub raw_distance_m: f64,
    /// Corrected distance in this pass, `S`.
    pub distance_m: f64,
    /// Current cell, `null` outside the field or not in a pass.
    pub m: Option<u32>,
    /// Current cell.
    pub n: Option<u32>,
    /// Target rate.
    pub rate: f64,
    /// Its unit.
    pub unit: String,
    /// Corrected speed, m/s.
    pub speed_m_s: f64,
    /// Product flow, kg/min.
    pub flow_kg_min: f64,
    /// Area worked.
    pub area_ha: f64,
    /// Product applied.
    pub amount_kg: f64,
    /// The columns under the implement on this pass and their shares of its width.
    pub span: Vec<ColumnShare>,
    /// How many stays the as-applied record has.
    pub stays: usize,
    /// Warnings, one per code: `outside_field`, `seq_gap`, `implausible_count`,
    /// `sensor_disagreement`, `key_ignored`, `bridge_offline`.
    pub warnings: Vec<Value>,
    /// The bridge's connection.
    pub bridge: BridgeStatus,
    /// Created, ms since the epoch.
    pub created_ms: i64,
    /// Finished, ms since the epoch.
    pub finished_ms: Option<i64>,
}

/// The command a job's state means for the rate controller.
///
/// Speed and flow are given to 0.1 (m/s, kg/min): finer is noise to a rate controller,
/// and it would make every sample a change worth a command.
pub fn command_of(job_id: i64, seq: u64, state: &JobState) -> Command {
    let tenth = |v: f64| (v * 10.0).round() / 10.0;
    Command {
        seq,
        job_id,
        applying: state.applying,
        m: state.m,
        n: state.n,
        rate: state.rate,
        unit: state.unit.clone(),
        speed_m_s: tenth(state.speed_m_s),
        flow_kg_min: tenth(state.flow_kg_min),
    }
}

impl Hub {
    /// A hub over `db`, with the receiving end of its engine's queue.
    pub fn new(db: Db, shutdown: CancellationToken) -> (Arc<Hub>, mpsc::Receiver<engine::Request>) {
        let (tx, rx) = mpsc::channel(engine::QUEUE);
        let hub = Hub {
            db,
            engine: tx,
            state: Mutex::new(HubState::default()),
            shutdown,
            connections: TaskTracker::new(),
            next_conn: AtomicU64::new(1),
        };
        (Arc::new(hub), rx)
    }

    /// The live state, locked. Never held across an await.
    pub fn lock(&self) -> MutexGuard<'_, HubState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A new connection id.
    pub fn next_conn_id(&self) -> u64 {
        self.next_conn.fetch_add(1, Ordering::Relaxed)
    }

    /// Sends a request to the engine and waits for its answer.
    pub async fn ask<T>(
        &self,
        make: impl FnOnce(tokio::sync::oneshot::Sender<AppResult<T>>) -> engine::Request,
    ) -> AppResult<T> {
        let (tx, rx) = tokio::sync::oneshot::channel();
        self.engine
            .send(make(tx))
            .await
            .map_err(|_| AppError::Internal(anyhow::anyhow!("the log writer has stopped")))?;
        rx.await
            .map_err(|_| AppError::Internal(anyhow::anyhow!("the log writer dropped a request")))?
    }

    /// The engine's queue, for connections.
    pub fn engine(&self) -> &mpsc::Sender<engine::Request> {
        &self.engine
    }

    /// Rebuilds every running job and live run from the log (after a start).
    pub async fn restore(&self) -> anyhow::Result<()> {
        for row in db::jobs::running(&self.db.read).await? {
            let setup: JobSetup = serde_json::from_str(&row.setup)?;
            let entries =
                db::log::range(&self.db.read, row.device_id, row.first_log_id, None).await?;
            let (job, reader) = replay::replay(setup.config()?, &entries);
            let last_seq = entries.iter().rev().find_map(|e| e.seq).unwrap_or(0) as u64;
            let mut state = self.lock();
            state.attached.insert(row.device_id, Attached::Job(row.id));
            state.jobs.insert(
                row.id,
                LiveJob {
                    row,
                    setup,
                    job,
                    reader,
                    last_command: None,
                    last_command_at: None,
                    last_seq,
                    feed: watch::channel(0).0,
                },
            );
        }
        for live in db::calibrations::live(&self.db.read).await? {
            let calibration = self.calibration_implement(live.calibration_id).await?;
            let entries =
                db::log::range(&self.db.read, live.device_id, live.first_log_id, None).await?;
            let mut run = LiveRun::new(calibration.clone());
            let mut reader = LogReader::new();
            for entry in &entries {
                for input in reader.inputs(entry, &calibration) {
                    run.feed(input);
                }
            }
            let mut state = self.lock();
            state
                .attached
                .insert(live.device_id, Attached::Calibration(live.calibration_id));
            state.calibrations.insert(
                live.calibration_id,
                LiveCalibration {
                    calibration_id: live.calibration_id,
                    device_id: live.device_id,
                    implement: calibration,
                    run,
                    reader,
                    feed: watch::channel(0).0,
                },
            );
        }
        Ok(())
    }

    /// The implement of a calibration's setup.
    pub async fn calibration_implement(&self, calibration_id: i64) -> anyhow::Result<Implement> {
        let row = db::calibrations::get(&self.db.read, calibration_id)
            .await?
            .ok_or_else(|| anyhow::anyhow!("no calibration {calibration_id}"))?;
        let implement = db::implements::get(&self.db.read, row.implement_id)
            .await?
            .ok_or_else(|| anyhow::anyhow!("no implement {}", row.implement_id))?;
        Implement::new(&implement.spec().map_err(|e| anyhow::anyhow!("{e}"))?)
            .map_err(|e| anyhow::anyhow!("{e}"))
    }

    /// A device's connection status.
    pub fn bridge_status(state: &HubState, device_id: i64) -> BridgeStatus {
        let connected = state.connections.contains_key(&device_id);
        let seen = state.last_seen.get(&device_id);
        BridgeStatus {
            online: connected && seen.is_some_and(|(at, _)| at.elapsed() <= OFFLINE_AFTER),
            connected,
            last_seen_ms: seen.map(|(_, ms)| *ms),
        }
    }

    /// A device's connection status.
    pub fn device_status(&self, device_id: i64) -> BridgeStatus {
        Hub::bridge_status(&self.lock(), device_id)
    }

    fn view(
        row: &JobRow,
        setup: &JobSetup,
        s: &JobState,
        stays: usize,
        span: Vec<ColumnShare>,
        bridge: BridgeStatus,
    ) -> JobView {
        let mut warnings: Vec<Value> = s
            .warnings
            .iter()
            .map(|w| serde_json::to_value(w).unwrap_or(Value::Null))
            .collect();
        if row.state == "running" && !bridge.online {
            warnings.push(json!({
                "code": "bridge_offline", "count": 1, "active": true,
                "latest": {"code": "bridge_offline", "last_seen_ms": bridge.last_seen_ms}
            }));
        }
        JobView {
            id: row.id,
            name: row.name.clone(),
            state: row.state.clone(),
            field_id: row.field_id,
            implement_id: row.implement_id,
            device_id: row.device_id,
            calibration_id: row.calibration_id,
            coefficients: setup.coefficients.clone(),
            phase: s.phase,
            pass: s.pass,
            direction: s.direction,
            applying: s.applying,
            raw_distance_m: s.raw_distance_m,
            distance_m: s.distance_m,
            m: s.m,
            n: s.n,
            rate: s.rate,
            unit: s.unit.clone(),
            speed_m_s: s.speed_m_s,
            flow_kg_min: s.flow_kg_min,
            area_ha: s.area_ha,
            amount_kg: s.amount_kg,
            span,
            stays,
            warnings,
            bridge,
            created_ms: row.created_ms,
            finished_ms: row.finished_ms,
        }
    }

    /// A running job's view, if it is running.
    pub fn running_view(&self, job_id: i64) -> Option<JobView> {
        let state = self.lock();
        let live = state.jobs.get(&job_id)?;
        let s = live.job.state();
        let span = live
            .job
            .config()
            .grid
            .span(s.pass, live.job.config().implement.working_width_m());
        let bridge = Hub::bridge_status(&state, live.row.device_id);
        Some(Hub::view(
            &live.row,
            &live.setup,
            &s,
            live.job.stays().len(),
            span,
            bridge,
        ))
    }

    /// A finished job, computed from the log once and kept.
    pub async fn finished(&self, row: &JobRow) -> AppResult<Arc<FinishedJob>> {
        if let Some(done) = self.lock().finished.get(&row.id) {
            return Ok(done.clone());
        }
        let setup = setup_of(row)?;
        let entries = db::log::range(
            &self.db.read,
            row.device_id,
            row.first_log_id,
            row.last_log_id,
        )
        .await?;
        let config = setup.config()?;
        let (mut job, _) = replay::replay(config, &entries);
        job.finish();
        let done = Arc::new(FinishedJob {
            row: row.clone(),
            state: job.state(),
            stays: job.stays().to_vec(),
            setup,
        });
        self.lock().finished.insert(row.id, done.clone());
        Ok(done)
    }

    /// Any job's view.
    pub async fn job_view(&self, row: &JobRow) -> AppResult<JobView> {
        if row.state == "running"
            && let Some(view) = self.running_view(row.id)
        {
            return Ok(view);
        }
        let done = self.finished(row).await?;
        let grid = wheelgrid_core::grid::FieldGrid::new(done.setup.grid)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let span = grid.span(done.state.pass, done.setup.implement.working_width_m);
        let bridge = self.device_status(row.device_id);
        Ok(Hub::view(
            &done.row,
            &done.setup,
            &done.state,
            done.stays.len(),
            span,
            bridge,
        ))
    }

    /// Any job's as-applied record.
    pub async fn stays(&self, row: &JobRow) -> AppResult<Vec<Stay>> {
        if row.state == "running" {
            let state = self.lock();
            if let Some(live) = state.jobs.get(&row.id) {
                return Ok(live.job.stays().to_vec());
            }
        }
        Ok(self.finished(row).await?.stays.clone())
    }

    /// A receiver that changes whenever a running job does.
    pub fn subscribe_job(&self, job_id: i64) -> Option<watch::Receiver<u64>> {
        self.lock().jobs.get(&job_id).map(|j| j.feed.subscribe())
    }

    /// A receiver that changes whenever a live run records a pole.
    pub fn subscribe_calibration(&self, calibration_id: i64) -> Option<watch::Receiver<u64>> {
        self.lock()
            .calibrations
            .get(&calibration_id)
            .map(|c| c.feed.subscribe())
    }

    /// The run being recorded live for a calibration, and its device.
    pub fn live_run(&self, calibration_id: i64) -> Option<(i64, Run)> {
        self.lock()
            .calibrations
            .get(&calibration_id)
            .map(|c| (c.device_id, c.run.run()))
    }

    /// The command for a device's running job now.
    pub fn current_command(&self, device_id: i64) -> Option<Command> {
        let mut state = self.lock();
        let Some(Attached::Job(job_id)) = state.attached.get(&device_id).copied() else {
            return None;
        };
        let live = state.jobs.get_mut(&job_id)?;
        let command = command_of(job_id, live.last_seq, &live.job.state());
        live.last_command = Some(command.clone());
        live.last_command_at = Some(Instant::now());
        Some(command)
    }

    /// Closes a device's connection, if it has one.
    pub fn close_device(&self, device_id: i64, code: u16, reason: &'static str) {
        if let Some(conn) = self.lock().connections.get(&device_id) {
            let _ = conn.outbound.try_send(Outbound::Close(code, reason));
            conn.close.cancel();
        }
    }

    /// Tells viewers of the job a device drives that something changed (it came or went).
    pub fn touch_device(&self, device_id: i64) {
        let state = self.lock();
        if let Some(Attached::Job(job_id)) = state.attached.get(&device_id)
            && let Some(live) = state.jobs.get(job_id)
        {
            live.feed.send_modify(|v| *v += 1);
        }
    }
}

fn setup_of(row: &JobRow) -> AppResult<JobSetup> {
    serde_json::from_str(&row.setup)
        .map_err(|e| AppError::Internal(anyhow::anyhow!("job {} has a bad setup: {e}", row.id)))
}

/// One entry fed to whatever its device drives; answers what to send to the device.
pub fn apply(state: &mut HubState, entry: &LogEntry, fresh: bool) -> Vec<ServerMessage> {
    let mut out = Vec::new();
    match state.attached.get(&entry.device_id).copied() {
        Some(Attached::Job(job_id)) => {
            let Some(live) = state.jobs.get_mut(&job_id) else {
                return out;
            };
            let inputs = live.reader.inputs(entry, &live.job.config().implement);
            let mut events = Vec::new();
            for input in inputs {
                events.extend(live.job.feed(input));
            }
            if let Some(seq) = entry.seq {
                live.last_seq = seq as u64;
            }
            for event in &events {
                if let wheelgrid_core::job::Event::Warned(
                    wheelgrid_core::job::Warning::ImplausibleCount {
                        sensor,
                        seq,
                        speed_m_s,
                    },
                ) = event
                {
                    out.push(ServerMessage::Error(wheelgrid_core::wire::FrameError::new(
                        Some(*seq),
                        wheelgrid_core::wire::ErrorCode::ImplausibleCount,
                        format!("{sensor}: the count implies {speed_m_s:.0} m/s; that reading was rejected"),
                    )));
                }
            }
            let command = command_of(job_id, live.last_seq, &live.job.state());
            let changed = live.last_command.as_ref().is_none_or(|last| {
                Command {
                    seq: command.seq,
                    ..last.clone()
                } != command
            });
            // A sample from a backlog is stored and computed, but the controller is only
            // told about the present.
            if changed && (fresh || entry.seq.is_none()) {
                live.last_command = Some(command.clone());
                live.last_command_at = Some(Instant::now());
                out.push(ServerMessage::Command(command));
            }
            live.feed.send_modify(|v| *v += 1);
        }
        Some(Attached::Calibration(calibration_id)) => {
            let Some(live) = state.calibrations.get_mut(&calibration_id) else {
                return out;
            };
            for input in live.reader.inputs(entry, &live.implement) {
                if live.run.feed(input).is_some() {
                    live.feed.send_modify(|v| *v += 1);
                }
            }
        }
        None => {}
    }
    out
}
