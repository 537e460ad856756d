//! The bridge's connection to the server: hello, resend what was not acked, stream,
//! reconnect with jittered backoff; and what the server sends back, for the edge (the
//! job, keys pressed on the cab page, and with protocol 1 the rate commands).
//!
//! Nothing here commands the controller: the edge does, on its own thread, so a link
//! that stalls holds up no command. This task only stores the edge's messages in the
//! spool and sends them on.

use crate::edge::{FromEdge, ToEdge};
use crate::spool::Spool;
use futures_util::{SinkExt, StreamExt};
use rand::Rng as _;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::mpsc;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use wheelgrid_core::edge::MAX_JOB_BYTES;
use wheelgrid_core::wire::{
    BridgeMessage, Close, Command, ErrorCode, HeldJob, Hello, PROTOCOL_EDGE, PROTOCOL_VERSION,
    ServerMessage,
};

/// The most messages sent and not yet acked: a resend after hours offline waits for acks.
pub const WINDOW: u64 = 256;
/// The fastest a bridge sends, messages a second: below the 1,000 a second the server
/// reads a device at, so a long resend is never taken for a flood.
pub const MAX_RATE: f64 = 800.0;

/// The send pace: a token bucket of [`MAX_RATE`] a second with a short burst.
#[derive(Debug)]
struct Pace {
    tokens: f64,
    at: tokio::time::Instant,
}

impl Pace {
    const BURST: f64 = 64.0;

    fn new() -> Pace {
        Pace {
            tokens: Pace::BURST,
            at: tokio::time::Instant::now(),
        }
    }

    fn refill(&mut self) {
        let now = tokio::time::Instant::now();
        self.tokens =
            (self.tokens + now.duration_since(self.at).as_secs_f64() * MAX_RATE).min(Pace::BURST);
        self.at = now;
    }

    /// Takes a token if one is there.
    fn take(&mut self) -> bool {
        self.refill();
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }

    /// When the next token is there.
    fn next(&self) -> tokio::time::Instant {
        self.at + Duration::from_secs_f64(((1.0 - self.tokens) / MAX_RATE).max(0.0))
    }
}

/// Where and how to connect.
#[derive(Debug, Clone)]
pub struct ClientConfig {
    /// The server's base URL (`http://farm-pc:8080`), or several of one fleet, comma-separated.
    pub server: String,
    /// The device token.
    pub token: String,
    /// The sensor names sent in hello.
    pub sensors: Vec<String>,
    /// After the source ends, how long to wait for the last acks.
    pub drain_timeout: Duration,
    /// The longest wait between reconnection attempts.
    pub max_backoff: Duration,
    /// Whether a plain `ws://` link to another machine is allowed (`--trusted-link`).
    pub trusted_link: bool,
    /// How `wss://` links check the server ([`crate::link::tls_config`]).
    pub tls: std::sync::Arc<rustls::ClientConfig>,
    /// The protocol version to speak: 2 runs the job on the implement, 1 takes the rate
    /// from the server.
    pub protocol: u32,
    /// A dead spot the simulator drives through: the link goes silent for a while.
    pub dip: Option<Dip>,
}

/// A dead spot: from `at` after the drive began (the source's first reading), for
/// `length`, open connections stall (nothing is read or written) and no new one is made;
/// then the stalled one is given up and the bridge connects again.
#[derive(Debug, Clone, Copy)]
pub struct Dip {
    /// When it begins, after the first reading.
    pub at: Duration,
    /// How long it lasts.
    pub length: Duration,
}

/// Takes each rate command for the controller.
pub trait CommandSink: Send {
    /// A new command for the rate controller.
    fn command(&mut self, command: &Command);
}

/// Writes each command as a JSON line to standard output.
#[derive(Debug, Default)]
pub struct StdoutJson;

impl CommandSink for StdoutJson {
    fn command(&mut self, command: &Command) {
        println!("{}", ServerMessage::Command(command.clone()).to_json());
    }
}

