//! Holding the server's connections and its memory from outside (issue 24): each attack
//! reproduced against the real server and shown to hold it no longer. Clients on other
//! machines are played by other loopback addresses (`127.0.0.N`), which Linux routes to
//! this one.
//!
//! None of this touches the database, so the PostgreSQL pass of the suite skips it.

use reqwest::{Method, StatusCode};
use serde_json::json;
use std::net::{IpAddr, SocketAddr};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};
use tokio::net::TcpStream;
use wheelgrid_tests::{BOOTSTRAP, Server, memory_kb, on_postgres, send};

/// The server's address.
fn address(server: &Server) -> SocketAddr {
    server
        .base
        .trim_start_matches("http://")
        .parse()
        .expect("an address")
}

/// A connection to the server from the loopback address `127.0.0.{from}`.
async fn connect_from(server: &Server, from: u8) -> TcpStream {
    let socket = tokio::net::TcpSocket::new_v4().expect("a socket");
    let local = SocketAddr::new(IpAddr::from([127, 0, 0, from]), 0);
    socket.bind(local).expect("binding a loopback address");
    socket.connect(address(server)).await.expect("connect")
}

/// Sends `GET /healthz` on a kept-alive connection; answers the status line, or `None`
/// when the server closed the connection instead.
async fn health_on(socket: &mut TcpStream) -> Option<String> {
    let request = b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";
    socket.write_all(request).await.ok()?;
    let mut answer = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        let n = tokio::time::timeout(Duration::from_secs(30), socket.read(&mut buf))
            .await
            .expect("an answer or a close within 30 s")
            .ok()?;
        if n == 0 {
            return None;
        }
        answer.extend_from_slice(&buf[..n]);
        let text = String::from_utf8_lossy(&answer);
        if let Some((head, body)) = text.split_once("\r\n\r\n") {
            let length: usize = head
                .lines()
                .find_map(|l| {
                    l.to_ascii_lowercase()
                        .strip_prefix("content-length:")
                        .map(|v| v.trim().to_string())
                })
                .and_then(|v| v.parse().ok())
                .unwrap_or(0);
            if body.len() >= length {
                return head.lines().next().map(str::to_string);
            }
        }
    }
}

/// `n` connections from `127.0.0.{from}`, each answered once: those the server kept
/// (their status lines) and how many it closed at once.
async fn hold(server: &Server, from: u8, n: usize) -> (Vec<(TcpStream, String)>, usize) {
    let mut kept = Vec::new();
    let mut closed = 0;
    for _ in 0..n {
        let mut socket = connect_from(server, from).await;
        match health_on(&mut socket).await {
            Some(status) => kept.push((socket, status)),
            None => closed += 1,
        }
    }
    (kept, closed)
}

/// Opens the bridge's WebSocket from `127.0.0.{from}` with a device token.
async fn bridge_from(
    server: &Server,
    from: u8,
    token: &str,
) -> Result<wheelgrid_tests::Ws, String> {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let mut request = server
        .bridge_url()
        .into_client_request()
        .expect("a request");
    request.headers_mut().insert(
        "authorization",
        format!("Bearer {token}").parse().expect("a header"),
    );
    let socket = connect_from(server, from).await;
    let stream = tokio_tungstenite::MaybeTlsStream::Plain(socket);
    tokio_tungstenite::client_async(request, stream)
        .await
        .map(|(ws, _)| ws)
        .map_err(|e| e.to_string())
}

/// A bridge that says hello is welcomed.
async fn welcomed(ws: &mut wheelgrid_tests::Ws) {
    use wheelgrid_tests::ws;
    ws::say(ws, ws::hello("slots")).await;
    let welcome = ws::hear_type(ws, "welcome").await;
    assert!(welcome["device_id"].as_i64().is_some(), "{welcome}");
}

