//! One bridge's WebSocket: the bridge protocol, version 1 (docs/bridge-protocol.md).
//!
//! The reader loop parses each frame, queues good messages to the [`super::engine`]
//! without waiting, and acks each as its commit comes back, in order — so a bridge
//! resending a backlog is stored in large group commits rather than one fsync a message.
//! The writer half is a separate task fed by a bounded queue; nothing the engine does
//! ever waits on a slow socket.

use super::engine::{Request, Stored};
use super::{ConnInfo, Hub, Outbound};
use crate::db::{self, devices::DeviceRow, log::NewEntry};
use crate::error::AppResult;
use axum::extract::ws::{CloseFrame, Message, Utf8Bytes, WebSocket};
use futures_util::stream::FuturesOrdered;
use futures_util::{FutureExt, SinkExt, StreamExt};
use std::collections::{HashSet, VecDeque};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, oneshot, watch};
use wheelgrid_core::wire::{
    BridgeMessage, ErrorCode, FrameError, MAX_FRAME_BYTES, PROTOCOL_VERSION, ServerMessage,
    parse_bridge_frame,
};

/// Server pings this often.
pub const PING_EVERY: Duration = Duration::from_secs(15);
/// A connection with no frame (pongs included) for this long is closed.
pub const IDLE_AFTER: Duration = Duration::from_secs(60);
/// More bad frames than this within [`FLOOD_WINDOW`] closes the connection with 1008.
pub const FLOOD_LIMIT: usize = 100;
/// The window of [`FLOOD_LIMIT`].
pub const FLOOD_WINDOW: Duration = Duration::from_secs(10);
/// A sample later than this behind the bridge's clock (as best seen) is from a backlog.
pub const STALE_AFTER_MS: i64 = 500;
/// The writer's queue; a bridge that does not read falls this far behind, then is closed.
const OUTBOUND: usize = 256;

fn monotonic_ms() -> i64 {
    static START: OnceLock<Instant> = OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_millis() as i64
}

/// The bridge's clock, as seen from here: how far behind the fastest-arriving message
/// each message is. The smallest `arrival - t_ms` of a boot is the best estimate of the
/// offset between the two clocks; a message much later than that waited in a backlog.
#[derive(Debug, Default)]
struct Clock {
    boot: String,
    min_offset_ms: Option<i64>,
}

impl Clock {
    fn fresh(&mut self, t_ms: u64) -> bool {
        let offset = monotonic_ms() - t_ms as i64;
        let min = self.min_offset_ms.map_or(offset, |m| m.min(offset));
        self.min_offset_ms = Some(min);
        offset - min <= STALE_AFTER_MS
    }
}

/// The clocks of every device and boot, kept across reconnects: a backlog sent right
/// after a reconnect must not look fresh just because it came first.
fn clocks() -> &'static std::sync::Mutex<std::collections::HashMap<i64, Clock>> {
    static CLOCKS: OnceLock<std::sync::Mutex<std::collections::HashMap<i64, Clock>>> =
        OnceLock::new();
    CLOCKS.get_or_init(Default::default)
}

fn fresh(device_id: i64, boot: &str, t_ms: u64) -> bool {
    let mut clocks = clocks().lock().unwrap_or_else(|e| e.into_inner());
    let clock = clocks.entry(device_id).or_default();
    if clock.boot != boot {
        *clock = Clock {
            boot: boot.to_string(),
            min_offset_ms: None,
        };
    }
    clock.fresh(t_ms)
}

/// One message waiting for its commit.
type Pending =
    FuturesOrdered<futures_util::future::BoxFuture<'static, (u64, Option<AppResult<Stored>>)>>;

struct Session {
    hub: Arc<Hub>,
    device: DeviceRow,
    out: mpsc::Sender<Outbound>,
    boot: Option<String>,
    sensors: Vec<String>,
    expected_seq: u64,
    bad_frames: VecDeque<Instant>,
    warned_sensors: HashSet<String>,
    pending: Pending,
}

impl Session {
    fn send(&self, message: ServerMessage) -> bool {
        self.out.try_send(Outbound::Message(message)).is_ok()
    }

    fn error(&self, error: FrameError) -> bool {
        self.send(ServerMessage::Error(error))
    }