/// The WebSocket URL of the bridge endpoint of a server URL.
pub fn bridge_url(server: &str) -> anyhow::Result<String> {
    let base = server.trim_end_matches('/');
    let ws = if let Some(rest) = base.strip_prefix("http://") {
        format!("ws://{rest}")
    } else if let Some(rest) = base.strip_prefix("https://") {
        format!("wss://{rest}")
    } else if base.starts_with("ws://") || base.starts_with("wss://") {
        base.to_string()
    } else {
        anyhow::bail!("--server must be an http:// or https:// URL, got '{server}'");
    };
    Ok(format!("{ws}/api/v1/bridge"))
}

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// How a session ended.
enum Ended {
    /// Everything the source gave is acked.
    Drained,
    /// Reconnect (the link failed, or the next boot's messages are due).
    Reconnect(String),
    /// The server refused the device (revoked or unknown token): stop.
    Refused(String),
}

/// What the link task works with: the spool, the edge's messages, the way back to the
/// edge, and what job the edge holds (for hello).
pub struct Link {
    /// The spool.
    pub spool: Spool,
    /// The edge's messages.
    pub messages: mpsc::UnboundedReceiver<FromEdge>,
    /// To the edge.
    pub edge: crate::edge::Inlet,
    /// The job the edge holds.
    pub claim: Arc<Mutex<Option<HeldJob>>>,
}

/// The dead spot, as instants.
#[derive(Debug, Clone, Copy)]
struct DipWindow {
    from: tokio::time::Instant,
    until: tokio::time::Instant,
}

impl DipWindow {
    fn covers(&self, now: tokio::time::Instant) -> bool {
        now >= self.from && now < self.until
    }
}

/// The dead spot asked for, placed once the drive begins.
#[derive(Debug, Clone, Copy)]
struct DeadSpot {
    planned: Option<Dip>,
    window: Option<DipWindow>,
}

impl DeadSpot {
    /// A message was read: the first one places the window.
    fn reading(&mut self) {
        if self.window.is_none()
            && let Some(d) = self.planned
        {
            let from = tokio::time::Instant::now() + d.at;
            self.window = Some(DipWindow {
                from,
                until: from + d.length,
            });
        }
    }

    /// The window, while it has not ended.
    fn ahead(&self) -> Option<DipWindow> {
        self.window
            .filter(|d| d.until > tokio::time::Instant::now())
    }
}

/// Takes what the edge hands on: a message into the spool, what to keep, the end.
fn take(
    spool: &mut Spool,
    item: Option<FromEdge>,
    source_done: &mut bool,
    dip: &mut DeadSpot,
) -> anyhow::Result<()> {
    match item {
        Some(FromEdge::Message(p)) => {
            dip.reading();
            spool.store(&p)
        }
        Some(FromEdge::Retain(r)) => spool.retain(r),
        Some(FromEdge::SourceEnded) | None => {
            *source_done = true;
            Ok(())
        }
    }
}

