//! The bridge's connection to the server: hello, resend what was not acked, stream,
//! reconnect with jittered backoff, and hand rate commands to the controller.

use crate::line::Reading;
use crate::spool::Spool;
use futures_util::{SinkExt, StreamExt};
use rand::Rng as _;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use wheelgrid_core::wire::{BridgeMessage, Close, Command, Hello, PROTOCOL_VERSION, ServerMessage};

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
}

/// Takes each rate command the server sends.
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

/// Streams every reading to the server until the source ends and all is acked.
pub async fn run(
    config: ClientConfig,
    mut spool: Spool,
    mut readings: mpsc::Receiver<Reading>,
    sink: &mut dyn CommandSink,
) -> anyhow::Result<()> {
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
        let url = &urls[at % urls.len()];
        match connect(url, &config.token, &config.tls).await {
            Ok(socket) => {
                match session(
                    &config,
                    socket,
                    &mut spool,
                    &mut readings,
                    &mut source_done,
                    sink,
                    drain_deadline,
                )
                .await
                {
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
                let text = format!("{e:#}");
                if text.contains("401") {
                    anyhow::bail!("the server refused the device token (401): check --token");
                }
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
                reading = readings.recv(), if !source_done => match reading {
                    Some(r) => { spool.push(&r)?; }
                    None => source_done = true,
                },
            }
        }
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

async fn session(
    config: &ClientConfig,
    mut socket: Socket,
    spool: &mut Spool,
    readings: &mut mpsc::Receiver<Reading>,
    source_done: &mut bool,
    sink: &mut dyn CommandSink,
    drain_deadline: Option<tokio::time::Instant>,
) -> anyhow::Result<Ended> {
    let boot = spool.next_boot();
    let hello = BridgeMessage::Hello(Hello {
        protocol: PROTOCOL_VERSION,
        boot: boot.clone(),
        sensors: config.sensors.clone(),
    });
    socket.send(Message::text(hello.to_json())).await?;
    let last_seq = loop {
        let frame = tokio::time::timeout(Duration::from_secs(10), socket.next())
            .await
            .map_err(|_| anyhow::anyhow!("no welcome within 10 s"))?;
        match frame {
            Some(Ok(Message::Text(text))) => match serde_json::from_str::<ServerMessage>(&text) {
                Ok(ServerMessage::Welcome { last_seq, .. }) => break last_seq,
                Ok(ServerMessage::Error(e)) => anyhow::bail!("the server refused hello: {e}"),
                _ => continue,
            },
            Some(Ok(Message::Close(frame))) => {
                return Ok(Ended::Reconnect(format!(
                    "closed before welcome: {frame:?}"
                )));
            }
            Some(Ok(_)) => continue,
            Some(Err(e)) => return Err(e.into()),
            None => anyhow::bail!("closed before welcome"),
        }
    };
    spool.ack(&boot, last_seq)?;
    tracing::info!(boot, last_seq, pending = spool.pending_len(), "connected");
    // Everything pending of this boot goes out in order, at most WINDOW unacked and at
    // most MAX_RATE a second, whether it is a resend or new.
    let (mut sent, mut acked) = (last_seq, last_seq);
    let mut pace = Pace::new();
    let mut check = tokio::time::interval(Duration::from_millis(200));
    loop {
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
            reading = readings.recv(), if !*source_done => match reading {
                Some(r) => {
                    spool.push(&r)?;
                }
                None => *source_done = true,
            },
            () = tokio::time::sleep_until(pace.next()), if waiting => {}
            frame = socket.next() => match frame {
                Some(Ok(Message::Text(text))) => match serde_json::from_str::<ServerMessage>(&text) {
                    Ok(ServerMessage::Ack { seq }) => {
                        acked = acked.max(seq);
                        sent = sent.max(acked);
                        spool.ack(&boot, seq)?;
                    }
                    Ok(ServerMessage::Command(c)) => sink.command(&c),
                    Ok(ServerMessage::Error(e)) => tracing::warn!("the server says: {e}"),
                    Ok(ServerMessage::Welcome { .. }) | Err(_) => {}
                },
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
                if spool.pending_len() == 0 && *source_done {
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
