//! The bridge protocol, rule by rule, with a raw WebSocket client.

use futures_util::SinkExt;
use reqwest::Method;
use serde_json::json;
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;
use wheelgrid_tests::ws::{closed, hear, hear_type, hello, key, sample, say};
use wheelgrid_tests::{Server, send};

#[tokio::test]
async fn the_token_is_checked_before_the_upgrade() {
    let server = Server::start().await;
    let (device, token) = server.device("cab-pi").await;
    assert_eq!(server.ws(None).await.err(), Some(401));
    assert_eq!(server.ws(Some("wgd_unknown")).await.err(), Some(401));
    assert_eq!(
        server.ws(Some(wheelgrid_tests::BOOTSTRAP)).await.err(),
        Some(401),
        "a user token is not a device token"
    );
    let user = server.user_token("otto", "operator").await;
    assert_eq!(server.ws(Some(&user)).await.err(), Some(401));
    assert!(server.ws(Some(&token)).await.is_ok());
    send(server.admin(Method::DELETE, &format!("/api/v1/devices/{device}"))).await;
    assert_eq!(
        server.ws(Some(&token)).await.err(),
        Some(401),
        "a revoked token"
    );
}

#[tokio::test]
async fn hello_welcome_ack_and_resend_after_last_seq() {
    let server = Server::start().await;
    let (device, token) = server.device("cab-pi").await;
    let mut ws = server.ws(Some(&token)).await.expect("connect");
    // Anything before hello is refused, and the connection stays open.
    say(&mut ws, sample(1, 0, 0, 0)).await;
    let error = hear(&mut ws).await.expect("an error frame");
    assert_eq!(
        (
            error["type"].as_str(),
            error["code"].as_str(),
            error["seq"].as_u64()
        ),
        (Some("error"), Some("not_hello"), Some(1))
    );
    say(
        &mut ws,
        json!({"type": "hello", "protocol": 3, "boot": "b1"}),
    )
    .await;
    assert_eq!(
        hear(&mut ws).await.expect("error")["code"],
        "unsupported_protocol"
    );
    say(&mut ws, hello("b1")).await;
    let welcome = hear(&mut ws).await.expect("welcome");
    assert_eq!(
        welcome,
        json!({"type": "welcome", "protocol": 1, "device_id": device, "last_seq": 0})
    );
    for seq in 1..=5 {
        say(&mut ws, sample(seq, seq * 100, seq as u32 * 10, seq as u32)).await;
    }
    // Acks may be coalesced; the last one covers all five.
    let mut acked = 0;
    while acked < 5 {
        acked = hear_type(&mut ws, "ack").await["seq"]
            .as_u64()
            .expect("seq");
    }
    drop(ws);
    // A reconnect of the same boot learns what is stored; a resend is acked, not stored twice.
    let mut ws = server.ws(Some(&token)).await.expect("reconnect");
    say(&mut ws, hello("b1")).await;
    assert_eq!(hear_type(&mut ws, "welcome").await["last_seq"], 5);
    say(&mut ws, sample(5, 500, 50, 5)).await;
    assert_eq!(hear_type(&mut ws, "ack").await["seq"], 5);
    say(&mut ws, sample(6, 600, 60, 6)).await;
    assert_eq!(hear_type(&mut ws, "ack").await["seq"], 6);
    let (_, view) = send(server.admin(Method::GET, &format!("/api/v1/devices/{device}"))).await;
    assert_eq!(view["messages"], 6, "the resent seq 5 is stored once");
    // Another boot starts from 0.
    drop(ws);
    let mut ws = server.ws(Some(&token)).await.expect("reconnect");
    say(&mut ws, hello("b2")).await;
    assert_eq!(hear_type(&mut ws, "welcome").await["last_seq"], 0);
}

