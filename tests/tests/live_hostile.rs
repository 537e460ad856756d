//! Hostile and broken input on the live side, each shown refused over the real protocol:
//! a seq that jumps, junk sensor names, a device flooding faster than it is read, a full
//! disk, revocation racing a connection, feeds that outlive their credential, absurd
//! numbers, and key presses retried on a flaky link.

use futures_util::SinkExt;
use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;
use wheelgrid_tests::ws::{hear, hear_type, hello, key, sample, say, until_closed};
use wheelgrid_tests::{Seeded, Server, Ws, send};

/// A bridge past hello for the seeded job's device.
async fn bridge(server: &Server, token: &str, boot: &str) -> (Ws, u64) {
    let mut ws = server.ws(Some(token)).await.expect("connect");
    say(&mut ws, hello(boot)).await;
    let last = hear_type(&mut ws, "welcome").await["last_seq"]
        .as_u64()
        .expect("last_seq");
    (ws, last)
}

async fn job(server: &Server, seeded: &Seeded) -> Value {
    send(server.admin(Method::GET, &format!("/api/v1/jobs/{}", seeded.job_id)))
        .await
        .1
}

async fn messages(server: &Server, device: i64) -> i64 {
    let (_, view) = send(server.admin(Method::GET, &format!("/api/v1/devices/{device}"))).await;
    view["messages"].as_i64().expect("messages")
}

/// Pulses of both of the study's sensors for `m` metres of wheel.
fn pulses(m: f64, per_rev: u32) -> u32 {
    (m / (std::f64::consts::PI * 0.62) * f64::from(per_rev)) as u32
}

/// Reads until an ack of at least `seq`.
async fn acked(ws: &mut Ws, seq: u64) {
    loop {
        let frame = hear(ws).await.expect("open");
        if frame["type"] == "ack" && frame["seq"].as_u64() >= Some(seq) {
            return;
        }
    }
}

#[tokio::test]
async fn a_seq_jump_does_not_freeze_the_job_nor_make_the_bridge_drop_its_spool() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0).await;
    let (mut ws, _) = bridge(&server, &seeded.device_token, "jump").await;
    say(&mut ws, sample(1, 0, 0, 0)).await;
    say(&mut ws, key(2, 0, "pass_start")).await;
    acked(&mut ws, 2).await;
    // A replayed or forged frame: seq 10^15, then one past 2^63.
    for forged in [1_000_000_000_000_000u64, (1 << 63) + 5] {
        say(&mut ws, sample(forged, 100, 99_999, 99_999)).await;
        let error = hear_type(&mut ws, "error").await;
        assert_eq!(
            (error["code"].as_str(), error["seq"].as_u64()),
            (Some("bad_field"), Some(forged)),
            "{error}"
        );
    }
    // The honest stream goes on: 41 m into cell 2, commanded.
    say(
        &mut ws,
        sample(3, 16_000, pulses(41.0, 360), pulses(41.0, 30)),
    )
    .await;
    let command = loop {
        let frame = hear(&mut ws).await.expect("open");
        assert_ne!(frame["type"], "error", "{frame}");
        if frame["type"] == "ack" {
            assert_eq!(frame["seq"], 3, "the forged seqs were never acked");
        }
        if frame["type"] == "command" && frame["m"] == 2 {
            break frame;
        }
    };
    assert_eq!(command["seq"], 3);
    let state = job(&server, &seeded).await;
    assert_eq!(state["m"], 2, "{state}");
    // A reconnect is told the true last seq, so the bridge keeps what it has not sent.
    drop(ws);
    let (_, last) = bridge(&server, &seeded.device_token, "jump").await;
    assert_eq!(last, 3);
}