#[tokio::test]
async fn one_address_holds_its_share_and_bridges_reconnect_past_a_full_office() {
    if on_postgres() {
        return;
    }
    // 64 slots, 8 of them the bridges'; 16 per address.
    let server = Server::start_with_env(&[
        ("WHEELGRID_MAX_CONNECTIONS", "64"),
        ("WHEELGRID_CONNECTIONS_PER_ADDRESS", "16"),
    ])
    .await;
    let (_, token) = server.device("tractor").await;

    // One machine opening 40 connections keeps 16; the rest are closed at once rather
    // than left waiting in the backlog.
    // (127.0.0.1 is the tests' own client's address: the stranger is another.)
    let (stranger, closed) = hold(&server, 21, 40).await;
    assert_eq!(stranger.len(), 16, "an address holds its share");
    assert_eq!(closed, 24);
    assert!(stranger.iter().all(|(_, s)| s.starts_with("HTTP/1.1 200")));
    // Meanwhile another machine's /healthz and a bridge get in.
    let (fresh, _) = hold(&server, 9, 1).await;
    assert_eq!(fresh.len(), 1, "another address is answered");
    assert!(fresh[0].1.starts_with("HTTP/1.1 200"), "{}", fresh[0].1);
    drop(fresh);
    let mut bridge = bridge_from(&server, 10, &token)
        .await
        .expect("the bridge connects");
    welcomed(&mut bridge).await;
    drop(bridge);

    // Three more machines take the rest of the office's 56 slots.
    let mut office = Vec::new();
    for (from, n) in [(2, 16), (3, 16), (4, 8)] {
        let (kept, closed) = hold(&server, from, n).await;
        assert_eq!((kept.len(), closed), (n, 0), "from 127.0.0.{from}");
        office.extend(kept);
    }
    // The office is full: a page is told so (503), not queued...
    let (refused, _) = hold(&server, 5, 1).await;
    assert_eq!(refused.len(), 1);
    assert!(refused[0].1.starts_with("HTTP/1.1 503"), "{}", refused[0].1);
    drop(refused);
    // ...and a bridge reconnecting still gets one of its reserved slots.
    let mut bridge = bridge_from(&server, 11, &token)
        .await
        .expect("the bridge reconnects past a full office");
    welcomed(&mut bridge).await;
    println!(
        "16 of 40 kept from one address; office full with {} more; bridge welcomed",
        office.len()
    );
}

#[tokio::test]
async fn a_kept_alive_connection_trickling_requests_is_closed_after_its_lifetime() {
    if on_postgres() {
        return;
    }
    let server = Server::start_with_env(&[("WHEELGRID_CONNECTION_LIFETIME_SECS", "3")]).await;
    let mut socket = connect_from(&server, 1).await;
    let started = Instant::now();
    let mut answered = 0;
    // A request a second, within the idle limit, as a holder of slots would send them.
    while health_on(&mut socket).await.is_some() {
        answered += 1;
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "still kept after {answered} requests"
        );
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
    assert!(answered >= 2, "it was kept alive at first ({answered})");
    println!("closed after {answered} requests, {:?}", started.elapsed());
}

/// An HTTP/2 frame: its type, flags, stream and payload.
fn h2_frame(kind: u8, flags: u8, stream: u32, payload: &[u8]) -> Vec<u8> {
    let len = u32::try_from(payload.len()).expect("a small frame");
    let mut frame = len.to_be_bytes()[1..].to_vec();
    frame.extend([kind, flags]);
    frame.extend(stream.to_be_bytes());
    frame.extend(payload);
    frame
}

