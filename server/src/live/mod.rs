//! Live operation: bridges streaming in, jobs and calibration runs computed from the log,
//! rate commands going back.
//!
//! The path of a frame, in five named steps (ARCHITECTURE.md draws it):
//!
//! 1. **Read** — [`connection`] reads a WebSocket frame at the device's read pace and
//!    hands it to its [`session::Session`].
//! 2. **Decide** — the session, a pure state machine, parses the frame once and decides:
//!    answer an error, drop a resend, or queue a message to store.
//! 3. **Store** — [`engine`], the log writer on its own thread, takes everything queued
//!    by every connection and stores it in one transaction, keeping each boot's seqs
//!    stored once.
//! 4. **Apply** — right after the commit, in commit order, it feeds each new entry to the
//!    job or calibration run its device drives, then builds at most one command per job
//!    ([`engine::Throttle`]).
//! 5. **Answer** — it leaves one ack per connection, with the commands and errors, in the
//!    connection's [`Link`]; the connection's session turns them into frames and its
//!    writer sends them in one write.
//!
//! [`Hub`] is what the handlers see of this: the connections, what each device drives,
//! and each running job behind a lock of its own.

pub(crate) mod connection;
pub(crate) mod engine;
pub(crate) mod job_frame;
pub(crate) mod replay;
pub(crate) mod session;

use crate::db::{Db, fleet::DeviceState, jobs::JobRow};
use crate::error::{AppError, AppResult};
use replay::JobSetup;
use serde::Serialize;
use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};
use tokio::sync::{Notify, oneshot, watch};
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use wheelgrid_core::calibration::Run;
use wheelgrid_core::calibration_live::LiveRun;
use wheelgrid_core::job::{Event, Job, JobState, Stay, Warning};
use wheelgrid_core::odometry::Implement;
use wheelgrid_core::units::Key;
use wheelgrid_core::wire::{Close, Command, PressRequest, ServerMessage};

/// A bridge silent for longer than this is offline.
pub(crate) const OFFLINE_AFTER: Duration = Duration::from_secs(5);

/// Locks a mutex, carrying on past a panic elsewhere: every section under these locks
/// leaves its data whole.
pub(crate) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// What a device's messages drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Attached {
    /// A running job.
    Job(i64),
    /// A calibration run being recorded.
    Calibration(i64),
}

/// What the log writer has for one connection: the highest seq stored, and the frames
/// to send with its ack. The writer fills it; the connection takes it whole, so a burst
/// of commits becomes one ack and one command.
#[derive(Debug, Default)]
pub struct Inbox {
    /// Every message of this connection up to here is stored and processed.
    pub committed: u64,
    /// Errors about single frames (implausible counts).
    pub errors: Vec<ServerMessage>,
    /// The latest command; a newer one replaces one not yet sent.
    pub command: Option<Command>,
    /// The writer's reason to close the connection.
    pub close: Option<Close>,
    /// Protocol 2: the device's job changed; tell the bridge.
    pub job_changed: bool,
    /// Protocol 2: keys pressed on the cab page, for the bridge to enter.
    pub presses: Vec<PressRequest>,
}

/// The most errors an inbox holds between two takes.
const INBOX_ERRORS: usize = 64;

/// The log writer's way back to one connection.
#[derive(Debug)]
pub struct Link {
    /// The connection.
    pub conn_id: u64,
    /// Its device.
    pub device_id: i64,
    inbox: Mutex<Inbox>,
    notify: Notify,
    /// The protocol its hello asked for (0 before hello).
    protocol: AtomicU32,
    /// The session's best offset between the server's clock and the bridge's
    /// (`i64::MIN`: none yet).
    offset_ms: AtomicI64,
}

impl Link {
    /// A link for a new connection.
    pub fn new(conn_id: u64, device_id: i64) -> Link {
        Link {
            conn_id,
            device_id,
            inbox: Mutex::new(Inbox::default()),
            notify: Notify::new(),
            protocol: AtomicU32::new(0),
            offset_ms: AtomicI64::new(i64::MIN),
        }
    }

    /// The protocol the connection speaks.
    pub fn protocol(&self) -> u32 {
        self.protocol.load(Ordering::Relaxed)
    }

    /// Sets the protocol, when the boot opens.
    pub fn set_protocol(&self, protocol: u32) {
        self.protocol.store(protocol, Ordering::Relaxed);
    }