#[tokio::test]
async fn junk_sensor_names_are_refused_and_leave_the_log_its_size() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0).await;
    let (mut ws, _) = bridge(&server, &seeded.device_token, "junk").await;
    let url = server.database_url();
    // The database's size in bytes: SQLite's pages, or PostgreSQL's log tables.
    let pages = || async {
        if url.starts_with("postgres") {
            let pool = sqlx::PgPool::connect(&url).await.expect("open");
            let n: i64 = sqlx::query_scalar(
                "SELECT pg_total_relation_size('device_log') + pg_total_relation_size('device_boots')",
            )
            .fetch_one(&pool)
            .await
            .expect("relation sizes");
            pool.close().await;
            return n;
        }
        let pool = sqlx::SqlitePool::connect(&format!("{url}?mode=ro"))
            .await
            .expect("open");
        // The server makes its pages 1 KiB (db::Db::open): counted, not assumed.
        let n: i64 = sqlx::query_scalar(
            "SELECT page_count * page_size FROM pragma_page_count(), pragma_page_size()",
        )
        .fetch_one(&pool)
        .await
        .expect("page_count");
        pool.close().await;
        n
    };
    say(&mut ws, sample(1, 0, 0, 0)).await;
    acked(&mut ws, 1).await;
    let before = pages().await;
    // 1,500 frames, each with six junk names of 2 KB beside the real counts: 18 MB.
    let mut sent = 0usize;
    let frames = 1_500u64;
    for seq in 2..=frames + 1 {
        let mut counts = serde_json::Map::new();
        counts.insert("encoder".into(), json!(seq));
        counts.insert("proximity".into(), json!(seq / 12));
        for j in 0..6 {
            counts.insert(format!("junk{j}-{}", "x".repeat(2_000)), json!(seq));
        }
        let frame =
            json!({"type": "sample", "seq": seq, "t_ms": seq * 100, "counts": counts}).to_string();
        sent += frame.len();
        ws.send(Message::text(frame)).await.expect("send");
    }
    let mut unknown = 0;
    loop {
        let frame = hear(&mut ws).await.expect("stays open");
        if frame["type"] == "error" {
            assert_eq!(frame["code"], "unknown_sensor", "{frame}");
            unknown += 1;
        }
        if frame["type"] == "ack" && frame["seq"] == frames + 1 {
            break;
        }
    }
    assert_eq!(unknown, 6, "each junk name is refused once a connection");
    let grown = pages().await - before;
    assert!(sent > 18_000_000, "{sent}");
    assert!(
        grown < 400_000,
        "the log grew by {grown} bytes for {frames} samples ({sent} bytes of junk sent)"
    );
    assert_eq!(messages(&server, seeded.device_id).await, frames as i64 + 1);
    // Nine names in one frame is refused whole.
    let nine: serde_json::Map<String, Value> =
        (0..9).map(|i| (format!("s{i}"), json!(1))).collect();
    say(
        &mut ws,
        json!({"type": "sample", "seq": frames + 2, "t_ms": 1, "counts": nine}),
    )
    .await;
    let error = hear_type(&mut ws, "error").await;
    assert_eq!(error["code"], "bad_field");
    assert!(
        error["message"]
            .as_str()
            .unwrap_or("")
            .contains("at most 8"),
        "{error}"
    );
}

#[tokio::test]
async fn a_device_sending_faster_than_it_is_read_for_ten_seconds_is_closed() {
    let server = Server::start().await;
    let (_, token) = server.device("flood").await;
    let (ws, _) = bridge(&server, &token, "flood").await;
    let (mut tx, mut rx) = futures_util::StreamExt::split(ws);
    let started = Instant::now();
    // Never waits for an ack: sends as fast as the socket takes, while acks are read.
    let writer = tokio::spawn(async move {
        let mut seq = 0u64;
        while started.elapsed() < Duration::from_secs(25) {
            seq += 1;
            let frame = sample(seq, seq, seq as u32, 0).to_string();
            if tx.send(Message::text(frame)).await.is_err() {
                break;
            }
        }
    });
    let code = loop {
        match tokio::time::timeout(
            Duration::from_secs(30),
            futures_util::StreamExt::next(&mut rx),
        )
        .await
        {
            Ok(Some(Ok(Message::Close(frame)))) => break frame.map(|f| u16::from(f.code)),
            Ok(Some(Ok(_))) => continue,
            _ => break None,
        }
    };
    let took = started.elapsed();
    writer.abort();
    assert_eq!(code, Some(1008), "after {took:?}");
    assert!(
        took >= Duration::from_secs(10) && took < Duration::from_secs(20),
        "{took:?}"
    );
}