#[tokio::test]
async fn bad_frames_get_their_codes_and_the_connection_stays_open() {
    let server = Server::start().await;
    let (device, token) = server.device("cab-pi").await;
    let mut ws = server.ws(Some(&token)).await.expect("connect");
    say(&mut ws, hello("b1")).await;
    hear_type(&mut ws, "welcome").await;
    let cases = [
        ("{not json".to_string(), "bad_json", None),
        ("[1,2]".to_string(), "bad_json", None),
        (
            json!({"type": "gps", "seq": 1}).to_string(),
            "unknown_type",
            Some(1),
        ),
        (
            json!({"type": "sample", "seq": 2, "t_ms": 1}).to_string(),
            "bad_field",
            Some(2),
        ),
        (
            json!({"type": "key", "seq": 3, "t_ms": 1, "key": "reverse"}).to_string(),
            "bad_field",
            Some(3),
        ),
        (
            json!({"type": "sample", "seq": 4, "t_ms": 1, "counts": {"encoder": -1}}).to_string(),
            "bad_field",
            Some(4),
        ),
        (hello("again").to_string(), "bad_field", None),
    ];
    for (frame, code, seq) in cases {
        ws.send(Message::text(frame.clone())).await.expect("send");
        let error = hear_type(&mut ws, "error").await;
        assert_eq!(error["code"], code, "{frame}: {error}");
        assert_eq!(error["seq"].as_u64(), seq, "{frame}: {error}");
        if let Some(seq) = seq {
            // A rejected message with a seq is acked too: it is never to be sent again.
            assert_eq!(hear_type(&mut ws, "ack").await["seq"], seq, "{frame}");
        }
    }
    // An unknown sensor is named once; its counts are ignored, the others kept.
    say(
        &mut ws,
        json!({"type": "sample", "seq": 5, "t_ms": 100, "counts": {"encoder": 1, "gps": 2}}),
    )
    .await;
    let error = hear_type(&mut ws, "error").await;
    assert_eq!(
        (error["code"].as_str(), error["seq"].as_u64()),
        (Some("unknown_sensor"), Some(5))
    );
    assert!(error["message"].as_str().unwrap_or("").contains("gps"));
    assert_eq!(hear_type(&mut ws, "ack").await["seq"], 5);
    // Unknown extra fields are ignored.
    say(
        &mut ws,
        json!({"type": "sample", "seq": 6, "t_ms": 200, "counts": {"encoder": 2}, "battery": 0.8}),
    )
    .await;
    assert_eq!(hear_type(&mut ws, "ack").await["seq"], 6);
    let (_, view) = send(server.admin(Method::GET, &format!("/api/v1/devices/{device}"))).await;
    assert_eq!(
        view["messages"], 6,
        "four rejected and two good messages are in the log"
    );
}

#[tokio::test]
async fn a_frame_over_16_kib_closes_with_1009_and_a_flood_with_1008() {
    let server = Server::start().await;
    let (_, token) = server.device("cab-pi").await;
    let mut ws = server.ws(Some(&token)).await.expect("connect");
    say(&mut ws, hello("b1")).await;
    hear_type(&mut ws, "welcome").await;
    let big = json!({"type": "sample", "seq": 1, "t_ms": 1, "counts": {"encoder": 1}, "pad": "x".repeat(17 * 1024)});
    say(&mut ws, big).await;
    loop {
        match hear(&mut ws).await {
            Ok(_) => continue,
            Err(code) => {
                assert_eq!(code, Some(1009));
                break;
            }
        }
    }
    let mut ws = server.ws(Some(&token)).await.expect("connect");
    for _ in 0..101 {
        if ws.send(Message::text("{oops")).await.is_err() {
            break;
        }
    }
    let code = loop {
        match hear(&mut ws).await {
            Ok(frame) => assert_eq!(frame["code"], "bad_json"),
            Err(code) => break code,
        }
    };
    assert_eq!(code, Some(1008));
}

#[tokio::test]
async fn a_new_connection_replaces_the_old_one() {
    let server = Server::start().await;
    let (_, token) = server.device("cab-pi").await;
    let mut old = server.ws(Some(&token)).await.expect("connect");
    say(&mut old, hello("b1")).await;
    hear_type(&mut old, "welcome").await;
    say(&mut old, sample(1, 100, 0, 0)).await;
    hear_type(&mut old, "ack").await;
    let mut new = server.ws(Some(&token)).await.expect("connect");
    say(&mut new, hello("b1")).await;
    assert_eq!(hear_type(&mut new, "welcome").await["last_seq"], 1);
    assert_eq!(
        closed(&mut old).await,
        Some(4000),
        "the old connection is told it was replaced"
    );
}

