//! What office work a client's input decides may cost, and what text it may carry: each
//! attack of issue 24 on the office's budget and on names, reproduced against the real
//! server and shown to hold.

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use std::time::{Duration, Instant};
use wheelgrid_tests::{Server, north_12, send};

async fn field(server: &Server, body: &Value) -> i64 {
    let (status, field) = send(server.admin(Method::POST, "/api/v1/fields").json(body)).await;
    assert_eq!(status, StatusCode::CREATED, "{field}");
    field["id"].as_i64().expect("id")
}

#[tokio::test]
async fn names_and_units_refuse_control_and_direction_characters() {
    let server = Server::start().await;
    // A right-to-left override makes "North 12\u{202E}21" read as another field's name;
    // a bell or an escape sequence is no part of a name, and XML cannot carry it.
    for name in [
        "North\u{202E}21 htroN",
        "North\u{7} 12",
        "North\u{1b}[31m 12",
    ] {
        let mut body = north_12();
        body["name"] = json!(name);
        let (status, answer) = send(server.admin(Method::POST, "/api/v1/fields").json(&body)).await;
        assert_eq!(
            status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{name:?}: {answer}"
        );
        let detail = &answer["error"]["details"][0];
        assert_eq!(detail["field"], "name", "{answer}");
        assert!(
            detail["message"]
                .as_str()
                .is_some_and(|m| m.contains("control or text-direction characters")),
            "{answer}"
        );
    }
    let (status, answer) = send(
        server
            .admin(Method::POST, "/api/v1/devices")
            .json(&json!({"name": "cab\u{2066}1"})),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");

    let id = field(&server, &north_12()).await;
    let (status, answer) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/fields/{id}/prescription"))
            .json(&json!({"unit": "kg\u{202E}/ha", "default_rate": 100, "cells": []})),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
    assert!(answer.to_string().contains("U+202E"), "{answer}");
    // Letters of every language are names.
    let mut body = north_12();
    body["name"] = json!("Ährenfeld – شمال 12");
    field(&server, &body).await;
}

/// A GeoJSON of `features` squares, each holding the whole of a field at (43.83,
/// 125.35) two kilometres a side, all at one rate: every feature places every cell.
fn squares_over_the_field(features: usize) -> String {
    let square = r#"{"type":"Feature","properties":{"rate":120},"geometry":{"type":"Polygon","coordinates":[[[125.34,43.82],[125.40,43.82],[125.40,43.86],[125.34,43.86],[125.34,43.82]]]}}"#;
    let mut body = String::from(r#"{"type":"FeatureCollection","features":["#);
    for i in 0..features {
        if i > 0 {
            body.push(',');
        }
        body.push_str(square);
    }
    body.push_str("]}");
    body
}

#[tokio::test]
async fn office_work_past_its_budget_stops_and_the_right_password_still_gets_in() {
    let server = Server::start().await;
    // 4 million cells, and 20,000 features (the most an upload may hold) over all of
    // them: 80 billion cells to place, hours of work if nothing stopped it.
    let mut big = north_12();
    big["name"] = json!("big");
    big["cell_length_m"] = json!(1);
    big["cell_width_m"] = json!(1);
    big["cells_along"] = json!(2000);
    big["cells_across"] = json!(2000);
    big["origin"]["bearing_deg"] = json!(0);
    let big = field(&server, &big).await;
    let upload = squares_over_the_field(20_000);
    println!("the upload: {} bytes", upload.len());
    let started = Instant::now();
    // Two at once: every office thread.
    let costly: Vec<_> = (0..2)
        .map(|_| {
            let request = server
                .admin(
                    Method::PUT,
                    &format!("/api/v1/fields/{big}/prescription?dry_run=true"),
                )
                .header("content-type", "application/geo+json")
                .body(upload.clone());
            tokio::spawn(async move {
                let r = request.send().await.expect("an answer");
                (r.status(), started.elapsed())
            })
        })
        .collect();

    // While they run, a user signs in with the right password, again and again: the
    // hashing has threads of its own.
    let (status, body) = send(server.admin(Method::POST, "/api/v1/users").json(
        &json!({"username": "farmer", "password": "a-long-one-time-pass", "role": "operator"}),
    ))
    .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    tokio::time::sleep(Duration::from_secs(3)).await;
    let mut signed_in = 0;
    while started.elapsed() < Duration::from_secs(20) {
        let answer = server
            .anonymous(Method::POST, "/api/v1/session")
            .json(&json!({"username": "farmer", "password": "a-long-one-time-pass"}))
            .send()
            .await
            .expect("an answer");
        assert_eq!(
            answer.status(),
            StatusCode::OK,
            "sign-in while the office is full"
        );
        signed_in += 1;
        tokio::time::sleep(Duration::from_secs(2)).await;
    }
    for job in costly {
        let (status, at) = job.await.expect("task");
        println!("a costly upload answered {status} after {at:?}");
        assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE);
    }
    // The work stopped at its budget, so the threads are free for the next upload:
    // were they still placing, it would wait its 20 s and be turned away.
    let small = field(&server, &north_12()).await;
    let asked = Instant::now();
    let (status, answer) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/fields/{small}/prescription"))
            .json(&json!({"unit": "kg/ha", "default_rate": 100, "cells": [{"m": 1, "n": 1, "rate": 180}]})),
    )
    .await;
    println!(
        "{signed_in} sign-ins with the right password while the office was full; the next \
         upload answered {status} in {:?}",
        asked.elapsed()
    );
    assert_eq!(status, StatusCode::OK, "{answer}");
}
