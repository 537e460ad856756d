//! Fields, implements and devices: every validation rule, conflicts, limits and restarts.

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use wheelgrid_tests::{Server, north_12, paper_implement, send};

/// `body` with `key` set to `value` (`null` removes it).
fn with(mut body: Value, key: &str, value: Value) -> Value {
    let map = body.as_object_mut().expect("an object");
    if value.is_null() {
        map.remove(key);
    } else {
        map.insert(key.to_string(), value);
    }
    body
}

/// Posts `body` to `path` and asserts a 422 whose details name exactly `fields`.
async fn check_invalid(server: &Server, path: &str, body: Value, fields: &[&str]) {
    let (status, answer) = send(server.admin(Method::POST, path).json(&body)).await;
    assert_eq!(
        status,
        StatusCode::UNPROCESSABLE_ENTITY,
        "{body} -> {answer}"
    );
    assert_eq!(answer["error"]["code"], "invalid");
    let named: Vec<&str> = answer["error"]["details"]
        .as_array()
        .expect("details")
        .iter()
        .map(|d| d["field"].as_str().unwrap_or(""))
        .collect();
    assert_eq!(named, fields, "{body} -> {answer}");
}

#[tokio::test]
async fn every_field_rule_has_its_case() {
    let server = Server::start().await;
    let cases: Vec<(Value, Vec<&str>)> = vec![
        (with(north_12(), "name", json!("  ")), vec!["name"]),
        (
            with(north_12(), "cell_length_m", json!(0)),
            vec!["cell_length_m"],
        ),
        (
            with(north_12(), "cell_width_m", json!(-3)),
            vec!["cell_width_m"],
        ),
        (with(north_12(), "lean_deg", json!(85)), vec!["lean_deg"]),
        (
            with(north_12(), "cells_along", json!(0)),
            vec!["cells_along"],
        ),
        (
            with(north_12(), "cells_across", json!(20000)),
            vec!["cells_across"],
        ),
        (
            with(north_12(), "cells_along", json!(-1)),
            vec!["cells_along"],
        ),
        (
            with(north_12(), "cells_along", json!("seven")),
            vec!["cells_along"],
        ),
        (with(north_12(), "cell_length_m", Value::Null), vec!["body"]),
        (
            with(
                north_12(),
                "origin",
                json!({"lat": 95, "lon": 125.35, "bearing_deg": 12.5}),
            ),
            vec!["origin.lat"],
        ),
        (
            with(
                north_12(),
                "origin",
                json!({"lat": 43.8, "lon": 200, "bearing_deg": 400}),
            ),
            vec!["origin.lon", "origin.bearing_deg"],
        ),
        (
            with(
                with(north_12(), "cell_length_m", json!(-1)),
                "name",
                json!(""),
            ),
            vec!["name", "cell_length_m"],
        ),
    ];
    for (body, fields) in cases {
        check_invalid(&server, "/api/v1/fields", body, &fields).await;
    }
    let (status, fields) = send(server.admin(Method::GET, "/api/v1/fields")).await;
    assert_eq!(
        (status, fields),
        (StatusCode::OK, json!([])),
        "nothing invalid was stored"
    );
}