    /// Counts a bad frame; answers whether the client is flooding.
    fn bad_frame(&mut self) -> bool {
        let now = Instant::now();
        self.bad_frames.push_back(now);
        while self
            .bad_frames
            .front()
            .is_some_and(|t| now.duration_since(*t) > FLOOD_WINDOW)
        {
            self.bad_frames.pop_front();
        }
        self.bad_frames.len() > FLOOD_LIMIT
    }

    /// Queues a message to the engine, in order: the send is awaited here (the engine's
    /// queue is the backpressure), and only the wait for its commit is left pending.
    async fn queue(&mut self, entry: NewEntry, fresh: bool) {
        let seq = entry.seq.unwrap_or(0) as u64;
        let (reply, answer) = oneshot::channel();
        let sent = self
            .hub
            .engine()
            .send(Request::Log {
                entry,
                fresh,
                reply,
            })
            .await
            .is_ok();
        self.pending.push_back(
            async move {
                if !sent {
                    return (seq, None);
                }
                (seq, answer.await.ok())
            }
            .boxed(),
        );
    }

    /// The names in `counts` that are not sensors of the attached implement (or, with
    /// nothing attached, of the hello).
    fn unknown_sensors<'a>(
        &self,
        names: impl Iterator<Item = &'a String>,
    ) -> (Vec<String>, String) {
        let state = self.hub.lock();
        let implement = match state.attached.get(&self.device.id) {
            Some(super::Attached::Job(id)) => state.jobs.get(id).map(|j| &j.job.config().implement),
            Some(super::Attached::Calibration(id)) => {
                state.calibrations.get(id).map(|c| &c.implement)
            }
            None => None,
        };
        let known = |name: &str| match implement {
            Some(i) => i.sensor_id(name).is_some(),
            None => self.sensors.iter().any(|s| s == name),
        };
        let unknown: Vec<String> = names.filter(|n| !known(n)).cloned().collect();
        if unknown.is_empty() {
            return (unknown, String::new());
        }
        let list = match implement {
            Some(i) => i
                .sensors()
                .iter()
                .map(|s| s.name.clone())
                .collect::<Vec<_>>()
                .join(", "),
            None => self.sensors.join(", "),
        };
        (unknown, list)
    }

    /// Handles one text frame; answers a close code when the connection must end.
    async fn frame(&mut self, text: &str) -> Option<(u16, &'static str)> {
        if text.len() > MAX_FRAME_BYTES {
            return Some((1009, "a frame may be at most 16 KiB"));
        }
        let message = match parse_bridge_frame(text) {
            Ok(m) => m,
            Err(e) => {
                // A frame with a readable seq, after hello, is stored as rejected so that
                // its ack stays true: it is never to be sent again.
                if let (Some(seq), Some(boot)) = (e.seq, &self.boot)
                    && seq > 0
                {
                    let body = serde_json::to_string(&e).unwrap_or_default();
                    let entry = NewEntry {
                        device_id: self.device.id,
                        boot: boot.clone(),
                        seq: Some(seq as i64),
                        t_ms: 0,
                        kind: "rejected",
                        body,
                    };
                    self.note_seq(seq).await;
                    self.queue(entry, false).await;
                }
                self.error(e);
                return self.bad_frame().then_some((1008, "too many bad frames"));
            }
        };
        match (message, &self.boot) {
            (BridgeMessage::Hello(hello), None) => {
                if hello.protocol != PROTOCOL_VERSION {
                    self.error(FrameError::new(
                        None,
                        ErrorCode::UnsupportedProtocol,
                        format!(
                            "this server speaks protocol {PROTOCOL_VERSION}, not {}",
                            hello.protocol
                        ),
                    ));
                    return self.bad_frame().then_some((1008, "too many bad frames"));
                }
                let last_seq =
                    match db::log::last_seq(&self.hub.db.read, self.device.id, &hello.boot).await {
                        Ok(s) => s.max(0) as u64,
                        Err(e) => {
                            tracing::error!(error = %e, "reading last_seq");
                            return Some((1011, "the server could not read its log"));
                        }
                    };
                self.expected_seq = last_seq + 1;
                self.sensors = hello.sensors.clone();
                self.boot = Some(hello.boot.clone());
                if let Some(conn) = self.hub.lock().connections.get_mut(&self.device.id) {
                    conn.boot = Some(hello.boot);
                    conn.sensors = hello.sensors;
                }
                self.send(ServerMessage::Welcome {
                    protocol: PROTOCOL_VERSION,
                    device_id: self.device.id,
                    last_seq,
                });
                self.hub.touch_device(self.device.id);
                None
            }
            (BridgeMessage::Hello(_), Some(_)) => {
                self.error(FrameError::new(
                    None,
                    ErrorCode::BadField,
                    "hello may only be the first frame of a connection",
                ));
                self.bad_frame().then_some((1008, "too many bad frames"))
            }
            (other, None) => {
                self.error(FrameError::new(
                    other.seq(),
                    ErrorCode::NotHello,
                    "the first frame must be hello",
                ));
                self.bad_frame().then_some((1008, "too many bad frames"))
            }
            (BridgeMessage::Sample(sample), Some(boot)) => {
                let boot = boot.clone();
                let (unknown, known) = self.unknown_sensors(sample.counts.keys());
                for name in unknown {
                    if self.warned_sensors.insert(name.clone()) {
                        self.error(FrameError::new(
                            Some(sample.seq),
                            ErrorCode::UnknownSensor,
                            format!("'{name}' is not a sensor of this device's implement ({known}); its counts are ignored"),
                        ));
                    }
                }
                self.note_seq(sample.seq).await;
                let fresh = fresh(self.device.id, &boot, sample.t_ms);
                let body = serde_json::to_string(&sample.counts).unwrap_or_default();
                let entry = NewEntry {
                    device_id: self.device.id,
                    boot,
                    seq: Some(sample.seq as i64),
                    t_ms: sample.t_ms as i64,
                    kind: "sample",
                    body,
                };
                self.queue(entry, fresh).await;
                None
            }
            (BridgeMessage::Key(key), Some(boot)) => {
                let boot = boot.clone();
                self.note_seq(key.seq).await;
                let fresh = fresh(self.device.id, &boot, key.t_ms);
                let entry = NewEntry {
                    device_id: self.device.id,
                    boot,
                    seq: Some(key.seq as i64),
                    t_ms: key.t_ms as i64,
                    kind: "key",
                    body: key.key.as_str().to_string(),
                };
                self.queue(entry, fresh).await;
                None
            }
        }
    }

    /// Records a gap in the seq as a device warning (the job sees it in the log itself).
    async fn note_seq(&mut self, seq: u64) {
        if seq > self.expected_seq {
            let message = format!(
                "messages {} to {} never arrived",
                self.expected_seq,
                seq - 1
            );
            if let Err(e) =
                db::log::warn(&self.hub.db.write, self.device.id, "seq_gap", &message).await
            {
                tracing::warn!(error = %e, "recording a seq gap");
            }
        }
        self.expected_seq = self.expected_seq.max(seq + 1);
    }

    /// Acks everything whose commit has come back, in one ack, and passes on what the
    /// engine had to say. Answers false when the engine failed.
    fn acked(&mut self, first: (u64, Option<AppResult<Stored>>)) -> bool {
        let mut highest = 0;
        let mut out = Vec::new();
        let mut next = Some(first);
        while let Some((seq, result)) = next.take() {
            match result {
                Some(Ok(stored)) => {
                    highest = highest.max(seq);
                    out.extend(stored.out);
                }
                _ => return false,
            }
            next = self.pending.next().now_or_never().flatten();
        }
        if highest > 0 {
            self.send(ServerMessage::Ack { seq: highest });
        }
        for message in out {
            self.send(message);
        }
        true
    }
}