#[tokio::test]
async fn an_http2_connection_sending_pings_is_closed_once_idle() {
    if on_postgres() {
        return;
    }
    let server = Server::start().await;
    let mut socket = connect_from(&server, 1).await;
    // HTTP/2 without TLS (prior knowledge): the preface, empty settings, and one
    // `GET /healthz` (HPACK: :method GET, :scheme http, :path and :authority literal).
    let mut hello = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n".to_vec();
    hello.extend(h2_frame(4, 0, 0, &[]));
    let mut headers = vec![0x82, 0x86, 0x04, 8];
    headers.extend(b"/healthz");
    headers.extend([0x01, 9]);
    headers.extend(b"127.0.0.1");
    hello.extend(h2_frame(1, 0x5, 1, &headers));
    socket.write_all(&hello).await.expect("write");
    let started = Instant::now();
    let (mut reader, mut writer) = socket.into_split();
    // A PING every two seconds, as a client holding the connection would send.
    let pinger = tokio::spawn(async move {
        loop {
            tokio::time::sleep(Duration::from_secs(2)).await;
            if writer.write_all(&h2_frame(6, 0, 0, &[7; 8])).await.is_err() {
                return;
            }
        }
    });
    let mut buf = [0u8; 4096];
    let mut got = 0;
    let limit = wheelgrid_server::HEADER_READ_TIMEOUT + Duration::from_secs(50);
    loop {
        let left = limit.saturating_sub(started.elapsed());
        match tokio::time::timeout(left, reader.read(&mut buf)).await {
            Err(_) => panic!("still open after {limit:?} of PINGs"),
            Ok(Ok(0) | Err(_)) => break,
            Ok(Ok(n)) => got += n,
        }
    }
    pinger.abort();
    assert!(got > 0, "the server spoke HTTP/2 first");
    println!(
        "an idle HTTP/2 connection closed after {:?}",
        started.elapsed()
    );
}

#[tokio::test]
async fn a_user_holds_a_few_live_feeds_and_gets_them_back_when_closed() {
    if on_postgres() {
        return;
    }
    let server = Server::start().await;
    let seeded = server.seed_job(0.0).await;
    let path = format!("/api/v1/jobs/{}/live", seeded.job_id);
    let viewer = server.user_token("viewer", "viewer").await;
    let mut feeds = Vec::new();
    for _ in 0..8 {
        let feed = server
            .as_token(Method::GET, &path, &viewer)
            .send()
            .await
            .expect("an answer");
        assert_eq!(feed.status(), StatusCode::OK);
        feeds.push(feed);
    }
    let ninth = server
        .as_token(Method::GET, &path, &viewer)
        .send()
        .await
        .expect("an answer");
    assert_eq!(ninth.status(), StatusCode::TOO_MANY_REQUESTS);
    assert!(ninth.headers().contains_key("retry-after"));
    let body: serde_json::Value = ninth.json().await.expect("JSON");
    assert_eq!(body["error"]["code"], "too_many_feeds", "{body}");
    // Another user's are their own.
    let other = server
        .as_token(Method::GET, &path, BOOTSTRAP)
        .send()
        .await
        .expect("an answer");
    assert_eq!(other.status(), StatusCode::OK);
    // A closed feed gives its slot back.
    feeds.pop();
    let again = wheelgrid_tests::eventually(Duration::from_secs(30), async || {
        let feed = server.as_token(Method::GET, &path, &viewer).send().await;
        feed.is_ok_and(|f| f.status() == StatusCode::OK)
    })
    .await;
    assert!(again, "a closed feed's slot came back");
}

/// A field of 500 × 1000 cells with every cell's rate given: its prescription's JSON is
/// about 16 MB. Answers the download's path and its size.
async fn big_prescription(server: &Server) -> (String, usize) {
    let field = json!({"name": "Big", "cell_length_m": 10, "cell_width_m": 10,
        "cells_along": 1000, "cells_across": 500, "lean_deg": 0});
    let (status, body) = send(server.admin(Method::POST, "/api/v1/fields").json(&field)).await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    let id = body["id"].as_i64().expect("id");
    let mut csv = String::from("m,n,rate\n");
    for m in 1..=1000 {
        for n in 1..=500 {
            csv.push_str(&format!("{m},{n},{}\n", 100 + (m + n) % 50));
        }
    }
    let path = format!("/api/v1/fields/{id}/prescription");
    let uploaded = server
        .admin(Method::PUT, &path)
        .header("content-type", "text/csv")
        .body(csv)
        .timeout(Duration::from_secs(300))
        .send()
        .await
        .expect("an answer");
    assert_eq!(uploaded.status(), StatusCode::OK);
    let whole = server
        .admin(Method::GET, &path)
        .send()
        .await
        .expect("an answer")
        .bytes()
        .await
        .expect("the whole answer");
    assert!(whole.len() > 10_000_000, "{} bytes", whole.len());
    (path, whole.len())
}