#[tokio::test]
async fn below_the_free_space_floor_nothing_is_stored_and_the_office_is_told() {
    // A floor no disk reaches, on SQLite's disk (PostgreSQL's is its server's to watch).
    let server = Server::start_on_with_env(
        wheelgrid_tests::sqlite_dir(tempfile::tempdir().expect("dir")),
        &[("WHEELGRID_MIN_FREE_MB", "1000000000000")],
    )
    .await;
    let (device, token) = server.device("full").await;
    let mut ws = server.ws(Some(&token)).await.expect("connect");
    say(&mut ws, hello("full")).await;
    let (frames, code) = until_closed(&mut ws).await;
    assert_eq!(
        frames.first().map(|f| f["code"].clone()),
        Some(json!("storage_full")),
        "{frames:?}"
    );
    assert_eq!(code, Some(1013));
    assert_eq!(messages(&server, device).await, 0);
    let (_, health) = send(server.anonymous(Method::GET, "/healthz")).await;
    assert_eq!(health["storage_full"], true);
}

#[tokio::test]
async fn a_revoked_device_is_closed_within_a_second_even_when_its_connection_races() {
    let server = Server::start().await;
    for round in 0..20 {
        let (device, token) = server.device(&format!("race {round}")).await;
        // The handshake and the revocation at once, with a few ms between them.
        let connect = async {
            tokio::time::sleep(Duration::from_millis(round % 5)).await;
            server.ws(Some(&token)).await
        };
        let revoke = async {
            tokio::time::sleep(Duration::from_millis(2)).await;
            let (status, _) =
                send(server.admin(Method::DELETE, &format!("/api/v1/devices/{device}"))).await;
            assert_eq!(status, StatusCode::NO_CONTENT);
            Instant::now()
        };
        let (connected, revoked_at) = tokio::join!(connect, revoke);
        let stored_at_revocation = messages(&server, device).await;
        let Ok(mut ws) = connected else {
            // Refused before the upgrade: the revocation came first.
            continue;
        };
        let _ = ws.send(Message::text(hello("race").to_string())).await;
        let mut seq = 0;
        let closed = loop {
            seq += 1;
            let _ = ws
                .send(Message::text(sample(seq, seq * 100, 0, 0).to_string()))
                .await;
            match tokio::time::timeout(Duration::from_millis(20), hear(&mut ws)).await {
                Ok(Err(code)) => break code,
                _ if revoked_at.elapsed() > Duration::from_secs(3) => {
                    panic!("round {round}: still open")
                }
                _ => {}
            }
        };
        assert!(
            revoked_at.elapsed() < Duration::from_secs(1) + Duration::from_millis(100),
            "round {round}: closed {:?} after the revocation",
            revoked_at.elapsed()
        );
        assert!(
            matches!(closed, Some(1008) | None),
            "round {round}: {closed:?}"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
        assert_eq!(
            messages(&server, device).await,
            stored_at_revocation,
            "round {round}: something sent after the revocation was stored"
        );
    }
}

/// Reads a live feed until it ends; answers the event names seen.
async fn feed_events(response: reqwest::Response, within: Duration) -> Vec<String> {
    let mut response = response;
    let mut text = String::new();
    let deadline = Instant::now() + within;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, response.chunk()).await {
            Ok(Ok(Some(chunk))) => text.push_str(&String::from_utf8_lossy(&chunk)),
            Ok(_) => break,
            Err(_) => panic!("the feed was still open after {within:?}: {text}"),
        }
    }
    text.lines()
        .filter_map(|l| {
            l.strip_prefix("event: ")
                .or_else(|| l.strip_prefix("event:"))
        })
        .map(|e| e.trim().to_string())
        .collect()
}

