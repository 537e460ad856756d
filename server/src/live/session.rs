//! One bridge's connection as a state machine: frames, commits and ticks in, actions out.
//!
//! Everything the server decides about a bridge's stream is here, with time passed in and
//! no socket, task or database, in the style of `quinn-proto`: the hello and the boot it
//! opens, the seq bookkeeping (duplicates, gaps, the window a seq may jump), which sensor
//! counts are stored, the per-boot clock that tells a backlog from the present, the read
//! pace, the bad-frame flood window, pings, the idle timeout and every close. The
//! connection task (`connection.rs`) feeds it what arrives, carries out its [`Action`]s in
//! order, and owns only the socket, the select loop and the writer.
//!
//! Decisions beyond the protocol's words, each held by a test below:
//!
//! - A seq at or below the highest this boot has seen is a resend: not stored again, and
//!   acked again at once when its ack has already gone.
//! - A seq more than [`SEQ_WINDOW`] past the highest seen, or of 2^63 or more, is
//!   answered `bad_field` and stored as rejected *without* its seq: an ack is cumulative,
//!   so acking it would tell an honest bridge to forget messages it never sent.
//! - A sample's counts for a sensor its boot did not name in hello, or (while a job or
//!   run is attached) that the implement does not have, are refused: `unknown_sensor`,
//!   once per name and connection, and never stored. The rest of the sample is.
//! - Gaps in the seq are reported as device warnings at most once a second, summed up,
//!   so a flood of gaps writes a row a second, not a row a frame.
//! - The read pace is a token bucket of [`READ_RATE`] frames a second with a second of
//!   burst; a bridge that keeps it (nearly) empty for [`TOO_FAST_FOR`] is closed.

use crate::db::log::{Counts, Kind, NewEntry, SLOTS};
use std::collections::{HashSet, VecDeque};
use std::sync::Arc;
use std::time::{Duration, Instant};
use wheelgrid_core::job::WarningCode;
use wheelgrid_core::wire::{
    BridgeMessage, Close, ErrorCode, FrameError, HeldJob, KeyFrame, MAX_FRAME_BYTES, MAX_SEQ,
    PROTOCOL_EDGE, PROTOCOL_VERSION, Report, SampleFrame, ServerMessage, parse_bridge_frame,
};

/// The server pings this often.
pub(crate) const PING_EVERY: Duration = Duration::from_secs(15);
/// A connection with no frame (pongs included) for this long is closed.
pub(crate) const IDLE_AFTER: Duration = Duration::from_secs(60);
/// A connection whose bridge has not said `hello` this long after connecting (or after
/// its hello was refused) is closed: it would otherwise hold a socket for ever, pinged
/// and ponging, without ever being a bridge.
pub(crate) const HELLO_WITHIN: Duration = Duration::from_secs(10);
/// More bad frames than this within [`FLOOD_WINDOW`] closes the connection.
pub(crate) const FLOOD_LIMIT: usize = 100;
/// The window of [`FLOOD_LIMIT`].
pub(crate) const FLOOD_WINDOW: Duration = Duration::from_secs(10);
/// A message later than this behind the bridge's clock (as best seen) is from a backlog.
pub(crate) const STALE_AFTER_MS: i64 = 500;
/// How far past the highest seq seen a message's seq may jump.
pub(crate) const SEQ_WINDOW: u64 = 100_000;
/// Frames a second the server reads from one device.
pub(crate) const READ_RATE: f64 = 1_000.0;
/// A device that keeps the read pace's bucket empty this long is closed.
pub(crate) const TOO_FAST_FOR: Duration = Duration::from_secs(10);
/// Seq gaps are reported at most this often.
pub(crate) const GAP_REPORT_EVERY: Duration = Duration::from_secs(1);
/// Unknown sensor names are each reported once; after this many, no more are.
const MAX_REPORTED_NAMES: usize = 64;

/// What the connection task must do, in order.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Action {
    /// Send a protocol message.
    Send(ServerMessage),
    /// Send a WebSocket ping.
    Ping,
    /// Ask the log writer to open this boot, and answer with [`Session::boot_opened`].
    /// Read no frame until then.
    OpenBoot {
        /// The bridge's name for it.
        name: String,
        /// The sensors hello named.
        sensors: Vec<String>,
        /// The protocol the bridge speaks.
        protocol: u32,
        /// Version 2: the job the bridge holds.
        job: Option<HeldJob>,
    },
    /// Queue a message to the log writer, in this order.
    Store {
        /// The message.
        entry: NewEntry,
        /// Whether it arrived in time to command the rate controller.
        fresh: bool,
    },
    /// Record a warning about the device through the log writer.
    Warn {
        /// `seq_gap`.
        code: WarningCode,
        /// What happened.
        message: String,
    },
    /// Close the connection, after sending what came before.
    Close(Close),
}

/// A boot the log writer opened.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BootOpened {
    /// Its small integer.
    pub boot_id: i64,
    /// Slot `i` of a stored sample holds the count of `sensors[i]`.
    pub sensors: Arc<[String]>,
    /// The highest seq it has stored.
    pub last_seq: u64,
    /// The best clock offset seen for the boot by earlier connections, so that a backlog
    /// sent right after a reconnect does not look fresh for coming first.
    pub min_offset_ms: Option<i64>,
}

