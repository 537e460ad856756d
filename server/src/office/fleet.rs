//! Several servers on one PostgreSQL database (docs/deploy.md).
//!
//! Each device is served by exactly one server at a time: the one holding its lease
//! ([`crate::db::fleet`]), a session lock on the connection its log writer writes
//! through. That server stores the device's log, runs its job or live calibration run
//! and sends its commands. What arrives elsewhere meets it like this:
//!
//! - **A bridge.** The server it connects to takes the device's lease: it asks the holder
//!   to give it up (`NOTIFY`), and the holder closes its connection (4000), stores what
//!   it had queued and unlocks. A holder that does not answer within [`LEASE_EXPIRY`]
//!   has its database session ended (it then stops itself, exit code 3). PostgreSQL frees
//!   the leases of a server that died with its connection at once.
//! - **Office work** (keys, start, finish, recompute, attach, detach, revoke): done here
//!   when this server holds the device or can take its lease; otherwise handed to the
//!   holder as a row in `fleet_requests`, which it does and answers ([`Fleet::place`]).
//! - **Views and live feeds.** A running job served elsewhere is replayed here from the
//!   log, which holds everything the job was fed, and fed what the log gains on each
//!   look: the same state, by construction, as the holder's. Each server publishes its
//!   devices' connections each second for the others' lists.

use super::{OfficeAnswer, OfficeOp};
use crate::db::{self, fleet::DeviceState, jobs::JobRow};
use crate::error::{AppError, AppResult};
use crate::live::engine::Request;
use crate::live::{lock, replay};
use crate::service::job_view::JobView;
use crate::state::AppState;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use sqlx::postgres::PgPool;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{Notify, OwnedMutexGuard};
use tokio_util::sync::CancellationToken;
use wheelgrid_core::job::Stay;

/// How long a server that holds a wanted device may take to give it up before its
/// database session is ended.
pub(crate) const LEASE_EXPIRY: Duration = Duration::from_secs(5);
/// How long a bridge's server tries to take the lease before the bridge is told to retry
/// (less than the bridge waits for its welcome).
const TAKE_WAIT: Duration = Duration::from_secs(8);
/// How long office work handed to another server may take to be answered.
const ANSWER_WAIT: Duration = Duration::from_secs(30);
/// How often each server publishes its devices.
const PUBLISH_EVERY: Duration = Duration::from_secs(1);
/// What another server published is taken as its bridges' state for this long.
const PUBLISHED_FOR: Duration = Duration::from_secs(3);
/// Log rows received this long ago are taken as settled: none numbered before them is
/// still to commit.
const SETTLE: Duration = Duration::from_secs(2);
/// A replica nobody looked at for this long is dropped.
const REPLICA_IDLE: Duration = Duration::from_secs(60);

/// What another server answered: the result, or the error it gave, by its code.
#[derive(Debug, Serialize, Deserialize)]
enum Answer {
    Done(OfficeAnswer),
    Failed {
        code: String,
        message: String,
        details: Vec<Value>,
    },
}

/// A job served elsewhere, replayed here from the log. The replica keeps the job as the
/// log was [`SETTLE`] ago and each look feeds a copy the rest: a row is numbered when its
/// statement runs and seen when it commits, so the newest rows are read again each time
/// rather than passed by (entries must be fed in their order, once).
#[derive(Debug)]
struct Replica {
    row: JobRow,
    setup: replay::JobSetup,
    settled: Option<replay::Replayed>,
    used: Instant,
}

/// A replica, looked at by one view at a time.
type SharedReplica = Arc<tokio::sync::Mutex<Replica>>;

/// This server's part in a fleet.
#[derive(Debug)]
pub(crate) struct Fleet {
    /// This server's name in the database's tables.
    server: String,
    /// The database session of its log writer, which holds its leases.
    pid: i32,
    pool: PgPool,
    /// Cancelled once the server has stopped: until then it gives devices up when asked,
    /// its bridges draining meanwhile.
    stopped: CancellationToken,
    /// Per device, the lock that taking its lease, giving it up and office work on it
    /// take in turn. Whether this server holds the lease is the hub's to say
    /// (`Hub::served`), which the log writer keeps as it takes and ends leases.
    leases: Mutex<HashMap<i64, Arc<tokio::sync::Mutex<()>>>>,
    /// Office work handed elsewhere, waiting for its answer.
    waiting: Mutex<HashMap<i64, Arc<Notify>>>,
    /// Per running job served elsewhere: its device and its replica.
    replicas: Mutex<HashMap<i64, (i64, SharedReplica)>>,
}