/// Streams every message to the server until the source ends and all is acked.
pub async fn run(config: ClientConfig, link: Link) -> anyhow::Result<()> {
    let Link {
        mut spool,
        messages: mut readings,
        edge,
        claim,
    } = link;
    let mut protocol = config.protocol;
    let mut dip = DeadSpot {
        planned: config.dip,
        window: None,
    };
    // Several servers, comma-separated: the next is tried whenever a connection fails.
    let urls = config
        .server
        .split(',')
        .map(|s| bridge_url(s.trim()))
        .collect::<anyhow::Result<Vec<_>>>()?;
    for url in &urls {
        crate::link::check(url, config.trusted_link)?;
    }
    let mut at = 0;
    let mut source_done = false;
    let mut failures: u32 = 0;
    let mut drain_deadline: Option<tokio::time::Instant> = None;
    loop {
        if source_done && spool.pending_len() == 0 {
            return Ok(());
        }
        if source_done && drain_deadline.is_none() {
            drain_deadline = Some(tokio::time::Instant::now() + config.drain_timeout);
        }
        if drain_deadline.is_some_and(|d| tokio::time::Instant::now() >= d) {
            anyhow::bail!(
                "{} messages were not acknowledged in time; they stay in the spool",
                spool.pending_len()
            );
        }
        if let Some(window) = dip.ahead()
            && window.covers(tokio::time::Instant::now())
        {
            tracing::warn!("in a dead spot: no link until it ends");
            loop {
                tokio::select! {
                    () = tokio::time::sleep_until(window.until) => break,
                    item = readings.recv(), if !source_done => take(&mut spool, item, &mut source_done, &mut dip)?,
                }
            }
        }
        let url = &urls[at % urls.len()];
        match connect(url, &config.token, &config.tls).await {
            Ok(socket) => {
                let mut ends = Ends {
                    spool: &mut spool,
                    readings: &mut readings,
                    source_done: &mut source_done,
                    edge: &edge,
                    claim: &claim,
                    dip: &mut dip,
                    protocol: &mut protocol,
                };
                match session(&config, socket, &mut ends, drain_deadline).await {
                    Ok(Ended::Drained) => return Ok(()),
                    Ok(Ended::Refused(why)) => {
                        anyhow::bail!("the server refused this device: {why}")
                    }
                    Ok(Ended::Reconnect(why)) => {
                        tracing::info!("reconnecting: {why}");
                        failures = 0;
                        continue;
                    }
                    Err(e) => tracing::warn!("connection lost: {e:#}"),
                }
            }
            Err(e) => {
                let _ = edge.send(ToEdge::Unreachable);
                if refused_token(&e) {
                    anyhow::bail!("the server refused the device token (401): check --token");
                }
                let text = format!("{e:#}");
                // Only words the warning: rustls carries webpki's reason as text here.
                let hint = if text.contains("CaUsedAsEndEntity") {
                    " (the server's certificate is marked as an authority: make it with \
                     basicConstraints CA:FALSE, see docs/security.md)"
                } else {
                    ""
                };
                tracing::warn!("cannot connect to {url}: {text}{hint}");
            }
        }
        failures += 1;
        at += 1;
        // Jittered exponential backoff, spooling whatever the source sends meanwhile.
        let base = Duration::from_millis(200).saturating_mul(2u32.saturating_pow(failures.min(10)));
        let wait = base
            .min(config.max_backoff)
            .mul_f64(rand::rng().random_range(0.5..1.0));
        let until = tokio::time::Instant::now() + wait;
        loop {
            tokio::select! {
                () = tokio::time::sleep_until(until) => break,
                item = readings.recv(), if !source_done => take(&mut spool, item, &mut source_done, &mut dip)?,
            }
        }
    }
}

/// What a session works on.
struct Ends<'a> {
    spool: &'a mut Spool,
    readings: &'a mut mpsc::UnboundedReceiver<FromEdge>,
    source_done: &'a mut bool,
    edge: &'a crate::edge::Inlet,
    claim: &'a Arc<Mutex<Option<HeldJob>>>,
    dip: &'a mut DeadSpot,
    /// The protocol hello asks for: the configured one, or 1 once a server said it
    /// speaks no other.
    protocol: &'a mut u32,
}

/// Completes at `at`, or never.
async fn sleep_until_some(at: Option<tokio::time::Instant>) {
    match at {
        Some(at) => tokio::time::sleep_until(at).await,
        None => std::future::pending().await,
    }
}

async fn connect(
    url: &str,
    token: &str,
    tls: &std::sync::Arc<rustls::ClientConfig>,
) -> anyhow::Result<Socket> {
    let mut request = url.into_client_request()?;
    request.headers_mut().insert(
        "authorization",
        HeaderValue::from_str(&format!("Bearer {token}"))?,
    );
    let (socket, _) = tokio::time::timeout(
        Duration::from_secs(10),
        tokio_tungstenite::connect_async_tls_with_config(
            request,
            None,
            true,
            Some(tokio_tungstenite::Connector::Rustls(tls.clone())),
        ),
    )
    .await
    .map_err(|_| anyhow::anyhow!("timed out"))??;
    Ok(socket)
}