/// Why the log writer did not open a boot.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BootRefused {
    /// The device's token is revoked.
    Revoked,
    /// The disk is below its free-space floor.
    StorageFull,
    /// The hello cannot be taken as it is (the boot would name too many sensors).
    Bad(String),
    /// The database failed.
    Failed,
}

/// What a closing session leaves for the boot's next connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BootLeft {
    /// The boot.
    pub boot_id: i64,
    /// The highest seq this connection queued or saw stored.
    pub highest_seq: u64,
    /// Its clock offset.
    pub min_offset_ms: Option<i64>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
enum Stage {
    AwaitingHello,
    Opening,
    Open,
    Closed,
}

#[derive(Debug)]
struct OpenBoot {
    id: i64,
    sensors: Arc<[String]>,
    /// The highest seq stored or queued.
    highest: u64,
    /// The highest seq acked to the bridge.
    acked: u64,
    min_offset_ms: Option<i64>,
}

/// What a message's seq makes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Admit {
    New,
    Resend,
    /// Too far past the highest seen (which it carries).
    Jump(u64),
}

/// Gaps not yet reported.
#[derive(Debug, Default)]
struct Gaps {
    count: u64,
    missing: u64,
    last: Option<(u64, u64)>,
}

/// The read pace: a token bucket.
#[derive(Debug)]
struct Pace {
    tokens: f64,
    at: Instant,
    empty_since: Option<Instant>,
}

/// One bridge connection's state. See the module documentation.
#[derive(Debug)]
pub(crate) struct Session {
    device_id: i64,
    /// The protocol the bridge's hello asked for.
    protocol: u32,
    /// What the clock offsets are measured from.
    epoch: Instant,
    stage: Stage,
    boot: Option<OpenBoot>,
    /// The attached implement's sensors, when a job or run is attached.
    implement: Option<Arc<[String]>>,
    bad_frames: VecDeque<Instant>,
    reported_names: HashSet<String>,
    last_frame: Instant,
    /// While no hello is welcomed: by when one must come.
    hello_by: Instant,
    next_ping: Instant,
    pace: Pace,
    gaps: Gaps,
    next_gap_report: Instant,
    actions: VecDeque<Action>,
}

impl Session {
    /// A session for a device's new connection, `now`.
    pub(crate) fn new(device_id: i64, epoch: Instant, now: Instant) -> Session {
        Session {
            device_id,
            protocol: PROTOCOL_VERSION,
            epoch,
            stage: Stage::AwaitingHello,
            boot: None,
            implement: None,
            bad_frames: VecDeque::new(),
            reported_names: HashSet::new(),
            last_frame: now,
            hello_by: now + HELLO_WITHIN,
            next_ping: now + PING_EVERY,
            pace: Pace {
                tokens: READ_RATE,
                at: now,
                empty_since: None,
            },
            gaps: Gaps::default(),
            next_gap_report: now,
            actions: VecDeque::new(),
        }
    }

    /// The next thing to do, in order.
    pub(crate) fn poll_action(&mut self) -> Option<Action> {
        self.actions.pop_front()
    }

    /// Whether a frame may be read now: not while a boot is being opened, and not faster
    /// than the read pace. `Err` names when to look again.
    pub(crate) fn may_read(&self, now: Instant) -> Result<(), Option<Instant>> {
        match self.stage {
            Stage::Opening | Stage::Closed => Err(None),
            _ => {
                let tokens = self.tokens_at(now);
                if tokens >= 1.0 {
                    Ok(())
                } else {
                    Err(Some(
                        now + Duration::from_secs_f64((1.0 - tokens) / READ_RATE),
                    ))
                }
            }
        }
    }

    /// When [`Session::tick`] next has something to do.
    pub(crate) fn next_tick(&self) -> Instant {
        let mut at = (self.last_frame + IDLE_AFTER).min(self.next_ping);
        if self.stage == Stage::AwaitingHello {
            at = at.min(self.hello_by);
        }
        if self.gaps.count > 0 {
            at = at.min(self.next_gap_report);
        }
        at
    }

    /// Whether the session has ended.
    #[cfg(test)]
    pub(crate) fn is_closed(&self) -> bool {
        self.stage == Stage::Closed
    }

    /// The attached implement's sensors, or `None` when nothing is attached.
    pub(crate) fn set_implement(&mut self, sensors: Option<Arc<[String]>>) {
        self.implement = sensors;
    }

    /// What the boot's next connection should start from.
    pub(crate) fn left(&self) -> Option<BootLeft> {
        self.boot.as_ref().map(|b| BootLeft {
            boot_id: b.id,
            highest_seq: b.highest,
            min_offset_ms: b.min_offset_ms,
        })
    }

    fn close(&mut self, why: Close) {
        if self.stage != Stage::Closed {
            self.stage = Stage::Closed;
            self.actions.push_back(Action::Close(why));
        }
    }

    /// Closes the connection from outside: replaced, revoked, shutting down, the log
    /// writer failed.
    pub(crate) fn close_with(&mut self, why: Close) {
        if why == Close::StorageFull {
            self.error(None, ErrorCode::StorageFull, "the server's disk is below its free-space floor; nothing more is stored until space is freed");
        }
        self.close(why);
    }

