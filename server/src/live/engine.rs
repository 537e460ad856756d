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
//! bridge from here only, through [`Engine::command`] and one [`Throttle`] a job.

use super::replay::{self, JobSetup};
use super::session::{BootLeft, BootOpened, BootRefused};
use super::{
    Attached, FinishedJob, Hub, Inbox, Link, LiveCalibration, LiveJob, Press, command_of, lock,
    stop_command,
};
use crate::db::log::{BootError, Entry, Kind, LogDb, NewEntry, NewWarning, SLOTS};
use crate::db::{self, jobs::JobRow, jobs::NewJob};
use crate::error::{AppError, AppResult};
use std::collections::{HashMap, HashSet, VecDeque};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{oneshot, watch};
use wheelgrid_core::job::{Event, Input, JobConfig, JobState, Warning};
use wheelgrid_core::odometry::Implement;
use wheelgrid_core::units::Key;
use wheelgrid_core::wire::{
    Close, Command, ErrorCode, FrameError, PROTOCOL_EDGE, PressRequest, ServerMessage,
};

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
/// A commit slower than this is logged: every bridge's acks wait for it.
const SLOW_COMMIT: Duration = Duration::from_millis(100);
/// How often the free space of the database's disk is measured.
const STORAGE_EVERY: Duration = Duration::from_secs(1);

/// What a job's rate controller is sent, and when: after a message that changes the
/// command (unless the message is from a backlog: the controller hears of the present
/// only), and the same again at least once a second.
#[derive(Debug, Default)]
pub(crate) struct Throttle {
    last: Option<Command>,
    at: Option<Instant>,
}

impl Throttle {
    /// The command to send after a change, if it is one.
    pub(crate) fn changed(
        &mut self,
        now: Instant,
        command: Command,
        fresh: bool,
    ) -> Option<Command> {
        let changed = self.last.as_ref().is_none_or(|last| {
            Command {
                seq: command.seq,
                ..last.clone()
            } != command
        });
        (changed && fresh).then(|| self.sent(now, command))
    }

    /// The command to send because a second passed without one.
    pub(crate) fn due(&mut self, now: Instant, command: Command) -> Option<Command> {
        let due = self
            .at
            .is_none_or(|at| now.duration_since(at) >= COMMAND_EVERY);
        due.then(|| self.sent(now, command))
    }

    fn sent(&mut self, now: Instant, command: Command) -> Command {
        self.last = Some(command.clone());
        self.at = Some(now);
        command
    }
}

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
    },
    /// Record a warning about a device, with the next batch.
    Warn {
        /// The device.
        device_id: i64,
        /// `seq_gap`.
        code: &'static str,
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
    /// Take a device's lease, on a database several servers share (`crate::fleet`).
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
    /// Whether the database has several servers, each serving the devices it leases.
    fleet: bool,
    /// The devices this server leases (with `fleet`).
    held: HashSet<i64>,
    /// Presses sent to a protocol-2 bridge, by id, each answered once the bridge's
    /// message entering it is stored and fed.
    waiting: HashMap<String, Vec<oneshot::Sender<AppResult<Press>>>>,
}

/// What one batch means for one connection.
#[derive(Default)]
struct Answer {
    committed: u64,
    errors: Vec<ServerMessage>,
    close: Option<Close>,
}

/// What one batch means for each connection it touched, in the order first touched.
#[derive(Default)]
struct Answers {
    list: Vec<(Arc<Link>, Answer)>,
    at: HashMap<u64, usize>,
}

impl Answers {
    fn of(&mut self, link: &Arc<Link>) -> &mut Answer {
        let i = *self.at.entry(link.conn_id).or_insert_with(|| {
            self.list.push((link.clone(), Answer::default()));
            self.list.len() - 1
        });
        &mut self.list[i].1
    }
}

/// The jobs a batch changed, each with whether a fresh message changed it.
#[derive(Default)]
struct Touched {
    list: Vec<(i64, bool)>,
    at: HashMap<i64, usize>,
}

