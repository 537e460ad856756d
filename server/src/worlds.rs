//! The two worlds of a server, which share no thread: the live one and the office.
//!
//! **The live world** is the runtime the server is started on (the binary's, or a test's):
//! it accepts every connection, so every socket is registered with its I/O driver; it
//! runs the bridges' WebSocket sessions, the leases and the upkeep, beside the log
//! writer's own thread. The runtime's workers run at normal priority, the log writer
//! under the real-time policy ([`LivePriority`]) where the system allows it.
//!
//! **The office world** is [`Office`], a runtime of [`OFFICE_THREADS`] threads at the
//! lowest CPU priority the process may give (the idle policy, `SCHED_IDLE`), the same as
//! the office work threads of [`crate::offload`]. Every connection's HTTP is served there:
//! the TLS handshake, parsing requests, the pages, the API, live feeds, downloads and
//! uploads, and writing their answers. A request for the bridge's WebSocket is answered
//! there too (it is one small request a connection); its session is then handed to the
//! live world ([`crate::api::bridge`]) and never touches an office thread again. Under
//! load the operating system gives the live world the cores first and the office what
//! is left, however many office requests are under way.
//!
//! Why the log writer is real-time: the idle policy alone does not keep the office out of
//! its way. Measured, its wake-ups waited behind office threads busy in their own code
//! until the next timer tick, up to 4.5 ms (which fits the kernel's fair scheduler
//! holding back a woken thread that has run more than its share, as a log writer that
//! has just committed a batch has). A real-time thread is run the moment it wakes. The
//! runtime's workers stay at normal priority: raised too, they answered each frame alone
//! and took twice the CPU a message at the ingest ceiling (docs/benchmarks.md, "The log
//! writer at real-time priority").
//!
//! What stays shared, and why, is in docs/benchmarks.md: the live world's I/O driver
//! wakes the office's sockets (one readiness event, no work), and the database pools,
//! whose connections are used from both.

use tokio::runtime::{Handle, Runtime};

/// Threads of the office runtime: as many as the build machine has cores, so office
/// answers go on while one is busy, and at the lowest priority, so they cannot take a
/// core the live world wants.
pub(crate) const OFFICE_THREADS: usize = 2;

/// The office runtime of one server ([`crate::AppState::office`]): stopped when the last
/// of the server's state is dropped.
#[derive(Debug)]
pub(crate) struct Office {
    runtime: Option<Runtime>,
}

impl Office {
    /// Starts the office runtime's threads.
    pub(crate) fn start() -> anyhow::Result<Office> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(OFFICE_THREADS)
            .thread_name("office-http")
            .on_thread_start(lower_priority)
            .enable_all()
            .build()?;
        Ok(Office {
            runtime: Some(runtime),
        })
    }

    /// Where office work is spawned.
    pub(crate) fn handle(&self) -> Option<&Handle> {
        self.runtime.as_ref().map(Runtime::handle)
    }
}

impl Drop for Office {
    fn drop(&mut self) {
        // The last of the state may go on one of the runtime's own threads, or inside
        // another runtime, where a runtime may not be dropped: it is stopped on a thread
        // of its own, without waiting for what it still runs.
        if let Some(runtime) = self.runtime.take() {
            let _ = std::thread::Builder::new()
                .name("office-stop".into())
                .spawn(move || runtime.shutdown_background());
        }
    }
}

/// How the log writer is scheduled (`WHEELGRID_LIVE_PRIORITY`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum LivePriority {
    /// The real-time policy (`SCHED_FIFO`) at [`REALTIME_PRIORITY`], where the system
    /// allows it (root, `CAP_SYS_NICE`, or an `RLIMIT_RTPRIO` of at least 1:
    /// `LimitRTPRIO=1` under systemd); else normal priority, with a warning at the start.
    #[default]
    Realtime,
    /// Normal priority, as any other program's threads.
    Normal,
}

/// The real-time priority the log writer runs at: the lowest there is.
pub const REALTIME_PRIORITY: i32 = 1;

/// Puts the calling thread under the real-time policy (`SCHED_FIFO`) at `priority`, with
/// `SCHED_RESET_ON_FORK`: a thread it starts (a blocking pool's, a database
/// connection's) begins at normal priority, so only the threads meant to be real-time
/// are. Fails where the system refuses it (no privilege) or has no such policy.
pub fn realtime(priority: i32) -> std::io::Result<()> {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: a plain system call on the calling thread (pid 0) with a parameter
        // that lives on this stack for the call; it reads nothing else of this process.
        #[allow(unsafe_code)]
        let done = unsafe {
            libc::sched_setscheduler(0, libc::SCHED_FIFO | libc::SCHED_RESET_ON_FORK, &param)
        };
        if done == 0 {
            Ok(())
        } else {
            Err(std::io::Error::last_os_error())
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = priority;
        Err(std::io::ErrorKind::Unsupported.into())
    }
}

