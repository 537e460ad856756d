//! One bridge's WebSocket: the socket, the select loop and the writer around its
//! [`Session`], which decides everything (docs/bridge-protocol.md).
//!
//! The loop reads a frame when the session allows it (never while a boot is being
//! opened, never faster than the read pace), hands it to the session, and carries out
//! the session's actions in order: frames to the writer, messages to the log writer,
//! warnings, the close. What the log writer stored comes back through the connection's
//! [`Link`] and goes to the session, which acks. The writer is a separate task fed by a
//! bounded queue and sends everything queued in one write, so the log writer never
//! waits on a slow socket and an ack and its command are one syscall.

use super::engine::Request;
use super::job_frame::Framer;
use super::job_frame::{self, Offer};
use super::session::{Action, BootRefused, Session};
use super::{Hub, Link, Registered};
use crate::db::devices::DeviceRow;
use axum::extract::ws::{CloseFrame, Message, Utf8Bytes, WebSocket};
use futures_util::{SinkExt, StreamExt};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, oneshot};
use wheelgrid_core::wire::{Close, HeldJob, PROTOCOL_EDGE, ServerMessage};

/// The writer's queue; a bridge that does not read falls this far behind, then is closed.
const OUTBOUND: usize = 256;
/// How long a closing connection waits for what it queued to be stored and acked.
const DRAIN: Duration = Duration::from_secs(5);

/// What the writer half sends.
#[derive(Debug)]
enum Outbound {
    Message(ServerMessage),
    /// Protocol 2: the bridge's job, or a notice of it.
    Job(Offer),
    Ping,
    Close(Close),
}

/// What a bridge's connection works with.
#[derive(Debug, Clone)]
pub(crate) struct Wiring {
    /// Builds its job frames (protocol 2); its hub is the connection's.
    pub framer: Framer,
    /// What its device may send a second, past its burst.
    pub quota: crate::conn::DeviceQuota,
}

/// Serves one bridge until it leaves, is replaced or revoked, or the server stops.
pub(crate) async fn run(wiring: Wiring, device: DeviceRow, socket: WebSocket) {
    let hub = wiring.framer.hub.clone();
    let Some(registered) = hub.register(device.id) else {
        // Revoked while the upgrade was under way.
        refuse(socket, Close::Revoked).await;
        return;
    };
    let conn_id = registered.conn_id;
    tracing::info!(device = device.id, conn_id, "bridge connected");
    let link = Arc::new(Link::new(conn_id, device.id));
    let (sink, stream) = socket.split();
    let (out, out_rx) = mpsc::channel::<Outbound>(OUTBOUND);
    let writer = tokio::spawn(write(sink, out_rx));
    let session = Session::new(device.id, hub.epoch, Instant::now());
    let mut conn = Connection {
        wiring,
        seen: registered.seen.clone(),
        hub: hub.clone(),
        link: link.clone(),
        session,
        out,
        queued_seq: 0,
        edge: None,
    };
    let why = conn.serve(stream, registered).await;
    conn.drain(why).await;
    let left = conn.session.left();
    let _ = hub
        .requests()
        .send_async(Request::Left { link, left })
        .await;
    hub.unregister(device.id, conn_id);
    drop(conn);
    let _ = tokio::time::timeout(Duration::from_secs(2), writer).await;
    tracing::info!(device = device.id, conn_id, ?why, "bridge disconnected");
}

/// Closes a connection before it is served.
pub(crate) async fn refuse(mut socket: WebSocket, why: Close) {
    let _ = socket.send(Message::Close(Some(close_frame(why)))).await;
}

fn close_frame(why: Close) -> CloseFrame {
    CloseFrame {
        code: why.code(),
        reason: Utf8Bytes::from_static(why.reason()),
    }
}