    /// The best offset seen between the server's clock (ms since the hub's epoch) and the
    /// bridge's: a moment of the server's is the bridge's clock plus this.
    pub fn clock_offset_ms(&self) -> Option<i64> {
        Some(self.offset_ms.load(Ordering::Relaxed)).filter(|o| *o != i64::MIN)
    }

    /// Keeps the session's offset.
    pub fn set_clock_offset_ms(&self, offset: Option<i64>) {
        if let Some(offset) = offset {
            self.offset_ms.store(offset, Ordering::Relaxed);
        }
    }

    /// Changes the inbox and wakes the connection.
    pub fn deliver(&self, f: impl FnOnce(&mut Inbox)) {
        f(&mut lock(&self.inbox));
        self.notify.notify_one();
    }

    /// Adds an error, dropping it when too many wait.
    pub fn error(inbox: &mut Inbox, message: ServerMessage) {
        if inbox.errors.len() < INBOX_ERRORS {
            inbox.errors.push(message);
        }
    }

    /// Takes everything delivered.
    pub fn take(&self) -> Inbox {
        std::mem::take(&mut lock(&self.inbox))
    }

    /// Completes when something is delivered (at once if it already was).
    pub async fn delivered(&self) {
        self.notify.notified().await;
    }
}

/// When a device's bridge was last heard, without a lock on the frame path.
#[derive(Debug, Default)]
pub struct Seen {
    /// Milliseconds since the hub started (monotonic), 0 for never.
    mono_ms: AtomicU64,
    /// Milliseconds since the Unix epoch.
    wall_ms: AtomicI64,
    /// The protocol its latest hello asked for (0 before any).
    protocol: AtomicU32,
    /// What the device may still send at the read pace, and when that was counted
    /// (`None`: a full bucket). Kept per device, across its reconnections.
    quota: Mutex<Option<(f64, Instant)>>,
}

impl Seen {
    /// A frame arrived now.
    pub fn touch(&self, mono_ms: u64) {
        self.mono_ms.store(mono_ms.max(1), Ordering::Relaxed);
        self.wall_ms.store(crate::db::now_ms(), Ordering::Relaxed);
    }

    /// Its bridge's hello asked for `protocol`.
    pub fn set_protocol(&self, protocol: u32) {
        self.protocol.store(protocol, Ordering::Relaxed);
    }

    /// What is left of the device's quota `now`.
    fn quota_left(&self, now: Instant, quota: &crate::conn::DeviceQuota) -> f64 {
        match *lock(&self.quota) {
            None => quota.burst,
            Some((left, at)) => {
                let refill = now.saturating_duration_since(at).as_secs_f64() * quota.per_second;
                (left + refill).min(quota.burst)
            }
        }
    }

    /// When the device's next frame may be read: `None` for now, else when its quota has
    /// refilled enough for one.
    pub(crate) fn quota_wait(
        &self,
        now: Instant,
        quota: &crate::conn::DeviceQuota,
    ) -> Option<Instant> {
        let left = self.quota_left(now, quota);
        (left < 1.0).then(|| now + Duration::from_secs_f64((1.0 - left) / quota.per_second))
    }

    /// A frame of `bytes` was read `now`: charged to the device's quota.
    pub(crate) fn charge(&self, now: Instant, bytes: usize, quota: &crate::conn::DeviceQuota) {
        let left = self.quota_left(now, quota);
        *lock(&self.quota) = Some((left - crate::conn::DeviceQuota::cost(bytes), now));
    }
}

/// A connection asked to end, and why.
#[derive(Debug, Default)]
pub struct Closer {
    token: CancellationToken,
    why: OnceLock<Close>,
}

impl Closer {
    /// Asks the connection to close (the first reason given wins).
    pub fn close(&self, why: Close) {
        let _ = self.why.set(why);
        self.token.cancel();
    }

    /// Completes when the connection is asked to close; answers why.
    pub async fn closed(&self) -> Close {
        self.token.cancelled().await;
        self.why.get().copied().unwrap_or(Close::GoingAway)
    }
}

/// A connection as the hub keeps it.
#[derive(Debug)]
struct ConnEntry {
    conn_id: u64,
    closer: Arc<Closer>,
}