/// Says hello on a new connection and waits for the welcome: answers the highest seq of
/// `boot` the server has stored, or how the session ended before it began.
async fn greet(
    config: &ClientConfig,
    socket: &mut Socket,
    boot: &str,
    claim: &Arc<Mutex<Option<HeldJob>>>,
    edge: &crate::edge::Inlet,
    protocol: &mut u32,
) -> anyhow::Result<Result<u64, Ended>> {
    let job = match *protocol {
        PROTOCOL_EDGE => claim.lock().unwrap_or_else(|e| e.into_inner()).clone(),
        _ => None,
    };
    let hello = BridgeMessage::Hello(Hello {
        protocol: *protocol,
        boot: boot.to_string(),
        sensors: config.sensors.clone(),
        job,
    });
    socket.send(Message::text(hello.to_json())).await?;
    loop {
        let frame = tokio::time::timeout(Duration::from_secs(10), socket.next())
            .await
            .map_err(|_| anyhow::anyhow!("no welcome within 10 s"))?;
        match frame {
            Some(Ok(Message::Text(text))) => match serde_json::from_str::<ServerMessage>(&text) {
                Ok(ServerMessage::Welcome {
                    last_seq, protocol, ..
                }) => {
                    let _ = edge.send(ToEdge::Protocol(protocol));
                    return Ok(Ok(last_seq));
                }
                Ok(ServerMessage::Error(e))
                    if e.code == ErrorCode::UnsupportedProtocol && *protocol == PROTOCOL_EDGE =>
                {
                    // A server from before the job on the implement: the rate comes from it.
                    *protocol = PROTOCOL_VERSION;
                    let _ = edge.send(ToEdge::Protocol(PROTOCOL_VERSION));
                    return Ok(Err(Ended::Reconnect(format!("{e}; speaking protocol 1"))));
                }
                Ok(ServerMessage::Error(e)) => anyhow::bail!("the server refused hello: {e}"),
                _ => continue,
            },
            Some(Ok(Message::Close(frame))) => {
                return Ok(Err(Ended::Reconnect(format!(
                    "closed before welcome: {frame:?}"
                ))));
            }
            Some(Ok(_)) => continue,
            Some(Err(e)) => return Err(e.into()),
            None => anyhow::bail!("closed before welcome"),
        }
    }
}

/// What a session's messages from the server go to.
struct Seen<'a> {
    spool: &'a mut Spool,
    boot: &'a str,
    edge: &'a crate::edge::Inlet,
    /// A job's binary frames so far, before the `job` notice naming their length.
    job_bytes: &'a mut Vec<u8>,
}

impl Seen<'_> {
    /// Takes one message from the server: acks move the window on (`acked`, `sent`),
    /// commands, jobs, notices and presses go to the edge. Answers how the session
    /// ends, when a message ends it.
    fn message(
        self,
        message: ServerMessage,
        acked: &mut u64,
        sent: &mut u64,
    ) -> anyhow::Result<Option<Ended>> {
        match message {
            ServerMessage::Ack { seq } => {
                *acked = (*acked).max(seq);
                *sent = (*sent).max(*acked);
                self.spool.ack(self.boot, seq)?;
            }
            ServerMessage::Command(c) => {
                let _ = self.edge.send(ToEdge::Command(c));
            }
            ServerMessage::Job(notice) => match notice.bytes {
                Some(bytes) if bytes == self.job_bytes.len() as u64 => {
                    let _ = self.edge.send(ToEdge::Job(std::mem::take(self.job_bytes)));
                }
                Some(bytes) => {
                    tracing::warn!(
                        "a job of {bytes} bytes came as {} bytes: dropped, it is sent again on reconnecting",
                        self.job_bytes.len()
                    );
                    self.job_bytes.clear();
                    return Ok(Some(Ended::Reconnect("a job came cut short".into())));
                }
                None => {
                    self.job_bytes.clear();
                    let _ = self.edge.send(ToEdge::Notice(notice));
                }
            },
            ServerMessage::Press(press) => {
                let _ = self.edge.send(ToEdge::Press(press));
            }
            ServerMessage::Error(e) => tracing::warn!("the server says: {e}"),
            ServerMessage::Welcome { .. } => {}
        }
        Ok(None)
    }
}