#[tokio::test]
async fn a_job_gets_commands_after_changes_implausible_counts_and_seq_gaps_warn() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0).await;
    let mut ws = server
        .ws(Some(&seeded.device_token))
        .await
        .expect("connect");
    say(&mut ws, hello("b1")).await;
    hear_type(&mut ws, "welcome").await;
    // 360 encoder pulses and 30 proximity pulses are one wheel revolution, 1.948 m.
    say(&mut ws, sample(1, 0, 0, 0)).await;
    say(&mut ws, key(2, 0, "pass_start")).await;
    let command = loop {
        let c = hear_type(&mut ws, "command").await;
        if c["applying"] == true {
            break c;
        }
    };
    assert_eq!(
        (
            command["m"].as_u64(),
            command["n"].as_u64(),
            command["seq"].as_u64()
        ),
        (Some(1), Some(1), Some(2))
    );
    assert_eq!(command["rate"], 101.0);
    assert_eq!(command["job_id"], seeded.job_id);
    // 21 revolutions (40.9 m) in 16 s: into cell 2.
    say(&mut ws, sample(3, 16_000, 21 * 360, 21 * 30)).await;
    let command = loop {
        let c = hear_type(&mut ws, "command").await;
        if c["m"] == 2 {
            break c;
        }
    };
    assert_eq!(command["rate"], 201.0);
    assert_eq!(command["seq"], 3);
    // Speed and flow come to 0.1; the flow is the method's for the speed to within that.
    let (speed, flow) = (
        command["speed_m_s"].as_f64().expect("speed"),
        command["flow_kg_min"].as_f64().expect("flow"),
    );
    assert!(
        (flow - 201.0 * 3.6 * speed * 0.006).abs() <= 0.05 + 201.0 * 3.6 * 0.05 * 0.006,
        "{command}"
    );
    assert!(
        (speed * 10.0 - (speed * 10.0).round()).abs() < 1e-9,
        "{command}"
    );
    // A glitch: 100,000 proximity pulses in 0.1 s.
    say(&mut ws, sample(4, 16_100, 21 * 360 + 10, 100_000)).await;
    let error = hear_type(&mut ws, "error").await;
    assert_eq!(
        (error["code"].as_str(), error["seq"].as_u64()),
        (Some("implausible_count"), Some(4))
    );
    // Messages 5 to 9 never arrive.
    say(&mut ws, sample(10, 17_000, 22 * 360, 22 * 30)).await;
    assert_eq!(
        hear_type(&mut ws, "ack").await["seq"]
            .as_u64()
            .map(|s| s >= 10),
        Some(true)
    );
    let (_, job) =
        send(server.admin(Method::GET, &format!("/api/v1/jobs/{}", seeded.job_id))).await;
    let codes: Vec<&str> = job["warnings"]
        .as_array()
        .expect("warnings")
        .iter()
        .filter_map(|w| w["code"].as_str())
        .collect();
    assert!(
        codes.contains(&"implausible_count") && codes.contains(&"seq_gap"),
        "{codes:?}"
    );
    assert!(
        (job["distance_m"].as_f64().expect("S") - 22.0 * std::f64::consts::PI * 0.62).abs() < 1e-9,
        "{job}"
    );
    let (_, device) = send(server.admin(
        Method::GET,
        &format!("/api/v1/devices/{}", seeded.device_id),
    ))
    .await;
    assert_eq!(device["warnings"][0]["code"], "seq_gap");
    assert_eq!(device["bridge"]["online"], true);
    // With nothing changing, a command still comes at least once a second.
    let started = tokio::time::Instant::now();
    hear_type(&mut ws, "command").await;
    assert!(started.elapsed() < Duration::from_millis(2500));
}

#[tokio::test]
async fn backlog_samples_are_stored_and_computed_but_command_nothing() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0).await;
    let mut ws = server
        .ws(Some(&seeded.device_token))
        .await
        .expect("connect");
    say(&mut ws, hello("b1")).await;
    hear_type(&mut ws, "welcome").await;
    say(&mut ws, sample(1, 0, 0, 0)).await;
    say(&mut ws, key(2, 0, "pass_start")).await;
    hear_type(&mut ws, "command").await;
    // 39 m in the first three seconds, sent as it happens.
    let pulses =
        |m: f64, per_rev: u32| (m / (std::f64::consts::PI * 0.62) * f64::from(per_rev)) as u32;
    tokio::time::sleep(Duration::from_secs(3)).await;
    say(
        &mut ws,
        sample(3, 3_000, pulses(39.0, 360), pulses(39.0, 30)),
    )
    .await;
    hear_type(&mut ws, "ack").await;
    // Then the link stalls for three seconds and what was sampled meanwhile arrives at
    // once: a backlog that crosses into cell 2.
    tokio::time::sleep(Duration::from_secs(3)).await;
    for (i, seq) in (4..=8).enumerate() {
        let at = 40.0 + i as f64;
        say(
            &mut ws,
            sample(seq, 3_100 + i as u64 * 100, pulses(at, 360), pulses(at, 30)),
        )
        .await;
    }
    let mut acked = 0;
    while acked < 8 {
        let frame = hear(&mut ws).await.expect("frames");
        match frame["type"].as_str() {
            Some("ack") => acked = frame["seq"].as_u64().expect("seq"),
            // The once-a-second command is fine; a command for a backlog sample is not.
            Some("command") => assert!(
                frame["m"] != 2 || frame["seq"].as_u64() < Some(4),
                "a backlog sample commanded: {frame}"
            ),
            other => panic!("unexpected {other:?}: {frame}"),
        }
    }
    let (_, job) =
        send(server.admin(Method::GET, &format!("/api/v1/jobs/{}", seeded.job_id))).await;
    assert_eq!(job["m"], 2, "the backlog is computed: {job}");
    assert!(
        job["warnings"].as_array().expect("warnings").is_empty(),
        "{job}"
    );
}
