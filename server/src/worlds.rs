//! The two worlds of a server, which share no thread: the live one and the office.
//!
//! **The live world** is the runtime the server is started on (the binary's, or a test's):
//! it accepts every connection, so every socket is registered with its I/O driver; it
//! runs the bridges' WebSocket sessions, the leases and the upkeep, beside the log
//! writer's own thread, all at normal priority.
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
            .on_thread_start(crate::offload::lower_priority)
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

#[cfg(test)]
mod tests {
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
