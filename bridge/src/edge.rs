//! The job on the implement (protocol version 2): the bridge commands the rate controller
//! itself, from its own copy of the job, the moment it reads each reading, whatever the
//! link does.
//!
//! The [`Edge`] is the only one that talks to the controller's sink. A reading is fed to
//! it on the thread that read it ([`Inlet`]); jobs, notices and presses from the link go
//! through a thread of its own ([`run`]), which also ticks. Each reading becomes the
//! bridge's next message (the edge gives boots and seqs), is fed to the job
//! ([`wheelgrid_core::edge::OwnReader`]), and the command goes to the sink at once; only
//! then does the message, carrying what the controller was given ([`Report`]), go on to
//! the spool and the link. The job comes from
//! the server as a [`JobFrame`] and is kept on disk beside the spool (`job/job.bin`),
//! with the messages after the frame's in the spool's file, so a bridge restarted in a
//! dead spot takes its job up again before it reads anything.
//!
//! With no job, a job it cannot read or one of a format it does not know, the edge
//! commands `applying: false` and says why (on stderr and in the next message's
//! report). With protocol 1 (`--protocol 1`, or a server that speaks only version 1) it
//! holds no job and the sink gets the server's commands, as before.

use crate::client::CommandSink;
use crate::line::Reading;
use crate::spool::{Pending, after_position, new_boot_name};
use std::collections::{HashSet, VecDeque};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::mpsc::UnboundedSender;
use wheelgrid_core::edge::{JobFrame, JobFrameError, OwnReader, Position};
use wheelgrid_core::job::{Commanded, Job, stop_command};
use wheelgrid_core::wire::{
    BridgeMessage, Command, Gave, HeldJob, JobNotice, KeyFrame, PROTOCOL_EDGE, PressRequest,
    Report, SampleFrame, parse_bridge_frame,
};

/// The sink hears the same command again at least this often.
pub const COMMAND_EVERY: Duration = Duration::from_secs(1);
/// The most of its own messages the edge keeps while it holds no job (for a job frame
/// that comes a little after the messages it ends at).
const RECENT_WITHOUT_JOB: usize = 6_000;
/// The most it keeps while it holds one (a frame sent after a long dip may end hours
/// back): about five and a half hours at 10 Hz.
const RECENT_WITH_JOB: usize = 200_000;
/// The most press ids remembered, so a press the server asks for again is entered once.
const PRESSES_KEPT: usize = 1_024;

/// A reading, with when the bridge read it.
#[derive(Debug, Clone)]
pub struct Read {
    /// The reading.
    pub reading: Reading,
    /// When it was read (from the serial port, standard input or the simulator).
    pub at: Instant,
}

impl Read {
    /// A reading read now.
    pub fn now(reading: Reading) -> Read {
        Read {
            reading,
            at: Instant::now(),
        }
    }
}

/// What the edge is told.
#[derive(Debug)]
pub enum ToEdge {
    /// A reading from the source.
    Reading(Read),
    /// The source ended.
    SourceEnded,
    /// A job, as the binary frames brought it.
    Job(Vec<u8>),
    /// What the server says of the bridge's job.
    Notice(JobNotice),
    /// A key pressed on the cab page.
    Press(PressRequest),
    /// Protocol 1: the server's command.
    Command(Command),
    /// The protocol the server answered with.
    Protocol(u32),
    /// The server cannot be reached: the job will not be known for now.
    Unreachable,
}

/// What the edge hands on.
#[derive(Debug, Clone)]
pub enum FromEdge {
    /// A message, to store and send.
    Message(Pending),
    /// Keep the messages after this one on disk (`None` inside: all), or (`None`) only
    /// the unacked ones.
    Retain(Option<Option<Position>>),
    /// The source ended: drain and stop.
    SourceEnded,
}

/// How the edge starts.
pub struct EdgeConfig {
    /// `PROTOCOL_EDGE` to run the job here, `PROTOCOL_VERSION` to obey the server.
    pub protocol: u32,
    /// The spool folder (the job is kept in `job/` inside it), if on disk.
    pub dir: Option<PathBuf>,
    /// The current boot epoch and the next seq, from the spool.
    pub boot: String,
    /// The next seq.
    pub next_seq: u64,
    /// The messages the spool kept after the held job's frame.
    pub retained: Vec<Pending>,
    /// The controller.
    pub sink: Box<dyn CommandSink>,
    /// Where each sample's latency (read to sink, µs) is written, one a line.
    pub latency_log: Option<PathBuf>,
    /// Set once the edge knows its job: it holds one (from disk or the server), the
    /// server said there is none, or the server cannot be reached. The simulator waits
    /// for it at the headland.
    pub known: Option<tokio::sync::watch::Sender<bool>>,
}