/// What a new connection gets from the hub.
#[derive(Debug)]
pub struct Registered {
    /// Its id.
    pub conn_id: u64,
    /// Asked to close through this.
    pub closer: Arc<Closer>,
    /// Its device's last-heard clock.
    pub seen: Arc<Seen>,
    /// The attached implement's sensors, as they change.
    pub implement: watch::Receiver<Option<Arc<[String]>>>,
}

/// A running job: the core's state machine and where it is in the log.
#[derive(Debug)]
pub(crate) struct LiveJob {
    /// The stored row.
    pub row: JobRow,
    /// Its revision ([`JobRow::revision`]).
    pub revision: String,
    /// What it is computed with.
    pub setup: JobSetup,
    /// The state machine.
    pub job: Job,
    /// Where the log reader is.
    pub reader: replay::LogReader,
    /// The last bridge seq fed.
    pub last_seq: u64,
    /// The position of the last entry fed.
    pub last_id: i64,
    /// When to send the rate controller a command.
    pub throttle: engine::Throttle,
    /// Ids of keys pressed from the office, so a retried press is applied once.
    pub press_ids: HashSet<String>,
    /// Bumped on every change, for live viewers.
    pub feed: watch::Sender<u64>,
}

/// What became of a key pressed from the office or a cab page: the answer of
/// `POST /api/v1/jobs/{id}/keys` beside the job's state.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct Press {
    /// The press's id, as given (or made for it).
    pub id: Option<String>,
    /// The key.
    pub key: Key,
    /// `applied` (taken now), `repeat` (a press with this id was taken before; nothing
    /// more happened) or `ignored` (the job had no use for it: `reason` says why).
    pub outcome: PressOutcome,
    /// Why it was ignored.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// How long after it was pressed it reached the job, seconds (0: in time).
    pub late_s: f64,
    /// How far the implement had gone on meanwhile, metres: the press was placed back
    /// that far, where it was made.
    pub late_m: f64,
    /// The pass it was placed in, when it was placed late.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pass: Option<u32>,
    /// Where in that pass, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_m: Option<f64>,
}

/// See [`Press::outcome`].
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum PressOutcome {
    /// Taken now.
    Applied,
    /// Taken before.
    Repeat,
    /// Taken, and of no use to the job.
    Ignored,
}

impl Press {
    /// A press with `id` that was taken before.
    pub(crate) fn repeat(id: String, key: Key) -> Press {
        Press {
            id: Some(id),
            key,
            outcome: PressOutcome::Repeat,
            reason: None,
            late_s: 0.0,
            late_m: 0.0,
            pass: None,
            distance_m: None,
        }
    }

    /// What the events of feeding a key made of it.
    pub(crate) fn of(id: Option<String>, key: Key, events: &[Event]) -> Press {
        let mut press = Press {
            id,
            key,
            outcome: PressOutcome::Applied,
            reason: None,
            late_s: 0.0,
            late_m: 0.0,
            pass: None,
            distance_m: None,
        };
        for event in events {
            match event {
                Event::KeyPlaced(late) => {
                    press.late_s = late.late_ms as f64 / 1000.0;
                    press.late_m = late.late_m;
                    press.pass = Some(late.pass);
                    press.distance_m = Some(late.distance_m);
                }
                Event::Warned(Warning::KeyIgnored { reason, .. }) => {
                    press.outcome = PressOutcome::Ignored;
                    press.reason = Some(reason.clone());
                }
                _ => {}
            }
        }
        press
    }
}

/// What a job frame is built from: a running job's row, revision and place in the log,
/// and the rates it meters.
#[derive(Debug, Clone)]
pub(crate) struct RunningHead {
    /// The stored row.
    pub row: JobRow,
    /// Its revision ([`JobRow::revision`]).
    pub revision: String,
    /// The position of the last entry fed.
    pub last_id: i64,
    /// The prescription it meters.
    pub prescription: Arc<wheelgrid_core::prescription::Prescription>,
    /// The highest rate it meters.
    pub max_rate: f64,
}

