//! Many bridges at once: each a WebSocket streaming samples at a rate (or as fast as
//! acks allow), timing every ack and command against the send of the message it answers.

use anyhow::Context;
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::Mutex;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// Messages in flight per bridge when streaming as fast as acks allow.
pub const WINDOW: usize = 64;

/// Latencies, in microseconds.
#[derive(Debug, Default, Clone)]
pub struct Samples(pub Vec<u64>);

impl Samples {
    /// The quantile `q` in milliseconds (NaN when empty).
    pub fn quantile(&mut self, q: f64) -> f64 {
        if self.0.is_empty() {
            return f64::NAN;
        }
        self.0.sort_unstable();
        let i = ((self.0.len() - 1) as f64 * q).round() as usize;
        self.0[i] as f64 / 1000.0
    }
}

/// One run's figures.
#[derive(Debug, Default, Clone)]
pub struct Figures {
    /// Messages sent.
    pub sent: u64,
    /// Messages acked.
    pub acked: u64,
    /// Error frames received.
    pub errors: u64,
    /// How long the run took.
    pub seconds: f64,
    /// Ack latency of each message.
    pub ack: Samples,
    /// Latency of each command that changed something, from the send of the message it
    /// names (the once-a-second repeats are not counted).
    pub command: Samples,
}

impl Figures {
    /// Messages acked a second.
    pub fn rate(&self) -> f64 {
        self.acked as f64 / self.seconds.max(1e-9)
    }

    /// The report line.
    pub fn report(&mut self, name: &str) -> String {
        format!(
            "{name}: {} sent, {} acked in {:.1} s = {:.0} msg/s; ack latency p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; \
             command latency p50 {:.2} ms, p99 {:.2} ms ({} commands); {} error frames",
            self.sent,
            self.acked,
            self.seconds,
            self.rate(),
            self.ack.quantile(0.5),
            self.ack.quantile(0.99),
            self.ack.quantile(1.0),
            self.command.quantile(0.5),
            self.command.quantile(0.99),
            self.command.0.len(),
            self.errors
        )
    }
}

/// The server's resident memory, KiB, from /proc.
pub fn rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

/// The CPU time the server has used, user and system, in seconds, from /proc: its
/// `utime` and `stime` in clock ticks, which Linux reports at 100 a second (`USER_HZ`).
pub fn cpu_seconds(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // After the command's name in parentheses, which may hold spaces: state is field 3,
    // utime field 14 and stime field 15.
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks = |i: usize| fields.get(i)?.parse::<u64>().ok();
    Some((ticks(11)? + ticks(12)?) as f64 / 100.0)
}

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// The sockets' buffers, on both ends: the server's own for a bridge (4 KiB each way).
/// tungstenite's default read buffer is 128 KiB, and it clears the unused part on every
/// read: with it, this client and the echo baseline spent a third of the machine's two
/// cores in `memset` at 1,000 bridges, and the server's acks waited for a core.
fn socket_config() -> tokio_tungstenite::tungstenite::protocol::WebSocketConfig {
    tokio_tungstenite::tungstenite::protocol::WebSocketConfig::default()
        .read_buffer_size(4 * 1024)
        .write_buffer_size(4 * 1024)
}

async fn connect(url: &str, token: Option<&str>, boot: &str) -> anyhow::Result<Socket> {
    let mut request = url.into_client_request()?;
    if let Some(token) = token {
        request
            .headers_mut()
            .insert("authorization", format!("Bearer {token}").parse()?);
    }
    let (mut ws, _) =
        tokio_tungstenite::connect_async_with_config(request, Some(socket_config()), true).await?;
    let hello =
        json!({"type": "hello", "protocol": 1, "boot": boot, "sensors": ["encoder", "proximity"]});
    ws.send(Message::text(hello.to_string())).await?;
    // The server answers welcome; the echo baseline echoes the hello.
    ws.next().await.context("no answer to hello")??;
    Ok(ws)
}