impl Touched {
    fn touch(&mut self, job_id: i64, fresh: bool) {
        match self.at.get(&job_id) {
            Some(&i) => self.list[i].1 |= fresh,
            None => {
                self.at.insert(job_id, self.list.len());
                self.list.push((job_id, fresh));
            }
        }
    }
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
        let db = config.db.log_writer()?;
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
            fleet: false,
            held: HashSet::new(),
            waiting: HashMap::new(),
        };
        engine.fleet = engine.config.db.postgres().is_some();
        for (row, setup, job_config) in jobs {
            let replayed = replay::replay(&engine.db, job_config, &row, None)?;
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
                    self.store(batch);
                }
                Some(other) => self.control(other),
            }
        }
        tracing::info!("log writer stopped");
    }

    /// Once every [`TICK`]: commands that are due, the disk's free space.
    fn tick(&mut self, now: Instant) {
        for (job_id, job) in &self.jobs {
            let mut live = lock(job);
            let Some(link) = self
                .devices
                .get(&live.row.device_id)
                .and_then(|d| d.link.clone())
                .filter(|l| l.protocol() != PROTOCOL_EDGE)
            else {
                continue;
            };
            let command = command_of(*job_id, live.last_seq, &live.job.state());
            if let Some(command) = live.throttle.due(now, command) {
                link.deliver(|inbox| inbox.command = Some(command));
            }
        }
        if !self.warnings.is_empty() {
            self.store(Vec::new());
        }
        // Presses whose page stopped waiting need no answer.
        self.waiting.retain(|_, waiting| {
            waiting.retain(|w| !w.is_closed());
            !waiting.is_empty()
        });
        self.check_storage(now);
    }

    /// Whether the disk is below its free-space floor, measured at most once a second.
    fn check_storage(&mut self, now: Instant) -> bool {
        if self
            .storage_checked
            .is_none_or(|at| now.duration_since(at) >= STORAGE_EVERY)
        {
            self.storage_checked = Some(now);
            // On PostgreSQL the database's disk is its server's, watched by its own tools.
            let Some(file) = self.config.db.file() else {
                return false;
            };
            let dir = file.parent().unwrap_or(Path::new("."));
            let full = match fs4::available_space(dir) {
                Ok(free) => free < self.config.min_free_bytes,
                Err(e) => {
                    tracing::warn!(error = %e, "measuring free disk space");
                    false
                }
            };
            if full != self.storage_full {
                if full {
                    tracing::error!(
                        floor = self.config.min_free_bytes,
                        "the database's disk is below its free-space floor: bridge messages are no longer stored"
                    );
                } else {
                    tracing::info!("free disk space is back above the floor: storing again");
                }
                self.storage_full = full;
                self.hub.set_storage_full(full);
            }
        }
        self.storage_full
    }

    fn store(&mut self, batch: Vec<Request>) {
        let now = Instant::now();
        let full = self.check_storage(now);
        let mut answers = Answers::default();
        let mut entries: Vec<NewEntry> = Vec::with_capacity(batch.len());
        let mut sources: Vec<(Arc<Link>, bool)> = Vec::with_capacity(batch.len());
        for request in batch {
            match request {
                Request::Warn {
                    device_id,
                    code,
                    message,
                } => self.warnings.push(NewWarning {
                    device_id,
                    code,
                    message,
                }),
                Request::Log { link, entry, fresh } => {
                    if !self.serves(entry.device_id) {
                        // Given up to another server: the bridge resends there.
                        answers.of(&link).close = Some(Close::Replaced);
                        continue;
                    }
                    if self.revoked.contains(&entry.device_id) {
                        answers.of(&link).close = Some(Close::Revoked);
                        continue;
                    }
                    if full {
                        answers.of(&link).close = Some(Close::StorageFull);
                        continue;
                    }
                    if let (Some(seq), Some(boot_id)) = (entry.seq, entry.boot_id) {
                        let Some(boot) = self.boots.get_mut(&boot_id) else {
                            // A boot this writer never opened: its connection outlived a
                            // failed batch. It must reconnect and start from welcome.
                            answers.of(&link).close = Some(Close::StoreFailed);
                            continue;
                        };
                        if seq <= boot.last_seq {
                            let answer = answers.of(&link);
                            answer.committed = answer.committed.max(boot.last_seq);
                            continue;
                        }
                        boot.last_seq = seq;
                    }
                    entries.push(entry);
                    sources.push((link, fresh));
                }
                _ => {}
            }
        }
        if entries.is_empty() && self.warnings.is_empty() {
            deliver(answers);
            return;
        }
        let storing = Instant::now();
        let stored = self.db.append(&entries, &self.warnings);
        let took = storing.elapsed();
        if took > SLOW_COMMIT {
            tracing::warn!(
                entries = entries.len(),
                ms = took.as_millis() as u64,
                "a slow commit of the device log"
            );
        }
        match stored {
            Ok(ids) => {
                self.warnings.clear();
                let mut touched = Touched::default();
                for ((entry, id), (link, fresh)) in entries.iter().zip(ids).zip(&sources) {
                    let answer = answers.of(link);
                    if let Some(seq) = entry.seq {
                        answer.committed = answer.committed.max(seq);
                    }
                    let stored = Entry::stored(id, entry);
                    self.apply(
                        &stored,
                        entry.device_id,
                        *fresh,
                        &mut touched,
                        &mut answer.errors,
                    );
                }
                self.commands(now, &touched);
            }
            Err(e) => {
                tracing::error!(error = %e, entries = entries.len(), "storing log entries failed");
                self.warnings.clear();
                for (entry, (link, _)) in entries.iter().zip(&sources) {
                    // What the boots remember of this batch is not stored: forget them, so
                    // the next hello reads the truth back from the database.
                    if let Some(boot) = entry.boot_id {
                        self.boots.remove(&boot);
                    }
                    answers.of(link).close = Some(Close::StoreFailed);
                }
            }
        }
        deliver(answers);
    }

    /// Feeds one stored entry to whatever its device drives; answers what became of a
    /// key, when it was one a job took (and answers the pages waiting for it).
    fn apply(
        &mut self,
        entry: &Entry,
        device_id: i64,
        fresh: bool,
        touched: &mut Touched,
        errors: &mut Vec<ServerMessage>,
    ) -> Option<Press> {
        let device = self.devices.entry(device_id).or_default();
        // The bridge's clock now: its newest message's, never a key's that was pressed
        // earlier and entered late.
        if entry.seq.is_some() {
            device.clock = match device.clock {
                Some((boot, t)) if boot == entry.boot_id => Some((boot, t.max(entry.t_ms))),
                _ => Some((entry.boot_id, entry.t_ms)),
            };
        }
        match device.attached {
            Some(Attached::Job(job_id)) => {
                let job = self.jobs.get(&job_id)?;
                let mut live = lock(job);
                let live = &mut *live;
                if let Some(boot) = entry.boot_id
                    && !live.reader.knows(boot)
                    && let Some(b) = self.boots.get(&boot)
                {
                    let implement = live.job.config().implement.clone();
                    live.reader.learn(boot, &b.sensors, &implement);
                }
                let (job_state, reader) = (&mut live.job, &mut live.reader);
                let mut press = None;
                reader.read(entry, |input, control| {
                    let events = job_state.feed_with(input, control);
                    if let Input::Key(k) = input {
                        press = Some(Press::of(entry.press_id.clone(), k.key, &events));
                    }
                    for event in events {
                        if let Event::Warned(Warning::ImplausibleCount {
                            sensor,
                            seq,
                            speed_m_s,
                        }) = event
                            && errors.len() < 64
                        {
                            errors.push(ServerMessage::Error(FrameError::new(
                                Some(seq),
                                ErrorCode::ImplausibleCount,
                                format!("{sensor}: the count implies {speed_m_s:.0} m/s; that reading was rejected"),
                            )));
                        }
                    }
                });
                if let Some(seq) = entry.seq {
                    live.last_seq = seq;
                }
                if let Some(id) = &entry.press_id {
                    live.press_ids.insert(id.clone());
                }
                live.last_id = entry.id;
                touched.touch(job_id, fresh);
                if let Some(press) = &press
                    && let Some(id) = &press.id
                    && let Some(waiting) = self.waiting.remove(id)
                {
                    for reply in waiting {
                        let _ = reply.send(Ok(press.clone()));
                    }
                }
                press
            }
            Some(Attached::Calibration(calibration_id)) => {
                let run = self.calibrations.get(&calibration_id)?;
                let mut live = lock(run);
                let live = &mut *live;
                if let Some(boot) = entry.boot_id
                    && !live.reader.knows(boot)
                    && let Some(b) = self.boots.get(&boot)
                {
                    live.reader.learn(boot, &b.sensors, &live.implement);
                }
                let (run, reader, feed) = (&mut live.run, &mut live.reader, &live.feed);
                reader.read(entry, |input, _| {
                    if run.feed(input).is_some() {
                        feed.send_modify(|v| *v += 1);
                    }
                });
                None
            }
            None => None,
        }
    }

    /// After a batch, the one command each touched job's controller needs now.
    fn commands(&self, now: Instant, touched: &Touched) {
        for &(job_id, fresh) in &touched.list {
            self.command(now, job_id, fresh);
        }
    }

    /// The one way a command reaches a bridge: the job's current command, through its
    /// throttle, to its device's connection. Viewers of the job hear of the change too.
    fn command(&self, now: Instant, job_id: i64, fresh: bool) {
        let Some(job) = self.jobs.get(&job_id) else {
            return;
        };
        let mut live = lock(job);
        live.feed.send_modify(|v| *v += 1);
        // A protocol-2 bridge commands its controller itself.
        let Some(link) = self
            .devices
            .get(&live.row.device_id)
            .and_then(|d| d.link.clone())
            .filter(|l| l.protocol() != PROTOCOL_EDGE)
        else {
            return;
        };
        let command = command_of(job_id, live.last_seq, &live.job.state());
        if let Some(command) = live.throttle.changed(now, command, fresh) {
            link.deliver(|inbox| inbox.command = Some(command));
        }
    }

    fn control(&mut self, request: Request) {
        match request {
            Request::Log { .. } | Request::Warn { .. } | Request::Stop { .. } => {}
            Request::OpenBoot {
                link,
                name,
                sensors,
                protocol,
                reply,
            } => {
                let _ = reply.send(self.open_boot(link, &name, &sensors, protocol));
            }
            Request::Left { link, left } => self.left(&link, left),
            Request::OfficeKey {
                job_id,
                key,
                press_id,
                pressed_at_ms,
                reply,
            } => self.office_key(job_id, key, press_id, pressed_at_ms, reply),
            Request::StartJob {
                job,
                setup,
                config,
                reply,
            } => {
                let _ = reply.send(self.start_job(job, setup, *config));
            }
            Request::FinishJob { job_id, reply } => {
                let _ = reply.send(self.finish_job(job_id));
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

    /// Whether this server serves a device: every one on SQLite, the leased ones on a
    /// database several servers share.
    fn serves(&self, device_id: i64) -> bool {
        !self.fleet || self.held.contains(&device_id)
    }

    fn lease(&mut self, device_id: i64) -> AppResult<bool> {
        if self.serves(device_id) {
            return Ok(true);
        }
        let taken = db::fleet::try_lease(&self.db, device_id)?;
        if taken {
            self.held.insert(device_id);
        }
        Ok(taken)
    }

    fn adopt(
        &mut self,
        device_id: i64,
        jobs: Vec<(JobRow, JobSetup, Box<replay::Replayed>)>,
        runs: Vec<(db::calibrations::LiveRow, Implement)>,
    ) -> AppResult<()> {
        if !self.serves(device_id) {
            return Err(AppError::Busy(format!(
                "device {device_id} is served by another server; try again"
            )));
        }
        for (row, setup, mut replayed) in jobs {
            // The replay stopped somewhere; what the log gained since is fed here.
            replayed.feed(&self.db, device_id, None)?;
            self.install_job(row, setup, *replayed);
        }
        for (live, implement) in runs {
            self.install_calibration(live.calibration_id, device_id, implement, live.first_log_id)?;
        }
        Ok(())
    }

    fn release(&mut self, device_id: i64) -> AppResult<()> {
        if !self.fleet || !self.held.contains(&device_id) {
            return Ok(());
        }
        if let Some(link) = self.devices.get(&device_id).and_then(|d| d.link.clone()) {
            link.deliver(|inbox| inbox.close = Some(Close::Replaced));
        }
        for (&boot_id, boot) in &self.boots {
            if boot.device_id == device_id
                && let Err(e) = self.db.close_boot(boot_id, boot.last_seq)
            {
                tracing::warn!(error = %e, "keeping a boot's last seq");
            }
        }
        self.boots.retain(|_, b| b.device_id != device_id);
        let jobs: Vec<i64> = self
            .jobs
            .iter()
            .filter(|(_, j)| lock(j).row.device_id == device_id)
            .map(|(id, _)| *id)
            .collect();
        for job_id in jobs {
            if let Some(job) = self.jobs.remove(&job_id) {
                self.hub.publish_job(job_id, None);
                lock(&job).feed.send_modify(|v| *v += 1);
            }
        }
        let runs: Vec<i64> = self
            .calibrations
            .iter()
            .filter(|(_, r)| lock(r).device_id == device_id)
            .map(|(id, _)| *id)
            .collect();
        for calibration_id in runs {
            self.calibrations.remove(&calibration_id);
            self.hub.publish_calibration(calibration_id, None);
        }
        self.devices.remove(&device_id);
        self.hub.publish_attached(device_id, None, None);
        self.held.remove(&device_id);
        db::fleet::end_lease(&self.db, device_id)?;
        Ok(())
    }

    fn open_boot(
        &mut self,
        link: Arc<Link>,
        name: &str,
        sensors: &[String],
        protocol: u32,
    ) -> Result<BootOpened, BootRefused> {
        let device_id = link.device_id;
        if !self.serves(device_id) {
            return Err(BootRefused::Failed);
        }
        let revoked = self.revoked.contains(&device_id)
            || db::devices::is_revoked(&self.db, device_id).unwrap_or(true);
        if revoked {
            self.revoked.insert(device_id);
            return Err(BootRefused::Revoked);
        }
        if self.check_storage(Instant::now()) {
            return Err(BootRefused::StorageFull);
        }
        let boot = match self.db.open_boot(device_id, name, sensors) {
            Ok(boot) => boot,
            Err(BootError::TooManySensors(n)) => {
                return Err(BootRefused::Bad(format!(
                    "sensors: this boot would name {n} sensors in all, and a boot names at most {SLOTS}; \
                     start a new boot to change the sensors"
                )));
            }
            Err(BootError::Db(e)) => {
                tracing::error!(error = %e, "opening a boot");
                return Err(BootRefused::Failed);
            }
        };
        let sensors: Arc<[String]> = boot.sensors.into();
        let min_offset_ms = self.boots.get(&boot.id).and_then(|b| b.min_offset_ms);
        self.boots.insert(
            boot.id,
            LiveBoot {
                device_id,
                sensors: sensors.clone(),
                last_seq: boot.last_seq,
                min_offset_ms,
            },
        );
        if let Err(e) = self.catch_up(device_id) {
            tracing::error!(error = %e, device_id, "reading the device's log back");
            return Err(BootRefused::Failed);
        }
        link.set_protocol(protocol);
        let device = self.devices.entry(device_id).or_default();
        device.link = Some(link);
        device.protocol = protocol;
        Ok(BootOpened {
            boot_id: boot.id,
            sensors,
            last_seq: boot.last_seq,
            min_offset_ms,
        })
    }

    /// Feeds the device's running job whatever its log holds past what the job was fed.
    /// Nothing, normally; but a batch whose commit was reported failed may still have
    /// been stored (PostgreSQL's connection lost as it answered), and the bridge, told
    /// its `last_seq` by this hello, will not send those messages again. Done before the
    /// hello is answered, so before anything new reaches the job.
    fn catch_up(&mut self, device_id: i64) -> crate::db::log::LogResult<()> {
        let Some(Attached::Job(job_id)) = self.devices.get(&device_id).and_then(|d| d.attached)
        else {
            return Ok(());
        };
        let Some(job) = self.jobs.get(&job_id).cloned() else {
            return Ok(());
        };
        let after = lock(&job).last_id;
        let mut missed = Vec::new();
        self.db
            .scan(device_id, after + 1, None, |e| missed.push(e.clone()))?;
        if missed.is_empty() {
            return Ok(());
        }
        tracing::warn!(
            job_id,
            entries = missed.len(),
            "the log holds messages the job was not fed (a commit reported failed): feeding them"
        );
        {
            let mut live = lock(&job);
            let implement = live.job.config().implement.clone();
            live.reader
                .learn_all(&self.db.boots(device_id)?, &implement);
        }
        let (mut touched, mut errors) = (Touched::default(), Vec::new());
        for entry in &missed {
            self.apply(entry, device_id, false, &mut touched, &mut errors);
        }
        Ok(())
    }

    fn left(&mut self, link: &Arc<Link>, left: Option<BootLeft>) {
        if let Some(device) = self.devices.get_mut(&link.device_id)
            && device.link.as_ref().is_some_and(|l| Arc::ptr_eq(l, link))
        {
            device.link = None;
        }
        if let Some(left) = left
            && self.serves(link.device_id)
            && let Some(boot) = self.boots.get_mut(&left.boot_id)
        {
            boot.min_offset_ms = left.min_offset_ms;
            if let Err(e) = self.db.close_boot(left.boot_id, boot.last_seq) {
                tracing::warn!(error = %e, "keeping a boot's last seq");
            }
            // A boot no connection uses is read back from the database when it returns.
            let device_id = boot.device_id;
            if self
                .devices
                .get(&device_id)
                .is_none_or(|d| d.link.is_none())
            {
                self.boots
                    .retain(|_, b| b.device_id != device_id || b.min_offset_ms.is_some());
            }
        }
    }

    fn leased(&self, device_id: i64) -> AppResult<()> {
        match self.serves(device_id) {
            true => Ok(()),
            false => Err(AppError::Busy(format!(
                "device {device_id} is served by another server; try again"
            ))),
        }
    }

    fn busy(&self, device_id: i64) -> AppResult<()> {
        match self.devices.get(&device_id).and_then(|d| d.attached) {
            Some(Attached::Job(id)) => Err(AppError::Conflict(format!(
                "device {device_id} is driving job {id}; finish it first (its Finish button on the Jobs page, or POST /api/v1/jobs/{id}/finish)"
            ))),
            Some(Attached::Calibration(id)) => Err(AppError::Conflict(format!(
                "device {device_id} is recording calibration {id}; detach it first"
            ))),
            None => Ok(()),
        }
    }

    fn attach(
        &mut self,
        device_id: i64,
        attached: Option<Attached>,
        sensors: Option<Arc<[String]>>,
    ) {
        self.devices.entry(device_id).or_default().attached = attached;
        self.hub.publish_attached(device_id, attached, sensors);
    }

    fn install_job(&mut self, row: JobRow, setup: JobSetup, replayed: replay::Replayed) {
        let (job_id, device_id) = (row.id, row.device_id);
        let sensors: Arc<[String]> = replayed
            .job
            .config()
            .implement
            .sensors()
            .iter()
            .map(|s| s.name.clone())
            .collect();
        let revision = row.revision(replayed.job.config().max_rate);
        // A protocol-2 bridge not heard since this server started still runs the job: a
        // key pressed meanwhile waits for it rather than going into the log behind its
        // back, where its own copy would never see it.
        let device = self.devices.entry(device_id).or_default();
        if device.protocol == 0 && replayed.edge {
            device.protocol = PROTOCOL_EDGE;
        }
        let live = Arc::new(Mutex::new(LiveJob {
            revision,
            row,
            setup,
            job: replayed.job,
            reader: replayed.reader,
            last_seq: replayed.last_seq,
            last_id: replayed.last_id,
            throttle: Throttle::default(),
            press_ids: replayed.press_ids.into_iter().collect(),
            feed: watch::channel(0).0,
        }));
        self.jobs.insert(job_id, live.clone());
        self.hub.publish_job(job_id, Some(live));
        self.attach(device_id, Some(Attached::Job(job_id)), Some(sensors));
        self.job_changed(device_id);
    }

    /// Tells a protocol-2 bridge's connection that its device's job changed (started,
    /// finished, recomputed): the connection sends it the job, or says there is none.
    fn job_changed(&self, device_id: i64) {
        if let Some(link) = self.devices.get(&device_id).and_then(|d| d.link.clone())
            && link.protocol() == PROTOCOL_EDGE
        {
            link.deliver(|inbox| inbox.job_changed = true);
        }
    }

    fn start_job(
        &mut self,
        mut job: NewJob,
        setup: JobSetup,
        config: JobConfig,
    ) -> AppResult<JobRow> {
        self.leased(job.device_id)?;
        self.busy(job.device_id)?;
        if self.revoked.contains(&job.device_id) {
            return Err(AppError::invalid_field(
                "device_id",
                format!("device {} is revoked", job.device_id),
            ));
        }
        job.first_log_id = self.db.attach_point(job.device_id)?;
        let row = db::jobs::insert(&self.db, &job)?;
        let replayed = replay::replay(&self.db, config, &row, None)?;
        self.install_job(row.clone(), setup, replayed);
        self.command(Instant::now(), row.id, true);
        Ok(row)
    }

    /// A key pressed from the office or a cab page. For a protocol-2 bridge it is sent
    /// to the bridge, which enters it into its stream; the press is answered once that
    /// message is stored (and fed here). Otherwise it goes into the log now, at the moment
    /// it was pressed, and is answered at once. Either way a press is placed where the
    /// implement was when it was pressed, however late it comes.
    fn office_key(
        &mut self,
        job_id: i64,
        key: Key,
        press_id: Option<String>,
        pressed_at_ms: Option<i64>,
        reply: oneshot::Sender<AppResult<Press>>,
    ) {
        let Some(job) = self.jobs.get(&job_id) else {
            let _ = reply.send(Err(AppError::Conflict(format!(
                "job {job_id} is not running"
            ))));
            return;
        };
        let device_id = {
            let live = lock(job);
            if let Some(id) = &press_id
                && live.press_ids.contains(id)
            {
                let _ = reply.send(Ok(Press::repeat(id.clone(), key)));
                return;
            }
            live.row.device_id
        };
        if self.storage_full {
            let _ = reply.send(Err(AppError::Busy(
                "the server's disk is below its free-space floor; nothing can be stored".into(),
            )));
            return;
        }
        let t_ms = match self.press_clock(device_id, pressed_at_ms) {
            Ok(t) => t,
            Err(e) => {
                let _ = reply.send(Err(e));
                return;
            }
        };
        let device = self.devices.get(&device_id);
        if device.is_some_and(|d| d.protocol == PROTOCOL_EDGE) {
            let Some(link) = device.and_then(|d| d.link.clone()) else {
                let _ = reply.send(Err(AppError::Busy(
                    "the bridge is not connected: the press waits until it is (the bridge's own keys work meanwhile)".into(),
                )));
                return;
            };
            let id = press_id.unwrap_or_else(|| format!("office-{}", rand_id()));
            let press = PressRequest {
                press: id.clone(),
                key,
                t_ms: t_ms.1,
            };
            link.deliver(|inbox| inbox.presses.push(press));
            self.waiting.entry(id).or_default().push(reply);
            return;
        }
        let _ = reply.send(self.office_entry(device_id, key, press_id, t_ms));
    }

    /// A key stored as an office entry of the device's log (a protocol-1 bridge, or none
    /// connected), fed to the job at once.
    fn office_entry(
        &mut self,
        device_id: i64,
        key: Key,
        press_id: Option<String>,
        (boot_id, t_ms): (Option<i64>, u64),
    ) -> AppResult<Press> {
        let entry = NewEntry {
            device_id,
            boot_id,
            seq: None,
            t_ms,
            kind: Kind::Key,
            key: Some(key),
            counts: [None; SLOTS],
            note: press_id.clone(),
            controller: None,
        };
        let ids = self.db.append(std::slice::from_ref(&entry), &[])?;
        let stored = Entry::stored(ids[0], &entry);
        let mut touched = Touched::default();
        let mut errors = Vec::new();
        // An office key has no seq, so it carries no boot: it must not start an epoch.
        let stored = Entry {
            boot_id: None,
            ..stored
        };
        let press = self.apply(&stored, device_id, true, &mut touched, &mut errors);
        self.commands(Instant::now(), &touched);
        press.ok_or_else(|| AppError::Conflict("the device's job is not running here".into()))
    }

    /// Where a key pressed at `pressed_at_ms` (the server's clock) falls in the device's
    /// stream: its latest boot, and that boot's clock then (as best the offset between
    /// the clocks is known; no later than its latest message, no earlier than its start).
    /// Without a time, the latest message's.
    fn press_clock(
        &self,
        device_id: i64,
        pressed_at_ms: Option<i64>,
    ) -> AppResult<(Option<i64>, u64)> {
        let clock = match self.devices.get(&device_id).and_then(|d| d.clock) {
            Some(clock) => Some(clock),
            None => self
                .db
                .latest_clock(device_id)?
                .map(|(boot, t_ms)| (Some(boot), t_ms)),
        };
        let (boot_id, latest) = clock.unwrap_or((None, 0));
        let Some(at) = pressed_at_ms else {
            return Ok((boot_id, latest));
        };
        let link_offset = self
            .devices
            .get(&device_id)
            .and_then(|d| d.link.as_ref())
            .and_then(|l| l.clock_offset_ms());
        let offset = link_offset.or_else(|| {
            boot_id
                .and_then(|b| self.boots.get(&b))
                .and_then(|b| b.min_offset_ms)
        });
        let Some(offset) = offset else {
            return Ok((boot_id, latest));
        };
        let bridge_ms = (at - self.hub.epoch_wall_ms()) - offset;
        Ok((boot_id, bridge_ms.clamp(0, latest as i64) as u64))
    }

    fn finish_job(&mut self, job_id: i64) -> AppResult<()> {
        let Some(job) = self.jobs.get(&job_id).cloned() else {
            return Err(AppError::Conflict(format!("job {job_id} is not running")));
        };
        let device_id = lock(&job).row.device_id;
        let last = self.db.last_id(device_id)?;
        db::jobs::finish(&self.db, job_id, last)?;
        let row = db::jobs::get_now(&self.db, job_id)?
            .ok_or_else(|| AppError::not_found("job", job_id))?;
        self.jobs.remove(&job_id);
        self.hub.publish_job(job_id, None);
        self.attach(device_id, None, None);
        let mut live = lock(&job);
        live.job.finish();
        let JobState { unit, sections, .. } = live.job.state();
        let done = FinishedJob {
            row,
            setup: live.setup.clone(),
            state: live.job.state(),
            stays: live.job.stays().to_vec(),
        };
        self.hub.keep_finished(job_id, Some(Arc::new(done)));
        live.feed.send_modify(|v| *v += 1);
        // Tell the controller to stop: nothing is attached any more (a protocol-2 bridge
        // hears that its job ended, and stops itself).
        if let Some(link) = self.devices.get(&device_id).and_then(|d| d.link.clone()) {
            if link.protocol() == PROTOCOL_EDGE {
                link.deliver(|inbox| inbox.job_changed = true);
            } else {
                let stop = stop_command(job_id, live.last_seq, &unit, sections.len());
                link.deliver(|inbox| inbox.command = Some(stop));
            }
        }
        Ok(())
    }

    fn recompute(
        &mut self,
        job_id: i64,
        setup: JobSetup,
        replayed: Option<Box<replay::Replayed>>,
        calibration_id: Option<i64>,
        coefficient: Option<f64>,
    ) -> AppResult<()> {
        let text = serde_json::to_string(&setup).map_err(anyhow::Error::from)?;
        db::jobs::set_setup(&self.db, job_id, &text, calibration_id, coefficient)?;
        let row = db::jobs::get_now(&self.db, job_id)?
            .ok_or_else(|| AppError::not_found("job", job_id))?;
        self.hub.keep_finished(job_id, None);
        let (Some(job), Some(mut replayed)) = (self.jobs.get(&job_id).cloned(), replayed) else {
            return Ok(());
        };
        // The replay stopped somewhere; what the log gained since is fed here.
        replayed.feed(&self.db, row.device_id, None)?;
        let mut live = lock(&job);
        live.revision = row.revision(replayed.job.config().max_rate);
        live.job = replayed.job;
        live.reader = replayed.reader;
        live.last_seq = replayed.last_seq;
        live.last_id = replayed.last_id;
        live.press_ids = replayed.press_ids.into_iter().collect();
        live.setup = setup;
        let device_id = row.device_id;
        live.row = row;
        live.feed.send_modify(|v| *v += 1);
        drop(live);
        self.command(Instant::now(), job_id, true);
        self.job_changed(device_id);
        Ok(())
    }

    fn install_calibration(
        &mut self,
        calibration_id: i64,
        device_id: i64,
        implement: Implement,
        first: i64,
    ) -> anyhow::Result<()> {
        let (run, reader) = replay::replay_run(&self.db, device_id, &implement, first)?;
        let sensors: Arc<[String]> = implement.sensors().iter().map(|s| s.name.clone()).collect();
        let live = Arc::new(Mutex::new(LiveCalibration {
            device_id,
            implement,
            run,
            reader,
            feed: watch::channel(0).0,
        }));
        self.calibrations.insert(calibration_id, live.clone());
        self.hub.publish_calibration(calibration_id, Some(live));
        self.attach(
            device_id,
            Some(Attached::Calibration(calibration_id)),
            Some(sensors),
        );
        Ok(())
    }

    fn attach_calibration(
        &mut self,
        calibration_id: i64,
        device_id: i64,
        implement: Implement,
    ) -> AppResult<()> {
        self.leased(device_id)?;
        self.busy(device_id)?;
        if self.calibrations.contains_key(&calibration_id) {
            return Err(AppError::Conflict(format!(
                "calibration {calibration_id} is already recording; detach it first"
            )));
        }
        let first = self.db.attach_point(device_id)?;
        db::calibrations::start_live(&self.db, calibration_id, device_id, first)?;
        self.install_calibration(calibration_id, device_id, implement, first)?;
        Ok(())
    }

    fn detach_calibration(&mut self, calibration_id: i64) -> AppResult<()> {
        let Some(live) = self.calibrations.get(&calibration_id).cloned() else {
            return Err(AppError::Conflict(format!(
                "calibration {calibration_id} is not recording"
            )));
        };
        let (run, device_id) = {
            let live = lock(&live);
            (live.run.run(), live.device_id)
        };
        let readings = if run.readings.is_empty() {
            None
        } else {
            Some(serde_json::to_string(&run).map_err(anyhow::Error::from)?)
        };
        db::calibrations::finish_live(&mut self.db, calibration_id, readings.as_deref())?;
        self.calibrations.remove(&calibration_id);
        self.hub.publish_calibration(calibration_id, None);
        self.attach(device_id, None, None);
        lock(&live).feed.send_modify(|v| *v += 1);
        Ok(())
    }

    fn revoke(&mut self, device_id: i64) -> AppResult<bool> {
        let existed = db::devices::exists(&self.db, device_id)?;
        if !existed {
            return Ok(false);
        }
        // Marked first, then written: from this request on, nothing of the device's is
        // stored, whatever its connection is doing.
        self.revoked.insert(device_id);
        self.hub.revoke(device_id);
        if let Some(link) = self.devices.get_mut(&device_id).and_then(|d| d.link.take()) {
            link.deliver(|inbox: &mut Inbox| inbox.close = Some(Close::Revoked));
        }
        db::devices::revoke(&self.db, device_id)?;
        Ok(true)
    }
}

/// A random id for a press made without one.
fn rand_id() -> String {
    use rand::RngCore as _;
    let mut bytes = [0u8; 8];
    rand::rng().fill_bytes(&mut bytes);
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn deliver(answers: Answers) {
    for (link, answer) in answers.list {
        link.deliver(|inbox| {
            inbox.committed = inbox.committed.max(answer.committed);
            for e in answer.errors {
                Link::error(inbox, e);
            }
            if answer.close.is_some() {
                inbox.close = answer.close;
            }
        });
    }
}

/// Copies the WAL back into the database once a second, off the live path: the log
/// writer's commits never do it themselves.
pub(crate) fn checkpoints(
    db: &crate::db::Db,
    stop: tokio_util::sync::CancellationToken,
) -> anyhow::Result<()> {
    let Some(file) = db.file() else {
        return Ok(());
    };
    let db = LogDb::checkpointer(file)?;
    std::thread::Builder::new()
        .name("checkpoint".into())
        .spawn(move || {
            while !stop.is_cancelled() {
                std::thread::sleep(Duration::from_secs(1));
                if let Err(e) = db.checkpoint() {
                    tracing::warn!(error = %e, "checkpointing the WAL");
                }
            }
        })?;
    Ok(())
}