/// Sends everything queued in one write.
async fn write(
    mut sink: futures_util::stream::SplitSink<WebSocket, Message>,
    mut queue: mpsc::Receiver<Outbound>,
) {
    let mut batch = Vec::with_capacity(16);
    'write: while queue.recv_many(&mut batch, 64).await > 0 {
        for item in batch.drain(..) {
            let result = match item {
                Outbound::Message(m) => {
                    sink.feed(Message::Text(Utf8Bytes::from(m.to_json()))).await
                }
                Outbound::Job(offer) => {
                    let notice = match offer {
                        Offer::Notice(notice) => notice,
                        Offer::Job { chunks, notice } => {
                            let mut sent = Ok(());
                            for chunk in chunks {
                                sent = sink.feed(Message::Binary(chunk)).await;
                                if sent.is_err() {
                                    break;
                                }
                            }
                            if sent.is_err() {
                                break 'write;
                            }
                            notice
                        }
                    };
                    let text = ServerMessage::Job(notice).to_json();
                    sink.feed(Message::Text(Utf8Bytes::from(text))).await
                }
                Outbound::Ping => sink.feed(Message::Ping(axum::body::Bytes::new())).await,
                Outbound::Close(why) => {
                    let _ = sink.send(Message::Close(Some(close_frame(why)))).await;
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
}

struct Connection {
    wiring: Wiring,
    /// When the device was last heard, and what it speaks.
    seen: Arc<super::Seen>,
    hub: Arc<Hub>,
    link: Arc<Link>,
    session: Session,
    out: mpsc::Sender<Outbound>,
    /// The highest seq queued to the log writer.
    queued_seq: u64,
    /// Protocol 2: what the bridge holds of its job.
    edge: Option<Edge>,
}

/// What a protocol-2 connection knows of its bridge's job.
#[derive(Debug, Clone, Default)]
struct Edge {
    /// The job the bridge holds, as it said or as it was last sent.
    holds: Arc<Mutex<Option<HeldJob>>>,
    /// Each offer's number: only the newest is sent.
    latest: Arc<AtomicU64>,
}

impl Connection {
    /// Tells a protocol-2 bridge about its job: builds the offer off this task (the job
    /// may be megabytes), and sends it unless a newer one was asked for meanwhile.
    fn offer_job(&self) {
        let Some(edge) = self.edge.clone() else {
            return;
        };
        let number = edge.latest.fetch_add(1, Ordering::SeqCst) + 1;
        let framer = self.wiring.framer.clone();
        let (out, device_id) = (self.out.clone(), self.link.device_id);
        tokio::spawn(async move {
            let holds = edge.holds.lock().unwrap_or_else(|e| e.into_inner()).clone();
            match job_frame::offer(&framer, device_id, holds.as_ref()).await {
                Ok(offer) => {
                    if edge.latest.load(Ordering::SeqCst) != number {
                        return;
                    }
                    *edge.holds.lock().unwrap_or_else(|e| e.into_inner()) = offer.holds();
                    let _ = out.send(Outbound::Job(offer)).await;
                }
                Err(e) => {
                    tracing::warn!(error = %e, device_id, "building the bridge's job");
                }
            }
        });
    }
}

impl Connection {
    /// The select loop; answers why it ended (`None`: the bridge left).
    async fn serve(
        &mut self,
        mut stream: futures_util::stream::SplitStream<WebSocket>,
        registered: Registered,
    ) -> Option<Close> {
        let Registered {
            closer,
            seen,
            mut implement,
            ..
        } = registered;
        self.session
            .set_implement(implement.borrow_and_update().clone());
        // Made once, not on every turn of the loop: a bridge's turns are its frames.
        let closed = closer.closed();
        tokio::pin!(closed);
        let mut asked_to_close = false;
        let timer = tokio::time::sleep(Duration::ZERO);
        tokio::pin!(timer);
        let quota = self.wiring.quota.clone();
        loop {
            if let Some(why) = self.act().await {
                return Some(why);
            }
            let now = Instant::now();
            let (readable, wake) = match self.session.may_read(now) {
                // Past its device's quota, a bridge is read more slowly, not closed.
                Ok(()) => match seen.quota_wait(now, &quota) {
                    None => (true, self.session.next_tick()),
                    Some(at) => (false, at.min(self.session.next_tick())),
                },
                Err(Some(at)) => (false, at.min(self.session.next_tick())),
                Err(None) => (false, self.session.next_tick()),
            };
            let wake = tokio::time::Instant::from_std(wake);
            if timer.deadline() != wake {
                timer.as_mut().reset(wake);
            }
            tokio::select! {
                biased;
                why = &mut closed, if !asked_to_close => {
                    asked_to_close = true;
                    self.session.close_with(why);
                }
                () = self.link.delivered() => self.inbox(),
                changed = implement.changed() => {
                    if changed.is_ok() {
                        self.session.set_implement(implement.borrow_and_update().clone());
                    }
                }
                frame = stream.next(), if readable => {
                    let now = Instant::now();
                    seen.touch(self.hub.mono_ms());
                    let bytes = match &frame {
                        Some(Ok(Message::Text(text))) => text.len(),
                        Some(Ok(Message::Binary(data))) => data.len(),
                        _ => 1,
                    };
                    seen.charge(now, bytes, &quota);
                    match frame {
                        Some(Ok(Message::Text(text))) => {
                            self.session.on_text(now, text.as_str());
                            self.link.set_clock_offset_ms(self.session.clock_offset_ms());
                        }
                        Some(Ok(Message::Binary(_))) => self.session.on_binary(now),
                        Some(Ok(Message::Ping(_) | Message::Pong(_))) => self.session.on_control(now),
                        Some(Ok(Message::Close(_))) | None => return None,
                        Some(Err(e)) => {
                            // A read error past the size limit is the one case worth a code.
                            if too_long(e) {
                                self.session.close_with(Close::FrameTooLarge);
                            } else {
                                return None;
                            }
                        }
                    }
                }
                () = &mut timer => self.session.tick(Instant::now()),
            }
        }
    }

    /// What the log writer delivered, to the session.
    fn inbox(&mut self) {
        let inbox = self.link.take();
        let mut messages = inbox.errors;
        if let Some(command) = inbox.command {
            messages.push(ServerMessage::Command(command));
        }
        messages.extend(inbox.presses.into_iter().map(ServerMessage::Press));
        self.session.committed(inbox.committed, messages);
        if inbox.job_changed {
            self.offer_job();
        }
        if let Some(why) = inbox.close {
            self.session.close_with(why);
        }
    }

    /// Carries out the session's actions in order; answers the close, if one came.
    async fn act(&mut self) -> Option<Close> {
        while let Some(action) = self.session.poll_action() {
            match action {
                Action::Send(message) => {
                    if matches!(message, ServerMessage::Ack { .. }) {
                        self.hub.metrics.acks.inc();
                    }
                    if self.out.try_send(Outbound::Message(message)).is_err() {
                        // The bridge does not read what it is sent.
                        return Some(Close::GoingAway);
                    }
                }
                Action::Ping => {
                    let _ = self.out.try_send(Outbound::Ping);
                }
                Action::Store { entry, fresh } => {
                    if let Some(seq) = entry.seq {
                        self.queued_seq = self.queued_seq.max(seq);
                    }
                    let request = Request::Log {
                        link: self.link.clone(),
                        entry,
                        fresh,
                        queued: std::time::Instant::now(),
                    };
                    // The queue's bound is the backpressure: a bridge waits here.
                    if self.hub.requests().send_async(request).await.is_err() {
                        return Some(Close::StoreFailed);
                    }
                }
                Action::Warn { code, message } => {
                    let request = Request::Warn {
                        device_id: self.link.device_id,
                        code,
                        message,
                    };
                    let _ = self.hub.requests().send_async(request).await;
                }
                Action::OpenBoot {
                    name,
                    sensors,
                    protocol,
                    job,
                } => {
                    let (reply, answer) = oneshot::channel();
                    let request = Request::OpenBoot {
                        link: self.link.clone(),
                        name,
                        sensors,
                        protocol,
                        reply,
                    };
                    let opened = match self.hub.requests().send_async(request).await {
                        Ok(()) => answer.await.unwrap_or(Err(BootRefused::Failed)),
                        Err(_) => Err(BootRefused::Failed),
                    };
                    let welcomed = opened.is_ok();
                    self.session.boot_opened(opened);
                    if welcomed {
                        self.seen.set_protocol(protocol);
                    }
                    if welcomed && protocol == PROTOCOL_EDGE {
                        let edge = Edge::default();
                        *edge.holds.lock().unwrap_or_else(|e| e.into_inner()) = job;
                        self.edge = Some(edge);
                        // After the welcome, which the session queued first.
                        self.offer_job();
                    }
                }
                Action::Close(why) => return Some(why),
            }
        }
        None
    }

    /// When the server goes away, waits (briefly) until what this connection queued is
    /// stored and acked, so a bridge told to go has nothing left to resend; then sends
    /// the close.
    async fn drain(&mut self, why: Option<Close>) {
        if why == Some(Close::GoingAway) {
            let deadline = tokio::time::Instant::now() + DRAIN;
            while self.session.acked() < self.queued_seq
                && tokio::time::timeout_at(deadline, self.link.delivered())
                    .await
                    .is_ok()
            {
                let inbox = self.link.take();
                if inbox.close.is_some() {
                    break;
                }
                if let Some(ack) = self.session.drained(inbox.committed) {
                    let _ = self.out.try_send(Outbound::Message(ack));
                }
            }
        }
        if let Some(why) = why {
            let _ = self.out.try_send(Outbound::Close(why));
        }
    }
}

/// Whether a read failed because the frame was past the WebSocket layer's size limit.
fn too_long(e: axum::Error) -> bool {
    use tokio_tungstenite::tungstenite::{Error, error::CapacityError};
    matches!(
        e.into_inner().downcast_ref::<Error>(),
        Some(Error::Capacity(CapacityError::MessageTooLong { .. }))
    )
}
