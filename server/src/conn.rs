//! Who may hold the server's connections, and for how long (docs/security.md, chapter
//! "V5/V13 Files, resources and configuration").
//!
//! Every accepted connection takes a slot. One client address holds at most
//! [`Limits::per_address`] of them, so one machine on the farm network cannot take them
//! all; the last [`BRIDGE_RESERVE_PART`]th of the slots only takes a bridge's WebSocket
//! upgrade, so a bridge reconnecting never waits behind the office. A connection past
//! its cap is closed at once rather than left in the listen backlog, where it would
//! queue a bridge behind it.
//!
//! A connection lives at most [`Limits::lifetime`] and serves at most
//! [`MAX_REQUESTS`] requests; one on which no request has started for the idle limit is
//! closed too, whether HTTP/1.1 or HTTP/2 (whose PINGs do not count as use). Closing is
//! graceful: the answers under way are finished first.
//!
//! An answer must be taken by the client within [`Limits::send_deadline`] from when it
//! was ready: while the client keeps the server waiting to write past that, the
//! connection is cut ([`Deadlined`]). A bridge's WebSocket and a live feed (server-sent
//! events) are not answers in this sense: they stay open by design and have their own
//! rules (docs/bridge-protocol.md; a feed ends after ten minutes).

use crate::error::AppError;
use axum::body::{Body, Bytes};
use axum::http::{HeaderValue, Request, Response, StatusCode, header};
use axum::response::IntoResponse as _;
use hyper::body::{Frame, SizeHint};
use std::collections::HashMap;
use std::io;
use std::net::IpAddr;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll, ready};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::time::{Instant, Sleep};

/// The most connections served at once, below the file-descriptor limit, by default.
pub const DEFAULT_MAX_CONNECTIONS: usize = 4096;
/// The most connections one client address holds at once, by default: a dozen browsers
/// with their live maps behind one farm router fit; one stranger cannot take the rest.
pub const DEFAULT_PER_ADDRESS: usize = 128;
/// One slot in this many is kept for bridges' WebSocket upgrades (512 of 4096).
pub const BRIDGE_RESERVE_PART: usize = 8;
/// How long a connection lives, by default, before it is closed after its answers under
/// way: trickling requests does not keep a connection for ever.
pub const DEFAULT_LIFETIME: Duration = Duration::from_secs(5 * 60);
/// The most requests one connection serves.
pub const MAX_REQUESTS: u64 = 1000;
/// How long an answer may take to be taken by its client, by default: 31 MB at 256 KiB/s.
pub const DEFAULT_SEND_DEADLINE: Duration = Duration::from_secs(120);
/// The most live feeds one user holds open at once, by default.
pub const DEFAULT_FEEDS_PER_USER: usize = 8;
/// What one device may send, by default, in frames of up to 1 KiB (a larger frame
/// counts one for each KiB begun): a second's worth is read at once up to the burst,
/// then this many a second. A bridge sends about 10 readings a second.
pub const DEFAULT_DEVICE_FRAMES_PER_S: f64 = 100.0;
/// The burst of [`DEFAULT_DEVICE_FRAMES_PER_S`]: nearly three hours of a bridge's
/// readings, so a bridge resending its spool after that long offline is read at the full
/// pace (1,000 a second); a longer spool goes on at the sustained rate.
pub const DEFAULT_DEVICE_BURST: f64 = 100_000.0;
/// Answers are handed to the connection in pieces of this size, so a slow client holds
/// the server's write buffer, never a copy of a whole answer.
const ANSWER_PIECE: usize = 64 * 1024;
/// The bridge's WebSocket, the only request the reserved slots take.
const BRIDGE_PATH: &str = "/api/v1/bridge";

