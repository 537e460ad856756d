//! The log writer: the one thread that stores device messages and changes what is live.
//!
//! Messages from every connection queue here. The writer takes everything waiting (up to
//! [`MAX_BATCH`]), keeps each boot's messages stored once (a seq at or below the highest
//! its boot has stored is a resend), stores the rest in one transaction — one fsync for
//! the lot, so a busy server commits more per second, not fewer — and then, in commit
//! order, feeds each new entry to the job or run its device drives. Only then does it
//! answer the connections: one ack each, with at most one command per job. Opening
//! boots, office keys, attaching, finishing, recomputing and revoking are queued here
//! too, between batches, so the live state is at every moment the log replayed in order.
//!
//! It runs on a thread of its own with its own connection to the database, so nothing a
//! browser or an API client does on the async workers can hold it up. Commands reach a
//! bridge from here only, through one function and one [`Throttle`] a job
//! ([`commands`]).
//!
//! This file holds the writer's state, its requests and its loop; each responsibility
//! is an `impl Engine` of its own:
//!
//! - [`batch`]: storing a batch, each boot's messages once, and answering it;
//! - [`drive`]: feeding stored entries to jobs and runs, and opening and closing boots;
//! - [`commands`]: every command that leaves for a bridge, through the job's throttle;
//! - [`office`]: what the office asks of live jobs and runs (start, keys, finish,
//!   recompute, calibrations, revoking);
//! - [`leases`]: which devices this server serves on a database several servers share;
//! - [`upkeep`]: the tick, the disk's free space and the WAL's checkpoints.

mod batch;
mod commands;
mod drive;
mod leases;
mod office;
mod upkeep;

#[cfg(test)]
mod tests;

pub(crate) use commands::Throttle;
pub(crate) use upkeep::{WalRestart, checkpoints};

use super::replay::{self, JobSetup};
use super::session::{BootLeft, BootOpened, BootRefused};
use super::{Attached, Hub, Link, LiveCalibration, LiveJob, Press};
use crate::db::log::{LogDb, NewEntry, NewWarning};
use crate::db::{self, jobs::JobRow, jobs::NewJob};
use crate::error::AppResult;
use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::oneshot;
use wheelgrid_core::job::JobConfig;
use wheelgrid_core::odometry::Implement;
use wheelgrid_core::units::Key;

/// How many requests may wait for the writer; a connection waits when it is full.
pub(crate) const QUEUE: usize = 8192;
/// The most messages stored in one transaction.
pub(crate) const MAX_BATCH: usize = 1024;
/// A command goes to a running job's bridge at least this often.
pub(crate) const COMMAND_EVERY: Duration = Duration::from_secs(1);
/// Commits start at most this often.
const COMMIT_EVERY: Duration = Duration::from_millis(2);
/// How often the writer looks at the clock when nothing arrives.
const TICK: Duration = Duration::from_millis(100);