impl Fleet {
    /// This server's part in the fleet on `pool`, its leases held by the session `pid`.
    pub(crate) fn new(pool: PgPool, pid: i32) -> Arc<Fleet> {
        let host = std::env::var("HOSTNAME").unwrap_or_else(|_| "server".into());
        let server = format!(
            "{host}-{}-{:08x}",
            std::process::id(),
            rand::random::<u32>()
        );
        Arc::new(Fleet {
            server,
            pid,
            pool,
            stopped: CancellationToken::new(),
            leases: Mutex::new(HashMap::new()),
            waiting: Mutex::new(HashMap::new()),
            replicas: Mutex::new(HashMap::new()),
        })
    }

    fn lease_lock(&self, device_id: i64) -> Arc<tokio::sync::Mutex<()>> {
        lock(&self.leases).entry(device_id).or_default().clone()
    }

    /// Takes a device's lease, adopting its running job and live run. Without `steal`,
    /// answers `None` when another server holds it; with it (a bridge connecting here),
    /// asks that server to give it up and waits. The guard keeps the device this
    /// server's while it is held.
    pub(crate) async fn take(
        self: &Arc<Self>,
        state: &AppState,
        device_id: i64,
        steal: bool,
    ) -> AppResult<Option<OwnedMutexGuard<()>>> {
        let held = self.lease_lock(device_id).lock_owned().await;
        if state.hub.served().serves(device_id) {
            return Ok(Some(held));
        }
        let started = Instant::now();
        let mut asked: Option<Instant> = None;
        // The server seen holding the device, and since when.
        let mut holder: Option<(i32, Instant)> = None;
        loop {
            // The log writer is asked only when no other server is seen holding the
            // device: each ask is a statement on its connection, between bridges' batches.
            let holding = db::fleet::holder(&self.pool, device_id)
                .await?
                .filter(|pid| *pid != self.pid);
            if holding.is_none() {
                let taken = state
                    .hub
                    .ask(|reply| Request::Lease { device_id, reply })
                    .await?;
                if taken {
                    if let Err(e) = adopt(state, device_id).await {
                        let _ = state
                            .hub
                            .ask(|reply| Request::Release { device_id, reply })
                            .await;
                        return Err(e);
                    }
                    self.forget_replicas(device_id);
                    tracing::info!(device_id, "took the device's lease");
                    self.sweep(state, device_id);
                    return Ok(Some(held));
                }
            }
            if !steal {
                return Ok(None);
            }
            if asked.is_none_or(|at| at.elapsed() >= Duration::from_secs(1)) {
                db::fleet::notify(&self.pool, db::fleet::RELEASE, device_id).await?;
                asked = Some(Instant::now());
            }
            // A holder gets LEASE_EXPIRY of its own to give the device up.
            if let Some(pid) = holding {
                match holder {
                    Some((seen, since)) if seen == pid => {
                        if since.elapsed() >= LEASE_EXPIRY {
                            tracing::warn!(
                                device_id,
                                pid,
                                "the server holding the device did not give it up: ending its database session"
                            );
                            db::fleet::terminate(&self.pool, pid).await?;
                            holder = Some((pid, Instant::now()));
                        }
                    }
                    _ => holder = Some((pid, Instant::now())),
                }
            }
            if started.elapsed() >= TAKE_WAIT {
                return Err(AppError::Busy(format!(
                    "device {device_id} is served by another server that does not give it up; try again"
                )));
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// Drops the replicas of a device's jobs: it is served here now, or was until now,
    /// and a view of it elsewhere starts again from the log.
    fn forget_replicas(&self, device_id: i64) {
        lock(&self.replicas).retain(|_, (device, _)| *device != device_id);
    }

    /// Gives a device up, because its bridge connected to another server.
    async fn release(&self, state: &AppState, device_id: i64) {
        let _held = self.lease_lock(device_id).lock_owned().await;
        if !state.hub.served().serves(device_id) {
            return;
        }
        state.hub.replace(device_id);
        if let Err(e) = state
            .hub
            .ask(|reply| Request::Release { device_id, reply })
            .await
        {
            tracing::error!(error = %e, device_id, "giving the device up");
            return;
        }
        self.forget_replicas(device_id);
        tracing::info!(device_id, "gave the device's lease up to another server");
        if let Err(e) = db::fleet::unpublish(&self.pool, &self.server, device_id).await {
            tracing::warn!(error = %e, "forgetting a device's published state");
        }
    }

    /// Does the office work left for a device while no server held it.
    fn sweep(self: &Arc<Self>, state: &AppState, device_id: i64) {
        let (fleet, state) = (self.clone(), state.clone());
        tokio::spawn(async move {
            match db::fleet::untaken_for(&fleet.pool, device_id).await {
                Ok(ids) => {
                    for id in ids {
                        fleet.serve_request(&state, id).await;
                    }
                }
                Err(e) => tracing::warn!(error = %e, "reading office work left for a device"),
            }
        });
    }

    /// Does a request another server handed over, if this server holds its device.
    async fn serve_request(self: &Arc<Self>, state: &AppState, id: i64) {
        let device_id = match db::fleet::untaken_device(&self.pool, id).await {
            Ok(Some(device_id)) => device_id,
            Ok(None) => return,
            Err(e) => {
                tracing::warn!(error = %e, "reading an office request");
                return;
            }
        };
        if !state.hub.served().serves(device_id) {
            return;
        }
        let held = self.lease_lock(device_id).lock_owned().await;
        if !state.hub.served().serves(device_id) {
            return;
        }
        let answer = match db::fleet::take(&self.pool, id, &self.server, fresh_since()).await {
            Ok(Some(text)) => match serde_json::from_str::<OfficeOp>(&text) {
                Ok(op) => answer_of(op.perform(state).await),
                Err(e) => answer_of(Err(AppError::BadRequest(format!(
                    "a request from another server: {e}"
                )))),
            },
            Ok(None) => return,
            Err(e) => {
                tracing::warn!(error = %e, "taking an office request");
                return;
            }
        };
        drop(held);
        let text = serde_json::to_string(&answer).unwrap_or_default();
        if let Err(e) = db::fleet::answer(&self.pool, id, &text).await {
            tracing::error!(error = %e, "answering an office request");
            return;
        }
        let _ = db::fleet::notify(&self.pool, db::fleet::ANSWER, id).await;
    }

    /// Hands office work to the server holding the device and waits for its answer;
    /// does it here should that server go and the lease come free.
    async fn forward(
        self: &Arc<Self>,
        state: &AppState,
        device_id: i64,
        op: OfficeOp,
    ) -> AppResult<OfficeAnswer> {
        let text = serde_json::to_string(&op).map_err(anyhow::Error::from)?;
        let id = db::fleet::ask(&self.pool, device_id, &text).await?;
        let woken = Arc::new(Notify::new());
        lock(&self.waiting).insert(id, woken.clone());
        let result = self.wait(state, device_id, id, op, &woken).await;
        lock(&self.waiting).remove(&id);
        if let Err(e) = db::fleet::forget(&self.pool, id).await {
            tracing::warn!(error = %e, "deleting an answered office request");
        }
        result
    }

    async fn wait(
        self: &Arc<Self>,
        state: &AppState,
        device_id: i64,
        id: i64,
        op: OfficeOp,
        woken: &Notify,
    ) -> AppResult<OfficeAnswer> {
        db::fleet::notify(&self.pool, db::fleet::REQUEST, id).await?;
        let deadline = Instant::now() + ANSWER_WAIT;
        let mut recheck = Instant::now() + Duration::from_secs(1);
        loop {
            tokio::select! {
                () = woken.notified() => {}
                () = tokio::time::sleep(Duration::from_millis(200)) => {}
            }
            match db::fleet::answer_of(&self.pool, id).await? {
                Some((_, Some(answer))) => return answered(&answer),
                Some((None, None)) if Instant::now() >= recheck => {
                    // Not taken: its holder is gone (the lease may be free now) or missed
                    // the notification.
                    recheck = Instant::now() + Duration::from_secs(1);
                    if let Some(held) = self.take(state, device_id, false).await? {
                        if db::fleet::take(&self.pool, id, &self.server, fresh_since())
                            .await?
                            .is_some()
                        {
                            let done = op.perform(state).await;
                            drop(held);
                            return done;
                        }
                    } else {
                        db::fleet::notify(&self.pool, db::fleet::REQUEST, id).await?;
                    }
                }
                Some(_) => {}
                None => {
                    return Err(AppError::Internal(anyhow::anyhow!(
                        "office request {id} vanished"
                    )));
                }
            }
            // Given up on only while nobody took it: taken, it is being done.
            if Instant::now() >= deadline && db::fleet::forget_untaken(&self.pool, id).await? {
                return Err(AppError::Busy(format!(
                    "the server serving device {device_id} did not answer within {} s; try again \
                     (a key pressed with an id is applied once)",
                    ANSWER_WAIT.as_secs()
                )));
            }
        }
    }

    /// The view of a running job served elsewhere, from its replica.
    pub(crate) async fn running_view(&self, state: &AppState, row: &JobRow) -> AppResult<JobView> {
        let (setup, now) = self.replayed(state, row).await?;
        let bridge = state.hub.device_status(row.device_id);
        Ok(JobView::of(
            row,
            &setup,
            &now.job.state(),
            now.job.stays().len(),
            now.last_seq,
            bridge,
        ))
    }

    /// The as-applied record of a running job served elsewhere.
    pub(crate) async fn running_stays(
        &self,
        state: &AppState,
        row: &JobRow,
    ) -> AppResult<Vec<Stay>> {
        let (_, now) = self.replayed(state, row).await?;
        Ok(now.job.stays().to_vec())
    }

    /// A job served elsewhere, replayed to the end of its log: its settled replica, brought
    /// up to what settled since, and a copy of it fed the rest.
    async fn replayed(
        &self,
        state: &AppState,
        row: &JobRow,
    ) -> AppResult<(replay::JobSetup, replay::Replayed)> {
        let kept = {
            let mut replicas = lock(&self.replicas);
            replicas.retain(|_, (_, r)| {
                r.try_lock()
                    .map_or(true, |r| r.used.elapsed() < REPLICA_IDLE)
            });
            replicas.get(&row.id).map(|(_, r)| r.clone())
        };
        let replica = match kept {
            Some(r) if r.lock().await.row.setup == row.setup => r,
            _ => {
                let setup = row.setup()?;
                let prescription = crate::cache::job_prescription(state, row, &setup).await?;
                let config = setup.config(&prescription, state.config.max_rate)?;
                let settled = replay::Replayed::new(config, row);
                let fresh = Arc::new(tokio::sync::Mutex::new(Replica {
                    row: row.clone(),
                    setup,
                    settled: Some(settled),
                    used: Instant::now(),
                }));
                lock(&self.replicas).insert(row.id, (row.device_id, fresh.clone()));
                fresh
            }
        };
        let mut r = replica.lock().await;
        let Some(settled) = r.settled.take() else {
            lock(&self.replicas).remove(&row.id);
            return Err(AppError::Internal(anyhow::anyhow!(
                "a replica lost its job"
            )));
        };
        let db = state.db.clone();
        let device_id = row.device_id;
        let settle_before = db::now_ms() - crate::state::duration_ms(SETTLE);
        let fed = state
            .offload
            .run(move || {
                let db = db.log_reader(Some(crate::offload::BUDGET))?;
                let mut settled = settled;
                if let Some(until) = db::log::settled(&db, device_id, settle_before)? {
                    settled.feed(&db, device_id, Some(until))?;
                }
                let mut now = settled.clone();
                now.feed(&db, device_id, None)?;
                db::log::LogResult::Ok((settled, now))
            })
            .await;
        let (settled, now) = match fed {
            Ok(Ok(fed)) => fed,
            Ok(Err(e)) => {
                lock(&self.replicas).remove(&row.id);
                return Err(e.into());
            }
            Err(e) => {
                lock(&self.replicas).remove(&row.id);
                return Err(e);
            }
        };
        r.settled = Some(settled);
        r.row = row.clone();
        r.used = Instant::now();
        Ok((r.setup.clone(), now))
    }

    /// Starts this server's listener and publisher.
    pub(crate) fn start(self: &Arc<Self>, state: &AppState) {
        tokio::spawn(self.clone().listen(state.clone()));
        tokio::spawn(self.clone().publish(state.clone()));
    }

    /// Does office work on a device where it is served: here when this server holds the
    /// device or can take its lease; otherwise by the server that holds it.
    pub(crate) async fn place(
        self: &Arc<Self>,
        state: &AppState,
        op: OfficeOp,
    ) -> AppResult<OfficeAnswer> {
        let device_id = op.device_id();
        // An unknown device (a revocation's) is refused by the work itself.
        if db::devices::get(&state.db.read, device_id).await?.is_none() {
            return op.perform(state).await;
        }
        // Done to the end even when the client goes away: a lease half taken, or a
        // request handed over and never cleared, would outlive it.
        let (fleet, state) = (self.clone(), state.clone());
        tokio::spawn(async move {
            match fleet.take(&state, device_id, false).await? {
                Some(held) => {
                    let done = op.perform(&state).await;
                    drop(held);
                    done
                }
                None => fleet.forward(&state, device_id, op).await,
            }
        })
        .await
        .map_err(|e| AppError::Internal(e.into()))?
    }

    /// Stops listening to the other servers (the server has stopped).
    pub(crate) fn stop(&self) {
        self.stopped.cancel();
    }

    /// Listens for what other servers ask of this one, until the server has stopped.
    async fn listen(self: Arc<Fleet>, state: AppState) {
        let shutdown = self.stopped.clone();
        loop {
            let mut listener = match db::fleet::listen(&self.pool).await {
                Ok(l) => l,
                Err(e) => {
                    tracing::warn!(error = %e, "listening to the other servers");
                    tokio::select! {
                        () = tokio::time::sleep(Duration::from_secs(1)) => continue,
                        () = shutdown.cancelled() => return,
                    }
                }
            };
            loop {
                let note = tokio::select! {
                    note = listener.recv() => note,
                    () = shutdown.cancelled() => return,
                };
                let note = match note {
                    Ok(n) => n,
                    Err(e) => {
                        tracing::warn!(error = %e, "listening to the other servers");
                        break;
                    }
                };
                let Ok(id) = note.payload().parse::<i64>() else {
                    continue;
                };
                match note.channel() {
                    db::fleet::RELEASE if state.hub.served().serves(id) => {
                        let (fleet, state) = (self.clone(), state.clone());
                        tokio::spawn(async move { fleet.release(&state, id).await });
                    }
                    db::fleet::REQUEST => {
                        let (fleet, state) = (self.clone(), state.clone());
                        tokio::spawn(async move { fleet.serve_request(&state, id).await });
                    }
                    db::fleet::ANSWER => {
                        if let Some(woken) = lock(&self.waiting).get(&id) {
                            woken.notify_one();
                        }
                    }
                    _ => {}
                }
            }
        }
    }

    /// Publishes this server's devices each second, and reads the others'.
    async fn publish(self: Arc<Fleet>, state: AppState) {
        let shutdown = state.hub.shutdown().clone();
        let mut ticks: u64 = 0;
        loop {
            tokio::select! {
                () = tokio::time::sleep(PUBLISH_EVERY) => {}
                () = shutdown.cancelled() => return,
            }
            let mine: Vec<DeviceState> = state
                .hub
                .served()
                .leased()
                .into_iter()
                .map(|device_id| state.hub.local_state(device_id))
                .collect();
            if let Err(e) = db::fleet::publish(&self.pool, &self.server, self.pid, &mine).await {
                tracing::warn!(error = %e, "publishing this server's devices");
            }
            let since = db::now_ms() - crate::state::duration_ms(PUBLISHED_FOR);
            match db::fleet::others(&self.pool, &self.server, since).await {
                Ok(others) => state.hub.set_elsewhere(others),
                Err(e) => tracing::warn!(error = %e, "reading the other servers' devices"),
            }
            ticks += 1;
            if ticks.is_multiple_of(600) {
                let hour_ago = db::now_ms() - 3_600_000;
                if let Err(e) = db::fleet::forget_before(&self.pool, hour_ago).await {
                    tracing::warn!(error = %e, "deleting old office requests");
                }
            }
        }
    }
}

/// Requests older than this are not done any more: their asker has given up on them.
fn fresh_since() -> i64 {
    db::now_ms() - crate::state::duration_ms(ANSWER_WAIT)
}

/// Takes up a device whose lease was just taken: its running job and live run, replayed
/// here off the log writer's thread.
async fn adopt(state: &AppState, device_id: i64) -> AppResult<()> {
    let (jobs, runs) = crate::service::jobs::running_on(state, Some(device_id)).await?;
    let mut replayed = Vec::with_capacity(jobs.len());
    for (row, setup, config) in jobs {
        let r = replay::replay_offloaded(&state.db, &state.offload, config, &row, None).await?;
        replayed.push((row, setup, Box::new(r)));
    }
    state
        .hub
        .ask(|reply| Request::Adopt {
            device_id,
            jobs: replayed,
            runs,
            reply,
        })
        .await
}

/// Work done here, as handed back to the server that asked.
fn answer_of(done: AppResult<OfficeAnswer>) -> Answer {
    match done {
        Ok(value) => Answer::Done(value),
        Err(e) => {
            let code = e.code().to_string();
            let (message, details) = match e {
                AppError::Invalid { message, details } => (message, details),
                AppError::Internal(e) => {
                    tracing::error!(error = format!("{e:#}"), "office work for another server");
                    (
                        "internal server error on the server serving the device".into(),
                        Vec::new(),
                    )
                }
                other => (other.to_string(), Vec::new()),
            };
            Answer::Failed {
                code,
                message,
                details,
            }
        }
    }
}

/// Another server's answer, as this server's.
fn answered(text: &str) -> AppResult<OfficeAnswer> {
    match serde_json::from_str::<Answer>(text).map_err(anyhow::Error::from)? {
        Answer::Done(value) => Ok(value),
        Answer::Failed {
            code,
            message,
            details,
        } => Err(AppError::from_code(&code, message, details)),
    }
}