/// The limits on connections, fixed at start.
#[derive(Debug, Clone)]
pub struct Limits {
    /// `WHEELGRID_MAX_CONNECTIONS`: the most connections at once (also bounded by the
    /// open-files limit).
    pub max_connections: usize,
    /// `WHEELGRID_CONNECTIONS_PER_ADDRESS`: the most one client address holds at once.
    /// Behind a TLS proxy every connection comes from the proxy, so this is the proxy's
    /// to enforce (docs/deploy.md) and the server does not apply it.
    pub per_address: usize,
    /// `WHEELGRID_CONNECTION_LIFETIME_SECS`: how long a connection lives.
    pub lifetime: Duration,
    /// How long a connection may go without starting a request.
    pub idle: Duration,
    /// `WHEELGRID_SEND_DEADLINE_SECS`: how long an answer may take to be taken.
    pub send_deadline: Duration,
    /// `WHEELGRID_FEEDS_PER_USER`: the most live feeds one user holds open.
    pub feeds_per_user: usize,
    /// What one device may send.
    pub device: DeviceQuota,
}

/// What one device may send, across its connections: a token bucket the bridge's reads
/// wait on once it is empty, so a device past it is read more slowly (it waits for its
/// acks, as the protocol has it) and cannot fill the disk every device's log is on.
#[derive(Debug, Clone)]
pub struct DeviceQuota {
    /// `WHEELGRID_DEVICE_FRAMES_PER_S`: frames a second, sustained.
    pub per_second: f64,
    /// `WHEELGRID_DEVICE_BURST_FRAMES`: frames sent ahead of that.
    pub burst: f64,
}

impl DeviceQuota {
    /// What a frame of `bytes` costs: one for each KiB begun.
    pub(crate) fn cost(bytes: usize) -> f64 {
        (bytes.max(1).div_ceil(1024)) as f64
    }
}

impl Default for DeviceQuota {
    fn default() -> Self {
        DeviceQuota {
            per_second: DEFAULT_DEVICE_FRAMES_PER_S,
            burst: DEFAULT_DEVICE_BURST,
        }
    }
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_connections: DEFAULT_MAX_CONNECTIONS,
            per_address: DEFAULT_PER_ADDRESS,
            lifetime: DEFAULT_LIFETIME,
            idle: crate::HEADER_READ_TIMEOUT,
            send_deadline: DEFAULT_SEND_DEADLINE,
            feeds_per_user: DEFAULT_FEEDS_PER_USER,
            device: DeviceQuota::default(),
        }
    }
}

/// The slots: how many connections are open, in all and per client address.
#[derive(Debug)]
pub(crate) struct Admission {
    cap: usize,
    reserve: usize,
    per_address: Option<usize>,
    counts: Mutex<Counts>,
}

#[derive(Debug, Default)]
struct Counts {
    open: usize,
    by_address: HashMap<IpAddr, usize>,
}

/// What an admitted connection may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Admitted {
    /// Anything.
    Any,
    /// Only a bridge's WebSocket upgrade: it holds one of the reserved slots.
    BridgeOnly,
}

/// A connection's slot, given back when dropped.
#[derive(Debug)]
pub(crate) struct Ticket {
    admission: Arc<Admission>,
    address: Option<IpAddr>,
}

impl Admission {
    /// `cap` slots; per address when `per_address` says so.
    pub(crate) fn new(cap: usize, per_address: Option<usize>) -> Arc<Admission> {
        let reserve = if cap >= 2 {
            (cap / BRIDGE_RESERVE_PART).max(1)
        } else {
            0
        };
        Arc::new(Admission {
            cap,
            reserve,
            per_address,
            counts: Mutex::default(),
        })
    }

    /// A slot for a connection from `peer`, or `None` when it must be closed at once.
    pub(crate) fn admit(self: &Arc<Self>, peer: IpAddr) -> Option<(Ticket, Admitted)> {
        let mut counts = crate::live::lock(&self.counts);
        if counts.open >= self.cap {
            return None;
        }
        let address = match self.per_address {
            Some(most) => {
                let held = counts.by_address.entry(peer).or_default();
                if *held >= most {
                    return None;
                }
                *held += 1;
                Some(peer)
            }
            None => None,
        };
        let admitted = match counts.open >= self.cap - self.reserve {
            true => Admitted::BridgeOnly,
            false => Admitted::Any,
        };
        counts.open += 1;
        Some((
            Ticket {
                admission: self.clone(),
                address,
            },
            admitted,
        ))
    }
}

