//! Catch tests (docs/api.md, "Catch tests"): recorded, listed and removed; the
//! implement's product per pulse the mean of those that count, with their spread and a
//! warning past 3 %; every bad value refused naming its field; a job started after a
//! test measuring with it; the response time its finished jobs measured.

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use wheelgrid_tests::ws::{hear_type, key, say};
use wheelgrid_tests::{Server, send};

/// The study's implement with a shaft encoder on its feed roller.
fn metered_implement() -> Value {
    json!({"name": "Spinner", "working_width_m": 3.6, "wheel_diameter_m": 0.62,
        "sensors": [{"name": "encoder", "pulses_per_rev": 360}, {"name": "proximity", "pulses_per_rev": 30},
                    {"name": "roller", "kind": "meter"}],
        "primary_sensor": "proximity"})
}

async fn post(server: &Server, path: &str, body: Value) -> (StatusCode, Value) {
    send(server.admin(Method::POST, path).json(&body)).await
}

async fn get(server: &Server, path: &str) -> Value {
    let (status, body) = send(server.admin(Method::GET, path)).await;
    assert_eq!(status, StatusCode::OK, "{path}: {body}");
    body
}

async fn implement(server: &Server, body: Value) -> i64 {
    let (status, made) = post(server, "/api/v1/implements", body).await;
    assert_eq!(status, StatusCode::CREATED, "{made}");
    made["id"].as_i64().expect("id")
}

fn close(a: &Value, b: f64) -> bool {
    a.as_f64()
        .is_some_and(|a| (a - b).abs() <= 1e-9 * b.abs().max(1.0))
}

fn fields_of(body: &Value) -> Vec<String> {
    body["error"]["details"]
        .as_array()
        .map(|d| {
            d.iter()
                .map(|p| p["field"].as_str().unwrap_or("").to_string())
                .collect()
        })
        .unwrap_or_default()
}

#[tokio::test]
async fn catch_tests_are_recorded_listed_and_removed_and_the_mean_follows() {
    let server = Server::start().await;
    let id = implement(&server, metered_implement()).await;
    let path = format!("/api/v1/implements/{id}/catch-tests");
    let fresh = get(&server, &format!("/api/v1/implements/{id}")).await;
    assert_eq!(fresh["catch_tests"], 0, "{fresh}");
    assert!(fresh.get("kg_per_pulse").is_none(), "{fresh}");
    assert_eq!(fresh["sensors"][2]["kind"], "meter", "{fresh}");

    let (status, first) = post(&server, &path, json!({"pulses": 2500, "kg": 21.0})).await;
    assert_eq!(status, StatusCode::CREATED, "{first}");
    assert!(close(&first["kg_per_pulse"], 21.0 / 2500.0), "{first}");
    assert_eq!(
        (&first["kg"], &first["unit"], &first["counts"]),
        (&json!(21.0), &json!("kg"), &json!(true))
    );
    assert_eq!(first["meter_sensors"], json!(["roller"]));
    post(&server, &path, json!({"pulses": 2000, "kg": 16.9})).await;
    // 0.0084, 0.00845 and 0.0090: the third is 7 % above the first.
    let (_, third) = post(&server, &path, json!({"pulses": 1000, "kg": 9.0})).await;
    let shown = get(&server, &format!("/api/v1/implements/{id}")).await;
    let mean = (0.0084 + 0.00845 + 0.009) / 3.0;
    assert!(close(&shown["kg_per_pulse"], mean), "{shown}");
    assert_eq!(shown["catch_tests"], 3);
    assert_eq!(shown["catch_test_unit"], "kg");
    assert!(
        close(&shown["kg_per_pulse_spread"], 0.009 / 0.0084 - 1.0),
        "{shown}"
    );
    assert_eq!(shown["warnings"][0]["code"], "catch_tests_apart", "{shown}");
    // The list of implements says the same.
    let listed = get(&server, "/api/v1/implements").await;
    assert_eq!(listed[0]["kg_per_pulse"], shown["kg_per_pulse"]);
    assert_eq!(get(&server, &path).await.as_array().map(Vec::len), Some(3));

    // The test that was off removed: the mean of the other two, no warning.
    let third = third["id"].as_i64().expect("id");
    let (status, _) = send(server.admin(Method::DELETE, &format!("{path}/{third}"))).await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    let (status, _) = send(server.admin(Method::DELETE, &format!("{path}/{third}"))).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "removed once");
    let after = get(&server, &format!("/api/v1/implements/{id}")).await;
    assert!(
        close(&after["kg_per_pulse"], (0.0084 + 0.00845) / 2.0),
        "{after}"
    );
    assert_eq!(after["catch_tests"], 2);
    assert_eq!(after["warnings"], json!([]), "{after}");

    // A liquid's tests are in litres, never mixed with kg: a conflict with the tests
    // stored.
    let (status, body) = post(&server, &path, json!({"pulses": 1000, "litres": 8.4})).await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    assert_eq!(fields_of(&body), ["litres"]);

    // An unknown implement, or another implement's test, is not there.
    let (status, _) = post(
        &server,
        "/api/v1/implements/999999/catch-tests",
        json!({"pulses": 1, "kg": 1}),
    )
    .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let other = implement(&server, json!({"name": "Other", "working_width_m": 3.6, "wheel_diameter_m": 0.62,
        "sensors": [{"name": "proximity", "pulses_per_rev": 30}, {"name": "roller", "kind": "meter"}]}))
    .await;
    let first = first["id"].as_i64().expect("id");
    let (status, _) = send(server.admin(
        Method::DELETE,
        &format!("/api/v1/implements/{other}/catch-tests/{first}"),
    ))
    .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
}