/// Serves one bridge until it leaves, is replaced or revoked, or the server stops.
pub async fn run(hub: Arc<Hub>, device: DeviceRow, socket: WebSocket) {
    let (mut sink, mut stream) = socket.split();
    let (out_tx, mut out_rx) = mpsc::channel::<Outbound>(OUTBOUND);
    let close = hub.shutdown.child_token();
    let (finished_tx, finished_rx) = watch::channel(());
    let conn_id = hub.next_conn_id();
    let previous = hub.lock().connections.insert(
        device.id,
        ConnInfo {
            conn_id,
            outbound: out_tx.clone(),
            close: close.clone(),
            finished: finished_rx,
            boot: None,
            sensors: Vec::new(),
        },
    );
    if let Some(old) = previous {
        let _ = old.outbound.try_send(Outbound::Close(
            4000,
            "replaced by a newer connection of this device",
        ));
        old.close.cancel();
        let mut finished = old.finished;
        let _ = tokio::time::timeout(Duration::from_secs(5), finished.changed()).await;
    }
    tracing::info!(device = device.id, conn_id, "bridge connected");

    let writer = tokio::spawn(async move {
        // Everything queued goes out in one write: an ack and the command it comes with
        // are one syscall, not two.
        let mut batch = Vec::with_capacity(16);
        'write: while out_rx.recv_many(&mut batch, 64).await > 0 {
            for item in batch.drain(..) {
                let result = match item {
                    Outbound::Message(m) => {
                        sink.feed(Message::Text(Utf8Bytes::from(m.to_json()))).await
                    }
                    Outbound::Ping => sink.feed(Message::Ping(axum::body::Bytes::new())).await,
                    Outbound::Close(code, reason) => {
                        let frame = CloseFrame {
                            code,
                            reason: Utf8Bytes::from_static(reason),
                        };
                        let _ = sink.send(Message::Close(Some(frame))).await;
                        break 'write;
                    }
                };
                if result.is_err() {
                    break 'write;
                }
            }
            if sink.flush().await.is_err() {
                break;
            }
        }
        let _ = sink.close().await;
    });

    let mut session = Session {
        hub: hub.clone(),
        device: device.clone(),
        out: out_tx,
        boot: None,
        sensors: Vec::new(),
        expected_seq: 1,
        bad_frames: VecDeque::new(),
        warned_sensors: HashSet::new(),
        pending: FuturesOrdered::new(),
    };
    let mut ping = tokio::time::interval(PING_EVERY);
    ping.reset();
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    let mut last_frame = Instant::now();
    let close_with: Option<(u16, &'static str)> = loop {
        let idle = tokio::time::sleep_until((last_frame + IDLE_AFTER).into());
        tokio::select! {
            () = close.cancelled() => {
                break hub.shutdown.is_cancelled().then_some((1001, "the server is shutting down"));
            }
            Some(done) = session.pending.next(), if !session.pending.is_empty() => {
                if !session.acked(done) {
                    break Some((1011, "the server could not store a message; resend it"));
                }
            }
            frame = stream.next() => {
                let Some(Ok(frame)) = frame else {
                    // A read error past the size limit is the one case worth a code.
                    if let Some(Err(e)) = &frame
                        && e.to_string().contains("too long")
                    {
                        break Some((1009, "a frame may be at most 16 KiB"));
                    }
                    break None;
                };
                last_frame = Instant::now();
                hub.lock().last_seen.insert(device.id, (last_frame, db::now_ms()));
                match frame {
                    Message::Text(text) => {
                        if let Some(code) = session.frame(text.as_str()).await {
                            break Some(code);
                        }
                    }
                    Message::Binary(_) => {
                        session.error(FrameError::new(None, ErrorCode::BadJson, "frames are JSON text, not binary"));
                        if session.bad_frame() {
                            break Some((1008, "too many bad frames"));
                        }
                    }
                    Message::Close(_) => break None,
                    Message::Ping(_) | Message::Pong(_) => {}
                }
            }
            _ = ping.tick() => {
                let _ = session.out.try_send(Outbound::Ping);
            }
            _ = tick.tick() => {
                let due = {
                    let state = hub.lock();
                    match state.attached.get(&device.id) {
                        Some(super::Attached::Job(id)) => state.jobs.get(id).is_some_and(|j| {
                            j.last_command_at.is_none_or(|at| at.elapsed() >= Duration::from_secs(1))
                        }),
                        _ => false,
                    }
                };
                if due && session.boot.is_some() && let Some(command) = hub.current_command(device.id) {
                    session.send(ServerMessage::Command(command));
                }
            }
            () = idle => break Some((1001, "no frame for 60 s")),
        }
    };
    // Whatever was queued is committed before this connection counts as finished, so a
    // replacing connection's welcome sees it.
    while let Some(done) = session.pending.next().await {
        session.acked(done);
    }
    if let Some((code, reason)) = close_with {
        let _ = session.out.try_send(Outbound::Close(code, reason));
    }
    drop(session);
    {
        let mut state = hub.lock();
        if state
            .connections
            .get(&device.id)
            .is_some_and(|c| c.conn_id == conn_id)
        {
            state.connections.remove(&device.id);
        }
    }
    let _ = tokio::time::timeout(Duration::from_secs(2), writer).await;
    hub.touch_device(device.id);
    tracing::info!(device = device.id, conn_id, "bridge disconnected");
    drop(finished_tx);
}