#[tokio::test]
async fn every_implement_rule_has_its_case() {
    let server = Server::start().await;
    let sensors = |list: Value| with(paper_implement(), "sensors", list);
    let cases: Vec<(Value, Vec<&str>)> = vec![
        (
            with(paper_implement(), "working_width_m", json!(0)),
            vec!["working_width_m"],
        ),
        (
            with(paper_implement(), "working_width_m", json!(100)),
            vec!["working_width_m"],
        ),
        (
            with(paper_implement(), "wheel_diameter_m", json!(-0.6)),
            vec!["wheel_diameter_m"],
        ),
        (sensors(json!([])), vec!["sensors", "primary_sensor"]),
        (
            sensors(
                json!([{"name": "encoder", "pulses_per_rev": 0}, {"name": "proximity", "pulses_per_rev": 30}]),
            ),
            vec!["sensors[0].pulses_per_rev"],
        ),
        (
            sensors(
                json!([{"name": "proximity", "pulses_per_rev": 360}, {"name": "proximity", "pulses_per_rev": 30}]),
            ),
            vec!["sensors[1].name"],
        ),
        (
            sensors(
                json!([{"name": "Encoder 1", "pulses_per_rev": 360}, {"name": "proximity", "pulses_per_rev": 30}]),
            ),
            vec!["sensors[0].name"],
        ),
        (
            with(paper_implement(), "primary_sensor", json!("gps")),
            vec!["primary_sensor"],
        ),
        (
            // A wheel sensor needs its pulses a revolution (a meter sensor does not).
            with(
                paper_implement(),
                "sensors",
                json!([{"name": "encoder"}, {"name": "proximity", "pulses_per_rev": 30}]),
            ),
            vec!["sensors[0].pulses_per_rev"],
        ),
    ];
    for (body, fields) in cases {
        check_invalid(&server, "/api/v1/implements", body, &fields).await;
    }
    check_invalid(&server, "/api/v1/devices", json!({"name": ""}), &["name"]).await;
    // A body is an object: an array is not read by position as one.
    check_invalid(&server, "/api/v1/devices", json!(["cab-pi"]), &["body"]).await;
    let (status, answer) = send(
        server
            .admin(Method::PUT, "/api/v1/users/1")
            .json(&json!([])),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
    assert_eq!(answer["error"]["details"][0]["field"], "body");
    // The first sensor is the primary one when none is named.
    let (status, made) = send(server.admin(Method::POST, "/api/v1/implements").json(&with(
        paper_implement(),
        "primary_sensor",
        Value::Null,
    )))
    .await;
    assert_eq!(status, StatusCode::CREATED);
    assert_eq!(made["primary_sensor"], "encoder");
    let mpp = made["sensors"][1]["metres_per_pulse"]
        .as_f64()
        .expect("metres per pulse");
    assert!((mpp - std::f64::consts::PI * 0.62 / 30.0).abs() < 1e-12);
}

#[tokio::test]
async fn malformed_too_large_and_mistyped_bodies_get_their_codes() {
    let server = Server::start().await;
    let (status, body) = send(
        server
            .admin(Method::POST, "/api/v1/fields")
            .header("content-type", "application/json")
            .body("{\"name\": "),
    )
    .await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{body}");
    assert_eq!(body["error"]["code"], "bad_request");
    let (status, _) = send(
        server
            .admin(Method::POST, "/api/v1/fields")
            .header("content-type", "text/plain")
            .body("name=x"),
    )
    .await;
    assert_eq!(status, StatusCode::UNSUPPORTED_MEDIA_TYPE);
    let huge = json!({"name": "x".repeat(100_000)});
    let (status, body) = send(server.admin(Method::POST, "/api/v1/fields").json(&huge)).await;
    assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE, "{body}");
    assert_eq!(body["error"]["code"], "too_large");
    let (status, body) = send(server.admin(Method::GET, "/api/v1/fields/abc")).await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{body}");
    let (status, body) = send(server.admin(Method::GET, "/api/v1/fields/42")).await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    assert_eq!(body["error"]["message"], "no field with id 42");
}