#[tokio::test]
async fn every_bad_catch_test_is_refused_naming_its_field() {
    let server = Server::start().await;
    let id = implement(&server, metered_implement()).await;
    let path = format!("/api/v1/implements/{id}/catch-tests");
    let cases: &[(&str, &str)] = &[
        (r#"{"pulses": 0, "kg": 21}"#, "pulses"),
        (r#"{"pulses": -2500, "kg": 21}"#, "pulses"),
        (r#"{"pulses": 2500.5, "kg": 21}"#, "pulses"),
        (r#"{"pulses": 1000000001, "kg": 21}"#, "pulses"),
        (r#"{"pulses": 1e999, "kg": 21}"#, "pulses"),
        (r#"{"pulses": "2500", "kg": 21}"#, "pulses"),
        (r#"{"kg": 21}"#, "body"),
        (r#"{"pulses": 2500, "kg": 0}"#, "kg"),
        (r#"{"pulses": 2500, "kg": -21}"#, "kg"),
        (r#"{"pulses": 2500, "kg": 10000.5}"#, "kg"),
        (r#"{"pulses": 2500, "kg": 1e999}"#, "kg"),
        (r#"{"pulses": 2500, "kg": -1e999}"#, "kg"),
        (r#"{"pulses": 2500, "kg": "Infinity"}"#, "kg"),
        (r#"{"pulses": 2500, "litres": 0}"#, "litres"),
        (r#"{"pulses": 2500, "litres": 1e999}"#, "litres"),
        (r#"{"pulses": 2500, "kg": 21, "litres": 21}"#, "litres"),
        (r#"{"pulses": 2500}"#, "kg"),
    ];
    for (body, field) in cases {
        let (status, answer) = send(
            server
                .admin(Method::POST, &path)
                .header("content-type", "application/json")
                .body(*body),
        )
        .await;
        assert_eq!(
            status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{body} -> {answer}"
        );
        assert_eq!(answer["error"]["code"], "invalid", "{body} -> {answer}");
        assert_eq!(fields_of(&answer), [*field], "{body} -> {answer}");
    }
    // Every problem at once.
    let (_, answer) = post(&server, &path, json!({"pulses": 0, "kg": 0})).await;
    assert_eq!(fields_of(&answer), ["pulses", "kg"], "{answer}");
    assert_eq!(get(&server, &path).await, json!([]), "nothing was stored");
    // The largest values a test may have are taken.
    let (status, _) = post(
        &server,
        &path,
        json!({"pulses": 1_000_000_000, "kg": 10_000}),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED);
}

#[tokio::test]
async fn an_implement_without_a_meter_takes_no_catch_test() {
    let server = Server::start().await;
    let id = implement(&server, wheelgrid_tests::paper_implement()).await;
    let (status, body) = post(
        &server,
        &format!("/api/v1/implements/{id}/catch-tests"),
        json!({"pulses": 2500, "kg": 21}),
    )
    .await;
    // A good test of an implement that has no meter yet: a conflict with what is stored.
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    assert_eq!(fields_of(&body), ["kind"], "{body}");
    assert!(
        body["error"]["message"]
            .as_str()
            .is_some_and(|m| m.contains("no meter sensor")),
        "{body}"
    );
    let shown = get(&server, &format!("/api/v1/implements/{id}")).await;
    for absent in [
        "kg_per_pulse",
        "catch_tests",
        "kg_per_pulse_spread",
        "measured_delay_s",
    ] {
        assert!(shown.get(absent).is_none(), "{absent}: {shown}");
    }
}

#[tokio::test]
async fn a_changed_meter_sensor_leaves_the_old_tests_uncounted() {
    let server = Server::start().await;
    let id = implement(&server, metered_implement()).await;
    let path = format!("/api/v1/implements/{id}/catch-tests");
    post(&server, &path, json!({"pulses": 2500, "kg": 21.0})).await;
    let mut changed = metered_implement();
    changed["sensors"][2] = json!({"name": "roller", "kind": "meter", "max_pulses_per_s": 20000});
    let (status, shown) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/implements/{id}"))
            .json(&changed),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{shown}");
    assert_eq!(shown["catch_tests"], 0, "{shown}");
    assert!(shown.get("kg_per_pulse").is_none(), "{shown}");
    let listed = get(&server, &path).await;
    assert_eq!(listed[0]["counts"], false, "{listed}");
    // A test in litres counts now: the kg one no longer does.
    let (status, body) = post(&server, &path, json!({"pulses": 1000, "litres": 8.0})).await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    let shown = get(&server, &format!("/api/v1/implements/{id}")).await;
    assert_eq!(
        (&shown["catch_tests"], &shown["catch_test_unit"]),
        (&json!(1), &json!("litres"))
    );
}

/// The proximity switch's metres a pulse: 30 a turn of a 0.62 m wheel.
fn metres_per_pulse() -> f64 {
    std::f64::consts::PI * 0.62 / 30.0
}

/// The prescription of the 7 x 1 strip: 100 kg/ha in odd cells, 200 in even ones.
fn alternating() -> Value {
    let cells: Vec<Value> = (1..=7)
        .map(|m| json!({"m": m, "n": 1, "rate": if m % 2 == 1 { 100 } else { 200 }}))
        .collect();
    json!({"unit": "kg/ha", "default_rate": 0, "cells": cells})
}

/// The roller's product per pulse the test records.
const KG_PER_PULSE: f64 = 2.1 / 2500.0;
/// How late the simulated roller follows the rate of the ground under the implement.
const METER_LAG_MS: u64 = 1_000;

/// A bridge driving one pass down the strip at about 2 m/s, ten samples a second, its
/// roller turning for the rate of the cell the implement was in [`METER_LAG_MS`] before.
struct Drive {
    ws: wheelgrid_tests::Ws,
    seq: u64,
    t_ms: u64,
    /// Proximity pulses since the pass began.
    proximity: u32,
    /// The roller's pulses, with the fraction not yet a whole one (the bridge sends
    /// them modulo 2^32, as its 32-bit counter wraps).
    roller: f64,
    /// `(t_ms, metres into the pass, roller pulses)` of every sample in the pass.
    points: Vec<(u64, f64, f64)>,
}

impl Drive {
    async fn frame(&mut self, frame: impl FnOnce(u64, u64) -> Value) {
        self.seq += 1;
        say(&mut self.ws, frame(self.seq, self.t_ms)).await;
    }

    async fn sample(&mut self) {
        let counts = json!({"encoder": self.proximity * 12, "proximity": self.proximity,
            "roller": (self.roller.floor() as u64 % (1 << 32)) as u32});
        self.frame(|seq, t| json!({"type": "sample", "seq": seq, "t_ms": t, "counts": counts}))
            .await;
    }

    async fn press(&mut self, name: &str) {
        self.frame(|seq, t| key(seq, t, name)).await;
        self.settle().await;
    }

    /// Waits for the ack of the last frame: everything before it is in the job.
    async fn settle(&mut self) {
        while hear_type(&mut self.ws, "ack").await["seq"].as_u64() != Some(self.seq) {}
    }

    /// The rate under the implement at `t_ms` (0 before the pass and past the strip).
    fn rate_at(&self, t_ms: u64) -> f64 {
        let Some(&(_, s, _)) = self.points.iter().rev().find(|p| p.0 <= t_ms) else {
            return 0.0;
        };
        match (s / 40.0).floor() as u32 + 1 {
            m @ 1..=7 if m % 2 == 1 => 100.0,
            1..=7 => 200.0,
            _ => 0.0,
        }
    }

    /// Drives until `to_m` into the pass.
    async fn drive(&mut self, to_m: f64) {
        while f64::from(self.proximity) * metres_per_pulse() < to_m {
            self.t_ms += 100;
            self.proximity += 3;
            let s = f64::from(self.proximity) * metres_per_pulse();
            let rate = self.rate_at(self.t_ms.saturating_sub(METER_LAG_MS));
            let area_ha = 3.0 * metres_per_pulse() * 3.6 / 10_000.0;
            self.roller += rate * area_ha / KG_PER_PULSE;
            self.points.push((self.t_ms, s, self.roller.floor()));
            self.sample().await;
        }
        self.settle().await;
    }
}

#[tokio::test]
async fn a_job_started_after_a_catch_test_measures_with_it_and_its_delay_is_kept() {
    let server = Server::start().await;
    let strip = json!({"name": "Strip", "cell_length_m": 40, "cell_width_m": 3.6,
        "cells_along": 7, "cells_across": 1});
    let (_, field) = post(&server, "/api/v1/fields", strip).await;
    let field_id = field["id"].as_i64().expect("field");
    let (status, body) = send(
        server
            .admin(
                Method::PUT,
                &format!("/api/v1/fields/{field_id}/prescription"),
            )
            .json(&alternating()),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{body}");
    let implement_id = implement(&server, metered_implement()).await;
    let (status, _) = post(
        &server,
        &format!("/api/v1/implements/{implement_id}/catch-tests"),
        json!({"pulses": 2500, "kg": 2.1}),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED);
    let (device_id, token) = server.device("cab-pi").await;
    let (status, job) = post(
        &server,
        "/api/v1/jobs",
        json!({"name": "Strip urea", "field_id": field_id, "implement_id": implement_id,
            "device_id": device_id}),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{job}");
    let job_id = job["id"].as_i64().expect("job");

    // A catch test's pulses are counted from a connected bridge.
    let counts = format!("/api/v1/devices/{device_id}/counts");
    let (status, body) = send(server.admin(Method::GET, &counts)).await;
    assert_eq!(status, StatusCode::CONFLICT, "not connected yet: {body}");
    let (status, _) = send(server.admin(Method::GET, "/api/v1/devices/999999/counts")).await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let mut ws = server.ws(Some(&token)).await.expect("connects");
    say(
        &mut ws,
        json!({"type": "hello", "protocol": 1, "boot": "b1",
            "sensors": ["encoder", "proximity", "roller"]}),
    )
    .await;
    hear_type(&mut ws, "welcome").await;
    let mut drive = Drive {
        ws,
        seq: 0,
        t_ms: 0,
        proximity: 0,
        roller: 0.0,
        points: Vec::new(),
    };
    drive.roller = 4_294_967_290.0;
    drive.sample().await;
    drive.press("pass_start").await;
    let (status, read) = send(server.admin(Method::GET, &counts)).await;
    assert_eq!(status, StatusCode::OK, "{read}");
    assert_eq!(
        (&read["boot"], &read["counts"]),
        (
            &json!("b1"),
            &json!({"encoder": 0, "proximity": 0, "roller": 4_294_967_290u32})
        )
    );
    drive.points.push((0, 0.0, drive.roller));
    drive.drive(290.0).await;
    drive.press("pass_end").await;

    // Every stay measured with the test's product per pulse: the roller's pulses while
    // the implement was in it, as the test counted them.
    let (_, stays) =
        send(server.admin(Method::GET, &format!("/api/v1/jobs/{job_id}/as-applied"))).await;
    let stays = stays.as_array().expect("stays").clone();
    assert_eq!(stays.len(), 7, "{stays:?}");
    let pulses_at = |s: f64| {
        let i = drive.points.partition_point(|p| p.1 <= s);
        let (a, b) = (drive.points[i - 1], drive.points[i]);
        a.2 + (b.2 - a.2) * (s - a.1) / (b.1 - a.1)
    };
    for stay in &stays {
        let (from, to) = (
            stay["from_m"].as_f64().unwrap(),
            stay["to_m"].as_f64().unwrap(),
        );
        let expected = (pulses_at(to) - pulses_at(from)) * KG_PER_PULSE;
        let measured = stay["measured_kg"]
            .as_f64()
            .unwrap_or_else(|| panic!("{stay}"));
        assert!(
            (measured - expected).abs() < 1e-6 * expected.max(1.0),
            "{stay}: {expected}"
        );
    }

    let (status, _) = post(&server, &format!("/api/v1/jobs/{job_id}/finish"), json!({})).await;
    assert_eq!(status, StatusCode::OK);
    // The roller followed each change a second late: the finished job kept the
    // response times it measured, and the implement offers their median.
    let shown = get(&server, &format!("/api/v1/implements/{implement_id}")).await;
    let changes = shown["measured_delay_changes"].as_u64().unwrap_or(0);
    assert!(changes >= 5, "{shown}");
    let delay = shown["measured_delay_s"].as_f64().unwrap_or(f64::NAN);
    assert!((delay - 1.0).abs() <= 0.25, "{shown}");

    // The page offers it with one press where the implement's delay is another: the
    // button's body is the implement as it is, with the measured delay, and its meter
    // stays the same, so the test still counts.
    let mut guessed = metered_implement();
    guessed["metering_delay_s"] = json!(5);
    let (status, body) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/implements/{implement_id}"))
            .json(&guessed),
    )
    .await;
    assert_eq!(
        (status, &body["catch_tests"]),
        (StatusCode::OK, &json!(1)),
        "{body}"
    );
    let (client, csrf) = server.signed_in("otto", "operator").await;
    let page = client
        .get(format!("{}/implements/{implement_id}", server.base))
        .send()
        .await
        .expect("page")
        .text()
        .await
        .expect("html");
    let body = page
        .split("data-body=\"")
        .nth(1)
        .and_then(|rest| rest.split('"').next())
        .unwrap_or_else(|| panic!("no 'Use as metering delay' button: {page}"))
        .replace("&#34;", "\"")
        .replace("&quot;", "\"")
        .replace("&#39;", "'")
        .replace("&amp;", "&");
    let body: Value = serde_json::from_str(&body).expect("the button's body");
    let (status, changed) = send(
        client
            .put(format!("{}/api/v1/implements/{implement_id}", server.base))
            .header("x-csrf-token", &csrf)
            .json(&body),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{changed}");
    assert_eq!(
        changed["metering_delay_s"],
        json!((delay * 10.0).round() / 10.0)
    );
    assert_eq!(changed["catch_tests"], 1, "{changed}");
}

#[tokio::test]
async fn the_implement_page_shows_the_meter_and_offers_a_catch_test_to_those_who_may() {
    let server = Server::start().await;
    let id = implement(&server, metered_implement()).await;
    let path = format!("/api/v1/implements/{id}/catch-tests");
    post(&server, &path, json!({"pulses": 2500, "kg": 21.0})).await;
    post(&server, &path, json!({"pulses": 1000, "kg": 9.0})).await;
    let page = |role: &'static str, name: &'static str| {
        let server = &server;
        async move {
            let (client, _) = server.signed_in(name, role).await;
            let response = client
                .get(format!("{}/implements/{id}", server.base))
                .send()
                .await
                .expect("page");
            assert_eq!(response.status(), StatusCode::OK);
            response.text().await.expect("html")
        }
    };
    let viewer = page("viewer", "vera").await;
    assert!(viewer.contains("roller (the meter)"), "{viewer}");
    assert!(viewer.contains("the mean of 2 catch tests,"), "{viewer}");
    assert!(
        viewer.contains("catch tests that count are 7.1 % apart"),
        "{viewer}"
    );
    assert!(
        !viewer.contains("Record the catch test"),
        "a viewer records nothing"
    );
    assert!(!viewer.contains("catch-tests/1"), "nor removes a test");
    let operator = page("operator", "otto").await;
    for shown in [
        "Record the catch test",
        "Start counting",
        "catch-tests/1",
        "implement.js",
    ] {
        assert!(operator.contains(shown), "{shown}: {operator}");
    }
    // An implement without a meter has no meter section.
    let plain = implement(&server, wheelgrid_tests::paper_implement()).await;
    let (client, _) = server.signed_in("olga", "operator").await;
    let html = client
        .get(format!("{}/implements/{plain}", server.base))
        .send()
        .await
        .expect("page")
        .text()
        .await
        .expect("html");
    assert!(
        html.contains("Change it") && !html.contains("Catch tests"),
        "{html}"
    );
    // The page and the script need a session.
    let anonymous = reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .expect("client");
    let response = anonymous
        .get(format!("{}/implements/{id}", server.base))
        .send()
        .await
        .expect("answer");
    assert_eq!(response.status(), StatusCode::SEE_OTHER);
}

#[tokio::test]
async fn a_meter_added_to_a_calibrated_implement_keeps_its_calibration_and_is_not_in_it() {
    let server = Server::start().await;
    let id = implement(&server, wheelgrid_tests::paper_implement()).await;
    let (status, calibration) = post(
        &server,
        "/api/v1/calibrations",
        json!({"name": "Poles",
        "implement_id": id, "pole_spacing_m": 25, "kind": "calibration"}),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{calibration}");
    let calibration_id = calibration["id"].as_i64().expect("id");
    // The wheel's sensors are the calibration's; a meter is not among them.
    let mut with_meter = wheelgrid_tests::paper_implement();
    with_meter["sensors"]
        .as_array_mut()
        .expect("sensors")
        .push(json!({"name": "roller", "kind": "meter"}));
    let (status, changed) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/implements/{id}"))
            .json(&with_meter),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{changed}");
    let (status, run) = post(
        &server,
        &format!("/api/v1/calibrations/{calibration_id}/runs"),
        wheelgrid_tests::paper_run(),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{run}");
    // A wheel sensor changed is still refused.
    let mut other_wheel = with_meter.clone();
    other_wheel["sensors"][0]["pulses_per_rev"] = json!(500);
    let (status, _) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/implements/{id}"))
            .json(&other_wheel),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT);
}
