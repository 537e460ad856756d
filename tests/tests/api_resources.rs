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

/// A validator for the document's schema `name`, its references resolved in the document
/// and its formats checked, as an outside fuzzer reads them.
fn documented(document: &Value, name: &str) -> jsonschema::Validator {
    let root = json!({"$ref": format!("#/components/schemas/{name}"),
        "components": document["components"].clone()});
    jsonschema::options()
        .should_validate_formats(true)
        .build(&root)
        .expect("a schema")
}

/// A calibration (not a validation) of `implement` made through the API; answers its id.
async fn calibration(server: &Server, implement: i64, name: &str) -> i64 {
    let body = json!({"name": name, "implement_id": implement, "pole_spacing_m": 25,
        "kind": "calibration"});
    let (status, made) = send(
        server
            .admin(Method::POST, "/api/v1/calibrations")
            .json(&body),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{made}");
    made["id"].as_i64().expect("calibration id")
}

/// Whether the server's answer agrees with the document: what the document allows is
/// never 422 (a 409 for something not stored is the state, not the shape), and what it
/// refuses is 422.
fn agrees(documented: bool, status: StatusCode) -> bool {
    documented == (status != StatusCode::UNPROCESSABLE_ENTITY)
}

/// The rules across a body's fields that a schema can state are in the document, and
/// hold case by case against the server: a wheel sensor's pulses a revolution, a
/// coefficient or a calibration, and a rate's unit. An outside fuzzer generating bodies
/// from the document gets none of these refused.
#[tokio::test]
async fn the_documents_cross_field_rules_are_the_servers() {
    let server = Server::start().await;
    let (_, document) = send(server.admin(Method::GET, "/api/v1/openapi.json")).await;

    // A wheel sensor needs its pulses; a meter does not.
    let implement = documented(&document, "ImplementInput");
    let wheel = json!({"name": "encoder", "pulses_per_rev": 360});
    let encoder = Some("encoder");
    let sensors = [
        (json!([wheel]), encoder, true),
        (
            json!([wheel, {"name": "feed", "kind": "meter"}]),
            encoder,
            true,
        ),
        (
            json!([wheel, {"name": "feed", "kind": "meter", "pulses_per_rev": 0}]),
            encoder,
            true,
        ),
        (json!([{"name": "encoder"}]), encoder, false),
        (
            json!([{"name": "encoder", "pulses_per_rev": 0}]),
            encoder,
            false,
        ),
        (
            json!([{"name": "encoder", "kind": "wheel"}]),
            encoder,
            false,
        ),
        (
            json!([wheel, {"name": "proximity", "kind": "wheel", "pulses_per_rev": 0}]),
            encoder,
            false,
        ),
        // Without a primary sensor named, the first wheel sensor positions it; a meter
        // alone cannot.
        (
            json!([{"name": "feed", "kind": "meter"}, wheel]),
            None,
            true,
        ),
        (json!([{"name": "feed", "kind": "meter"}]), None, false),
    ];
    let mut made = 0;
    for (i, (sensors, primary, valid)) in sensors.into_iter().enumerate() {
        let body = json!({"name": format!("implement {i}"), "working_width_m": 3.6,
            "wheel_diameter_m": 0.62, "sensors": sensors, "primary_sensor": primary});
        assert_eq!(implement.is_valid(&body), valid, "case {i}: {body}");
        let (status, answer) =
            send(server.admin(Method::POST, "/api/v1/implements").json(&body)).await;
        assert!(
            agrees(valid, status),
            "sensor case {i}: the server answered {status} {answer}"
        );
        if status == StatusCode::CREATED {
            made += 1;
            assert_eq!(answer["primary_sensor"], "encoder", "{answer}");
        }
    }
    assert_eq!(made, 4, "the four good implements are made");

    // A recompute takes exactly one of a coefficient and a calibration; a new job at
    // most one.
    let seeded = server.seed_job(0.0).await;
    let autumn = calibration(&server, seeded.implement_id, "autumn").await;
    let (status, run) = send(
        server
            .admin(Method::POST, &format!("/api/v1/calibrations/{autumn}/runs"))
            .json(&wheelgrid_tests::paper_run()),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{run}");
    let corrections = [
        (json!({"coefficient": 0.01}), true, true),
        (json!({"calibration_id": autumn}), true, true),
        (
            json!({"coefficient": null, "calibration_id": autumn}),
            true,
            true,
        ),
        (
            json!({"coefficient": 0.01, "calibration_id": null}),
            true,
            true,
        ),
        (
            json!({"coefficient": 0.01, "calibration_id": autumn}),
            false,
            false,
        ),
        (json!({}), false, true),
        (
            json!({"coefficient": null, "calibration_id": null}),
            false,
            true,
        ),
    ];
    let recompute = documented(&document, "Recompute");
    let job = documented(&document, "JobInput");
    let path = format!("/api/v1/jobs/{}/recompute", seeded.job_id);
    for (i, (correction, for_recompute, for_job)) in corrections.into_iter().enumerate() {
        assert_eq!(recompute.is_valid(&correction), for_recompute, "case {i}");
        let (status, answer) = send(server.admin(Method::POST, &path).json(&correction)).await;
        assert!(
            agrees(for_recompute, status),
            "recompute case {i} {correction}: the server answered {status} {answer}"
        );
        let mut body = json!({"name": format!("job {i}"), "field_id": seeded.field_id,
            "implement_id": seeded.implement_id, "device_id": seeded.device_id});
        body.as_object_mut()
            .unwrap()
            .extend(correction.as_object().unwrap().clone());
        assert_eq!(job.is_valid(&body), for_job, "case {i}");
        let (status, answer) = send(server.admin(Method::POST, "/api/v1/jobs").json(&body)).await;
        assert!(
            agrees(for_job, status),
            "job case {i} {body}: the server answered {status} {answer}"
        );
    }

    // A rate's unit, in the query and in the JSON form.
    let query = document["paths"]["/api/v1/fields/{id}/prescription"]["put"]["parameters"]
        .as_array()
        .and_then(|p| p.iter().find(|p| p["name"] == "unit"))
        .expect("the unit parameter")["schema"]
        .clone();
    let query = jsonschema::validator_for(&query).expect("a schema");
    let upload = documented(&document, "Prescription");
    let units = [
        ("kg/ha", true),
        ("lb/ac", true),
        ("kg N/ha", true),
        ("名/ha", true),
        ("kg//ha", true),
        ("abcdefghijklm/ha", true),
        ("abcdefghijklmn/ha", false),
        ("", false),
        ("/ha", false),
        (" kg/ha", false),
        ("kg /ha", false),
        ("kg\u{1}/ha", false),
        ("kg\u{202E}/ha", false),
        ("kg/acre", false),
        ("L/HA", false),
    ];
    let field = seeded.field_id;
    for (i, (unit, valid)) in units.into_iter().enumerate() {
        assert_eq!(
            query.is_valid(&json!(unit)),
            valid,
            "unit case {i} {unit:?}"
        );
        let (status, answer) = send(
            server
                .admin(
                    Method::PUT,
                    &format!("/api/v1/fields/{field}/prescription?dry_run=true"),
                )
                .query(&[("unit", unit)])
                .header("content-type", "text/csv")
                .body("m,n,rate\n1,1,180\n"),
        )
        .await;
        assert!(
            agrees(valid, status),
            "unit case {i} {unit:?} in the query: the server answered {status} {answer}"
        );
        let body = json!({"unit": unit, "cells": [{"m": 1, "n": 1, "rate": 180}]});
        assert_eq!(upload.is_valid(&body), valid, "unit case {i} {unit:?}");
        let (status, answer) = send(
            server
                .admin(
                    Method::PUT,
                    &format!("/api/v1/fields/{field}/prescription?dry_run=true"),
                )
                .json(&body),
        )
        .await;
        assert!(
            agrees(valid, status),
            "unit case {i} {unit:?} in the upload: the server answered {status} {answer}"
        );
    }
}

/// A query's parameters, name and value.
type Query<'a> = &'a [(&'a str, &'a str)];

/// Whether a query of `pairs` fits the operation's documented parameters: each one given
/// matches its schema, and each required one is given.
fn query_documented(document: &Value, path: &str, pairs: Query) -> bool {
    let parameters = document["paths"][path]["get"]["parameters"]
        .as_array()
        .expect("parameters");
    parameters.iter().all(|p| {
        let given = pairs.iter().find(|(name, _)| p["name"] == *name);
        match given {
            Some((_, value)) => jsonschema::options()
                .should_validate_formats(true)
                .build(&p["schema"])
                .expect("a schema")
                .is_valid(&json!(value)),
            None => p["required"] != true,
        }
    })
}

/// More of the rules the document states, case by case against the server: a product's
/// density, a calibration's coefficients, a job's notes, the farm's name, and the record's
/// and the jobs list's queries.
#[tokio::test]
async fn the_documents_body_and_query_rules_are_the_servers() {
    let server = Server::start().await;
    let (_, document) = send(server.admin(Method::GET, "/api/v1/openapi.json")).await;
    let seeded = server.seed_job(0.0).await;
    let check = async |schema: &str, method: Method, path: &str, body: Value, valid: bool| {
        assert_eq!(
            documented(&document, schema).is_valid(&body),
            valid,
            "{schema}: {body}"
        );
        let (status, answer) = send(server.admin(method, path).json(&body)).await;
        assert!(
            agrees(valid, status),
            "{schema} {body}: the server answered {status} {answer}"
        );
    };

    // A liquid needs its density; a solid has none.
    let densities = [
        (json!({}), true),
        (json!({"form": "solid", "density_kg_l": null}), true),
        (json!({"form": "liquid", "density_kg_l": 1.32}), true),
        (json!({"form": "solid", "density_kg_l": 1.3}), false),
        (json!({"density_kg_l": 1.3}), false),
        (json!({"form": "liquid"}), false),
        (json!({"form": "liquid", "density_kg_l": null}), false),
    ];
    for (i, (extra, valid)) in densities.into_iter().enumerate() {
        let mut body = json!({"name": format!("product {i}"), "n_percent": 28,
            "p2o5_percent": 0, "k2o_percent": 0, "s_percent": 0});
        body.as_object_mut()
            .unwrap()
            .extend(extra.as_object().unwrap().clone());
        check(
            "ProductInput",
            Method::POST,
            "/api/v1/products",
            body,
            valid,
        )
        .await;
    }

    // A calibration measures its coefficients; a validation gives each within ±0.5.
    let coefficients = [
        ("calibration", json!({}), true),
        ("calibration", json!({"encoder": 0.01}), false),
        (
            "validation",
            json!({"encoder": 0.01, "proximity": 0.02}),
            true,
        ),
        (
            "validation",
            json!({"encoder": 0.7, "proximity": 0.02}),
            false,
        ),
        (
            "validation",
            json!({"encoder": 0.01, "Proximity": 0.02}),
            false,
        ),
    ];
    for (i, (kind, coefficients, valid)) in coefficients.into_iter().enumerate() {
        let body = json!({"name": format!("run {i}"), "implement_id": seeded.implement_id,
            "pole_spacing_m": 25, "kind": kind, "coefficients": coefficients});
        check(
            "CalibrationInput",
            Method::POST,
            "/api/v1/calibrations",
            body,
            valid,
        )
        .await;
    }

    // Notes keep newlines and tabs, no other control character; the farm's name none.
    let notes = format!("/api/v1/jobs/{}/notes", seeded.job_id);
    for (text, valid) in [
        ("wet headland\n\tpass 3 slow", true),
        ("", true),
        ("a\r\nb", true),
        ("a\rb", false),
        ("a\u{0095}b", false),
    ] {
        check(
            "NotesInput",
            Method::PUT,
            &notes,
            json!({"text": text}),
            valid,
        )
        .await;
    }
    for (name, valid) in [("Hof Müller", true), ("  ", false), ("a\u{e}b", false)] {
        let body = json!({"farm_name": name});
        check("Settings", Method::PUT, "/api/v1/settings", body, valid).await;
    }

    // A catch test gives whole pulses and the product in kg or in litres, not both.
    let metered = json!({"name": "metered", "working_width_m": 3.6, "wheel_diameter_m": 0.62,
        "sensors": [{"name": "encoder", "pulses_per_rev": 360}, {"name": "roller", "kind": "meter"}]});
    let (status, metered) = send(
        server
            .admin(Method::POST, "/api/v1/implements")
            .json(&metered),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{metered}");
    let catch_tests = format!("/api/v1/implements/{}/catch-tests", metered["id"]);
    for (body, valid) in [
        (json!({"pulses": 2500, "kg": 21.0}), true),
        (json!({"pulses": 2500.0, "litres": 16.0, "kg": null}), true),
        (json!({"pulses": 2500.5, "kg": 21.0}), false),
        (json!({"pulses": 2500}), false),
        (json!({"pulses": 2500, "kg": 21.0, "litres": 16.0}), false),
    ] {
        check("CatchTestInput", Method::POST, &catch_tests, body, valid).await;
    }
    // A wheel sensor has no section or bound of its own; a section is wider than 0.
    let encoder = json!({"name": "encoder", "pulses_per_rev": 360});
    let sections = |widths: &[f64]| {
        json!(
            widths
                .iter()
                .map(|w| json!({"width_m": w}))
                .collect::<Vec<_>>()
        )
    };
    for (i, (sensor, sections, valid)) in [
        (
            json!({"name": "encoder", "pulses_per_rev": 360, "section": null}),
            json!([]),
            true,
        ),
        (
            json!({"name": "encoder", "pulses_per_rev": 360, "section": 0}),
            json!([]),
            false,
        ),
        (
            json!({"name": "encoder", "pulses_per_rev": 360, "max_pulses_per_s": 500}),
            json!([]),
            false,
        ),
        (encoder.clone(), sections(&[1.8, 1.8]), true),
        (encoder, sections(&[0.0, 3.6]), false),
    ]
    .into_iter()
    .enumerate()
    {
        let body = json!({"name": format!("implement {i}"), "working_width_m": 3.6,
            "wheel_diameter_m": 0.62, "sensors": [sensor], "sections": sections});
        check(
            "ImplementInput",
            Method::POST,
            "/api/v1/implements",
            body,
            valid,
        )
        .await;
    }
    // Poles count from 1.
    let poles = calibration(&server, seeded.implement_id, "poles").await;
    let runs = format!("/api/v1/calibrations/{poles}/runs");
    for (pole, valid) in [(1, true), (0, false)] {
        let body =
            json!({"readings": [{"pole": pole, "raw_m": {"encoder": 26.0, "proximity": 26.1}}]});
        check("Run", Method::POST, &runs, body, valid).await;
    }
    // A revoked device is a state, not a shape: 409 for a job or a live calibration run.
    let (device, _) = server.device("revoked").await;
    let (status, _) =
        send(server.admin(Method::DELETE, &format!("/api/v1/devices/{device}"))).await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    let (status, answer) = send(
        server
            .admin(
                Method::POST,
                &format!("/api/v1/calibrations/{poles}/attach"),
            )
            .json(&json!({"device_id": device})),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{answer}");
    assert_eq!(answer["error"]["details"][0]["field"], "device_id");
    let job = json!({"name": "on a revoked device", "field_id": seeded.field_id,
        "implement_id": seeded.implement_id, "device_id": device});
    let (status, answer) = send(server.admin(Method::POST, "/api/v1/jobs").json(&job)).await;
    assert_eq!(status, StatusCode::CONFLICT, "{answer}");
    assert_eq!(answer["error"]["details"][0]["field"], "device_id");
    // So is a calibration that has measured no coefficient yet.
    let empty = calibration(&server, seeded.implement_id, "not driven yet").await;
    let path = format!("/api/v1/jobs/{}/recompute", seeded.job_id);
    let body = json!({"calibration_id": empty});
    let (status, answer) = send(server.admin(Method::POST, &path).json(&body)).await;
    assert_eq!(status, StatusCode::CONFLICT, "{answer}");
    assert_eq!(answer["error"]["details"][0]["field"], "calibration_id");
    // An upload is not empty.
    let upload = format!(
        "/api/v1/fields/{}/prescription?dry_run=true",
        seeded.field_id
    );
    let (status, answer) = send(
        server
            .admin(Method::PUT, &upload)
            .header("content-type", "text/csv")
            .body(""),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
    let csv = &document["paths"]["/api/v1/fields/{id}/prescription"]["put"]["requestBody"]["content"]
        ["text/csv"]["schema"];
    assert!(!jsonschema::validator_for(csv).unwrap().is_valid(&json!("")));

    // The record needs its days; the jobs list takes each filter empty, as its page's
    // form sends it.
    let queries: [(&str, Query, bool); 11] = [
        (
            "/api/v1/records",
            &[("from", "2026-01-01"), ("to", "2026-12-31")],
            true,
        ),
        (
            "/api/v1/records",
            &[
                ("from", "2026-01-01"),
                ("to", "2026-12-31"),
                ("field_id", "007"),
            ],
            true,
        ),
        ("/api/v1/records", &[("from", "2026-01-01")], false),
        (
            "/api/v1/records",
            &[("from", "2026-01-01"), ("to", "")],
            false,
        ),
        (
            "/api/v1/records",
            &[("from", "2026-01-01"), ("to", "null")],
            false,
        ),
        (
            "/api/v1/records",
            &[
                ("from", "2026-01-01"),
                ("to", "2026-12-31"),
                ("field_id", "0"),
            ],
            false,
        ),
        (
            "/api/v1/jobs",
            &[("from", ""), ("to", ""), ("field_id", "")],
            true,
        ),
        (
            "/api/v1/jobs",
            &[("to", "2026-12-31"), ("field_id", "1")],
            true,
        ),
        ("/api/v1/jobs", &[("to", "2026-13-01")], false),
        ("/api/v1/jobs", &[("field_id", "00")], false),
        ("/api/v1/jobs", &[("field_id", "x1")], false),
    ];
    for (path, pairs, valid) in queries {
        assert_eq!(
            query_documented(&document, path, pairs),
            valid,
            "{path} {pairs:?}"
        );
        let (status, answer) = send(server.admin(Method::GET, path).query(pairs)).await;
        assert!(
            agrees(valid, status),
            "{path} {pairs:?}: the server answered {status} {answer}"
        );
    }
}