    fn send(&mut self, message: ServerMessage) {
        self.actions.push_back(Action::Send(message));
    }

    fn error(&mut self, seq: Option<u64>, code: ErrorCode, message: impl Into<String>) {
        self.send(ServerMessage::Error(FrameError::new(seq, code, message)));
    }

    fn tokens_at(&self, now: Instant) -> f64 {
        let elapsed = now.saturating_duration_since(self.pace.at).as_secs_f64();
        (self.pace.tokens + elapsed * READ_RATE).min(READ_RATE)
    }

    /// Any frame arrived: it counts for the idle timeout and against the read pace. A
    /// bridge is at the pace's limit while the bucket holds less than a tenth of a
    /// second's worth (timers wake a little late, so the bucket is rarely quite empty).
    fn arrived(&mut self, now: Instant) {
        self.last_frame = now;
        let tokens = self.tokens_at(now);
        self.pace.tokens = tokens - 1.0;
        self.pace.at = now;
        if tokens < READ_RATE / 10.0 {
            let since = *self.pace.empty_since.get_or_insert(now);
            if now.duration_since(since) >= TOO_FAST_FOR {
                self.close(Close::TooFast);
            }
        } else {
            self.pace.empty_since = None;
        }
    }

    /// Counts a bad frame; closes the connection on a flood.
    fn bad_frame(&mut self, now: Instant) {
        self.bad_frames.push_back(now);
        while self
            .bad_frames
            .front()
            .is_some_and(|t| now.duration_since(*t) > FLOOD_WINDOW)
        {
            self.bad_frames.pop_front();
        }
        if self.bad_frames.len() > FLOOD_LIMIT {
            self.close(Close::BadFrames);
        }
    }

    /// A ping or pong arrived.
    pub(crate) fn on_control(&mut self, now: Instant) {
        self.arrived(now);
    }

    /// A binary frame arrived.
    pub(crate) fn on_binary(&mut self, now: Instant) {
        self.arrived(now);
        self.error(None, ErrorCode::BadJson, "frames are JSON text, not binary");
        self.bad_frame(now);
    }

    /// A text frame arrived.
    pub(crate) fn on_text(&mut self, now: Instant, text: &str) {
        if self.stage == Stage::Closed {
            return;
        }
        self.arrived(now);
        if text.len() > MAX_FRAME_BYTES {
            self.close(Close::FrameTooLarge);
            return;
        }
        let parsed = parse_bridge_frame(text);
        match (&self.stage, parsed) {
            (Stage::Closed, _) => {}
            (Stage::AwaitingHello, Ok(BridgeMessage::Hello(hello))) => {
                if !(PROTOCOL_VERSION..=PROTOCOL_EDGE).contains(&hello.protocol) {
                    self.error(
                        None,
                        ErrorCode::UnsupportedProtocol,
                        format!(
                            "this server speaks protocols {PROTOCOL_VERSION} and {PROTOCOL_EDGE}, not {}",
                            hello.protocol
                        ),
                    );
                    self.bad_frame(now);
                    return;
                }
                self.protocol = hello.protocol;
                self.stage = Stage::Opening;
                self.actions.push_back(Action::OpenBoot {
                    name: hello.boot,
                    sensors: hello.sensors,
                    protocol: hello.protocol,
                    job: hello.job.filter(|_| hello.protocol == PROTOCOL_EDGE),
                });
            }
            (Stage::AwaitingHello, Ok(other)) => {
                self.error(
                    other.seq(),
                    ErrorCode::NotHello,
                    "the first frame must be hello",
                );
                self.bad_frame(now);
            }
            (Stage::Opening, _) => {
                // The connection task reads nothing while a boot is opened; a frame here
                // is a bug there, answered rather than lost.
                self.error(None, ErrorCode::NotHello, "wait for welcome");
                self.bad_frame(now);
            }
            (Stage::Open, Ok(BridgeMessage::Hello(_))) => {
                self.error(
                    None,
                    ErrorCode::BadField,
                    "hello may only be the first frame of a connection",
                );
                self.bad_frame(now);
            }
            (Stage::Open, Ok(BridgeMessage::Sample(sample))) => self.sample(now, sample),
            (Stage::Open, Ok(BridgeMessage::Key(key))) => self.key(now, key),
            (_, Err(error)) => self.rejected(now, error),
        }
    }

    /// What a message with `seq` is: new (the gap before it noted), a resend (acked
    /// again when its ack has gone), or a jump too far to take.
    fn admit(&mut self, seq: u64) -> Admit {
        let Some(boot) = &mut self.boot else {
            return Admit::Resend;
        };
        let highest = boot.highest;
        if seq <= highest {
            let acked = boot.acked;
            if seq <= acked {
                self.send(ServerMessage::Ack { seq: acked });
            }
            return Admit::Resend;
        }
        if seq > MAX_SEQ || seq - highest > SEQ_WINDOW {
            return Admit::Jump(highest);
        }
        boot.highest = seq;
        if seq > highest + 1 {
            self.gaps.count += 1;
            self.gaps.missing += seq - highest - 1;
            self.gaps.last = Some((highest + 1, seq - 1));
        }
        Admit::New
    }