/// The job the edge holds.
struct Held {
    job_id: i64,
    revision: String,
    job: Job,
    reader: OwnReader,
    sections: usize,
}

/// The bridge's own copy of its job. See the module documentation.
pub struct Edge {
    protocol: u32,
    held: Option<Held>,
    /// Why there is no job (said once on stderr, and in the reports).
    why_not: String,
    boot: String,
    next_seq: u64,
    /// The newest reading's clock, in the current boot.
    last_t_ms: u64,
    /// The last report given in full (and the job it named).
    last_report: Option<(Option<(i64, String)>, Commanded)>,
    /// The last command given to the sink, and when.
    last_command: Option<(Command, Instant)>,
    /// Sections of the last job, so a stop names each.
    sections: usize,
    sink: Box<dyn CommandSink>,
    recent: VecDeque<Pending>,
    presses: HashSet<String>,
    press_order: VecDeque<String>,
    dir: Option<PathBuf>,
    out: UnboundedSender<FromEdge>,
    /// What the bridge holds, for its hello.
    claim: Arc<Mutex<Option<HeldJob>>>,
    latency: Option<std::io::BufWriter<std::fs::File>>,
    known: Option<tokio::sync::watch::Sender<bool>>,
}

impl Edge {
    /// The edge, with the job on disk (if any) taken up again and fed the messages kept
    /// after its frame. The sink gets the job's command at once.
    pub fn start(
        config: EdgeConfig,
        out: UnboundedSender<FromEdge>,
        claim: Arc<Mutex<Option<HeldJob>>>,
    ) -> anyhow::Result<Edge> {
        let latency = match &config.latency_log {
            Some(path) => Some(std::io::BufWriter::new(std::fs::File::create(path)?)),
            None => None,
        };
        let mut edge = Edge {
            protocol: config.protocol,
            held: None,
            why_not: "no job: the server has not sent one yet".into(),
            boot: config.boot,
            next_seq: config.next_seq,
            last_t_ms: 0,
            last_report: None,
            last_command: None,
            sections: 0,
            sink: config.sink,
            recent: VecDeque::new(),
            presses: HashSet::new(),
            press_order: VecDeque::new(),
            dir: config.dir,
            out,
            claim,
            latency,
            known: config.known,
        };
        for p in config.retained {
            if let Ok(BridgeMessage::Key(KeyFrame {
                press: Some(id), ..
            })) = parse_bridge_frame(&p.frame)
            {
                edge.note_press(id);
            }
            edge.recent.push_back(p);
        }
        if edge.protocol == PROTOCOL_EDGE
            && let Some(bytes) = edge.stored_job()?
        {
            edge.adopt(&bytes, false);
            if let Some(held) = &edge.held {
                tracing::info!(
                    job = held.job_id,
                    messages = edge.recent.len(),
                    "took the job on disk up again"
                );
            }
        }
        // The controller hears at once what it is to do: the job's command (given as the
        // job was taken up) or, without one, to stop.
        if edge.protocol == PROTOCOL_EDGE && edge.held.is_none() {
            let seq = edge.next_seq.saturating_sub(1);
            edge.command_now(seq, true);
        }
        if edge.protocol != PROTOCOL_EDGE || edge.held.is_some() {
            edge.knows();
        }
        Ok(edge)
    }

    /// The edge knows its job (or that there is none).
    fn knows(&self) {
        if let Some(known) = &self.known {
            known.send_replace(true);
        }
    }

    /// Handles one thing it is told.
    pub fn handle(&mut self, event: ToEdge) {
        match event {
            ToEdge::Reading(read) => self.reading(read),
            ToEdge::SourceEnded => {
                let _ = self.out.send(FromEdge::SourceEnded);
            }
            ToEdge::Job(bytes) => self.adopt(&bytes, true),
            ToEdge::Notice(notice) => self.notice(notice),
            ToEdge::Press(press) => self.press(press),
            ToEdge::Command(command) => {
                if self.protocol != PROTOCOL_EDGE {
                    self.give(command, Instant::now(), true);
                }
            }
            ToEdge::Unreachable => self.knows(),
            ToEdge::Protocol(p) => {
                if p < self.protocol {
                    tracing::error!(
                        "the server speaks protocol {p} only: the rate comes from it, over the link"
                    );
                    self.protocol = p;
                    self.held = None;
                }
                if self.protocol != PROTOCOL_EDGE {
                    self.knows();
                }
            }
        }
    }