/// A request to the log writer.
#[derive(Debug)]
pub enum Request {
    /// Store one bridge message and feed it on.
    Log {
        /// The connection it came on.
        link: Arc<Link>,
        /// The message.
        entry: NewEntry,
        /// Whether it arrived in time to command the controller (not from a backlog).
        fresh: bool,
        /// When it was queued here, for the ack latency of `/metrics`.
        queued: Instant,
    },
    /// Record a warning about a device, with the next batch.
    Warn {
        /// The device.
        device_id: i64,
        /// `seq_gap`.
        code: wheelgrid_core::job::WarningCode,
        /// What happened.
        message: String,
    },
    /// Open a boot for a connection's hello.
    OpenBoot {
        /// The connection.
        link: Arc<Link>,
        /// The bridge's name for it.
        name: String,
        /// The sensors hello named.
        sensors: Vec<String>,
        /// The protocol hello asked for.
        protocol: u32,
        /// The answer.
        reply: oneshot::Sender<Result<BootOpened, BootRefused>>,
    },
    /// A connection ended.
    Left {
        /// The connection.
        link: Arc<Link>,
        /// What its boot's next connection starts from.
        left: Option<BootLeft>,
    },
    /// A key pressed from the office or a page for a running job.
    OfficeKey {
        /// The job.
        job_id: i64,
        /// The key.
        key: Key,
        /// The client's id for the press: a press repeated with it is applied once.
        press_id: Option<String>,
        /// When it was pressed, ms since the Unix epoch on the server's clock.
        pressed_at_ms: Option<i64>,
        /// The answer: what became of the press, once the job has it (for a protocol-2
        /// bridge, once the bridge's message entering it is stored).
        reply: oneshot::Sender<AppResult<Press>>,
    },
    /// Start a job on its device.
    StartJob {
        /// The job to store.
        job: NewJob,
        /// Its setup.
        setup: JobSetup,
        /// Its checked configuration.
        config: Box<JobConfig>,
        /// The answer: the stored job.
        reply: oneshot::Sender<AppResult<JobRow>>,
    },
    /// Finish a running job and detach its device.
    FinishJob {
        /// The job.
        job_id: i64,
        /// The answer.
        reply: oneshot::Sender<AppResult<()>>,
    },
    /// Recompute a job with other corrections, from a replay done off this thread.
    Recompute {
        /// The job.
        job_id: i64,
        /// The new setup.
        setup: JobSetup,
        /// For a running job, the job replayed with it up to some position in the log.
        replayed: Option<Box<replay::Replayed>>,
        /// The calibration the corrections came from.
        calibration_id: Option<i64>,
        /// The coefficient given instead.
        coefficient: Option<f64>,
        /// The answer.
        reply: oneshot::Sender<AppResult<()>>,
    },
    /// Start recording a calibration run live from a device.
    AttachCalibration {
        /// The calibration.
        calibration_id: i64,
        /// The device.
        device_id: i64,
        /// The implement whose sensors it reads.
        implement: Implement,
        /// The answer.
        reply: oneshot::Sender<AppResult<()>>,
    },
    /// Stop recording and store the run.
    DetachCalibration {
        /// The calibration.
        calibration_id: i64,
        /// The answer.
        reply: oneshot::Sender<AppResult<()>>,
    },
    /// Revoke a device's token and close its connection.
    Revoke {
        /// The device.
        device_id: i64,
        /// The answer: whether it existed.
        reply: oneshot::Sender<AppResult<bool>>,
    },
    /// Take a device's lease, on a database several servers share (docs/deploy.md).
    Lease {
        /// The device.
        device_id: i64,
        /// The answer: whether this server holds it now (false: another server does).
        reply: oneshot::Sender<AppResult<bool>>,
    },
    /// Take up a device whose lease this server just took: its running job and live
    /// run, each replayed from the log off this thread (the writer feeds what came since).
    Adopt {
        /// The device.
        device_id: i64,
        /// Its running job, replayed.
        jobs: Vec<(JobRow, JobSetup, Box<replay::Replayed>)>,
        /// Its live calibration run.
        runs: Vec<(db::calibrations::LiveRow, Implement)>,
        /// The answer.
        reply: oneshot::Sender<AppResult<()>>,
    },
    /// Give a device up to another server: close its connection, store what it sent,
    /// forget its job and run, and end its lease.
    Release {
        /// The device.
        device_id: i64,
        /// The answer.
        reply: oneshot::Sender<AppResult<()>>,
    },
    /// Answer everything queued before this, then stop (graceful shutdown).
    Stop {
        /// Answered once the writer has stopped taking requests.
        reply: oneshot::Sender<AppResult<()>>,
    },
}

/// Settings of the log writer.
#[derive(Debug, Clone)]
pub(crate) struct EngineConfig {
    /// The database.
    pub db: crate::db::Db,
    /// Below this many free bytes on its disk, nothing more is stored.
    pub min_free_bytes: u64,
    /// When to let the WAL start again, shared with the checkpointer ([`checkpoints`]).
    pub wal: WalRestart,
    /// Whether the log is stored with its chain (always, but in one benchmark).
    pub chained: bool,
}

/// A boot the writer has opened.
#[derive(Debug)]
struct LiveBoot {
    device_id: i64,
    sensors: Arc<[String]>,
    last_seq: u64,
    min_offset_ms: Option<i64>,
}

/// What the writer knows of a device.
#[derive(Debug, Default)]
struct Device {
    link: Option<Arc<Link>>,
    attached: Option<Attached>,
    /// Its latest bridge entry's boot and clock, for office keys.
    clock: Option<(Option<i64>, u64)>,
    /// The protocol its latest hello asked for (0 before any).
    protocol: u32,
}

/// The log writer's state. See the module documentation.
pub(crate) struct Engine {
    hub: Arc<Hub>,
    db: LogDb,
    config: EngineConfig,
    boots: HashMap<i64, LiveBoot>,
    devices: HashMap<i64, Device>,
    jobs: HashMap<i64, Arc<Mutex<LiveJob>>>,
    calibrations: HashMap<i64, Arc<Mutex<LiveCalibration>>>,
    revoked: HashSet<i64>,
    warnings: Vec<NewWarning>,
    storage_checked: Option<Instant>,
    storage_full: bool,
    /// Presses sent to a protocol-2 bridge, by id, each answered once the bridge's
    /// message entering it is stored and fed.
    waiting: HashMap<String, Vec<oneshot::Sender<AppResult<Press>>>>,
}