/// Streams from one bridge until `until`, its first sample `phase` of a period after
/// the start, recording latencies into `figures`.
async fn stream(
    mut ws: Socket,
    hz: f64,
    phase: f64,
    until: Instant,
    figures: Arc<Mutex<Figures>>,
) -> anyhow::Result<()> {
    let mut sent_at: VecDeque<(u64, Instant)> = VecDeque::new();
    let mut send_times: BTreeMap<u64, Instant> = BTreeMap::new();
    let mut seq = 0u64;
    let mut last_command: Option<Value> = None;
    let mut local = Figures::default();
    let period = (hz > 0.0).then(|| Duration::from_secs_f64(1.0 / hz));
    let mut next_send = Instant::now() + period.map_or(Duration::ZERO, |p| p.mul_f64(phase));
    loop {
        let now = Instant::now();
        let may_send = now < until
            && match period {
                Some(_) => now >= next_send,
                None => sent_at.len() < WINDOW,
            };
        if may_send {
            seq += 1;
            // About 2.5 m/s at any rate: 0.25 m of wheel a sample at 10 Hz.
            let metres = seq as f64 * 2.5 / hz.max(10.0);
            let revs = metres / (std::f64::consts::PI * 0.62);
            let frame = json!({"type": "sample", "seq": seq, "t_ms": (seq as f64 * 1000.0 / hz.max(10.0)) as u64,
                "counts": {"encoder": (revs * 360.0) as u32, "proximity": (revs * 30.0) as u32}});
            let at = Instant::now();
            ws.send(Message::text(frame.to_string())).await?;
            sent_at.push_back((seq, at));
            send_times.insert(seq, at);
            local.sent += 1;
            if let Some(p) = period {
                next_send += p;
            }
            continue;
        }
        if now >= until && sent_at.is_empty() {
            break;
        }
        let wait = match (period, now < until) {
            (Some(_), true) => next_send.saturating_duration_since(now),
            _ => Duration::from_secs(5),
        };
        let frame = match tokio::time::timeout(wait, ws.next()).await {
            Err(_) if now >= until => break,
            Err(_) => continue,
            Ok(None) => break,
            Ok(Some(frame)) => frame?,
        };
        let Message::Text(text) = frame else { continue };
        let value: Value = serde_json::from_str(&text).unwrap_or(Value::Null);
        let received = Instant::now();
        match value["type"].as_str() {
            // The server's ack covers everything up to seq; the echo answers each frame.
            Some("ack") | Some("sample") => {
                let upto = value["seq"].as_u64().unwrap_or(0);
                while let Some(&(s, at)) = sent_at.front() {
                    if s > upto {
                        break;
                    }
                    sent_at.pop_front();
                    local.acked += 1;
                    local
                        .ack
                        .0
                        .push(received.duration_since(at).as_micros() as u64);
                }
            }
            Some("command") => {
                // Only a command that changes something answers its message; the same
                // command again is the once-a-second repeat.
                let mut content = value.clone();
                content["seq"] = Value::Null;
                if last_command.as_ref() == Some(&content) {
                    continue;
                }
                last_command = Some(content);
                if let Some(at) = value["seq"].as_u64().and_then(|s| send_times.get(&s)) {
                    local
                        .command
                        .0
                        .push(received.duration_since(*at).as_micros() as u64);
                }
            }
            Some("error") => local.errors += 1,
            _ => {}
        }
        // Keep only what a later command could still answer.
        while send_times.len() > 4096 {
            send_times.pop_first();
        }
    }
    let _ = ws.close(None).await;
    let mut all = figures.lock().await;
    all.sent += local.sent;
    all.acked += local.acked;
    all.errors += local.errors;
    all.ack.0.extend(local.ack.0);
    all.command.0.extend(local.command.0);
    Ok(())
}

/// A fraction in [0, 1) that differs between bridges, without a random generator: the
/// local port of the bridge's socket.
fn rand_fraction(ws: &Socket) -> f64 {
    let port = match ws.get_ref() {
        tokio_tungstenite::MaybeTlsStream::Plain(tcp) => {
            tcp.local_addr().map(|a| a.port()).unwrap_or(0)
        }
        _ => 0,
    };
    f64::from(port.wrapping_mul(40_503) % 1000) / 1000.0
}

/// Connected bridges, ready to stream.
pub struct Bridges {
    sockets: Vec<Socket>,
    /// When in its period each bridge sends, as a fraction of it: bridges start at
    /// different moments, as a fleet would.
    phases: Vec<f64>,
}

impl Bridges {
    /// Connects one bridge per token (`None`: no token, for the echo baseline).
    pub async fn connect(
        url: &str,
        tokens: &[Option<String>],
        boot: &str,
    ) -> anyhow::Result<Bridges> {
        Bridges::connect_to(&[url.to_string()], tokens, boot).await
    }

    /// [`Bridges::connect`], bridge `i` to `urls[i % urls.len()]`.
    pub async fn connect_to(
        urls: &[String],
        tokens: &[Option<String>],
        boot: &str,
    ) -> anyhow::Result<Bridges> {
        let mut sockets = Vec::with_capacity(tokens.len());
        for (i, token) in tokens.iter().enumerate() {
            let url = &urls[i % urls.len()];
            sockets.push(
                connect(url, token.as_deref(), &format!("{boot}-{i}"))
                    .await
                    .with_context(|| format!("bridge {i}"))?,
            );
        }
        let phases = sockets.iter().map(rand_fraction).collect();
        Ok(Bridges { sockets, phases })
    }

    /// When in its period each bridge sends.
    pub fn phases(&self) -> Vec<f64> {
        self.phases.clone()
    }

    /// The same bridges, sending at `phases` instead: two measurements compared with each
    /// other then meet the same coincidences of bridges sending together.
    pub fn with_phases(mut self, phases: Vec<f64>) -> Bridges {
        assert_eq!(phases.len(), self.sockets.len(), "a phase for each bridge");
        self.phases = phases;
        self
    }

    /// Streams from every bridge at `hz` (0: as fast as acks allow) for `duration`.
    pub async fn stream(self, hz: f64, duration: Duration) -> anyhow::Result<Figures> {
        let figures = Arc::new(Mutex::new(Figures::default()));
        let start = Instant::now();
        let until = start + duration;
        let mut tasks = tokio::task::JoinSet::new();
        for (ws, phase) in self.sockets.into_iter().zip(self.phases) {
            tasks.spawn(stream(ws, hz, phase, until, figures.clone()));
        }
        while let Some(done) = tasks.join_next().await {
            done??;
        }
        let mut figures = Arc::try_unwrap(figures)
            .map_err(|_| anyhow::anyhow!("figures still shared"))?
            .into_inner();
        figures.seconds = start.elapsed().as_secs_f64();
        Ok(figures)
    }
}

/// A bare WebSocket echo server on loopback: the ceiling of the socket layer alone.
pub async fn echo_server() -> anyhow::Result<String> {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let address = listener.local_addr()?;
    tokio::spawn(async move {
        while let Ok((tcp, _)) = listener.accept().await {
            let _ = tcp.set_nodelay(true);
            tokio::spawn(async move {
                let Ok(mut ws) =
                    tokio_tungstenite::accept_async_with_config(tcp, Some(socket_config())).await
                else {
                    return;
                };
                while let Some(Ok(message)) = ws.next().await {
                    if message.is_text() && ws.send(message).await.is_err() {
                        break;
                    }
                }
            });
        }
    });
    Ok(format!("ws://{address}"))
}