    /// Once in a while: the sink hears the command again once a second.
    pub fn tick(&mut self) {
        let now = Instant::now();
        if let Some((command, at)) = &self.last_command
            && now.duration_since(*at) >= COMMAND_EVERY
        {
            let command = command.clone();
            self.give(command, now, true);
        }
    }

    fn reading(&mut self, read: Read) {
        let seq = self.next_seq;
        let message = match read.reading {
            Reading::Reset => {
                self.boot = new_boot_name();
                self.next_seq = 1;
                self.last_t_ms = 0;
                return;
            }
            Reading::Sample { t_ms, counts } => {
                self.last_t_ms = self.last_t_ms.max(t_ms);
                BridgeMessage::Sample(SampleFrame {
                    seq,
                    t_ms,
                    counts,
                    controller: None,
                })
            }
            Reading::Key { t_ms, key } => BridgeMessage::Key(KeyFrame {
                seq,
                t_ms,
                key,
                controller: None,
                press: None,
            }),
        };
        let sample = matches!(message, BridgeMessage::Sample(_));
        self.message(message, Some(read.at).filter(|_| sample));
    }

    /// A key the cab page pressed: entered as the next message, at the moment it was
    /// pressed (no later than the newest reading), once however often it is asked for.
    fn press(&mut self, press: PressRequest) {
        if self.presses.contains(&press.press) {
            return;
        }
        self.note_press(press.press.clone());
        let message = BridgeMessage::Key(KeyFrame {
            seq: self.next_seq,
            t_ms: press.t_ms.min(self.last_t_ms),
            key: press.key,
            controller: None,
            press: Some(press.press),
        });
        self.message(message, None);
    }

    fn note_press(&mut self, id: String) {
        if self.press_order.len() == PRESSES_KEPT
            && let Some(old) = self.press_order.pop_front()
        {
            self.presses.remove(&old);
        }
        self.presses.insert(id.clone());
        self.press_order.push_back(id);
    }

    /// Feeds a message to the job, commands the sink, and hands the message on with
    /// what the controller was given.
    fn message(&mut self, mut message: BridgeMessage, read_at: Option<Instant>) {
        let seq = self.next_seq;
        self.next_seq += 1;
        let report = if self.protocol == PROTOCOL_EDGE {
            if let Some(held) = &mut self.held {
                let job = &mut held.job;
                held.reader.read(&self.boot, &message, |input| {
                    job.feed(input);
                });
            }
            self.command_now(seq, false);
            if let (Some(at), Some(log)) = (read_at, &mut self.latency) {
                let _ = writeln!(log, "{}", at.elapsed().as_micros());
            }
            Some(self.report())
        } else {
            None
        };
        match &mut message {
            BridgeMessage::Sample(s) => s.controller = report,
            BridgeMessage::Key(k) => k.controller = report,
            BridgeMessage::Hello(_) => {}
        }
        let pending = Pending {
            boot: self.boot.clone(),
            seq,
            frame: message.to_json(),
        };
        self.remember(pending.clone());
        let _ = self.out.send(FromEdge::Message(pending));
    }

    /// The job's command now (a stop without a job) to the sink, when it changed or
    /// `always`.
    fn command_now(&mut self, seq: u64, always: bool) {
        let command = match &self.held {
            Some(held) => held.job.command(held.job_id, seq),
            None => stop_command(0, seq, "kg/ha", self.sections),
        };
        self.give(command, Instant::now(), always);
    }

    /// Gives the sink a command if it differs from the last (its seq aside) or `always`.
    fn give(&mut self, command: Command, now: Instant, always: bool) {
        let changed = self.last_command.as_ref().is_none_or(|(last, _)| {
            Command {
                seq: command.seq,
                ..last.clone()
            } != command
        });
        if changed || always {
            self.sink.command(&command);
            self.last_command = Some((command, now));
        }
    }

    /// What the controller was given as a result of the message just made: in full when
    /// it changed (or the job did), else `unchanged`.
    fn report(&mut self) -> Report {
        let (job, commanded, reason) = match &self.held {
            Some(held) => (
                Some((held.job_id, held.revision.clone())),
                held.job.controller().clone(),
                None,
            ),
            None => (
                None,
                Commanded::stopped(self.sections),
                Some(self.why_not.clone()),
            ),
        };
        if self
            .last_report
            .as_ref()
            .is_some_and(|(j, c)| *j == job && *c == commanded)
        {
            return Report::Unchanged;
        }
        self.last_report = Some((job.clone(), commanded.clone()));
        let (job_id, revision) = match job {
            Some((id, revision)) => (Some(id), Some(revision)),
            None => (None, None),
        };
        Report::Gave(Box::new(Gave {
            job_id,
            revision,
            commanded,
            reason,
        }))
    }