async fn session(
    config: &ClientConfig,
    mut socket: Socket,
    ends: &mut Ends<'_>,
    drain_deadline: Option<tokio::time::Instant>,
) -> anyhow::Result<Ended> {
    let Ends {
        spool,
        readings,
        source_done,
        edge,
        claim,
        dip,
        protocol,
    } = ends;
    let boot = spool.next_boot();
    let last_seq = match greet(config, &mut socket, &boot, claim, edge, protocol).await? {
        Ok(last_seq) => last_seq,
        Err(ended) => return Ok(ended),
    };
    spool.ack(&boot, last_seq)?;
    tracing::info!(boot, last_seq, pending = spool.pending_len(), "connected");
    // Everything pending of this boot goes out in order, at most WINDOW unacked and at
    // most MAX_RATE a second, whether it is a resend or new.
    let (mut sent, mut acked) = (last_seq, last_seq);
    let mut pace = Pace::new();
    let mut check = tokio::time::interval(Duration::from_millis(200));
    // A job comes in binary frames, then a `job` notice naming its length.
    let mut job_bytes: Vec<u8> = Vec::new();
    loop {
        // Placed by the drive's first reading, which may come during this session.
        let dip_window = dip.ahead();
        let mut waiting = false;
        while sent - acked < WINDOW {
            let Some((seq, frame)) = spool
                .pending_of(&boot, sent)
                .next()
                .map(|p| (p.seq, p.frame.clone()))
            else {
                break;
            };
            if !pace.take() {
                waiting = true;
                break;
            }
            socket.send(Message::text(frame)).await?;
            sent = seq;
        }
        tokio::select! {
            item = readings.recv(), if !**source_done => take(spool, item, source_done, dip)?,
            () = tokio::time::sleep_until(pace.next()), if waiting => {}
            () = sleep_until_some(dip_window.map(|d| d.from)) => {
                let until = dip_window.map_or_else(tokio::time::Instant::now, |d| d.until);
                tracing::warn!("in a dead spot: the link is silent until it ends");
                // Nothing read or written: the connection stalls, as in a field's dip.
                loop {
                    tokio::select! {
                        () = tokio::time::sleep_until(until) => break,
                        item = readings.recv(), if !**source_done => take(spool, item, source_done, dip)?,
                    }
                }
                return Ok(Ended::Reconnect("out of the dead spot".into()));
            }
            frame = socket.next() => match frame {
                Some(Ok(Message::Text(text))) => {
                    let server = serde_json::from_str::<ServerMessage>(&text);
                    let Ok(message) = server else { continue };
                    let seen = Seen { spool, boot: &boot, edge, job_bytes: &mut job_bytes };
                    if let Some(ended) = seen.message(message, &mut acked, &mut sent)? {
                        return Ok(ended);
                    }
                }
                Some(Ok(Message::Binary(bytes))) => {
                    if job_bytes.len() + bytes.len() > MAX_JOB_BYTES {
                        tracing::warn!("a job larger than {} MiB: refused", MAX_JOB_BYTES >> 20);
                        job_bytes = Vec::new();
                    } else {
                        job_bytes.extend_from_slice(&bytes);
                    }
                }
                Some(Ok(Message::Close(frame))) => {
                    let (code, reason) = frame
                        .map(|f| (u16::from(f.code), f.reason.to_string()))
                        .unwrap_or((1005, String::new()));
                    if Close::of_frame(code, &reason) == Some(Close::Revoked) {
                        return Ok(Ended::Refused(format!("{code} {reason}")));
                    }
                    return Ok(Ended::Reconnect(format!("the server closed: {code} {reason}")));
                }
                Some(Ok(_)) => {}
                Some(Err(e)) => return Err(e.into()),
                None => return Ok(Ended::Reconnect("the connection ended".into())),
            },
            _ = check.tick() => {
                if spool.pending_len() == 0 && **source_done {
                    let _ = socket.close(None).await;
                    return Ok(Ended::Drained);
                }
                if boot != spool.boot() && spool.pending_of(&boot, 0).next().is_none() {
                    let _ = socket.close(None).await;
                    return Ok(Ended::Reconnect("on to the next boot epoch".into()));
                }
                if drain_deadline.is_some_and(|d| tokio::time::Instant::now() >= d) {
                    return Ok(Ended::Reconnect("drain timeout".into()));
                }
            }
        }
    }
}

/// Whether connecting failed because the server refused the device token: its answer
/// to the upgrade was 401.
fn refused_token(e: &anyhow::Error) -> bool {
    use tokio_tungstenite::tungstenite::Error;
    matches!(e.downcast_ref::<Error>(), Some(Error::Http(response)) if response.status() == 401)
}