impl Drop for Ticket {
    fn drop(&mut self) {
        let mut counts = crate::live::lock(&self.admission.counts);
        counts.open = counts.open.saturating_sub(1);
        if let Some(address) = self.address
            && let Some(held) = counts.by_address.get_mut(&address)
        {
            *held -= 1;
            if *held == 0 {
                counts.by_address.remove(&address);
            }
        }
    }
}

/// What one connection has done: when it opened, its requests, its answers under way.
#[derive(Debug)]
pub(crate) struct Conn {
    born: Instant,
    requests: AtomicU64,
    answers: Mutex<Answers>,
    /// Told when the connection should close after its answers under way.
    pub(crate) close: tokio::sync::Notify,
}

#[derive(Debug)]
struct Answers {
    last_request: Instant,
    next_id: u64,
    /// The answers not yet handed whole to the connection, with when each was ready.
    open: Vec<(u64, Instant)>,
    /// When the latest answer handed whole was ready: its last pieces may still be in
    /// the write buffers.
    last: Option<Instant>,
    /// The connection became a WebSocket: no send deadline applies any more.
    upgraded: bool,
}

impl Conn {
    pub(crate) fn new() -> Arc<Conn> {
        let now = Instant::now();
        Arc::new(Conn {
            born: now,
            requests: AtomicU64::new(0),
            answers: Mutex::new(Answers {
                last_request: now,
                next_id: 0,
                open: Vec::new(),
                last: None,
                upgraded: false,
            }),
            close: tokio::sync::Notify::new(),
        })
    }

    /// Counts a request starting now.
    fn started(&self) {
        crate::live::lock(&self.answers).last_request = Instant::now();
        if self.requests.fetch_add(1, Ordering::Relaxed) + 1 >= MAX_REQUESTS {
            self.close.notify_one();
        }
    }

    /// Whether a whole request has arrived on this connection yet.
    pub(crate) fn any_requests(&self) -> bool {
        self.requests.load(Ordering::Relaxed) > 0
    }

    /// When this connection should next be looked at for closing: the end of its
    /// lifetime, or of its idle limit.
    pub(crate) fn next_check(&self, limits: &Limits) -> Instant {
        let last = crate::live::lock(&self.answers).last_request;
        (self.born + limits.lifetime).min(last + limits.idle)
    }

    /// Whether the connection has lived its lifetime or gone idle.
    pub(crate) fn spent(&self, limits: &Limits) -> bool {
        Instant::now() >= self.next_check(limits)
    }

    /// By when the client must have taken the answers under way, if any deadline applies.
    fn deadline(&self, limit: Duration) -> Option<Instant> {
        let answers = crate::live::lock(&self.answers);
        if answers.upgraded {
            return None;
        }
        let oldest = answers.open.iter().map(|(_, at)| *at).min();
        oldest.or(answers.last).map(|at| at + limit)
    }

    /// The answer, with its body handed over in pieces and timed against the deadline;
    /// WebSocket upgrades and live feeds as they are.
    fn track(self: &Arc<Self>, response: Response<Body>) -> Response<Body> {
        let mut answers = crate::live::lock(&self.answers);
        if response.status() == StatusCode::SWITCHING_PROTOCOLS {
            answers.upgraded = true;
            return response;
        }
        let streamed = response
            .headers()
            .get(header::CONTENT_TYPE)
            .is_some_and(|t| t.as_bytes().starts_with(b"text/event-stream"));
        if streamed {
            // What came before it on this connection was handed over whole already.
            answers.last = None;
            return response;
        }
        let id = answers.next_id;
        answers.next_id += 1;
        answers.open.push((id, Instant::now()));
        drop(answers);
        let conn = self.clone();
        response.map(|inner| {
            Body::new(Pieces {
                inner,
                rest: Bytes::new(),
                conn,
                id,
            })
        })
    }