#[tokio::test]
async fn a_field_answers_its_grid_and_a_put_replaces_it() {
    let server = Server::start().await;
    let (status, field) = send(
        server
            .admin(Method::POST, "/api/v1/fields")
            .json(&north_12()),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{field}");
    let id = field["id"].as_i64().expect("id");
    assert_eq!(field["row_length_m"], 280.0);
    assert_eq!(field["area_ha"], 5.6);
    assert_eq!(field["origin"]["bearing_deg"], 12.5);
    let renamed = with(
        with(north_12(), "name", json!("North 12 east")),
        "lean_deg",
        json!(10),
    );
    let (status, field) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/fields/{id}"))
            .json(&renamed),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{field}");
    assert_eq!(field["name"], "North 12 east");
    assert!(
        (field["column_width_m"].as_f64().expect("w") - 20.0 * 10f64.to_radians().cos()).abs()
            < 1e-12
    );
    let (status, _) = send(server.admin(Method::DELETE, &format!("/api/v1/fields/{id}"))).await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    let (status, _) = send(server.admin(Method::GET, &format!("/api/v1/fields/{id}"))).await;
    assert_eq!(status, StatusCode::NOT_FOUND);
}

#[tokio::test]
async fn changes_that_would_orphan_a_prescription_or_a_calibration_are_conflicts() {
    let server = Server::start().await;
    let (_, field) = send(
        server
            .admin(Method::POST, "/api/v1/fields")
            .json(&north_12()),
    )
    .await;
    let id = field["id"].as_i64().expect("id");
    let (status, _) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/fields/{id}/prescription"))
            .header("content-type", "text/csv")
            .body("m,n,rate\n1,1,180\n"),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    // Renaming is fine; regridding is not.
    let (status, _) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/fields/{id}"))
            .json(&with(north_12(), "name", json!("N12"))),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, body) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/fields/{id}"))
            .json(&with(north_12(), "cells_along", json!(8))),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    assert!(
        body["error"]["message"]
            .as_str()
            .unwrap_or("")
            .contains("prescription"),
        "{body}"
    );

    let (_, implement) = send(
        server
            .admin(Method::POST, "/api/v1/implements")
            .json(&paper_implement()),
    )
    .await;
    let imp = implement["id"].as_i64().expect("id");
    let setup =
        json!({"name": "autumn", "implement_id": imp, "pole_spacing_m": 25, "kind": "calibration"});
    let (status, _) = send(
        server
            .admin(Method::POST, "/api/v1/calibrations")
            .json(&setup),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED);
    let (status, body) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/implements/{imp}"))
            .json(&with(paper_implement(), "wheel_diameter_m", json!(0.7))),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    let (status, _) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/implements/{imp}"))
            .json(&with(paper_implement(), "name", json!("renamed"))),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, body) =
        send(server.admin(Method::DELETE, &format!("/api/v1/implements/{imp}"))).await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
}

#[tokio::test]
async fn data_survives_a_restart() {
    let server = Server::start().await;
    let (_, field) = send(
        server
            .admin(Method::POST, "/api/v1/fields")
            .json(&north_12()),
    )
    .await;
    let (_, implement) = send(
        server
            .admin(Method::POST, "/api/v1/implements")
            .json(&paper_implement()),
    )
    .await;
    let (device, _) = server.device("cab-pi").await;
    let id = field["id"].as_i64().expect("id");
    let (status, _) = send(server.admin(Method::PUT, &format!("/api/v1/fields/{id}/prescription")).json(&json!({"unit": "kg/ha", "default_rate": 150, "cells": [{"m": 2, "n": 3, "rate": 210}]}))).await;
    assert_eq!(status, StatusCode::OK);
    let token = server.user_token("otto", "operator").await;
    let server = server.restart().await;
    let (_, fields) = send(server.admin(Method::GET, "/api/v1/fields")).await;
    assert_eq!(fields[0], with(field, "has_prescription", json!(true)));
    let (_, implements) = send(server.admin(
        Method::GET,
        &format!("/api/v1/implements/{}", implement["id"]),
    ))
    .await;
    assert_eq!(implements, implement);
    let (_, devices) = send(server.admin(Method::GET, &format!("/api/v1/devices/{device}"))).await;
    assert_eq!(devices["name"], "cab-pi");
    let (_, prescription) =
        send(server.admin(Method::GET, &format!("/api/v1/fields/{id}/prescription"))).await;
    assert_eq!(
        prescription,
        json!({"unit": "kg/ha", "default_rate": 150.0, "cells": [{"m": 2, "n": 3, "rate": 210.0}]})
    );
    let (status, _) = send(server.as_token(Method::GET, "/api/v1/fields", &token)).await;
    assert_eq!(status, StatusCode::OK, "tokens survive too");
}

