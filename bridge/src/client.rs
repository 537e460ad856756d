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
use wheelgrid_core::wire::{BridgeMessage, Command, Hello, PROTOCOL_VERSION, ServerMessage};

/// Where and how to connect.
#[derive(Debug, Clone)]
pub struct ClientConfig {
    /// The server's base URL (`http://farm-pc:8080`).
    pub server: String,
    /// The device token.
    pub token: String,
    /// The sensor names sent in hello.
    pub sensors: Vec<String>,
    /// After the source ends, how long to wait for the last acks.
    pub drain_timeout: Duration,
    /// The longest wait between reconnection attempts.
    pub max_backoff: Duration,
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
    let url = bridge_url(&config.server)?;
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
        match connect(&url, &config.token).await {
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
                tracing::warn!("cannot connect to {url}: {text}");
            }
        }
        failures += 1;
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

async fn connect(url: &str, token: &str) -> anyhow::Result<Socket> {
    let mut request = url.into_client_request()?;
    request.headers_mut().insert(
        "authorization",
        HeaderValue::from_str(&format!("Bearer {token}"))?,
    );
    let (socket, _) = tokio::time::timeout(
        Duration::from_secs(10),
        tokio_tungstenite::connect_async(request),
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
    let resend: Vec<String> = spool
        .pending_of(&boot, last_seq)
        .map(|p| p.frame.clone())
        .collect();
    for frame in resend {
        socket.send(Message::text(frame)).await?;
    }
    let mut check = tokio::time::interval(Duration::from_millis(200));
    loop {
        tokio::select! {
            reading = readings.recv(), if !*source_done => match reading {
                Some(r) => {
                    if let Some(p) = spool.push(&r)?
                        && p.boot == boot
                    {
                        socket.send(Message::text(p.frame)).await?;
                    }
                }
                None => *source_done = true,
            },
            frame = socket.next() => match frame {
                Some(Ok(Message::Text(text))) => match serde_json::from_str::<ServerMessage>(&text) {
                    Ok(ServerMessage::Ack { seq }) => spool.ack(&boot, seq)?,
                    Ok(ServerMessage::Command(c)) => sink.command(&c),
                    Ok(ServerMessage::Error(e)) => tracing::warn!("the server says: {e}"),
                    Ok(ServerMessage::Welcome { .. }) | Err(_) => {}
                },
                Some(Ok(Message::Close(frame))) => {
                    let reason = frame.map(|f| format!("{} {}", u16::from(f.code), f.reason)).unwrap_or_default();
                    if reason.starts_with("1008") && reason.contains("revoked") {
                        return Ok(Ended::Refused(reason));
                    }
                    return Ok(Ended::Reconnect(format!("the server closed: {reason}")));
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