    fn handed_over(&self, id: u64) {
        let mut answers = crate::live::lock(&self.answers);
        if let Some(i) = answers.open.iter().position(|(a, _)| *a == id) {
            let (_, at) = answers.open.remove(i);
            answers.last = Some(answers.last.map_or(at, |l| l.max(at)));
        }
    }
}

/// Serves one request of a connection: counts it, keeps the reserved slots for the
/// bridge, and times its answer.
pub(crate) async fn serve_request(
    app: axum::Router,
    conn: Arc<Conn>,
    admitted: Admitted,
    request: Request<hyper::body::Incoming>,
) -> Response<Body> {
    use tower::ServiceExt as _;
    conn.started();
    if admitted == Admitted::BridgeOnly && !is_bridge_upgrade(&request) {
        conn.close.notify_one();
        let mut response = AppError::Busy(
            "the server's connections are all taken; try again in a few seconds".into(),
        )
        .into_response();
        response
            .headers_mut()
            .insert(header::RETRY_AFTER, HeaderValue::from_static("5"));
        return response;
    }
    let response = match app.oneshot(request).await {
        Ok(response) => response,
        Err(never) => match never {},
    };
    conn.track(response)
}

/// Whether a request asks for the bridge's WebSocket.
fn is_bridge_upgrade<B>(request: &Request<B>) -> bool {
    request.uri().path() == BRIDGE_PATH
        && request
            .headers()
            .get(header::UPGRADE)
            .and_then(|u| u.to_str().ok())
            .is_some_and(|u| u.eq_ignore_ascii_case("websocket"))
}

/// An answer's body, handed over in pieces of [`ANSWER_PIECE`] (slices of the same
/// buffer, not copies); counts the answer as under way until the last is taken.
struct Pieces {
    inner: Body,
    rest: Bytes,
    conn: Arc<Conn>,
    id: u64,
}

impl hyper::body::Body for Pieces {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, axum::Error>>> {
        let this = self.get_mut();
        if !this.rest.is_empty() {
            let n = this.rest.len().min(ANSWER_PIECE);
            return Poll::Ready(Some(Ok(Frame::data(this.rest.split_to(n)))));
        }
        match ready!(Pin::new(&mut this.inner).poll_frame(cx)) {
            Some(Ok(frame)) => match frame.into_data() {
                Ok(mut data) => {
                    if data.len() > ANSWER_PIECE {
                        this.rest = data.split_off(ANSWER_PIECE);
                    }
                    Poll::Ready(Some(Ok(Frame::data(data))))
                }
                Err(frame) => Poll::Ready(Some(Ok(frame))),
            },
            other => Poll::Ready(other),
        }
    }

    fn is_end_stream(&self) -> bool {
        self.rest.is_empty() && self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        let inner = self.inner.size_hint();
        let rest = self.rest.len() as u64;
        let mut hint = SizeHint::new();
        hint.set_lower(inner.lower() + rest);
        if let Some(upper) = inner.upper() {
            hint.set_upper(upper + rest);
        }
        hint
    }
}

impl Drop for Pieces {
    fn drop(&mut self) {
        self.conn.handed_over(self.id);
    }
}

/// A connection's socket whose writes fail once the client has kept an answer waiting
/// past the send deadline: the connection is then closed and the answer dropped.
pub(crate) struct Deadlined<IO> {
    inner: IO,
    conn: Arc<Conn>,
    limit: Duration,
    timer: Pin<Box<Sleep>>,
}

impl<IO> Deadlined<IO> {
    pub(crate) fn new(inner: IO, conn: Arc<Conn>, limit: Duration) -> Deadlined<IO> {
        Deadlined {
            inner,
            conn,
            limit,
            timer: Box::pin(tokio::time::sleep(Duration::ZERO)),
        }
    }