/// Asks for `path` on a raw connection and reads only the status line's first bytes.
async fn slow_reader(server: &Server, from: u8, path: &str) -> TcpStream {
    let socket = tokio::net::TcpSocket::new_v4().expect("a socket");
    // A small receive window, so what waits for the reader waits in the server.
    socket.set_recv_buffer_size(4096).expect("a receive buffer");
    socket
        .bind(SocketAddr::new(IpAddr::from([127, 0, 0, from]), 0))
        .expect("bind");
    let mut socket = socket.connect(address(server)).await.expect("connect");
    let request = format!(
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {BOOTSTRAP}\r\n\r\n"
    );
    socket.write_all(request.as_bytes()).await.expect("write");
    let mut head = [0u8; 12];
    tokio::time::timeout(Duration::from_secs(120), socket.read_exact(&mut head))
        .await
        .expect("the answer starts within 120 s")
        .expect("read");
    assert_eq!(&head, b"HTTP/1.1 200", "{}", String::from_utf8_lossy(&head));
    socket
}

#[tokio::test]
async fn slow_readers_of_a_big_answer_share_one_copy_of_it() {
    if on_postgres() {
        return;
    }
    let server = Server::start().await;
    let pid = server.pid().expect("the server runs");
    let (path, size) = big_prescription(&server).await;
    let (before, peak_before) = memory_kb(pid);
    const READERS: usize = 20;
    let mut readers = Vec::new();
    for i in 0..READERS {
        let from = 1 + u8::try_from(i % 8).expect("a small number");
        readers.push(slow_reader(&server, from, &path).await);
    }
    // Every reader's answer is under way; what the server holds for them now stays.
    tokio::time::sleep(Duration::from_secs(2)).await;
    let (during, peak_during) = memory_kb(pid);
    let grown_kb = peak_during.saturating_sub(peak_before.max(before));
    let copy_kb = u64::try_from(size).expect("a size") / 1024;
    println!(
        "answer {copy_kb} kB; RSS {before} kB -> {during} kB, peak {peak_before} kB -> {peak_during} kB \
         with {READERS} slow readers (grown {grown_kb} kB, {:.2} copies)",
        grown_kb as f64 / copy_kb as f64
    );
    assert!(
        grown_kb < 3 * copy_kb,
        "{READERS} slow readers grew the peak by {grown_kb} kB: more than 3 copies of {copy_kb} kB"
    );
    drop(readers);
}