/// Raises the calling thread (the log writer, one a server) to [`REALTIME_PRIORITY`] when
/// `live` asks for it; a refusal is logged, and the thread runs on at normal priority.
pub(crate) fn raise(live: LivePriority) {
    if live == LivePriority::Realtime
        && let Err(e) = realtime(REALTIME_PRIORITY)
    {
        tracing::warn!(
            error = %e,
            "the log writer runs at normal priority, as the system refused it a real-time one: \
             office work may then delay bridges' acks by a few milliseconds (docs/deploy.md, \
             \"CPU priority\")"
        );
    }
}

/// Lowers the calling thread to the least CPU priority a process may give itself: the
/// idle policy (`SCHED_IDLE`), whose threads run on a core nothing else wants and give
/// it up as soon as a thread of normal priority wakes. (Niceness 19 is not enough: the
/// kernel's scheduler lets a thread finish its slice of a few milliseconds before a
/// waking one of any priority gets the core, which is what a bridge's ack waited for.)
/// Failing is harmless (some systems refuse), so it is only logged.
pub(crate) fn lower_priority() {
    use thread_priority::{
        NormalThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy,
        set_thread_priority_and_policy, thread_native_id,
    };
    let policy = ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Idle);
    if let Err(e) = set_thread_priority_and_policy(thread_native_id(), ThreadPriority::Min, policy)
    {
        tracing::debug!(error = ?e, "could not lower the office threads' priority");
    }
    off_the_first_core();
}

/// Keeps the calling thread off the first of the process's cores when it has others, so
/// office work never holds every core: a bridge's ack always finds one it can run on at
/// once. (The idle policy alone is not enough: the kernel counts a core running only
/// idle-policy threads as free, places a waking thread there, and measured here, let it
/// wait up to a tick of 4 ms while the other core sat idle.)
fn off_the_first_core() {
    #[cfg(target_os = "linux")]
    {
        use nix::sched::{CpuSet, sched_getaffinity, sched_setaffinity};
        use nix::unistd::Pid;
        let Ok(mine) = sched_getaffinity(Pid::from_raw(0)) else {
            return;
        };
        let cores: Vec<usize> = (0..CpuSet::count())
            .filter(|&i| mine.is_set(i).unwrap_or(false))
            .collect();
        let Some((_, rest)) = cores.split_first().filter(|(_, rest)| !rest.is_empty()) else {
            return;
        };
        let mut office = CpuSet::new();
        for &core in rest {
            let _ = office.set(core);
        }
        if let Err(e) = sched_setaffinity(Pid::from_raw(0), &office) {
            tracing::debug!(error = %e, "could not keep the office threads off the first core");
        }
    }
}

#[cfg(test)]
mod tests {
    /// The calling thread's scheduling policy and real-time priority, as the kernel
    /// reports them (`/proc/thread-self/stat`, fields 41 and 40).
    fn scheduled() -> (u32, u32) {
        let stat = std::fs::read_to_string("/proc/thread-self/stat").expect("stat");
        let fields: Vec<&str> = stat
            .rsplit_once(')')
            .expect("comm")
            .1
            .split_whitespace()
            .collect();
        (
            fields[38].parse().expect("policy"),
            fields[37].parse().expect("priority"),
        )
    }

    #[test]
    fn a_real_time_thread_starts_its_own_threads_at_normal_priority() {
        std::thread::spawn(|| match super::realtime(super::REALTIME_PRIORITY) {
            // Without the privilege the thread is refused and stays as it was.
            Err(e) => {
                assert_eq!(e.kind(), std::io::ErrorKind::PermissionDenied, "{e}");
                assert_eq!(scheduled(), (0, 0));
            }
            Ok(()) => {
                // SCHED_FIFO at the writer's priority; what it starts is SCHED_OTHER.
                assert_eq!(scheduled(), (1, 1));
                let child = std::thread::spawn(scheduled).join().expect("joins");
                assert_eq!(child, (0, 0));
            }
        })
        .join()
        .expect("joins");
    }

    use crate::{AppState, ServerConfig};
    use futures_util::{SinkExt as _, StreamExt as _};
    use std::time::{Duration, Instant};
    use tokio_tungstenite::tungstenite::Message;