/// A finished job's final state and record.
#[derive(Debug, Clone)]
pub(crate) struct FinishedJob {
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
pub(crate) struct LiveCalibration {
    /// The device.
    pub device_id: i64,
    /// The implement whose sensors are read.
    pub implement: Implement,
    /// The run so far.
    pub run: LiveRun,
    /// Where the log reader is.
    pub reader: replay::LogReader,
}

/// The devices this server serves: every one on a SQLite file; on a database several
/// servers share, the ones whose lease it holds. Kept once, here: the log writer, which
/// takes and ends the leases on its connection, is its only writer, and the placement
/// of office work (`crate::office`) reads it.
#[derive(Debug)]
pub(crate) enum Served {
    /// Every device (SQLite).
    Every,
    /// The devices leased (PostgreSQL).
    Leased(Mutex<HashSet<i64>>),
}

impl Served {
    /// Whether this server serves `device_id`.
    pub(crate) fn serves(&self, device_id: i64) -> bool {
        match self {
            Served::Every => true,
            Served::Leased(held) => lock(held).contains(&device_id),
        }
    }

    /// The devices leased (none on SQLite, where no device is).
    pub(crate) fn leased(&self) -> Vec<i64> {
        match self {
            Served::Every => Vec::new(),
            Served::Leased(held) => lock(held).iter().copied().collect(),
        }
    }

    /// The log writer took or ended `device_id`'s lease.
    pub(crate) fn set_leased(&self, device_id: i64, leased: bool) {
        if let Served::Leased(held) = self {
            match leased {
                true => lock(held).insert(device_id),
                false => lock(held).remove(&device_id),
            };
        }
    }
}

/// What the handlers may see of the live side, published by the log writer.
#[derive(Debug, Default)]
struct Shared {
    connections: HashMap<i64, ConnEntry>,
    attached: HashMap<i64, Attached>,
    jobs: HashMap<i64, Arc<Mutex<LiveJob>>>,
    calibrations: HashMap<i64, Arc<Mutex<LiveCalibration>>>,
    revoked: HashSet<i64>,
    seen: HashMap<i64, Arc<Seen>>,
    implements: HashMap<i64, watch::Sender<Option<Arc<[String]>>>>,
    /// Devices other servers serve, as they last published them (docs/deploy.md).
    elsewhere: HashMap<i64, DeviceState>,
}

/// The live side of the server, shared by handlers, connections and the log writer.
#[derive(Debug)]
pub struct Hub {
    /// The database (sqlx pools for office reads and writes).
    db: Db,
    requests: flume::Sender<engine::Request>,
    shared: Mutex<Shared>,
    finished: Mutex<HashMap<i64, Arc<FinishedJob>>>,
    /// The devices this server serves.
    served: Served,
    /// Cancelled when the server shuts down.
    shutdown: CancellationToken,
    /// Every bridge connection's task, to wait for at shutdown.
    connections: TaskTracker,
    next_conn: AtomicU64,
    /// What monotonic times are counted from.
    epoch: Instant,
    /// The epoch, ms since the Unix epoch.
    epoch_wall_ms: i64,
    storage_full: AtomicBool,
    /// What the live path counts, for `/metrics`.
    pub(crate) metrics: crate::metrics::Metrics,
}

/// How much is live on this server, for `/metrics`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LiveCounts {
    /// Bridge connections open.
    pub connected: usize,
    /// Jobs running.
    pub jobs: usize,
}

/// A device's connection status.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub struct BridgeStatus {
    /// Whether a connection is open and a frame came within the last 5 s.
    pub online: bool,
    /// Whether a connection is open at all.
    pub connected: bool,
    /// When the last frame arrived, ms since the epoch.
    pub last_seen_ms: Option<i64>,
    /// The protocol it speaks: 2, a bridge that runs the job itself and meters on
    /// through a dead link; 1, one whose controller holds the last rate it was sent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub protocol: Option<u32>,
}

pub(crate) use wheelgrid_core::job::{command_of, stop_command};

impl Hub {
    /// Cancelled when the server shuts down: feeds and connections end on it.
    pub fn shutdown(&self) -> &CancellationToken {
        &self.shutdown
    }

    /// Every bridge connection's task.
    pub fn connections(&self) -> &TaskTracker {
        &self.connections
    }

    /// Stops the live side in order: bridges are closed with 1001 once what they sent is
    /// stored and acked (waiting at most 10 s), the log writer drains its queue and
    /// stops, and the database is closed.
    pub async fn stop(&self) {
        self.shutdown.cancel();
        self.close_all();
        self.connections.close();
        if tokio::time::timeout(Duration::from_secs(10), self.connections.wait())
            .await
            .is_err()
        {
            tracing::warn!("bridge connections did not close within 10 s");
        }
        if let Err(e) = self.ask(|reply| engine::Request::Stop { reply }).await {
            tracing::warn!(error = %e, "stopping the log writer");
        }
        self.db.close().await;
    }