#[tokio::test]
async fn a_feed_ends_when_its_token_is_revoked_or_its_session_signed_out() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0).await;
    let path = format!("/api/v1/jobs/{}/live", seeded.job_id);
    // A token, revoked while its feed streams.
    let token = server.user_token("vera", "viewer").await;
    let feed = server
        .as_token(Method::GET, &path, &token)
        .send()
        .await
        .expect("feed");
    assert_eq!(feed.status(), StatusCode::OK);
    let (_, tokens) = send(server.as_token(Method::GET, "/api/v1/tokens", &token)).await;
    let id = tokens[0]["id"].as_i64().expect("token id");
    let (status, _) =
        send(server.as_token(Method::DELETE, &format!("/api/v1/tokens/{id}"), &token)).await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    let events = ended_feed(feed).await;
    assert!(events.iter().any(|e| e == "state"), "{events:?}");
    // A session, signed out while its feed streams.
    let client = reqwest::Client::builder()
        .cookie_store(true)
        .build()
        .expect("client");
    let (status, _) = send(server.admin(Method::POST, "/api/v1/users").json(
        &json!({"username": "otto", "password": "a-long-enough-password", "role": "operator"}),
    ))
    .await;
    assert_eq!(status, StatusCode::CREATED);
    let (_, session) = send(
        client
            .post(format!("{}/api/v1/session", server.base))
            .json(&json!({"username": "otto", "password": "a-long-enough-password"})),
    )
    .await;
    let csrf = session["csrf_token"].as_str().expect("csrf").to_string();
    send(
        client
            .post(format!("{}/api/v1/session/password", server.base))
            .header("x-csrf-token", &csrf)
            .json(&json!({"current_password": "a-long-enough-password", "new_password": "another-long-password"})),
    )
    .await;
    let feed = client
        .get(format!("{}{path}", server.base))
        .send()
        .await
        .expect("feed");
    assert_eq!(feed.status(), StatusCode::OK);
    let (status, _) = send(
        client
            .delete(format!("{}/api/v1/session", server.base))
            .header("x-csrf-token", &csrf),
    )
    .await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    ended_feed(feed).await;
}

/// The events of a feed that must end within 5 s, with `ended` last.
async fn ended_feed(feed: reqwest::Response) -> Vec<String> {
    let events = feed_events(feed, Duration::from_secs(5)).await;
    assert_eq!(
        events.last().map(String::as_str),
        Some("ended"),
        "{events:?}"
    );
    events
}

#[tokio::test]
async fn a_retried_key_press_counts_once() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0).await;
    let path = format!("/api/v1/jobs/{}/keys", seeded.job_id);
    let press = |key: &str, id: &str| {
        server
            .admin(Method::POST, &path)
            .json(&json!({"key": key, "id": id}))
    };
    for _ in 0..3 {
        let (status, state) = send(press("pass_start", "cab-1")).await;
        assert_eq!(status, StatusCode::OK, "{state}");
        assert_eq!(state["phase"], "applying");
    }
    for _ in 0..3 {
        let (status, state) = send(press("pass_end", "cab-2")).await;
        assert_eq!(status, StatusCode::OK, "{state}");
        assert_eq!(state["pass"], 1, "three tries of one press end one pass");
    }
    let state = job(&server, &seeded).await;
    assert!(
        !state["warnings"]
            .as_array()
            .expect("warnings")
            .iter()
            .any(|w| w["code"] == "key_ignored"),
        "a repeat is not even a key out of place: {state}"
    );
    assert_eq!(
        messages(&server, seeded.device_id).await,
        2,
        "two presses stored"
    );
    // A new id is a new press; ids are 1 to 64 characters.
    let (_, state) = send(press("pass_start", "cab-3")).await;
    assert_eq!(
        (state["phase"].as_str(), state["pass"].as_u64()),
        (Some("applying"), Some(1))
    );
    let (status, body) = send(press("pause", &"x".repeat(65))).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(body["error"]["details"][0]["field"], "id");
    // Retried across a restart, it still counts once.
    let server = server.restart().await;
    let (_, state) = send(
        server
            .admin(Method::POST, &path)
            .json(&json!({"key": "pass_start", "id": "cab-3"})),
    )
    .await;
    assert_eq!(state["phase"], "applying", "{state}");
    assert_eq!(messages(&server, seeded.device_id).await, 3);
}

