//! Jobs from the office's side: creating, keys, finishing, the record's formats, the live
//! feed, live calibration runs, graceful shutdown and `wheelgrid-demo`.

use futures_util::{SinkExt, StreamExt};
use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;
use wheelgrid_tests::{
    Server, bridge_command, north_12, paper_implement, run, send, stderr, stdout,
};

async fn post(server: &Server, path: &str, body: Value) -> (StatusCode, Value) {
    send(server.admin(Method::POST, path).json(&body)).await
}

#[tokio::test]
async fn job_creation_checks_every_field_and_the_devices_availability() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0).await;
    let base = json!({"name": "J", "field_id": seeded.field_id, "implement_id": seeded.implement_id, "device_id": seeded.device_id});
    let with = |k: &str, v: Value| {
        let mut b = base.clone();
        b[k] = v;
        b
    };
    // A reference to what is not stored is a conflict with it (409); a bad figure is 422.
    let (conflict, invalid) = (StatusCode::CONFLICT, StatusCode::UNPROCESSABLE_ENTITY);
    let cases = [
        (with("field_id", json!(99)), "field_id", conflict),
        (with("implement_id", json!(99)), "implement_id", conflict),
        (with("device_id", json!(99)), "device_id", conflict),
        (with("coefficient", json!(0.7)), "coefficient", invalid),
        (
            with("calibration_id", json!(99)),
            "calibration_id",
            conflict,
        ),
        (with("name", json!("")), "name", invalid),
    ];
    for (body, field, expected) in cases {
        let (status, answer) = post(&server, "/api/v1/jobs", body.clone()).await;
        assert_eq!(status, expected, "{body}: {answer}");
        assert_eq!(
            answer["error"]["details"][0]["field"], field,
            "{body}: {answer}"
        );
    }
    // The device already drives a job.
    let (status, answer) = post(&server, "/api/v1/jobs", base.clone()).await;
    assert_eq!(status, StatusCode::CONFLICT, "{answer}");
    assert!(
        answer["error"]["message"]
            .as_str()
            .unwrap_or("")
            .contains("finish it first")
    );
    // A field without a prescription cannot be worked.
    let (_, bare) = post(&server, "/api/v1/fields", north_12()).await;
    let (other, _) = server.device("spare").await;
    let (status, _) = post(&server, "/api/v1/jobs", json!({"name": "J", "field_id": bare["id"], "implement_id": seeded.implement_id, "device_id": other})).await;
    assert_eq!(status, StatusCode::CONFLICT);
    // A field with a job is the job's record: it cannot be deleted.
    let (status, _) = send(server.admin(
        Method::DELETE,
        &format!("/api/v1/fields/{}", seeded.field_id),
    ))
    .await;
    assert_eq!(status, StatusCode::CONFLICT);
}

#[tokio::test]
async fn office_keys_drive_a_job_and_finishing_detaches_the_device() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0).await;
    let keys = format!("/api/v1/jobs/{}/keys", seeded.job_id);
    let (status, job) = post(&server, &keys, json!({"key": "pass_start"})).await;
    assert_eq!(status, StatusCode::OK, "{job}");
    assert_eq!(
        (
            job["phase"].as_str(),
            job["applying"].as_bool(),
            job["m"].as_u64()
        ),
        (Some("applying"), Some(true), Some(1))
    );
    let (_, job) = post(&server, &keys, json!({"key": "pass_end"})).await;
    assert_eq!(
        (job["pass"].as_u64(), job["direction"].as_str()),
        (Some(1), Some("reverse"))
    );
    let (status, answer) = post(&server, &keys, json!({"key": "reverse"})).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
    // A bridge offline shows in the job's warnings.
    assert!(
        job["warnings"].to_string().contains("bridge_offline"),
        "{job}"
    );
    let (status, job) = post(
        &server,
        &format!("/api/v1/jobs/{}/finish", seeded.job_id),
        json!({}),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(job["state"], "finished");
    let (status, _) = post(&server, &keys, json!({"key": "pass_start"})).await;
    assert_eq!(status, StatusCode::CONFLICT, "a finished job takes no keys");
    let (_, device) = send(server.admin(
        Method::GET,
        &format!("/api/v1/devices/{}", seeded.device_id),
    ))
    .await;
    assert_eq!(device["attached"], Value::Null);
    // The device is free for a new job.
    let body = json!({"name": "again", "field_id": seeded.field_id, "implement_id": seeded.implement_id, "device_id": seeded.device_id});
    let (status, _) = post(&server, "/api/v1/jobs", body).await;
    assert_eq!(status, StatusCode::CREATED);
    let (_, list) = send(server.admin(Method::GET, "/api/v1/jobs")).await;
    assert_eq!(list.as_array().map(Vec::len), Some(2));
}