#[tokio::test]
async fn names_a_farmer_tells_apart_by_are_unique_and_can_be_changed() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0).await;
    let taken = |answer: &Value| {
        let d = &answer["error"]["details"][0];
        (
            d["field"].clone(),
            d["message"].as_str().unwrap_or("").to_string(),
        )
    };
    // A second field called "strip " (case and spaces aside) is a conflict (409) with what
    // is stored, naming the field.
    let mut field = north_12();
    field["name"] = json!("strip ");
    let (status, answer) = send(server.admin(Method::POST, "/api/v1/fields").json(&field)).await;
    assert_eq!(status, StatusCode::CONFLICT, "{answer}");
    assert_eq!(
        taken(&answer),
        (
            json!("name"),
            "another field is already called “strip”: give this one a name that tells them apart"
                .into()
        )
    );
    // A clash beside a bad figure is invalid input, answered 422 naming both.
    field["cell_length_m"] = json!(-1);
    let (status, answer) = send(server.admin(Method::POST, "/api/v1/fields").json(&field)).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
    let named: Vec<&str> = answer["error"]["details"]
        .as_array()
        .expect("details")
        .iter()
        .filter_map(|d| d["field"].as_str())
        .collect();
    assert!(
        named.contains(&"name") && named.contains(&"cell_length_m"),
        "{answer}"
    );
    // Renaming a field to its own name is no clash; to another's is.
    let mut same = north_12();
    same["name"] = json!("North 12");
    let (_, other) = send(server.admin(Method::POST, "/api/v1/fields").json(&same)).await;
    let other_id = other["id"].as_i64().expect("id");
    let (status, answer) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/fields/{other_id}"))
            .json(&same),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{answer}");
    same["name"] = json!("STRIP");
    let (status, _) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/fields/{other_id}"))
            .json(&same),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT);

    let (status, answer) = send(
        server
            .admin(Method::POST, "/api/v1/implements")
            .json(&paper_implement()),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{answer}");
    assert!(
        taken(&answer)
            .1
            .starts_with("another implement is already called")
    );

    // Devices: a clash is refused, a rename works, and a revoked device's name is free.
    let (status, answer) = send(
        server
            .admin(Method::POST, "/api/v1/devices")
            .json(&json!({"name": "Cab-Pi"})),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{answer}");
    let device = format!("/api/v1/devices/{}", seeded.device_id);
    let (status, renamed) = send(
        server
            .admin(Method::PUT, &device)
            .json(&json!({"name": "  tractor 2 "})),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{renamed}");
    assert_eq!(renamed["name"], "tractor 2");
    let (status, _) = send(
        server
            .admin(Method::POST, "/api/v1/devices")
            .json(&json!({"name": "cab-pi"})),
    )
    .await;
    assert_eq!(
        status,
        StatusCode::CREATED,
        "the old name is free once renamed"
    );
    let (status, _) = send(
        server
            .admin(Method::PUT, "/api/v1/devices/9999")
            .json(&json!({"name": "x"})),
    )
    .await;
    assert_eq!(status, StatusCode::NOT_FOUND);

    // Calibrations: unique on creation and on renaming.
    let cal = json!({"name": "Autumn", "implement_id": seeded.implement_id, "pole_spacing_m": 25, "kind": "calibration"});
    let (status, first) = send(
        server
            .admin(Method::POST, "/api/v1/calibrations")
            .json(&cal),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{first}");
    let (status, _) = send(
        server
            .admin(Method::POST, "/api/v1/calibrations")
            .json(&cal),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT);
    let path = format!("/api/v1/calibrations/{}", first["id"]);
    let (status, renamed) = send(
        server
            .admin(Method::PUT, &path)
            .json(&json!({"name": "Autumn, north headland"})),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{renamed}");
    assert_eq!(renamed["name"], "Autumn, north headland");
    let (status, answer) = send(server.admin(Method::PUT, &path).json(&json!({"name": ""}))).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
}

#[tokio::test]
async fn a_finished_job_is_archived_and_brought_back_but_a_running_one_is_not() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0).await;
    let archived = format!("/api/v1/jobs/{}/archived", seeded.job_id);
    let (status, answer) = send(
        server
            .admin(Method::PUT, &archived)
            .json(&json!({"archived": true})),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{answer}");
    assert!(
        answer["error"]["message"]
            .as_str()
            .is_some_and(|m| m.contains("still running; finish it first")),
        "{answer}"
    );
    send(server.admin(
        Method::POST,
        &format!("/api/v1/jobs/{}/finish", seeded.job_id),
    ))
    .await;
    let (status, job) = send(
        server
            .admin(Method::PUT, &archived)
            .json(&json!({"archived": true})),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{job}");
    assert!(job["archived_ms"].as_i64().is_some(), "{job}");
    let (_, list) = send(server.admin(Method::GET, "/api/v1/jobs")).await;
    assert!(list[0]["archived_ms"].as_i64().is_some(), "{list}");
    // The record stays whole while archived.
    let (status, _) = send(server.admin(
        Method::GET,
        &format!("/api/v1/jobs/{}/as-applied", seeded.job_id),
    ))
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, job) = send(
        server
            .admin(Method::PUT, &archived)
            .json(&json!({"archived": false})),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{job}");
    assert_eq!(job["archived_ms"], Value::Null);
}

/// Fields without an origin or a row length, then fields with both, and each changed to
/// the other: on PostgreSQL the office's statements must not keep the types of the
/// first fields' NULLs (sqlx's Any driver binds a NULL double as a float4). More of each
/// than the office pool has connections, so that some connection runs each statement
/// first with NULLs and then with figures.
#[tokio::test]
async fn fields_with_and_without_their_optional_figures_follow_one_another() {
    let server = Server::start().await;
    let bare = json!({"name": "Bare", "cell_length_m": 40, "cell_width_m": 3.6,
        "cells_along": 10, "cells_across": 2});
    let mut full = bare.clone();
    full["row_length_m"] = json!(396);
    full["origin"] = json!({"lat": 52.1, "lon": 5.2, "bearing_deg": 12.5});
    let named = |body: &Value, name: String| with(body.clone(), "name", json!(name));
    let mut ids = Vec::new();
    for i in 0..40 {
        let body = if i < 20 { &bare } else { &full };
        let (status, made) = send(
            server
                .admin(Method::POST, "/api/v1/fields")
                .json(&named(body, format!("Field {i}"))),
        )
        .await;
        assert_eq!(status, StatusCode::CREATED, "field {i}: {made}");
        ids.push(made["id"].as_i64().expect("id"));
    }
    for (i, id) in ids.iter().enumerate() {
        let body = if i < 20 { &full } else { &bare };
        let (status, changed) = send(
            server
                .admin(Method::PUT, &format!("/api/v1/fields/{id}"))
                .json(&named(body, format!("Changed {i}"))),
        )
        .await;
        assert_eq!(status, StatusCode::OK, "field {i}: {changed}");
    }
    let (_, field) = send(server.admin(Method::GET, &format!("/api/v1/fields/{}", ids[0]))).await;
    assert_eq!(field["row_length_m"], 396.0, "{field}");
    let (_, field) = send(server.admin(Method::GET, &format!("/api/v1/fields/{}", ids[39]))).await;
    assert_eq!(field["row_length_m"], 400.0, "{field}");
}

/// The document's pattern for a name takes exactly the names the server takes: an
/// outside fuzzer generating names from it gets none refused.
#[tokio::test]
async fn the_documents_name_pattern_is_the_servers_name_rule() {
    let server = Server::start().await;
    let (_, document) = send(server.admin(Method::GET, "/api/v1/openapi.json")).await;
    let name = document["components"]["schemas"]["FieldInput"]["properties"]["name"].clone();
    let pattern = jsonschema::validator_for(&name).expect("a schema");
    let cases = [
        "North 12".to_string(),
        "  spaced  ".into(),
        "名字 Feld".into(),
        "\u{00A0}x\u{3000}".into(),
        "x".repeat(100),
        format!("  {}  ", "y".repeat(100)),
        String::new(),
        "   ".into(),
        "\tname".into(),
        "a\u{0}b".into(),
        "a\u{200E}b".into(),
        "a\u{0085}".into(),
        "z".repeat(101),
    ];
    let mut taken = 0;
    for (i, case) in cases.iter().enumerate() {
        let mut field = north_12();
        field["name"] = json!(case);
        // Names are unique: a field made is deleted before the next case.
        let (status, answer) =
            send(server.admin(Method::POST, "/api/v1/fields").json(&field)).await;
        let documented = pattern.is_valid(&json!(case));
        assert_eq!(
            status == StatusCode::CREATED,
            documented,
            "case {i} {case:?}: the server answered {status} {answer}, the document says {documented}"
        );
        if documented {
            taken += 1;
            let id = answer["id"].as_i64().expect("id");
            send(server.admin(Method::DELETE, &format!("/api/v1/fields/{id}"))).await;
        }
    }
    assert_eq!(taken, 6, "the first six cases are names");
}