    /// Keeps one of its own messages for a job frame that ends before it.
    fn remember(&mut self, pending: Pending) {
        if let Ok(BridgeMessage::Key(KeyFrame {
            press: Some(id), ..
        })) = parse_bridge_frame(&pending.frame)
            && !self.presses.contains(&id)
        {
            self.note_press(id);
        }
        let cap = if self.held.is_some() {
            RECENT_WITH_JOB
        } else {
            RECENT_WITHOUT_JOB
        };
        while self.recent.len() >= cap {
            self.recent.pop_front();
        }
        self.recent.push_back(pending);
    }

    /// Takes up a job: fed what its frame carries, then this bridge's messages after the
    /// frame's last. On a job it cannot take, stops applying and says why. A new job
    /// (`fresh`) is kept on disk.
    fn adopt(&mut self, bytes: &[u8], fresh: bool) {
        let taken = Taken::of(bytes);
        self.adopt_taken(taken, bytes, fresh);
    }

    /// Takes up a job already read ([`Taken::of`]): feeds it the messages after its
    /// frame's, keeps it on disk when `fresh`, and commands the sink from it.
    fn adopt_taken(&mut self, taken: Result<Taken, JobFrameError>, bytes: &[u8], fresh: bool) {
        let (frame, mut job, mut reader) = match taken {
            Ok(Taken { frame, job, reader }) => (frame, job, reader),
            Err(e) => {
                self.stop(format!("{e}"));
                return;
            }
        };
        let recent: Vec<Pending> = self.recent.iter().cloned().collect();
        let from = after_position(&recent, frame.after.as_ref());
        if let Some(after) = &frame.after
            && from == 0
            && recent
                .first()
                .is_some_and(|p| p.boot == after.boot && p.seq > after.seq + 1)
        {
            tracing::warn!(
                "the job ends at message {} of boot {}, before the oldest this bridge kept: the messages between are missing from its copy",
                after.seq,
                after.boot
            );
        }
        for p in &recent[from..] {
            if let Ok(message) = parse_bridge_frame(&p.frame) {
                reader.read(&p.boot, &message, |input| {
                    job.feed(input);
                });
            }
        }
        self.recent.drain(..from);
        if fresh && let Err(e) = self.store_job(bytes) {
            tracing::error!("keeping the job on disk: {e:#}; it runs, but not across a restart");
        }
        let _ = self.out.send(FromEdge::Retain(Some(frame.after.clone())));
        let sections = job.config().implement.sections().len();
        tracing::info!(
            job = frame.job_id,
            revision = frame.revision,
            name = frame.name,
            "running the job on the implement"
        );
        *self.claim.lock().unwrap_or_else(|e| e.into_inner()) = Some(HeldJob {
            id: frame.job_id,
            revision: frame.revision.clone(),
        });
        self.held = Some(Held {
            job_id: frame.job_id,
            revision: frame.revision,
            job,
            reader,
            sections,
        });
        self.sections = sections;
        self.last_report = None;
        let seq = self.next_seq.saturating_sub(1);
        self.command_now(seq, true);
        self.knows();
    }

    fn notice(&mut self, notice: JobNotice) {
        self.knows();
        match notice.job_id {
            None => {
                let why = notice
                    .reason
                    .unwrap_or_else(|| "the server has no job for this device".into());
                if self.held.is_some() || self.why_not != why {
                    self.stop(why);
                }
            }
            Some(id) => {
                if self.held.as_ref().is_none_or(|h| h.job_id != id) {
                    tracing::warn!(
                        job = id,
                        "the server names a job this bridge does not hold; waiting for it"
                    );
                }
            }
        }
    }

    /// No job: stop applying, say why, forget the job on disk.
    fn stop(&mut self, why: String) {
        tracing::warn!("not applying: {why}");
        if let Some(held) = self.held.take() {
            self.sections = held.sections;
        }
        self.why_not = why;
        *self.claim.lock().unwrap_or_else(|e| e.into_inner()) = None;
        if let Some(path) = self.job_path()
            && let Err(e) = std::fs::remove_file(&path)
            && e.kind() != std::io::ErrorKind::NotFound
        {
            tracing::warn!("removing {}: {e}", path.display());
        }
        let _ = self.out.send(FromEdge::Retain(None));
        self.last_report = None;
        let seq = self.next_seq.saturating_sub(1);
        self.command_now(seq, true);
        self.knows();
    }

    fn job_path(&self) -> Option<PathBuf> {
        self.dir.as_ref().map(|d| d.join("job").join("job.bin"))
    }