    /// A sample or key whose seq jumped too far: answered, kept as rejected without its
    /// seq, and not acked.
    fn jumped(&mut self, now: Instant, seq: u64, t_ms: u64, highest: u64) {
        let error = FrameError::new(
            Some(seq),
            ErrorCode::BadField,
            format!(
                "seq: jumps from {highest} to {seq}; a seq may move at most {SEQ_WINDOW} past the highest seen, and stays below 2^63"
            ),
        );
        self.store_rejected(None, t_ms, &error);
        self.send(ServerMessage::Error(error));
        self.bad_frame(now);
    }

    /// Whether a message that arrived `now`, stamped `t_ms` by the bridge, is the present
    /// rather than a backlog: the smallest `arrival - t_ms` of a boot is the best estimate
    /// of the offset between the clocks; a message much later than that waited.
    fn fresh(&mut self, now: Instant, t_ms: u64) -> bool {
        let arrival = now.saturating_duration_since(self.epoch).as_millis() as i64;
        let offset = arrival - t_ms.min(i64::MAX as u64) as i64;
        let Some(boot) = &mut self.boot else {
            return false;
        };
        let min = boot.min_offset_ms.map_or(offset, |m| m.min(offset));
        boot.min_offset_ms = Some(min);
        offset - min <= STALE_AFTER_MS
    }

    fn entry(&self, seq: Option<u64>, t_ms: u64, kind: Kind) -> NewEntry {
        NewEntry {
            device_id: self.device_id,
            boot_id: self.boot.as_ref().map(|b| b.id),
            seq,
            t_ms,
            kind,
            key: None,
            counts: [None; SLOTS],
            note: None,
            controller: None,
        }
    }

    /// What the controller got as a result of a message, as stored: for protocol 1,
    /// nothing new when it came from a backlog (the server's command then reached no
    /// controller); for protocol 2, what the bridge reports.
    fn controller(&self, fresh: bool, report: Option<&Report>) -> Option<String> {
        if self.protocol != PROTOCOL_EDGE {
            return (!fresh).then(|| "held".to_string());
        }
        match report? {
            Report::Unchanged => Some("unchanged".to_string()),
            Report::Gave(gave) => serde_json::to_string(gave).ok(),
        }
    }

    /// The best offset seen between the server's clock (ms since the hub's epoch) and the
    /// bridge's, of the open boot: `server - bridge`.
    pub(crate) fn clock_offset_ms(&self) -> Option<i64> {
        self.boot.as_ref().and_then(|b| b.min_offset_ms)
    }

    fn store_rejected(&mut self, seq: Option<u64>, t_ms: u64, error: &FrameError) {
        let mut entry = self.entry(seq, t_ms, Kind::Rejected);
        entry.note = Some(serde_json::to_string(error).unwrap_or_default());
        self.actions.push_back(Action::Store {
            entry,
            fresh: false,
        });
    }

    fn sample(&mut self, now: Instant, sample: SampleFrame) {
        match self.admit(sample.seq) {
            Admit::New => {}
            Admit::Resend => return,
            Admit::Jump(highest) => return self.jumped(now, sample.seq, sample.t_ms, highest),
        }
        let Some(boot) = &self.boot else { return };
        let slots = boot.sensors.clone();
        let mut counts: Counts = [None; SLOTS];
        let mut unknown = Vec::new();
        for (name, count) in &sample.counts {
            let slot = slots.iter().position(|s| s == name);
            let fits = self
                .implement
                .as_ref()
                .is_none_or(|sensors| sensors.iter().any(|s| s == name));
            match slot {
                Some(i) if fits => counts[i] = Some(*count),
                _ => unknown.push((name, slot.is_none())),
            }
        }
        for (name, not_in_hello) in unknown {
            if self.reported_names.len() < MAX_REPORTED_NAMES
                && self.reported_names.insert(name.clone())
            {
                let shown: String = name.chars().take(40).collect();
                let why = if not_in_hello {
                    format!("hello named {}", list(&slots))
                } else {
                    format!(
                        "the implement has {}",
                        list(self.implement.as_deref().unwrap_or(&[]))
                    )
                };
                self.error(
                    Some(sample.seq),
                    ErrorCode::UnknownSensor,
                    format!(
                        "'{shown}' is not a sensor of this device ({why}); its counts are refused"
                    ),
                );
            }
        }
        let fresh = self.fresh(now, sample.t_ms);
        let mut entry = self.entry(Some(sample.seq), sample.t_ms, Kind::Sample);
        entry.counts = counts;
        entry.controller = self.controller(fresh, sample.controller.as_ref());
        self.actions.push_back(Action::Store { entry, fresh });
    }

    fn key(&mut self, now: Instant, key: KeyFrame) {
        match self.admit(key.seq) {
            Admit::New => {}
            Admit::Resend => return,
            Admit::Jump(highest) => return self.jumped(now, key.seq, key.t_ms, highest),
        }
        // A key pressed on the cab page carries the moment it was pressed, behind the
        // samples after it: it says nothing of the link's delay.
        let fresh = match key.press {
            Some(_) => true,
            None => self.fresh(now, key.t_ms),
        };
        let mut entry = self.entry(Some(key.seq), key.t_ms, Kind::Key);
        entry.key = Some(key.key);
        entry.controller = self.controller(fresh, key.controller.as_ref());
        entry.note = key.press;
        self.actions.push_back(Action::Store { entry, fresh });
    }