    /// A hub over `db`, with the sending end of its log writer's queue.
    pub fn new(db: Db, requests: flume::Sender<engine::Request>) -> Hub {
        let served = match db.postgres() {
            Some(_) => Served::Leased(Mutex::default()),
            None => Served::Every,
        };
        Hub {
            db,
            requests,
            served,
            shared: Mutex::new(Shared::default()),
            finished: Mutex::new(HashMap::new()),
            shutdown: CancellationToken::new(),
            connections: TaskTracker::new(),
            next_conn: AtomicU64::new(1),
            epoch: Instant::now(),
            epoch_wall_ms: crate::db::now_ms(),
            storage_full: AtomicBool::new(false),
            metrics: crate::metrics::Metrics::default(),
        }
    }

    /// How many connections and running jobs this server has.
    pub(crate) fn counts(&self) -> LiveCounts {
        let shared = lock(&self.shared);
        LiveCounts {
            connected: shared.connections.len(),
            jobs: shared.jobs.len(),
        }
    }

    /// The devices this server serves.
    pub(crate) fn served(&self) -> &Served {
        &self.served
    }

    /// Milliseconds since the hub started.
    pub fn mono_ms(&self) -> u64 {
        self.epoch.elapsed().as_millis() as u64
    }

    /// When the hub started, ms since the Unix epoch.
    pub fn epoch_wall_ms(&self) -> i64 {
        self.epoch_wall_ms
    }

    /// Sends a request to the log writer and waits for its answer.
    pub async fn ask<T>(
        &self,
        make: impl FnOnce(oneshot::Sender<AppResult<T>>) -> engine::Request,
    ) -> AppResult<T> {
        let (tx, rx) = oneshot::channel();
        self.requests
            .send_async(make(tx))
            .await
            .map_err(|_| AppError::Internal(anyhow::anyhow!("the log writer has stopped")))?;
        rx.await
            .map_err(|_| AppError::Internal(anyhow::anyhow!("the log writer dropped a request")))?
    }

    /// The log writer's queue, for connections.
    pub fn requests(&self) -> &flume::Sender<engine::Request> {
        &self.requests
    }

    /// Registers a device's new connection, asking an older one to close. Refused when
    /// the device is revoked: registering and revoking take the same lock, so a
    /// connection that raced a revocation is either refused here or closed by it.
    pub fn register(&self, device_id: i64) -> Option<Registered> {
        let mut shared = lock(&self.shared);
        if shared.revoked.contains(&device_id) {
            return None;
        }
        let conn_id = self.next_conn.fetch_add(1, Ordering::Relaxed);
        let closer = Arc::new(Closer::default());
        if let Some(old) = shared.connections.insert(
            device_id,
            ConnEntry {
                conn_id,
                closer: closer.clone(),
            },
        ) {
            old.closer.close(Close::Replaced);
        }
        // Shutting down already: `close_all` may have passed (a connection that took its
        // device's lease from another server meanwhile comes late).
        if self.shutdown.is_cancelled() {
            closer.close(Close::GoingAway);
        }
        let seen = shared.seen.entry(device_id).or_default().clone();
        let implement = shared
            .implements
            .entry(device_id)
            .or_insert_with(|| watch::channel(None).0)
            .subscribe();
        Some(Registered {
            conn_id,
            closer,
            seen,
            implement,
        })
    }

    /// Forgets a connection that ended.
    pub fn unregister(&self, device_id: i64, conn_id: u64) {
        let mut shared = lock(&self.shared);
        if shared
            .connections
            .get(&device_id)
            .is_some_and(|c| c.conn_id == conn_id)
        {
            shared.connections.remove(&device_id);
        }
    }

    /// Marks a device revoked and closes its connection. Nothing it sends is stored
    /// after this.
    pub(crate) fn revoke(&self, device_id: i64) {
        let mut shared = lock(&self.shared);
        shared.revoked.insert(device_id);
        if let Some(conn) = shared.connections.get(&device_id) {
            conn.closer.close(Close::Revoked);
        }
    }