    /// A server on a fresh SQLite file and port 0, with a device: its address, the device's
    /// token and the server's office runtime.
    async fn served(
        dir: &std::path::Path,
    ) -> (
        String,
        String,
        tokio::runtime::Handle,
        tokio_util::sync::CancellationToken,
    ) {
        let url = format!("sqlite://{}", dir.join("worlds.db").display());
        let config = ServerConfig {
            bootstrap_token: Some("worlds-test-token-0123456789abcdefghij".into()),
            ..ServerConfig::default()
        };
        let (state, _): (AppState, _) = crate::start(&url, config).await.expect("starts");
        let token = "wgd_worlds-test-device-token-0123456789";
        crate::db::devices::insert(&state.db.write, "worlds", &crate::auth::token_hash(token))
            .await
            .expect("a device");
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("port");
        let address = listener.local_addr().expect("address").to_string();
        let stop = tokio_util::sync::CancellationToken::new();
        let office = state.office.handle().expect("running").clone();
        tokio::spawn(crate::serve(
            listener,
            state,
            stop.clone().cancelled_owned(),
        ));
        (address, token.to_string(), office, stop)
    }

    /// The next frame of a type, as JSON.
    async fn next_of<S>(ws: &mut S, kind: &str) -> serde_json::Value
    where
        S: futures_util::Stream<Item = Result<Message, tokio_tungstenite::tungstenite::Error>>
            + Unpin,
    {
        loop {
            let frame = ws.next().await.expect("open").expect("a frame");
            if let Message::Text(text) = frame {
                let value: serde_json::Value = serde_json::from_str(&text).expect("JSON");
                if value["type"] == kind {
                    return value;
                }
            }
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_connected_bridge_is_acked_while_every_office_thread_is_stuck() {
        let dir = tempfile::tempdir().expect("temp dir");
        let (address, token, office, stop) = served(dir.path()).await;
        let mut request =
            tokio_tungstenite::tungstenite::client::IntoClientRequest::into_client_request(
                format!("ws://{address}/api/v1/bridge"),
            )
            .expect("request");
        request.headers_mut().insert(
            "authorization",
            format!("Bearer {token}").parse().expect("header"),
        );
        let (mut ws, _) = tokio_tungstenite::connect_async(request)
            .await
            .expect("connects");
        let hello = r#"{"type":"hello","protocol":1,"boot":"b1","sensors":["encoder"]}"#;
        ws.send(Message::text(hello)).await.expect("hello");
        next_of(&mut ws, "welcome").await;

        // Every office thread busy with work that does not yield, for three seconds.
        let stuck = Instant::now();
        for _ in 0..super::OFFICE_THREADS {
            office.spawn(async { std::thread::sleep(Duration::from_secs(3)) });
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
        // An office request waits for them...
        let health = tokio::spawn(async move {
            let mut tcp = tokio::net::TcpStream::connect(&address)
                .await
                .expect("connects");
            let get =
                format!("GET /healthz HTTP/1.1\r\nhost: {address}\r\nconnection: close\r\n\r\n");
            tokio::io::AsyncWriteExt::write_all(&mut tcp, get.as_bytes())
                .await
                .expect("sent");
            let mut answer = Vec::new();
            tokio::io::AsyncReadExt::read_to_end(&mut tcp, &mut answer)
                .await
                .expect("read");
            (
                Instant::now(),
                String::from_utf8_lossy(&answer).into_owned(),
            )
        });
        // ...while the bridge's samples are stored and acked at once.
        for seq in 1..=5u64 {
            let sample = format!(
                r#"{{"type":"sample","seq":{seq},"t_ms":{},"counts":{{"encoder":{}}}}}"#,
                seq * 100,
                seq * 10
            );
            ws.send(Message::text(sample)).await.expect("sample");
            let ack = tokio::time::timeout(Duration::from_secs(2), next_of(&mut ws, "ack"))
                .await
                .expect("acked while the office threads are stuck");
            assert_eq!(ack["seq"], seq);
        }
        let acked = Instant::now();
        assert!(
            acked < stuck + Duration::from_secs(3),
            "the five acks came before the office threads were free"
        );
        let (answered, health) = health.await.expect("joined");
        assert!(health.starts_with("HTTP/1.1 200"), "{health}");
        assert!(
            answered >= stuck + Duration::from_secs(2),
            "the office request was answered once its threads were free, not before"
        );
        stop.cancel();
    }
}