    fn stored_job(&self) -> anyhow::Result<Option<Vec<u8>>> {
        let Some(path) = self.job_path() else {
            return Ok(None);
        };
        match std::fs::read(&path) {
            Ok(bytes) => Ok(Some(bytes)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(anyhow::anyhow!("reading {}: {e}", path.display())),
        }
    }

    fn store_job(&self, bytes: &[u8]) -> anyhow::Result<()> {
        let Some(path) = self.job_path() else {
            return Ok(());
        };
        write_atomically(&path, bytes)
    }

    /// Writes out what the latency log holds.
    pub fn flush(&mut self) {
        if let Some(log) = &mut self.latency {
            let _ = log.flush();
        }
    }
}

/// Writes `bytes` to `path` whole or not at all: a temporary file, synced, renamed.
fn write_atomically(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let dir = path
        .parent()
        .ok_or_else(|| anyhow::anyhow!("{} has no folder", path.display()))?;
    std::fs::create_dir_all(dir)?;
    let tmp = path.with_extension("tmp");
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    Ok(())
}

/// A job frame read and its job built: the costly part of taking up a job (a
/// 1,000 x 1,000-cell prescription takes a while to read), done before the edge is
/// locked, so readings go on being commanded meanwhile.
struct Taken {
    frame: JobFrame,
    job: Job,
    reader: OwnReader,
}

impl Taken {
    fn of(bytes: &[u8]) -> Result<Taken, JobFrameError> {
        let frame = JobFrame::decode(bytes)?;
        let (job, reader) = frame.job()?;
        Ok(Taken { frame, job, reader })
    }
}

/// The edge, shared by the thread that reads the counter and the edge's own thread.
type Slot = Arc<Mutex<Option<Edge>>>;

fn lock(slot: &Slot) -> std::sync::MutexGuard<'_, Option<Edge>> {
    slot.lock().unwrap_or_else(|e| e.into_inner())
}

/// The way into the edge, for the source and the link. A reading is fed to the job and
/// commanded on the caller's own thread, the one that read it: handing it to another
/// thread would leave it waiting for that thread to be woken, which on an idle machine
/// (a virtual one above all) can take a millisecond or more. Everything else (a job, a
/// notice, a press, the server's command) goes to the edge's thread ([`run`]), which
/// reads a job before it locks the edge. Until the edge has started, readings wait in
/// the same queue, in order.
#[derive(Clone)]
pub struct Inlet {
    slot: Slot,
    queue: std::sync::mpsc::Sender<ToEdge>,
}

/// The edge's side of an [`Inlet`], for [`run`].
pub struct Outlet {
    slot: Slot,
    events: std::sync::mpsc::Receiver<ToEdge>,
}

/// A way into an edge that is yet to start, and the side [`run`] takes.
pub fn inlet() -> (Inlet, Outlet) {
    let slot = Slot::default();
    let (queue, events) = std::sync::mpsc::channel();
    (
        Inlet {
            slot: slot.clone(),
            queue,
        },
        Outlet { slot, events },
    )
}

impl Inlet {
    /// Tells the edge `event`; false once the edge has stopped.
    pub fn send(&self, event: ToEdge) -> bool {
        if matches!(event, ToEdge::Reading(_)) {
            let mut edge = lock(&self.slot);
            if let Some(edge) = edge.as_mut() {
                edge.handle(event);
                return true;
            }
            // Not started yet (or stopped): queued, behind what came before it.
            return self.queue.send(event).is_ok();
        }
        self.queue.send(event).is_ok()
    }
}

/// Runs the edge on this thread until every [`Inlet`] is gone: first what was queued
/// before it started, then each event as it comes, and a tick every 100 ms.
pub fn run(edge: Edge, outlet: Outlet) {
    use std::sync::mpsc::RecvTimeoutError;
    let Outlet { slot, events } = outlet;
    {
        let mut held = lock(&slot);
        let mut edge = edge;
        while let Ok(event) = events.try_recv() {
            edge.handle(event);
        }
        *held = Some(edge);
    }
    loop {
        match events.recv_timeout(Duration::from_millis(100)) {
            Ok(ToEdge::Job(bytes)) => {
                let taken = Taken::of(&bytes);
                if let Some(edge) = lock(&slot).as_mut() {
                    edge.adopt_taken(taken, &bytes, true);
                }
            }
            Ok(event) => {
                if let Some(edge) = lock(&slot).as_mut() {
                    edge.handle(event);
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if let Some(edge) = lock(&slot).as_mut() {
            edge.tick();
        }
    }
    if let Some(mut edge) = lock(&slot).take() {
        edge.flush();
    }
}