    /// The socket cannot take more now: wait, unless the deadline has passed (and be
    /// woken at it).
    fn waiting<T>(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<T>> {
        let Some(at) = self.conn.deadline(self.limit) else {
            return Poll::Pending;
        };
        if Instant::now() < at {
            self.timer.as_mut().reset(at);
            if self.timer.as_mut().poll(cx).is_pending() {
                return Poll::Pending;
            }
        }
        tracing::debug!("a client did not take its answer within the send deadline");
        Poll::Ready(Err(io::Error::new(
            io::ErrorKind::TimedOut,
            "the client did not take its answer within the send deadline",
        )))
    }
}

impl<IO: AsyncRead + Unpin> AsyncRead for Deadlined<IO> {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_read(cx, buf)
    }
}

impl<IO: AsyncWrite + Unpin> AsyncWrite for Deadlined<IO> {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        match Pin::new(&mut this.inner).poll_write(cx, buf) {
            Poll::Pending => this.waiting(cx),
            done => done,
        }
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        match Pin::new(&mut this.inner).poll_write_vectored(cx, bufs) {
            Poll::Pending => this.waiting(cx),
            done => done,
        }
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        match Pin::new(&mut this.inner).poll_flush(cx) {
            Poll::Pending => this.waiting(cx),
            done => done,
        }
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        match Pin::new(&mut this.inner).poll_shutdown(cx) {
            Poll::Pending => this.waiting(cx),
            done => done,
        }
    }
}

/// Live feeds open, per user.
#[derive(Debug, Default)]
pub(crate) struct Feeds {
    open: Mutex<HashMap<String, usize>>,
}

/// One open feed, given back when dropped.
#[derive(Debug)]
pub(crate) struct FeedSlot {
    feeds: Arc<Feeds>,
    user: String,
}

impl Feeds {
    /// A slot for one more feed of `user`, or `None` when they hold `most` already.
    pub(crate) fn open(self: &Arc<Self>, user: &str, most: usize) -> Option<FeedSlot> {
        let mut open = crate::live::lock(&self.open);
        let held = open.entry(user.to_string()).or_default();
        if *held >= most {
            return None;
        }
        *held += 1;
        Some(FeedSlot {
            feeds: self.clone(),
            user: user.to_string(),
        })
    }
}

impl Drop for FeedSlot {
    fn drop(&mut self) {
        let mut open = crate::live::lock(&self.feeds.open);
        if let Some(held) = open.get_mut(&self.user) {
            *held -= 1;
            if *held == 0 {
                open.remove(&self.user);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_address_gets_its_share_and_the_last_slots_are_the_bridges() {
        let admission = Admission::new(16, Some(10));
        let a: IpAddr = "192.0.2.1".parse().expect("an address");
        let b: IpAddr = "192.0.2.2".parse().expect("an address");
        let mine: Vec<_> = (0..12).filter_map(|_| admission.admit(a)).collect();
        assert_eq!(mine.len(), 10, "an address holds its cap, no more");
        assert!(mine.iter().all(|(_, how)| *how == Admitted::Any));
        let others: Vec<_> = (0..6).filter_map(|_| admission.admit(b)).collect();
        let kinds: Vec<_> = others.iter().map(|(_, how)| *how).collect();
        // 16 slots, 2 of them the bridges'.
        assert_eq!(
            kinds,
            [
                Admitted::Any,
                Admitted::Any,
                Admitted::Any,
                Admitted::Any,
                Admitted::BridgeOnly,
                Admitted::BridgeOnly
            ]
        );
        assert!(admission.admit(b).is_none(), "full");
        drop(mine);
        assert!(admission.admit(a).is_some(), "slots come back when closed");
    }

    #[test]
    fn a_user_holds_a_few_feeds_and_gets_them_back() {
        let feeds = Arc::new(Feeds::default());
        let held: Vec<_> = (0..3).filter_map(|_| feeds.open("ann", 3)).collect();
        assert_eq!(held.len(), 3);
        assert!(feeds.open("ann", 3).is_none());
        assert!(
            feeds.open("bob", 3).is_some(),
            "another user's are their own"
        );
        drop(held);
        assert!(feeds.open("ann", 3).is_some());
    }
}