    /// A frame that failed a check. With a readable seq, after hello, it is stored as
    /// rejected so that its ack stays true: it is never to be sent again.
    fn rejected(&mut self, now: Instant, error: FrameError) {
        if self.stage == Stage::Open
            && let Some(seq) = error.seq.filter(|s| *s > 0)
        {
            match self.admit(seq) {
                Admit::New => self.store_rejected(Some(seq), 0, &error),
                Admit::Resend => {}
                Admit::Jump(_) => self.store_rejected(None, 0, &error),
            }
        }
        self.send(ServerMessage::Error(error));
        self.bad_frame(now);
    }

    /// The log writer's answer to [`Action::OpenBoot`].
    pub(crate) fn boot_opened(&mut self, result: Result<BootOpened, BootRefused>) {
        if self.stage != Stage::Opening {
            return;
        }
        match result {
            Ok(opened) => {
                self.stage = Stage::Open;
                self.send(ServerMessage::Welcome {
                    protocol: self.protocol,
                    device_id: self.device_id,
                    last_seq: opened.last_seq,
                });
                self.boot = Some(OpenBoot {
                    id: opened.boot_id,
                    sensors: opened.sensors,
                    highest: opened.last_seq,
                    acked: opened.last_seq,
                    min_offset_ms: opened.min_offset_ms,
                });
            }
            Err(BootRefused::Revoked) => self.close(Close::Revoked),
            Err(BootRefused::StorageFull) => self.close_with(Close::StorageFull),
            Err(BootRefused::Failed) => self.close(Close::StoreFailed),
            Err(BootRefused::Bad(message)) => {
                self.stage = Stage::AwaitingHello;
                self.hello_by = Instant::now() + HELLO_WITHIN;
                self.error(None, ErrorCode::BadField, message);
            }
        }
    }

    /// The log writer stored everything of this connection up to `seq` (and processed
    /// it), and has these messages for the bridge.
    pub(crate) fn committed(&mut self, seq: u64, messages: Vec<ServerMessage>) {
        if self.stage == Stage::Closed {
            return;
        }
        if let Some(boot) = &mut self.boot
            && seq > boot.acked
        {
            boot.acked = seq;
            self.actions
                .push_back(Action::Send(ServerMessage::Ack { seq }));
        }
        for message in messages {
            self.send(message);
        }
    }

    /// The highest seq acked to the bridge.
    pub(crate) fn acked(&self) -> u64 {
        self.boot.as_ref().map_or(0, |b| b.acked)
    }

    /// A commit that came back while the connection closes: the ack to send, if any.
    pub(crate) fn drained(&mut self, seq: u64) -> Option<ServerMessage> {
        let boot = self.boot.as_mut()?;
        (seq > boot.acked).then(|| {
            boot.acked = seq;
            ServerMessage::Ack { seq }
        })
    }

    /// Time passed: pings, the idle timeout, and reporting gaps.
    pub(crate) fn tick(&mut self, now: Instant) {
        if self.stage == Stage::Closed {
            return;
        }
        if now.duration_since(self.last_frame) >= IDLE_AFTER {
            self.close(Close::GoingAway);
            return;
        }
        if self.stage == Stage::AwaitingHello && now >= self.hello_by {
            self.error(
                None,
                ErrorCode::NotHello,
                format!("no hello within {} s", HELLO_WITHIN.as_secs()),
            );
            self.close(Close::GoingAway);
            return;
        }
        if now >= self.next_ping {
            self.actions.push_back(Action::Ping);
            self.next_ping = now + PING_EVERY;
        }
        if self.gaps.count > 0 && now >= self.next_gap_report {
            let gaps = std::mem::take(&mut self.gaps);
            let message = match gaps.last {
                Some((from, to)) if gaps.count == 1 => {
                    format!("messages {from} to {to} never arrived")
                }
                Some((from, to)) => format!(
                    "{} gaps in the seq, {} messages in all never arrived; the latest {from} to {to}",
                    gaps.count, gaps.missing
                ),
                None => return,
            };
            self.actions.push_back(Action::Warn {
                code: WarningCode::SeqGap,
                message,
            });
            self.next_gap_report = now + GAP_REPORT_EVERY;
        }
    }
}