impl Engine {
    /// The writer over the database at `config.path`, with every running job and live
    /// run (each with what it is computed with) rebuilt from the log.
    pub(crate) fn start(
        hub: Arc<Hub>,
        config: EngineConfig,
        jobs: Vec<(JobRow, JobSetup, JobConfig)>,
        runs: Vec<(db::calibrations::LiveRow, Implement)>,
    ) -> anyhow::Result<Engine> {
        let mut db = config.db.log_writer()?;
        if !config.chained {
            tracing::warn!(
                "the log is stored without its chain, for a benchmark: wheelgrid verify reports each row so stored"
            );
            db.set_chained(false);
        }
        let mut engine = Engine {
            hub,
            db,
            config,
            boots: HashMap::new(),
            devices: HashMap::new(),
            jobs: HashMap::new(),
            calibrations: HashMap::new(),
            revoked: HashSet::new(),
            warnings: Vec::new(),
            storage_checked: None,
            storage_full: false,
            waiting: HashMap::new(),
        };
        for (row, setup, job_config) in jobs {
            let ahead = || engine.config.db.log_reader(None);
            let replayed = replay::replay_ahead(&engine.db, ahead, job_config, &row)?;
            engine.install_job(row, setup, replayed);
        }
        for (live, implement) in runs {
            engine.install_calibration(
                live.calibration_id,
                live.device_id,
                implement,
                live.first_log_id,
            )?;
        }
        Ok(engine)
    }

    /// Runs until every sender is gone or [`Request::Stop`], answering what is queued.
    pub(crate) fn run(mut self, requests: flume::Receiver<Request>) {
        // What was taken off the channel and not yet done, in order.
        let mut queue: VecDeque<Request> = VecDeque::new();
        let mut next_tick = Instant::now() + TICK;
        let mut last_commit = Instant::now();
        loop {
            if queue.is_empty() {
                match requests.recv_deadline(next_tick) {
                    Ok(r) => queue.push_back(r),
                    Err(flume::RecvTimeoutError::Timeout) => {}
                    Err(flume::RecvTimeoutError::Disconnected) => break,
                }
            }
            let now = Instant::now();
            if now >= next_tick {
                self.tick(now);
                next_tick = now + TICK;
            }
            self.config.wal.between_batches(&self.db);
            match queue.pop_front() {
                None => {}
                Some(Request::Stop { reply }) => {
                    let _ = reply.send(Ok(()));
                    break;
                }
                Some(r @ (Request::Log { .. } | Request::Warn { .. })) => {
                    // Commits start at most every COMMIT_EVERY: under load a batch gathers
                    // what arrives meanwhile (the writer sleeps rather than waking for each
                    // message, then takes all that waits at once), so the fixed cost of a
                    // commit is paid a few hundred times a second, not thousands; a message
                    // after a quiet spell waits for nothing.
                    let open_until = last_commit + COMMIT_EVERY;
                    let now = Instant::now();
                    if now < open_until {
                        std::thread::sleep(open_until - now);
                    }
                    queue.extend(requests.drain());
                    let mut batch = vec![r];
                    while batch.len() < MAX_BATCH
                        && matches!(
                            queue.front(),
                            Some(Request::Log { .. } | Request::Warn { .. })
                        )
                    {
                        batch.extend(queue.pop_front());
                    }
                    last_commit = Instant::now();
                    self.store(last_commit, batch);
                }
                Some(other) => self.control(Instant::now(), other),
            }
        }
        tracing::info!("log writer stopped");
    }

    /// Does one request that is not a batch's, at `now`.
    fn control(&mut self, now: Instant, request: Request) {
        match request {
            Request::Log { .. } | Request::Warn { .. } | Request::Stop { .. } => {}
            Request::OpenBoot {
                link,
                name,
                sensors,
                protocol,
                reply,
            } => {
                let _ = reply.send(self.open_boot(now, link, &name, &sensors, protocol));
            }
            Request::Left { link, left } => self.left(&link, left),
            Request::OfficeKey {
                job_id,
                key,
                press_id,
                pressed_at_ms,
                reply,
            } => self.office_key(now, job_id, key, press_id, pressed_at_ms, reply),
            Request::StartJob {
                job,
                setup,
                config,
                reply,
            } => {
                let _ = reply.send(self.start_job(now, job, setup, *config));
            }
            Request::FinishJob { job_id, reply } => {
                let _ = reply.send(self.finish_job(now, job_id));
            }
            Request::Recompute {
                job_id,
                setup,
                replayed,
                calibration_id,
                coefficient,
                reply,
            } => {
                let _ = reply.send(self.recompute(
                    now,
                    job_id,
                    setup,
                    replayed,
                    calibration_id,
                    coefficient,
                ));
            }
            Request::AttachCalibration {
                calibration_id,
                device_id,
                implement,
                reply,
            } => {
                let _ = reply.send(self.attach_calibration(calibration_id, device_id, implement));
            }
            Request::DetachCalibration {
                calibration_id,
                reply,
            } => {
                let _ = reply.send(self.detach_calibration(calibration_id));
            }
            Request::Revoke { device_id, reply } => {
                let _ = reply.send(self.revoke(device_id));
            }
            Request::Lease { device_id, reply } => {
                let _ = reply.send(self.lease(device_id));
            }
            Request::Adopt {
                device_id,
                jobs,
                runs,
                reply,
            } => {
                let _ = reply.send(self.adopt(device_id, jobs, runs));
            }
            Request::Release { device_id, reply } => {
                let _ = reply.send(self.release(device_id));
            }
        }
    }
}