    /// Closes a device's connection because it connected to another server (4000).
    pub(crate) fn replace(&self, device_id: i64) {
        if let Some(conn) = lock(&self.shared).connections.get(&device_id) {
            conn.closer.close(Close::Replaced);
        }
    }

    /// A device this server serves, for the other servers' lists.
    pub(crate) fn local_state(&self, device_id: i64) -> DeviceState {
        let shared = lock(&self.shared);
        let status = self.status_here(&shared, device_id);
        let attached = shared.attached.get(&device_id).copied();
        DeviceState {
            device_id,
            connected: status.connected,
            last_seen_ms: status.last_seen_ms,
            job_id: match attached {
                Some(Attached::Job(id)) => Some(id),
                _ => None,
            },
            calibration_id: match attached {
                Some(Attached::Calibration(id)) => Some(id),
                _ => None,
            },
        }
    }

    /// What the other servers last published of their devices.
    pub(crate) fn set_elsewhere(&self, devices: Vec<DeviceState>) {
        lock(&self.shared).elsewhere = devices.into_iter().map(|d| (d.device_id, d)).collect();
    }

    /// Closes every connection (shutting down).
    pub fn close_all(&self) {
        for conn in lock(&self.shared).connections.values() {
            conn.closer.close(Close::GoingAway);
        }
    }

    /// Publishes what a device drives, and its implement's sensors for its connection.
    pub(crate) fn publish_attached(
        &self,
        device_id: i64,
        attached: Option<Attached>,
        sensors: Option<Arc<[String]>>,
    ) {
        let mut shared = lock(&self.shared);
        match attached {
            Some(a) => shared.attached.insert(device_id, a),
            None => shared.attached.remove(&device_id),
        };
        shared
            .implements
            .entry(device_id)
            .or_insert_with(|| watch::channel(None).0)
            .send_replace(sensors);
    }

    /// Publishes a running job (or, with `None`, that it stopped running).
    pub(crate) fn publish_job(&self, job_id: i64, job: Option<Arc<Mutex<LiveJob>>>) {
        let mut shared = lock(&self.shared);
        match job {
            Some(j) => shared.jobs.insert(job_id, j),
            None => shared.jobs.remove(&job_id),
        };
    }

    /// Publishes a live run (or, with `None`, that it ended).
    pub(crate) fn publish_calibration(
        &self,
        calibration_id: i64,
        run: Option<Arc<Mutex<LiveCalibration>>>,
    ) {
        let mut shared = lock(&self.shared);
        match run {
            Some(r) => shared.calibrations.insert(calibration_id, r),
            None => shared.calibrations.remove(&calibration_id),
        };
    }

    /// Says whether the disk is below its free-space floor.
    pub(crate) fn set_storage_full(&self, full: bool) {
        self.storage_full.store(full, Ordering::Relaxed);
    }

    /// Whether the disk is below its free-space floor, so nothing is stored.
    pub fn storage_full(&self) -> bool {
        self.storage_full.load(Ordering::Relaxed)
    }

    /// What a device drives (as its server published it, when another serves it).
    pub fn attached(&self, device_id: i64) -> Option<Attached> {
        let shared = lock(&self.shared);
        if let Some(a) = shared.attached.get(&device_id) {
            return Some(*a);
        }
        let there = shared.elsewhere.get(&device_id)?;
        match (there.job_id, there.calibration_id) {
            (Some(job), _) => Some(Attached::Job(job)),
            (None, Some(run)) => Some(Attached::Calibration(run)),
            (None, None) => None,
        }
    }

    fn status(&self, shared: &Shared, device_id: i64) -> BridgeStatus {
        let here = self.status_here(shared, device_id);
        match shared.elsewhere.get(&device_id) {
            Some(there) if !here.connected => {
                let quiet = crate::db::now_ms() - there.last_seen_ms.unwrap_or(0);
                let offline_after = OFFLINE_AFTER.as_millis() as i64;
                BridgeStatus {
                    online: there.connected && quiet <= offline_after,
                    connected: there.connected,
                    last_seen_ms: there.last_seen_ms.or(here.last_seen_ms),
                    protocol: here.protocol,
                }
            }
            _ => here,
        }
    }