#[tokio::test]
async fn a_reader_too_slow_for_the_send_deadline_is_cut_off() {
    if on_postgres() {
        return;
    }
    let server = Server::start_with_env(&[("WHEELGRID_SEND_DEADLINE_SECS", "5")]).await;
    let (path, size) = big_prescription(&server).await;
    let mut reader = slow_reader(&server, 2, &path).await;
    let started = Instant::now();
    // 1 KiB every half second, past the deadline and well beyond: the 16 MB would take
    // over two hours.
    let mut got = 12;
    let mut buf = vec![0u8; 64 * 1024];
    let mut ended = false;
    while started.elapsed() < Duration::from_secs(20) {
        match tokio::time::timeout(Duration::from_secs(60), reader.read(&mut buf[..1024])).await {
            Err(_) => panic!("neither data nor a close for 60 s"),
            Ok(Ok(0) | Err(_)) => {
                ended = true;
                break;
            }
            Ok(Ok(n)) => got += n,
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    let slowly = got;
    // Then everything at once: what the kernel had taken before the cut comes, then the
    // end, short of the answer's length. Had the server not cut it, all of it would come.
    while !ended {
        match tokio::time::timeout(Duration::from_secs(60), reader.read(&mut buf)).await {
            Err(_) => panic!("neither data nor a close for 60 s"),
            Ok(Ok(0) | Err(_)) => ended = true,
            Ok(Ok(n)) => got += n,
        }
    }
    assert!(got < size, "cut off before the end ({got} of {size} bytes)");
    println!(
        "a slow reader cut off: {slowly} bytes read slowly, {got} of {size} in all, by {:?}",
        started.elapsed()
    );
    // A reader that takes its answer is served whole meanwhile.
    let whole = server
        .admin(Method::GET, &path)
        .send()
        .await
        .expect("an answer")
        .bytes()
        .await
        .expect("the whole answer");
    assert_eq!(whole.len(), size);
}

/// Sends raw bytes on a fresh connection; answers the status line.
async fn status_of(server: &Server, request: &[u8]) -> String {
    let mut socket = connect_from(server, 1).await;
    socket.write_all(request).await.expect("write");
    let mut answer = Vec::new();
    let mut buf = [0u8; 1024];
    while !answer.windows(2).any(|w| w == b"\r\n") {
        let n = tokio::time::timeout(Duration::from_secs(30), socket.read(&mut buf))
            .await
            .expect("an answer within 30 s")
            .expect("read");
        assert!(n > 0, "closed without an answer");
        answer.extend_from_slice(&buf[..n]);
    }
    let text = String::from_utf8_lossy(&answer).to_string();
    text.lines().next().unwrap_or_default().to_string()
}

#[tokio::test]
async fn a_request_naming_no_single_host_is_refused() {
    if on_postgres() {
        return;
    }
    let server = Server::start().await;
    for (what, request) in [
        (
            "no Host (HTTP/1.0)",
            b"GET /healthz HTTP/1.0\r\n\r\n".to_vec(),
        ),
        (
            "two Hosts",
            b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nHost: evil.example\r\n\r\n".to_vec(),
        ),
        (
            "a Host that is not text",
            b"GET /healthz HTTP/1.1\r\nHost: \xff\xfe.example\r\n\r\n".to_vec(),
        ),
    ] {
        let status = status_of(&server, &request).await;
        assert!(status.contains(" 400"), "{what}: {status}");
    }
    // An absolute request line names its host too, and it must be this server's.
    let status = status_of(
        &server,
        b"GET http://evil.example/healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
    )
    .await;
    assert!(status.contains(" 421"), "{status}");
    // HTTP/1.0 naming this server is answered.
    let status = status_of(&server, b"GET /healthz HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n").await;
    assert!(status.contains(" 200"), "{status}");
}

#[tokio::test]
async fn a_bridge_that_never_says_hello_is_closed() {
    if on_postgres() {
        return;
    }
    use futures_util::StreamExt as _;
    use tokio_tungstenite::tungstenite::Message;
    let server = Server::start().await;
    let (_, token) = server.device("silent").await;
    let mut ws = server.ws(Some(&token)).await.expect("the upgrade");
    let started = Instant::now();
    let mut errors = Vec::new();
    // Pings are answered (tungstenite pongs by itself), but no hello is sent.
    let code = loop {
        match tokio::time::timeout(Duration::from_secs(60), ws.next())
            .await
            .expect("closed within 60 s")
        {
            Some(Ok(Message::Text(text))) => {
                let frame: serde_json::Value = serde_json::from_str(&text).expect("JSON");
                errors.push(frame["code"].as_str().unwrap_or_default().to_string());
            }
            Some(Ok(Message::Close(frame))) => break frame.map(|f| u16::from(f.code)),
            Some(Ok(_)) => continue,
            Some(Err(_)) | None => break None,
        }
    };
    assert_eq!(code, Some(1001));
    assert_eq!(errors, ["not_hello"]);
    println!("a hello-less bridge closed after {:?}", started.elapsed());
}

/// Pulses of both of the study's sensors for `m` metres of wheel.
fn pulses(m: f64, per_rev: u32) -> u32 {
    (m / (std::f64::consts::PI * 0.62) * f64::from(per_rev)) as u32
}

#[tokio::test]
async fn a_flooding_device_is_read_at_its_quota_while_another_is_commanded() {
    if on_postgres() {
        return;
    }
    use futures_util::{SinkExt as _, StreamExt as _};
    use tokio_tungstenite::tungstenite::Message;
    use wheelgrid_tests::ws::{hear, hear_type, hello, key, sample, say};
    // 50 frames a second past a burst of 500 (the defaults are 100 and 36,000).
    let server = Server::start_with_env(&[
        ("WHEELGRID_DEVICE_FRAMES_PER_S", "50"),
        ("WHEELGRID_DEVICE_BURST_FRAMES", "500"),
    ])
    .await;
    let seeded = server.seed_job(0.0).await;
    let (_, flood_token) = server.device("flood").await;
    let mut flood = server.ws(Some(&flood_token)).await.expect("connect");
    say(&mut flood, hello("flood")).await;
    hear_type(&mut flood, "welcome").await;
    let (mut tx, mut rx) = flood.split();
    let started = Instant::now();
    const FLOOD_FOR: Duration = Duration::from_secs(12);
    // 400 frames a second: under the read pace (1000), so only the quota slows it.
    let writer = tokio::spawn(async move {
        let mut seq = 0u64;
        while started.elapsed() < FLOOD_FOR {
            for _ in 0..40 {
                seq += 1;
                let frame = sample(seq, seq, u32::try_from(seq).unwrap_or(0), 0).to_string();
                if tx.send(Message::text(frame)).await.is_err() {
                    return (seq, tx);
                }
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        (seq, tx)
    });
    let acks = tokio::spawn(async move {
        let mut highest = 0u64;
        let mut closed = None;
        // What was read by a second after the flood ended (the rest is read on, slowly).
        let until = started + FLOOD_FOR + Duration::from_secs(1);
        while let Ok(Some(frame)) = tokio::time::timeout_at(until.into(), rx.next()).await {
            match frame {
                Ok(Message::Text(text)) => {
                    let frame: serde_json::Value = serde_json::from_str(&text).expect("JSON");
                    if frame["type"] == "ack" {
                        highest = highest.max(frame["seq"].as_u64().unwrap_or(0));
                    }
                }
                Ok(Message::Close(frame)) => {
                    closed = Some(frame.map(|f| u16::from(f.code)));
                    break;
                }
                Ok(_) => {}
                Err(_) => break,
            }
        }
        (highest, closed)
    });
    // Meanwhile the seeded job's bridge drives into cell 2 and is commanded there.
    tokio::time::sleep(Duration::from_secs(4)).await;
    let mut ws = server
        .ws(Some(&seeded.device_token))
        .await
        .expect("connect");
    say(&mut ws, hello("honest")).await;
    hear_type(&mut ws, "welcome").await;
    say(&mut ws, sample(1, 0, 0, 0)).await;
    say(&mut ws, key(2, 0, "pass_start")).await;
    say(
        &mut ws,
        sample(3, 16_000, pulses(41.0, 360), pulses(41.0, 30)),
    )
    .await;
    let command = loop {
        let frame = hear(&mut ws).await.expect("open");
        if frame["type"] == "command" && frame["m"] == 2 {
            break frame;
        }
    };
    assert_eq!(command["seq"], 3, "{command}");
    let (sent, _tx) = writer.await.expect("the flood");
    let (acked, closed) = acks.await.expect("the acks");
    println!(
        "a flood of {sent} frames in {FLOOD_FOR:?}: {acked} read (quota 500 + 50/s); the other device commanded"
    );
    assert_eq!(closed, None, "throttled, not closed");
    assert!(acked >= 500, "the burst was read ({acked})");
    // 500 + 50 a second for the flood's 12 s and a second more is 1150; a generous margin
    // for timers below what was sent (4800).
    assert!(
        acked < sent / 2,
        "{acked} of {sent} frames read: the quota held nothing back"
    );
}