#[tokio::test]
async fn absurd_numbers_are_refused_before_anything_is_stored_or_commanded() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0).await;
    let put = |body: Value| {
        server
            .admin(
                Method::PUT,
                &format!("/api/v1/fields/{}/prescription", seeded.field_id),
            )
            .json(&body)
    };
    let (status, body) = send(put(json!({"cells": [{"m": 1, "n": 1, "rate": 1e308}]}))).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert!(
        body["error"]["details"][0]["message"]
            .as_str()
            .unwrap_or("")
            .contains("5000"),
        "{body}"
    );
    let csv = server
        .admin(
            Method::PUT,
            &format!("/api/v1/fields/{}/prescription", seeded.field_id),
        )
        .header("content-type", "text/csv")
        .body("m,n,rate\n1,1,180\n2,1,5001\n");
    let (status, body) = send(csv).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(body["error"]["details"][0]["line"], 3, "{body}");
    // A calibration run with an absurd reading is refused; one that gives an absurd
    // coefficient cannot drive a job or a recompute.
    let (_, cal) = send(server.admin(Method::POST, "/api/v1/calibrations").json(&json!({
        "name": "typo", "implement_id": seeded.implement_id, "pole_spacing_m": 25, "kind": "calibration"}))).await;
    let cal = cal["id"].as_i64().expect("calibration id");
    let run =
        |raw: f64| json!({"readings": [{"pole": 1, "raw_m": {"encoder": raw, "proximity": raw}}]});
    let (status, body) = send(
        server
            .admin(Method::POST, &format!("/api/v1/calibrations/{cal}/runs"))
            .json(&run(1e308)),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    let (status, _) = send(
        server
            .admin(Method::POST, &format!("/api/v1/calibrations/{cal}/runs"))
            .json(&run(2612.0)),
    )
    .await;
    assert_eq!(
        status,
        StatusCode::CREATED,
        "a typo of 26.12 is within 10 km"
    );
    let (status, body) = send(
        server
            .admin(
                Method::POST,
                &format!("/api/v1/jobs/{}/recompute", seeded.job_id),
            )
            .json(&json!({"calibration_id": cal})),
    )
    .await;
    // The body is good; the stored runs give a coefficient no job may use: a conflict.
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    assert_eq!(
        body["error"]["details"][0]["field"], "calibration_id",
        "{body}"
    );
    let (status, _) = send(server.admin(
        Method::POST,
        &format!("/api/v1/jobs/{}/finish", seeded.job_id),
    ))
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, body) = send(server.admin(Method::POST, "/api/v1/jobs").json(&json!({
        "name": "typo", "field_id": seeded.field_id, "implement_id": seeded.implement_id,
        "device_id": seeded.device_id, "calibration_id": cal})))
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    assert!(
        body["error"]["message"]
            .as_str()
            .unwrap_or("")
            .contains("outside"),
        "{body}"
    );
}