fn list(names: &[String]) -> String {
    if names.is_empty() {
        "no sensors".to_string()
    } else {
        names.join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wheelgrid_core::units::Key;

    const DEVICE: i64 = 3;

    /// A session on a virtual clock.
    struct Bench {
        session: Session,
        start: Instant,
        now: Instant,
    }

    impl Bench {
        fn new() -> Bench {
            let start = Instant::now();
            Bench {
                session: Session::new(DEVICE, start, start),
                start,
                now: start,
            }
        }

        /// A session past hello, its boot opened with `last_seq`.
        fn open(last_seq: u64) -> Bench {
            let mut b = Bench::new();
            b.text(
                r#"{"type":"hello","protocol":1,"boot":"b1","sensors":["encoder","proximity"]}"#,
            );
            assert!(matches!(b.actions()[..], [Action::OpenBoot { .. }]));
            b.session.boot_opened(Ok(BootOpened {
                boot_id: 11,
                sensors: vec!["encoder".to_string(), "proximity".to_string()].into(),
                last_seq,
                min_offset_ms: None,
            }));
            b.actions();
            b
        }

        fn at(&mut self, ms: u64) -> &mut Bench {
            self.now = self.start + Duration::from_millis(ms);
            self
        }

        fn text(&mut self, frame: &str) -> &mut Bench {
            self.session.on_text(self.now, frame);
            self
        }

        fn actions(&mut self) -> Vec<Action> {
            std::iter::from_fn(|| self.session.poll_action()).collect()
        }
    }

    fn sample(seq: u64, t_ms: u64, encoder: u32) -> String {
        format!(r#"{{"type":"sample","seq":{seq},"t_ms":{t_ms},"counts":{{"encoder":{encoder}}}}}"#)
    }

    fn stored(actions: &[Action]) -> Vec<(Option<u64>, Kind)> {
        actions
            .iter()
            .filter_map(|a| match a {
                Action::Store { entry, .. } => Some((entry.seq, entry.kind)),
                _ => None,
            })
            .collect()
    }

    fn errors(actions: &[Action]) -> Vec<(ErrorCode, Option<u64>)> {
        actions
            .iter()
            .filter_map(|a| match a {
                Action::Send(ServerMessage::Error(e)) => Some((e.code, e.seq)),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn hello_opens_the_boot_and_welcome_says_what_is_stored() {
        let mut b = Bench::new();
        b.text(&sample(1, 0, 0));
        assert_eq!(errors(&b.actions()), [(ErrorCode::NotHello, Some(1))]);
        b.text(r#"{"type":"hello","protocol":3,"boot":"b1"}"#);
        assert_eq!(
            errors(&b.actions()),
            [(ErrorCode::UnsupportedProtocol, None)]
        );
        b.text(r#"{"type":"hello","protocol":1,"boot":"b1","sensors":["encoder"]}"#);
        assert_eq!(
            b.actions(),
            [Action::OpenBoot {
                name: "b1".into(),
                sensors: vec!["encoder".into()],
                protocol: 1,
                job: None,
            }]
        );
        assert_eq!(
            b.session.may_read(b.now),
            Err(None),
            "nothing is read while opening"
        );
        b.session.boot_opened(Ok(BootOpened {
            boot_id: 4,
            sensors: vec!["encoder".to_string()].into(),
            last_seq: 41,
            min_offset_ms: None,
        }));
        assert_eq!(
            b.actions(),
            [Action::Send(ServerMessage::Welcome {
                protocol: 1,
                device_id: DEVICE,
                last_seq: 41
            })]
        );
        assert!(b.session.may_read(b.now).is_ok());
    }

    #[test]
    fn a_refused_boot_closes_or_asks_again() {
        let mut b = Bench::new();
        b.text(r#"{"type":"hello","protocol":1,"boot":"b1"}"#);
        b.actions();
        b.session.boot_opened(Err(BootRefused::Revoked));
        assert_eq!(b.actions(), [Action::Close(Close::Revoked)]);
        let mut b = Bench::new();
        b.text(r#"{"type":"hello","protocol":1,"boot":"b1"}"#);
        b.actions();
        b.session.boot_opened(Err(BootRefused::StorageFull));
        let actions = b.actions();
        assert_eq!(errors(&actions), [(ErrorCode::StorageFull, None)]);
        assert_eq!(actions.last(), Some(&Action::Close(Close::StorageFull)));
        let mut b = Bench::new();
        b.text(r#"{"type":"hello","protocol":1,"boot":"b1"}"#);
        b.actions();
        b.session
            .boot_opened(Err(BootRefused::Bad("too many sensors".into())));
        assert_eq!(errors(&b.actions()), [(ErrorCode::BadField, None)]);
        b.text(r#"{"type":"hello","protocol":1,"boot":"b2"}"#);
        assert!(
            matches!(b.actions()[..], [Action::OpenBoot { .. }]),
            "a new hello is taken"
        );
    }

    #[test]
    fn messages_are_stored_in_order_and_acked_as_they_commit() {
        let mut b = Bench::open(0);
        b.text(&sample(1, 0, 0))
            .text(r#"{"type":"key","seq":2,"t_ms":10,"key":"pass_start"}"#);
        let actions = b.actions();
        assert_eq!(
            stored(&actions),
            [(Some(1), Kind::Sample), (Some(2), Kind::Key)]
        );
        let Action::Store { entry, .. } = &actions[1] else {
            panic!("{actions:?}")
        };
        assert_eq!(
            (entry.key, entry.boot_id, entry.device_id),
            (Some(Key::PassStart), Some(11), DEVICE)
        );
        b.session.committed(2, Vec::new());
        assert_eq!(b.actions(), [Action::Send(ServerMessage::Ack { seq: 2 })]);
        b.session.committed(2, Vec::new());
        assert!(b.actions().is_empty(), "an ack is sent once");
    }

    #[test]
    fn a_resend_is_not_stored_again_and_is_acked_again() {
        let mut b = Bench::open(5);
        b.text(&sample(5, 500, 50));
        assert_eq!(b.actions(), [Action::Send(ServerMessage::Ack { seq: 5 })]);
        b.text(&sample(6, 600, 60)).text(&sample(6, 600, 60));
        assert_eq!(
            stored(&b.actions()),
            [(Some(6), Kind::Sample)],
            "queued once, its ack still to come"
        );
    }

    #[test]
    fn a_seq_jump_past_the_window_is_refused_unacked_and_freezes_nothing() {
        let mut b = Bench::open(10);
        b.text(&sample(1_000_000_000_000_000, 0, 0));
        let actions = b.actions();
        assert_eq!(
            errors(&actions),
            [(ErrorCode::BadField, Some(1_000_000_000_000_000))]
        );
        assert_eq!(
            stored(&actions),
            [(None, Kind::Rejected)],
            "kept, without the seq"
        );
        assert!(
            !actions
                .iter()
                .any(|a| matches!(a, Action::Send(ServerMessage::Ack { .. })))
        );
        b.text(&sample(11, 100, 1));
        assert_eq!(
            stored(&b.actions()),
            [(Some(11), Kind::Sample)],
            "the honest next seq still counts"
        );
        b.text(&sample(11 + SEQ_WINDOW, 100, 1));
        assert_eq!(
            stored(&b.actions()),
            [(Some(11 + SEQ_WINDOW), Kind::Sample)],
            "the window's edge is in"
        );
        b.text(&sample(u64::MAX, 0, 0));
        assert_eq!(stored(&b.actions()), [(None, Kind::Rejected)]);
    }

    #[test]
    fn gaps_are_reported_once_a_second_summed_up() {
        let mut b = Bench::open(0);
        b.text(&sample(1, 0, 0))
            .text(&sample(5, 100, 1))
            .text(&sample(9, 200, 2));
        b.actions();
        b.session.tick(b.now);
        assert_eq!(
            b.actions(),
            [Action::Warn {
                code: WarningCode::SeqGap,
                message: "2 gaps in the seq, 6 messages in all never arrived; the latest 6 to 8"
                    .into()
            }]
        );
        b.text(&sample(20, 300, 3));
        b.session.tick(b.now);
        assert!(
            !b.actions().iter().any(|a| matches!(a, Action::Warn { .. })),
            "not again within a second"
        );
        b.at(1_000);
        b.session.tick(b.now);
        assert_eq!(
            b.actions(),
            [Action::Warn {
                code: WarningCode::SeqGap,
                message: "messages 10 to 19 never arrived".into()
            }]
        );
    }

    #[test]
    fn unknown_sensors_are_refused_once_a_name_and_never_stored() {
        let mut b = Bench::open(0);
        b.text(r#"{"type":"sample","seq":1,"t_ms":0,"counts":{"encoder":7,"gps":2,"radar":3}}"#);
        let actions = b.actions();
        assert_eq!(
            errors(&actions),
            [
                (ErrorCode::UnknownSensor, Some(1)),
                (ErrorCode::UnknownSensor, Some(1))
            ]
        );
        let Some(Action::Store { entry, .. }) =
            actions.iter().find(|a| matches!(a, Action::Store { .. }))
        else {
            panic!("{actions:?}")
        };
        assert_eq!(
            entry.counts,
            [Some(7), None, None, None, None, None, None, None]
        );
        b.text(r#"{"type":"sample","seq":2,"t_ms":0,"counts":{"encoder":8,"gps":2}}"#);
        assert!(
            errors(&b.actions()).is_empty(),
            "each name once a connection"
        );
        // While attached, what the implement lacks is unknown too, even if hello named it.
        b.session
            .set_implement(Some(vec!["encoder".to_string()].into()));
        b.text(r#"{"type":"sample","seq":3,"t_ms":0,"counts":{"encoder":9,"proximity":1}}"#);
        let actions = b.actions();
        assert_eq!(errors(&actions), [(ErrorCode::UnknownSensor, Some(3))]);
        let Some(Action::Store { entry, .. }) =
            actions.iter().find(|a| matches!(a, Action::Store { .. }))
        else {
            panic!("{actions:?}")
        };
        assert_eq!(entry.counts[..2], [Some(9), None]);
    }

    #[test]
    fn rejected_frames_with_a_seq_are_stored_to_keep_their_ack_true() {
        let mut b = Bench::open(0);
        b.text(r#"{"type":"key","seq":1,"t_ms":1,"key":"reverse"}"#);
        let actions = b.actions();
        assert_eq!(stored(&actions), [(Some(1), Kind::Rejected)]);
        assert_eq!(errors(&actions), [(ErrorCode::BadField, Some(1))]);
        b.text("{not json");
        let actions = b.actions();
        assert!(stored(&actions).is_empty());
        assert_eq!(errors(&actions), [(ErrorCode::BadJson, None)]);
    }

    #[test]
    fn a_flood_of_bad_frames_closes_with_1008() {
        let mut b = Bench::open(0);
        for i in 0..=FLOOD_LIMIT {
            b.at(i as u64).text("{oops");
        }
        assert_eq!(b.actions().last(), Some(&Action::Close(Close::BadFrames)));
        assert!(b.session.is_closed());
        let mut b = Bench::open(0);
        for i in 0..=FLOOD_LIMIT {
            // Spread over more than the window, they are only bad frames.
            b.at(i as u64 * 200).text("{oops");
        }
        assert!(!b.session.is_closed());
    }

    #[test]
    fn the_read_pace_holds_a_device_to_1000_frames_a_second() {
        let mut b = Bench::open(0);
        // A burst of a second's worth (hello was the first frame) is read at once.
        for seq in 1..=999 {
            assert!(b.session.may_read(b.now).is_ok(), "frame {seq}");
            b.text(&sample(seq, seq * 100, 0));
        }
        let Err(Some(next)) = b.session.may_read(b.now) else {
            panic!("the bucket is empty");
        };
        assert!(next > b.now && next <= b.now + Duration::from_millis(2));
        // Kept empty for ten seconds: closed.
        let mut seq = 999;
        let mut t = 0;
        while !b.session.is_closed() && t < 11_000 {
            t += 1;
            b.at(t);
            while b.session.may_read(b.now).is_ok() {
                seq += 1;
                b.text(&sample(seq, seq * 100, 0));
            }
        }
        assert!(b.session.is_closed());
        assert!((10_000..=10_010).contains(&t), "closed after {t} ms");
        assert_eq!(b.actions().last(), Some(&Action::Close(Close::TooFast)));
        // A bridge resending at 900 a second is never closed.
        let mut b = Bench::open(0);
        for seq in 1..=20_000u64 {
            b.at(seq * 10 / 9);
            assert!(b.session.may_read(b.now).is_ok());
            b.text(&sample(seq, seq * 100, 0));
        }
        assert!(!b.session.is_closed());
    }

    #[test]
    fn a_backlog_is_stored_but_not_fresh_even_across_reconnects() {
        let mut b = Bench::open(0);
        b.at(10_000).text(&sample(1, 0, 0));
        b.at(13_000).text(&sample(2, 3_000, 1));
        // The link stalls three seconds; then what was sampled meanwhile arrives at once.
        b.at(16_100)
            .text(&sample(3, 3_100, 2))
            .text(&sample(4, 6_000, 3));
        let fresh: Vec<bool> = b
            .actions()
            .iter()
            .filter_map(|a| match a {
                Action::Store { fresh, .. } => Some(*fresh),
                _ => None,
            })
            .collect();
        assert_eq!(fresh, [true, true, false, true]);
        // The next connection of the boot starts from this one's clock.
        let left = b.session.left().expect("a boot");
        let mut next = Bench::new();
        next.at(20_000)
            .text(r#"{"type":"hello","protocol":1,"boot":"b1"}"#);
        next.actions();
        next.session.boot_opened(Ok(BootOpened {
            boot_id: left.boot_id,
            sensors: vec!["encoder".to_string()].into(),
            last_seq: left.highest_seq,
            min_offset_ms: left.min_offset_ms,
        }));
        next.actions();
        next.text(&sample(5, 6_100, 4));
        assert!(
            matches!(next.actions()[..], [Action::Store { fresh: false, .. }]),
            "a backlog first after reconnecting"
        );
    }

    #[test]
    fn pings_and_the_idle_timeout_come_from_ticks() {
        let mut b = Bench::open(0);
        b.at(15_000);
        b.session.tick(b.now);
        assert_eq!(b.actions(), [Action::Ping]);
        assert_eq!(b.session.next_tick(), b.start + Duration::from_secs(30));
        b.at(30_000);
        b.session.on_control(b.now);
        b.at(89_999);
        b.session.tick(b.now);
        assert!(!b.session.is_closed(), "a pong counts as a frame");
        b.at(90_000);
        b.session.tick(b.now);
        assert_eq!(b.actions().last(), Some(&Action::Close(Close::GoingAway)));
    }

    #[test]
    fn a_bridge_that_never_says_hello_is_closed_after_ten_seconds() {
        let mut b = Bench::new();
        assert_eq!(b.session.next_tick(), b.start + HELLO_WITHIN);
        b.at(9_999);
        b.session.on_control(b.now);
        b.session.tick(b.now);
        assert!(!b.session.is_closed(), "pongs are no hello");
        b.at(10_000);
        b.session.tick(b.now);
        let actions = b.actions();
        assert_eq!(errors(&actions), [(ErrorCode::NotHello, None)]);
        assert_eq!(actions.last(), Some(&Action::Close(Close::GoingAway)));
        // A welcomed bridge has no such deadline.
        let mut b = Bench::open(0);
        b.at(30_000);
        b.session.tick(b.now);
        assert!(!b.session.is_closed());
    }

    #[test]
    fn a_frame_over_16_kib_closes_with_1009() {
        let mut b = Bench::open(0);
        let big = format!(
            r#"{{"type":"sample","seq":1,"t_ms":1,"counts":{{}},"pad":"{}"}}"#,
            "x".repeat(17 * 1024)
        );
        b.text(&big);
        assert_eq!(b.actions(), [Action::Close(Close::FrameTooLarge)]);
        assert_eq!(Close::FrameTooLarge.code(), 1009);
    }
}