    fn status_here(&self, shared: &Shared, device_id: i64) -> BridgeStatus {
        let connected = shared.connections.contains_key(&device_id);
        let seen = shared.seen.get(&device_id);
        let mono = seen.map_or(0, |s| s.mono_ms.load(Ordering::Relaxed));
        let wall = seen
            .map(|s| s.wall_ms.load(Ordering::Relaxed))
            .filter(|w| *w > 0);
        BridgeStatus {
            online: connected
                && mono > 0
                && self.mono_ms().saturating_sub(mono) <= OFFLINE_AFTER.as_millis() as u64,
            connected,
            last_seen_ms: wall,
            protocol: seen
                .map(|s| s.protocol.load(Ordering::Relaxed))
                .filter(|p| *p > 0),
        }
    }

    /// A device's connection status.
    pub fn device_status(&self, device_id: i64) -> BridgeStatus {
        self.status(&lock(&self.shared), device_id)
    }

    fn live_job(&self, job_id: i64) -> Option<Arc<Mutex<LiveJob>>> {
        lock(&self.shared).jobs.get(&job_id).cloned()
    }

    /// What `f` makes of a running job, if it is running here.
    pub(crate) fn running<T>(&self, job_id: i64, f: impl FnOnce(&LiveJob) -> T) -> Option<T> {
        let job = self.live_job(job_id)?;
        let live = lock(&job);
        Some(f(&live))
    }

    /// A running job's head, for a job frame.
    pub(crate) fn running_head(&self, job_id: i64) -> Option<RunningHead> {
        let job = self.live_job(job_id)?;
        let live = lock(&job);
        let config = live.job.config();
        Some(RunningHead {
            row: live.row.clone(),
            revision: live.revision.clone(),
            last_id: live.last_id,
            prescription: config.prescription.clone(),
            max_rate: config.max_rate,
        })
    }

    /// A running job's place in the log, for a recomputation to start from.
    pub fn running_position(&self, job_id: i64) -> Option<i64> {
        let job = self.live_job(job_id)?;
        let id = lock(&job).last_id;
        Some(id)
    }

    /// A receiver that changes whenever a running job does.
    pub fn subscribe_job(&self, job_id: i64) -> Option<watch::Receiver<u64>> {
        let job = self.live_job(job_id)?;
        let feed = lock(&job).feed.subscribe();
        Some(feed)
    }

    /// The run being recorded live for a calibration, and its device.
    pub fn live_run(&self, calibration_id: i64) -> Option<(i64, Run)> {
        let run = lock(&self.shared)
            .calibrations
            .get(&calibration_id)
            .cloned()?;
        let live = lock(&run);
        Some((live.device_id, live.run.run()))
    }

    /// A finished job's record, if it was computed since the server started.
    pub(crate) fn finished_cached(&self, job_id: i64) -> Option<Arc<FinishedJob>> {
        lock(&self.finished).get(&job_id).cloned()
    }

    /// Keeps a finished job's record (or forgets it, with `None`).
    pub(crate) fn keep_finished(&self, job_id: i64, done: Option<Arc<FinishedJob>>) {
        let mut finished = lock(&self.finished);
        match done {
            Some(d) => finished.insert(job_id, d),
            None => finished.remove(&job_id),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conn::DeviceQuota;

    #[test]
    fn a_device_past_its_burst_is_read_at_its_quota() {
        let quota = DeviceQuota {
            per_second: 10.0,
            burst: 3.0,
        };
        let seen = Seen::default();
        let start = Instant::now();
        for _ in 0..3 {
            assert_eq!(seen.quota_wait(start, &quota), None, "the burst");
            seen.charge(start, 200, &quota);
        }
        let wait = seen.quota_wait(start, &quota).expect("past the burst");
        assert_eq!(
            wait,
            start + Duration::from_millis(100),
            "one frame a tenth"
        );
        assert_eq!(seen.quota_wait(wait, &quota), None);
        // A 16 KiB frame costs sixteen.
        seen.charge(wait, 16 * 1024, &quota);
        let wait = seen.quota_wait(wait, &quota).expect("in debt");
        assert_eq!(wait, start + Duration::from_millis(1700));
        // The quota refills up to its burst, no further.
        let later = start + Duration::from_secs(60);
        seen.charge(later, 1, &quota);
        seen.charge(later, 1, &quota);
        seen.charge(later, 1, &quota);
        assert!(seen.quota_wait(later, &quota).is_some());
    }
}