#[tokio::test]
async fn a_stored_rate_above_a_lowered_ceiling_is_not_metered_and_warns() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0).await;
    send(server.admin(
        Method::POST,
        &format!("/api/v1/jobs/{}/finish", seeded.job_id),
    ))
    .await;
    // The strip's cell (1, 1) is 101 kg/ha and (2, 1) 201; the ceiling drops to 150.
    let dir = server.stop().await;
    let server = Server::start_on_with_env(dir, &[("WHEELGRID_MAX_RATE", "150")]).await;
    let (status, job) = send(server.admin(Method::POST, "/api/v1/jobs").json(&json!({
        "name": "lowered", "field_id": seeded.field_id, "implement_id": seeded.implement_id,
        "device_id": seeded.device_id})))
    .await;
    assert_eq!(status, StatusCode::CREATED, "{job}");
    let (mut ws, last) = bridge(&server, &seeded.device_token, "lowered").await;
    assert_eq!(last, 0);
    say(&mut ws, sample(1, 0, 0, 0)).await;
    say(&mut ws, key(2, 0, "pass_start")).await;
    let first = loop {
        let c = hear_type(&mut ws, "command").await;
        if c["applying"] == true {
            break c;
        }
    };
    assert_eq!(
        (first["m"].as_u64(), first["rate"].as_f64()),
        (Some(1), Some(101.0))
    );
    say(
        &mut ws,
        sample(3, 16_000, pulses(41.0, 360), pulses(41.0, 30)),
    )
    .await;
    let refused = loop {
        let c = hear_type(&mut ws, "command").await;
        if c["applying"] == false {
            break c;
        }
    };
    assert_eq!(refused["rate"], 0.0, "{refused}");
    assert_eq!(refused["flow_kg_min"], 0.0, "{refused}");
    let (_, state) = send(server.admin(Method::GET, &format!("/api/v1/jobs/{}", job["id"]))).await;
    let warning = state["warnings"]
        .as_array()
        .expect("warnings")
        .iter()
        .find(|w| w["code"] == "rate_refused")
        .cloned()
        .unwrap_or(Value::Null);
    assert_eq!(warning["active"], true, "{state}");
    assert_eq!(warning["latest"]["m"], 2, "{state}");
}

#[tokio::test]
async fn messages_stored_but_never_fed_to_the_job_are_fed_before_the_next_hello_is_answered() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0).await;
    let (mut ws, _) = bridge(&server, &seeded.device_token, "lost").await;
    say(&mut ws, sample(1, 0, 0, 0)).await;
    say(&mut ws, key(2, 0, "pass_start")).await;
    acked(&mut ws, 2).await;
    drop(ws);
    // A batch that was stored though its commit was reported failed (PostgreSQL's
    // connection lost as it answered): its row is in the log, the job was never fed it,
    // and the bridge, told last_seq 3 at its next hello, will not send it again.
    sqlx::any::install_default_drivers();
    let url = server.database_url();
    let db = sqlx::AnyPool::connect(&url).await.expect("open");
    let boot: i64 = sqlx::query_scalar("SELECT id FROM device_boots WHERE device_id = $1")
        .bind(seeded.device_id)
        .fetch_one(&db)
        .await
        .expect("the boot");
    sqlx::query(
        "INSERT INTO device_log (device_id, boot_id, seq, t_ms, kind, c0, c1, received_ms) \
         VALUES ($1, $2, 3, 16000, 1, $3, $4, 0)",
    )
    .bind(seeded.device_id)
    .bind(boot)
    .bind(i64::from(pulses(41.0, 360)))
    .bind(i64::from(pulses(41.0, 30)))
    .execute(&db)
    .await
    .expect("a row the job was not fed");
    db.close().await;
    assert_eq!(job(&server, &seeded).await["m"], 1, "not fed yet");
    let (_, last) = bridge(&server, &seeded.device_token, "lost").await;
    assert_eq!(last, 3);
    // 41 m: the job is in cell 2, as if the row had been fed when it was stored.
    let state = job(&server, &seeded).await;
    assert_eq!(state["m"], 2, "{state}");
    assert_eq!(state["seq"], 3, "{state}");
}