#[tokio::test]
async fn a_new_upload_does_not_change_a_running_job() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0).await;
    let job_path = format!("/api/v1/jobs/{}", seeded.job_id);
    let (_, job) = post(
        &server,
        &format!("{job_path}/keys"),
        json!({"key": "pass_start"}),
    )
    .await;
    assert_eq!(
        (job["m"].as_u64(), job["rate"].as_f64()),
        (Some(1), Some(101.0)),
        "{job}"
    );
    // The field gets another prescription while the job runs.
    let every_cell_555 = json!({"unit": "kg/ha", "default_rate": 555, "cells": []});
    let (status, answer) = send(
        server
            .admin(
                Method::PUT,
                &format!("/api/v1/fields/{}/prescription", seeded.field_id),
            )
            .json(&every_cell_555),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{answer}");
    assert_eq!(answer["summary"]["max_rate"], 555.0, "{answer}");
    // The job goes on with the version it started with: live, recomputed, restarted.
    let (_, job) = send(server.admin(Method::GET, &job_path)).await;
    assert_eq!(job["rate"].as_f64(), Some(101.0), "{job}");
    let (status, job) = post(
        &server,
        &format!("{job_path}/recompute"),
        json!({"coefficient": 0.01}),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{job}");
    assert_eq!(job["rate"].as_f64(), Some(101.0), "{job}");
    let server = server.restart().await;
    let (_, job) = send(server.admin(Method::GET, &job_path)).await;
    assert_eq!(
        (job["m"].as_u64(), job["rate"].as_f64()),
        (Some(1), Some(101.0)),
        "{job}"
    );
}

#[tokio::test]
async fn the_record_comes_as_json_csv_and_geojson_and_the_live_feed_streams() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.038).await;
    // A viewer watches the live feed while the tractor drives.
    let mut feed = server
        .admin(Method::GET, &format!("/api/v1/jobs/{}/live", seeded.job_id))
        .send()
        .await
        .expect("feed");
    assert_eq!(feed.headers()["content-type"], "text/event-stream");
    let args = [
        "--server",
        server.base.as_str(),
        "simulate",
        "--passes",
        "2",
        "--pass-length",
        "279",
        "--speedup",
        "40",
    ];
    let bridge = bridge_command(&seeded.device_token, &args)
        .spawn()
        .expect("the bridge starts");
    let driving = tokio::spawn(bridge.wait_with_output());
    let mut text = String::new();
    let mut cells = std::collections::BTreeSet::new();
    while !driving.is_finished() {
        let Ok(Ok(Some(chunk))) = tokio::time::timeout(Duration::from_secs(2), feed.chunk()).await
        else {
            break;
        };
        text.push_str(&String::from_utf8_lossy(&chunk));
        while let Some(end) = text.find("\n\n") {
            let event: String = text.drain(..end + 2).collect();
            if let Some(data) = event.lines().find_map(|l| l.strip_prefix("data: "))
                && let Ok(state) = serde_json::from_str::<Value>(data)
            {
                cells.insert((state["pass"].as_u64(), state["m"].as_u64()));
            }
            assert!(event.contains("event: state"), "{event}");
        }
    }
    let out = driving.await.expect("joined").expect("output");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        cells.len() > 8,
        "the feed showed the cells change: {cells:?}"
    );
    let (_, job) = post(
        &server,
        &format!("/api/v1/jobs/{}/finish", seeded.job_id),
        json!({}),
    )
    .await;
    let path = format!("/api/v1/jobs/{}/as-applied", seeded.job_id);
    let (_, stays) = send(server.admin(Method::GET, &path)).await;
    let stays = stays.as_array().expect("stays").clone();
    assert_eq!(stays.len(), 14);
    let total: f64 = stays
        .iter()
        .map(|s| s["amount_kg"].as_f64().unwrap_or(0.0))
        .sum();
    assert!((total - job["amount_kg"].as_f64().expect("amount")).abs() < 1e-9);
    let csv = server
        .admin(Method::GET, &format!("{path}?format=csv"))
        .send()
        .await
        .expect("csv")
        .text()
        .await
        .expect("text");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "pass,m,n,from_m,to_m,area_ha,rate,amount_kg,commanded"
    );
    assert_eq!(lines.len(), 15);
    assert!(
        lines[1].starts_with("0,1,1,0.000,40.000,0.014400,101,") && lines[1].ends_with(",true"),
        "{}",
        lines[1]
    );
    let geo = server
        .admin(Method::GET, &format!("{path}?format=geojson"))
        .send()
        .await
        .expect("geojson");
    assert_eq!(geo.headers()["content-type"], "application/geo+json");
    let geo: Value = geo.json().await.expect("json");
    assert_eq!(geo["features"].as_array().map(Vec::len), Some(14));
    assert_eq!(
        geo["features"][0]["geometry"]["coordinates"][0]
            .as_array()
            .map(Vec::len),
        Some(5)
    );
    assert_eq!(geo["features"][0]["properties"]["rate"], 101.0);

    // One pass's stays alone, and the record cell by cell as the maps draw it.
    let (_, second) = send(server.admin(Method::GET, &format!("{path}?pass=1"))).await;
    let second = second.as_array().expect("stays").clone();
    assert!(
        !second.is_empty() && second.iter().all(|s| s["pass"] == 1),
        "{second:?}"
    );
    assert_eq!(
        second.len(),
        stays.iter().filter(|s| s["pass"] == 1).count()
    );
    let (status, cells) = send(server.admin(Method::GET, &format!("{path}/cells"))).await;
    assert_eq!(status, StatusCode::OK, "{cells}");
    assert_eq!(cells["stays"], 14);
    let (along, across) = (7, 2);
    // The rates the job runs with, cell by cell: 100 m + n.
    let (status, rates) = send(server.admin(
        Method::GET,
        &format!("/api/v1/jobs/{}/rates", seeded.job_id),
    ))
    .await;
    assert_eq!(status, StatusCode::OK, "{rates}");
    let rates = unpacked(&rates, along * across);
    let want: Vec<Option<f64>> = (1..=along)
        .flat_map(|m| (1..=across).map(move |n| Some((100 * m + n) as f64)))
        .collect();
    assert_eq!(rates, want);
    let applied = unpacked(&cells["applied"], along * across);
    let worked = unpacked(&cells["worked"], along * across);
    let held = unpacked(&cells["held"], along * across);
    for s in &stays {
        let c = (s["m"].as_u64().expect("m") as usize - 1) * across
            + s["n"].as_u64().expect("n") as usize
            - 1;
        let rate = s["amount_kg"].as_f64().expect("kg") / s["area_ha"].as_f64().expect("ha");
        assert!(
            (applied[c].expect("applied") - rate).abs() <= 0.005,
            "cell {c}: {applied:?}"
        );
        assert!(worked[c].expect("worked") > 0.0);
        assert_eq!(held[c], Some(0.0));
    }
    assert_eq!(
        applied.iter().filter(|a| a.is_some()).count(),
        14,
        "{applied:?}"
    );
    let (_, first_pass) =
        send(server.admin(Method::GET, &format!("{path}/cells?before_pass=1"))).await;
    assert_eq!(first_pass["stays"].as_u64(), Some(14 - second.len() as u64));
}

/// Every cell's figure from a `RateRaster` (docs/api.md), `None` where it has none.
fn unpacked(raster: &Value, cells: usize) -> Vec<Option<f64>> {
    use base64::Engine as _;
    let values: Vec<Option<f64>> = raster["values"]
        .as_array()
        .expect("values")
        .iter()
        .map(Value::as_f64)
        .collect();
    let index: Vec<usize> = match raster.get("runs") {
        Some(runs) => runs
            .as_array()
            .expect("runs")
            .iter()
            .flat_map(|r| {
                std::iter::repeat_n(
                    r[1].as_u64().expect("i") as usize,
                    r[0].as_u64().expect("n") as usize,
                )
            })
            .collect(),
        None => {
            let bytes = raster["bytes"].as_u64().expect("bytes") as usize;
            base64::engine::general_purpose::STANDARD
                .decode(raster["index"].as_str().expect("index"))
                .expect("base64")
                .chunks(bytes)
                .map(|b| {
                    b.iter()
                        .rev()
                        .fold(0, |i, byte| i * 256 + usize::from(*byte))
                })
                .collect()
        }
    };
    assert_eq!(index.len(), cells);
    index.into_iter().map(|i| values[i]).collect()
}

#[tokio::test]
async fn a_calibration_run_recorded_live_from_marker_keys() {
    let server = Server::start().await;
    let (_, implement) = post(&server, "/api/v1/implements", paper_implement()).await;
    let (device, token) = server.device("cab-pi").await;
    let (_, setup) = post(&server, "/api/v1/calibrations", json!({"name": "live", "implement_id": implement["id"], "pole_spacing_m": 25, "kind": "calibration"})).await;
    let id = setup["id"].as_i64().expect("id");
    let (status, live) = post(
        &server,
        &format!("/api/v1/calibrations/{id}/attach"),
        json!({"device_id": device}),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{live}");
    assert_eq!(live["live"]["device_id"], device);
    // A tractor slipping exactly 4 % drives past six poles.
    let args = wheelgrid_tests::six_poles_args(&server.base);
    wheelgrid_tests::bridge_ran(&token, &args).await;
    let (_, during) = send(server.admin(Method::GET, &format!("/api/v1/calibrations/{id}"))).await;
    assert_eq!(
        during["live"]["readings"].as_array().map(Vec::len),
        Some(6),
        "each pole shows as it is reached"
    );
    let (status, done) = post(
        &server,
        &format!("/api/v1/calibrations/{id}/detach"),
        json!({}),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(done["live"], Value::Null);
    assert_eq!(done["runs"], 1);
    for sensor in ["encoder", "proximity"] {
        let u = done["sensors"][sensor]["coefficient"].as_f64().expect("u");
        // Raw = true x 1.04, to within one pulse of each sensor.
        assert!((u - 0.04).abs() < 0.002, "{sensor}: {u}");
        let poles = done["sensors"][sensor]["poles"].as_array().expect("poles");
        assert_eq!(poles.len(), 6);
        assert_eq!(poles[5]["true_m"], 150.0);
    }
    let (_, device_view) =
        send(server.admin(Method::GET, &format!("/api/v1/devices/{device}"))).await;
    assert_eq!(device_view["attached"], Value::Null);
}

#[tokio::test]
async fn sigterm_closes_bridges_with_1001_after_storing_what_they_sent() {
    let mut server = Server::start().await;
    let (device, token) = server.device("cab-pi").await;
    let mut ws = server.ws(Some(&token)).await.expect("connect");
    ws.send(Message::text(
        json!({"type": "hello", "protocol": 1, "boot": "b", "sensors": ["encoder"]}).to_string(),
    ))
    .await
    .expect("hello");
    for seq in 1..=50u64 {
        let frame =
            json!({"type": "sample", "seq": seq, "t_ms": seq * 100, "counts": {"encoder": seq}});
        ws.send(Message::text(frame.to_string()))
            .await
            .expect("send");
    }
    let mut acked = 0;
    let stopping = server.terminate();
    let (exited, close) = tokio::join!(stopping, async {
        loop {
            match tokio::time::timeout(Duration::from_secs(20), ws.next()).await {
                Ok(Some(Ok(Message::Text(t)))) => {
                    let v: Value = serde_json::from_str(&t).expect("json");
                    if v["type"] == "ack" {
                        acked = v["seq"].as_u64().expect("seq");
                    }
                }
                Ok(Some(Ok(Message::Close(frame)))) => break frame.map(|f| u16::from(f.code)),
                Ok(Some(Ok(_))) => {}
                _ => break None,
            }
        }
    });
    assert!(exited, "the server exits cleanly on SIGTERM");
    assert_eq!(close, Some(1001));
    let server = server.restart().await;
    let (_, view) = send(server.admin(Method::GET, &format!("/api/v1/devices/{device}"))).await;
    assert!(
        view["messages"].as_u64().unwrap_or(0) >= acked,
        "every acked message is stored"
    );
}

#[tokio::test]
async fn the_demo_works_a_whole_field_and_again_on_the_same_database() {
    // On the suite's database (a fresh SQLite file, or PostgreSQL database), twice: the
    // second demo's records are its own.
    let dir = tempfile::tempdir().expect("dir");
    let database = wheelgrid_tests::database_for(dir.path()).await;
    for _ in 0..2 {
        let out = run(
            "wheelgrid-demo",
            &[
                "--listen",
                "127.0.0.1:0",
                "--speedup",
                "0",
                "--exit",
                "--database-url",
                &database,
            ],
        );
        assert!(out.status.success(), "{}", stderr(&out));
        let text = stdout(&out);
        assert!(text.contains("sign in as demo-"), "{text}");
        // It points a newcomer at the pages, not at the API's JSON.
        let page = |line: &str| {
            text.lines()
                .find_map(|l| l.strip_prefix(line))
                .and_then(|rest| rest.split_whitespace().next())
                .map(|url| url.trim_end_matches(';').to_string())
        };
        let live = page("watch it live: ").expect("the live page");
        assert!(live.starts_with("http://127.0.0.1:"), "{text}");
        assert!(live.contains("/jobs/") && !live.contains("/api/"), "{text}");
        assert_eq!(
            page("the report: "),
            Some(format!("{live}/report")),
            "{text}"
        );
        // Twenty passes of seven cells over 279 m rows (2.0088 ha of ground): the record
        // re-anchored at the two marks and placed at the row's end of every pass covers
        // that but for the driver's timing at the row's end, which a pass driven back
        // overshoots outside the field.
        assert!(
            text.contains("finished: 140 stays, 2.008 ha worked"),
            "{text}"
        );
        // The field's slip is learned, and the record placed after the fact.
        assert!(
            text.contains("the field's slip, learned from its last 6 passes"),
            "{text}"
        );
        assert!(
            text.contains("the record was placed after the fact: 140 stays"),
            "{text}"
        );
        // Its implement has a meter and a catch test: the report says what it measured.
        assert!(text.contains("the meter measured"), "{text}");
        assert!(text.contains("its response time (T50)"), "{text}");
    }
}

/// One sample of `/metrics`: the value of the line `name` (a metric without labels).
fn metric(text: &str, name: &str) -> Option<f64> {
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.parse().ok())
}

/// `GET /metrics` as a viewer's API token: its text, after checking the content type.
async fn scrape(server: &Server, token: &str) -> String {
    let answer = server
        .as_token(Method::GET, "/metrics", token)
        .send()
        .await
        .expect("scraped");
    assert_eq!(answer.status(), StatusCode::OK);
    let kind = answer.headers()[reqwest::header::CONTENT_TYPE].clone();
    assert!(
        kind.to_str()
            .unwrap()
            .starts_with("application/openmetrics-text"),
        "{kind:?}"
    );
    answer.text().await.expect("text")
}

/// Whoever runs a fleet scrapes `/metrics` while a bridge streams: its connection, the
/// running job, every message stored and acked, the ack latency and commit histograms,
/// the queues and the disk. Scraping takes a viewer's credential.
#[tokio::test]
async fn metrics_are_scraped_while_a_bridge_streams() {
    let server = Server::start().await;
    let (status, _) = send(server.anonymous(Method::GET, "/metrics")).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    let viewer = server.user_token("prometheus", "viewer").await;
    let seeded = server.seed_job(0.0).await;
    let before = scrape(&server, &viewer).await;
    assert!(before.ends_with("# EOF\n"), "{before}");
    assert_eq!(metric(&before, "wheelgrid_jobs_running"), Some(1.0));
    assert_eq!(metric(&before, "wheelgrid_bridges_connected"), Some(0.0));
    assert_eq!(
        metric(&before, "wheelgrid_messages_stored_total"),
        Some(0.0)
    );

    let spool = tempfile::tempdir().expect("spool");
    let args = wheelgrid_tests::strip_bridge_args(&server.base, spool.path(), 13, 20.0);
    let bridge = bridge_command(&seeded.device_token, &args)
        .spawn()
        .expect("the bridge starts");
    let bridge = tokio::spawn(bridge.wait_with_output());
    let mut streaming = String::new();
    let seen = wheelgrid_tests::eventually(Duration::from_secs(30), async || {
        streaming = scrape(&server, &viewer).await;
        metric(&streaming, "wheelgrid_bridges_connected") == Some(1.0)
            && metric(&streaming, "wheelgrid_acks_total").is_some_and(|n| n > 0.0)
    })
    .await;
    assert!(seen, "a streaming bridge shows in:\n{streaming}");
    assert!(!bridge.is_finished(), "scraped while the bridge streamed");
    wheelgrid_tests::bridge_finished(bridge).await;

    let after = scrape(&server, &viewer).await;
    let sent = wheelgrid_tests::message_count(wheelgrid_tests::strip_drive(13)) as f64;
    assert_eq!(
        metric(&after, "wheelgrid_messages_stored_total"),
        Some(sent),
        "every message the bridge sent, stored once:\n{after}"
    );
    let acked = metric(&after, "wheelgrid_ack_latency_seconds_count").expect("ack latency");
    assert!(acked >= sent, "each message's ack timed: {acked} of {sent}");
    let inf = metric(&after, "wheelgrid_ack_latency_seconds_bucket{le=\"+Inf\"}");
    assert_eq!(inf, Some(acked));
    let under_a_second = metric(&after, "wheelgrid_ack_latency_seconds_bucket{le=\"1.0\"}");
    assert!(under_a_second.is_some_and(|n| n > 0.0), "{after}");
    let commits = metric(&after, "wheelgrid_commit_seconds_count").expect("commits");
    assert!(
        commits >= 1.0 && commits <= sent,
        "{commits} commits for {sent}"
    );
    assert!(metric(&after, "wheelgrid_acks_total").is_some_and(|n| n >= 1.0));
    assert_eq!(metric(&after, "wheelgrid_commits_failed_total"), Some(0.0));
    assert!(metric(&after, "wheelgrid_database_size_bytes").is_some_and(|b| b > 0.0));
    // The free space of the SQLite file's disk; PostgreSQL's disk is its server's to watch.
    let free = metric(&after, "wheelgrid_storage_free_bytes");
    if wheelgrid_tests::on_postgres() {
        assert_eq!(free, None, "{after}");
    } else {
        assert!(free.is_some_and(|b| b > 0.0), "{after}");
    }
    assert_eq!(
        metric(&after, "wheelgrid_storage_floor_bytes"),
        Some(256.0 * 1024.0 * 1024.0)
    );
    assert_eq!(metric(&after, "wheelgrid_storage_full"), Some(0.0));
    assert_eq!(metric(&after, "wheelgrid_office_queue_depth"), Some(0.0));
    let gone = wheelgrid_tests::eventually(Duration::from_secs(10), async || {
        metric(
            &scrape(&server, &viewer).await,
            "wheelgrid_bridges_connected",
        ) == Some(0.0)
    })
    .await;
    assert!(gone, "the bridge's connection closed");
}
