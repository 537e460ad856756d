//! Records that hold up, end to end (issue 30, parts 1 to 4): products and their checks,
//! a job that names one and the nutrients it applied (commanded, and measured by a
//! meter) in its view, its exports and the application record, notes kept version by
//! version, and the record filtered by day and field, with bad queries refused naming
//! the parameter.

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use wheelgrid_tests::ws::{hear_type, say};
use wheelgrid_tests::{Server, eventually, send};

const WHEEL_M: f64 = 0.62;
const STEP_MS: u64 = 100;
const SPEED_M_S: f64 = 2.5;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1.0)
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

async fn post(server: &Server, path: &str, body: Value) -> Value {
    let (status, answer) = send(server.admin(Method::POST, path).json(&body)).await;
    assert_eq!(status, StatusCode::CREATED, "{path}: {answer}");
    answer
}

async fn get(server: &Server, path: &str) -> Value {
    let (status, answer) = send(server.admin(Method::GET, path)).await;
    assert_eq!(status, StatusCode::OK, "{path}: {answer}");
    answer
}

async fn text(server: &Server, path: &str) -> String {
    let response = server
        .admin(Method::GET, path)
        .send()
        .await
        .expect("answer");
    assert_eq!(response.status(), StatusCode::OK, "{path}");
    response.text().await.expect("text")
}

/// A field of four 10 m cells in one pass of 3.6 m, every cell at `rate` in `unit`.
async fn field(server: &Server, name: &str, unit: &str, rate: f64) -> i64 {
    let field = post(
        server,
        "/api/v1/fields",
        json!({"name": name, "cell_length_m": 10, "cell_width_m": 3.6, "cells_along": 4,
            "cells_across": 1, "origin": {"lat": 52.1, "lon": 9.7, "bearing_deg": 0}}),
    )
    .await;
    let id = field["id"].as_i64().expect("id");
    let cells: Vec<Value> = (1..=4)
        .map(|m| json!({"m": m, "n": 1, "rate": rate}))
        .collect();
    let (status, body) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/fields/{id}/prescription"))
            .json(&json!({"unit": unit, "default_rate": 0, "cells": cells})),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{body}");
    id
}

/// An implement of 3.6 m with an encoder, and a meter when `metered` (with a catch test
/// of 0.001 kg a pulse).
async fn implement(server: &Server, name: &str, metered: bool) -> i64 {
    let mut sensors = vec![json!({"name": "encoder", "pulses_per_rev": 360})];
    if metered {
        sensors.push(json!({"name": "meter", "kind": "meter"}));
    }
    let implement = post(
        server,
        "/api/v1/implements",
        json!({"name": name, "working_width_m": 3.6, "wheel_diameter_m": WHEEL_M,
            "sensors": sensors, "primary_sensor": "encoder"}),
    )
    .await;
    let id = implement["id"].as_i64().expect("id");
    if metered {
        post(
            server,
            &format!("/api/v1/implements/{id}/catch-tests"),
            json!({"pulses": 1000, "kg": 1.0}),
        )
        .await;
    }
    id
}

/// Drives one pass of 42 m over the field (the meter, when there is one, turning 20
/// pulses a sample while in the pass), waits until every message is stored, and
/// finishes the job.
async fn drive_and_finish(server: &Server, job_id: i64, device_id: i64, token: &str, meter: bool) {
    let mut ws = server.ws(Some(token)).await.expect("connects");
    let sensors = if meter {
        json!(["encoder", "meter"])
    } else {
        json!(["encoder"])
    };
    say(
        &mut ws,
        json!({"type": "hello", "protocol": 1, "boot": format!("boot-{job_id}"), "sensors": sensors}),
    )
    .await;
    hear_type(&mut ws, "welcome").await;
    let metres_per_pulse = std::f64::consts::PI * WHEEL_M / 360.0;
    let (mut seq, mut t_ms, mut ground_m, mut pulses) = (0u64, 0u64, 0.0f64, 0u32);
    let counts = |ground_m: f64, pulses: u32| {
        let mut counts = json!({"encoder": (ground_m / metres_per_pulse) as u32});
        if meter {
            counts["meter"] = json!(pulses);
        }
        counts
    };
    seq += 1;
    t_ms += STEP_MS;
    say(
        &mut ws,
        json!({"type": "sample", "seq": seq, "t_ms": t_ms, "counts": counts(ground_m, pulses)}),
    )
    .await;
    seq += 1;
    say(
        &mut ws,
        json!({"type": "key", "seq": seq, "t_ms": t_ms, "key": "pass_start"}),
    )
    .await;
    while ground_m < 42.0 {
        ground_m += SPEED_M_S * STEP_MS as f64 / 1000.0;
        pulses += 20;
        seq += 1;
        t_ms += STEP_MS;
        say(
            &mut ws,
            json!({"type": "sample", "seq": seq, "t_ms": t_ms, "counts": counts(ground_m, pulses)}),
        )
        .await;
    }
    seq += 1;
    say(
        &mut ws,
        json!({"type": "key", "seq": seq, "t_ms": t_ms, "key": "pass_end"}),
    )
    .await;
    let stored = eventually(std::time::Duration::from_secs(20), async || {
        let (_, device) =
            send(server.admin(Method::GET, &format!("/api/v1/devices/{device_id}"))).await;
        device["messages"].as_u64() == Some(seq)
    })
    .await;
    assert!(stored, "every message stored");
    let (status, body) =
        send(server.admin(Method::POST, &format!("/api/v1/jobs/{job_id}/finish"))).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    // The record is sealed after the finish answers; the application record names it.
    wheelgrid_tests::sealed(server, job_id, 1).await;
}

/// Starts a job; answers `(job_id, device_id, device token)`.
async fn job(
    server: &Server,
    name: &str,
    field_id: i64,
    implement_id: i64,
    product_id: Option<i64>,
) -> (i64, i64, String) {
    let (device_id, token) = server.device(&format!("{name} bridge")).await;
    let job = post(
        server,
        "/api/v1/jobs",
        json!({"name": name, "field_id": field_id, "implement_id": implement_id,
            "device_id": device_id, "coefficient": 0.0, "product_id": product_id}),
    )
    .await;
    (job["id"].as_i64().expect("id"), device_id, token)
}

fn today() -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .expect("clock")
        .as_secs() as i64;
    day(now.div_euclid(86_400))
}

/// The day `days` after 1970-01-01, `YYYY-MM-DD` (Howard Hinnant's civil_from_days).
fn day(days: i64) -> String {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

fn tomorrow() -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .expect("clock")
        .as_secs() as i64;
    day(now.div_euclid(86_400) + 1)
}

/// The field names and the first record's values of a .dbf file.
fn dbf(bytes: &[u8]) -> (Vec<String>, Vec<String>) {
    let header_len = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
    let mut fields = Vec::new();
    let mut offset = 32;
    while bytes[offset] != 0x0d {
        let name: String = bytes[offset..offset + 11]
            .iter()
            .take_while(|b| **b != 0)
            .map(|b| char::from(*b))
            .collect();
        fields.push((name, usize::from(bytes[offset + 16])));
        offset += 32;
    }
    let mut at = header_len + 1;
    let mut values = Vec::new();
    for (_, width) in &fields {
        values.push(
            String::from_utf8_lossy(&bytes[at..at + width])
                .trim()
                .to_string(),
        );
        at += width;
    }
    (fields.into_iter().map(|(n, _)| n).collect(), values)
}

#[tokio::test]
async fn products_are_checked_named_uniquely_and_kept_once_a_job_used_them() {
    let server = Server::start().await;
    let can = post(
        &server,
        "/api/v1/products",
        json!({"name": "CAN 27", "n_percent": 27, "p2o5_percent": 0, "k2o_percent": 0, "s_percent": 4}),
    )
    .await;
    assert_eq!(can["form"], "solid");
    assert_eq!(can["density_kg_l"], Value::Null);
    assert_eq!(can["jobs"], 0);
    let id = can["id"].as_i64().expect("id");
    let list = get(&server, "/api/v1/products").await;
    assert_eq!(list.as_array().map(Vec::len), Some(1));

    // The name rule and uniqueness, ignoring case and spaces.
    let (status, body) = send(server.admin(Method::POST, "/api/v1/products").json(
        &json!({"name": " can 27 ", "n_percent": 26, "p2o5_percent": 0, "k2o_percent": 0, "s_percent": 0}),
    ))
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    assert_eq!(fields_of(&body), ["name"]);
    // Each problem named: percents out of range, a sum over 100, densities.
    for (product, expected) in [
        (
            json!({"name": "X", "n_percent": 101, "p2o5_percent": 0, "k2o_percent": 0, "s_percent": 0}),
            vec!["n_percent"],
        ),
        (
            json!({"name": "X", "n_percent": 50, "p2o5_percent": 30, "k2o_percent": 30, "s_percent": 0}),
            vec!["n_percent"],
        ),
        (
            json!({"name": "X", "n_percent": 10, "p2o5_percent": -1, "k2o_percent": 0, "s_percent": 0}),
            vec!["p2o5_percent"],
        ),
        (
            json!({"name": "X", "n_percent": 10, "p2o5_percent": 0, "k2o_percent": 0, "s_percent": 0, "density_kg_l": 1.2}),
            vec!["density_kg_l"],
        ),
        (
            json!({"name": "X", "n_percent": 28, "p2o5_percent": 0, "k2o_percent": 0, "s_percent": 0, "form": "liquid"}),
            vec!["density_kg_l"],
        ),
        (
            json!({"name": "", "n_percent": 28, "p2o5_percent": 0, "k2o_percent": 0, "s_percent": 0, "form": "liquid", "density_kg_l": 0}),
            vec!["name", "density_kg_l"],
        ),
    ] {
        let (status, body) = send(
            server
                .admin(Method::POST, "/api/v1/products")
                .json(&product),
        )
        .await;
        assert_eq!(
            status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{product}: {body}"
        );
        assert_eq!(fields_of(&body), expected, "{product}");
    }
    // A viewer reads, but does not write.
    let viewer = server.user_token("vera", "viewer").await;
    let (status, _) = send(server.as_token(Method::GET, "/api/v1/products", &viewer)).await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = send(
        server
            .as_token(Method::POST, "/api/v1/products", &viewer)
            .json(&json!({"name": "Y", "n_percent": 1, "p2o5_percent": 0, "k2o_percent": 0, "s_percent": 0})),
    )
    .await;
    assert_eq!(status, StatusCode::FORBIDDEN);
    let (status, _) = send(server.admin(Method::GET, "/api/v1/products/999")).await;
    assert_eq!(status, StatusCode::NOT_FOUND);

    // A job with an unknown product is refused like one with an unknown implement; one
    // per volume with a solid product is refused naming product_id.
    let field_id = field(&server, "Litres", "L/ha", 100.0).await;
    let implement_id = implement(&server, "Sprayer", false).await;
    let (device_id, _) = server.device("sprayer bridge").await;
    for (product_id, status_wanted) in [(999, StatusCode::CONFLICT), (id, StatusCode::CONFLICT)] {
        let (status, body) = send(server.admin(Method::POST, "/api/v1/jobs").json(&json!({
            "name": "refused", "field_id": field_id, "implement_id": implement_id,
            "device_id": device_id, "coefficient": 0.0, "product_id": product_id})))
        .await;
        assert_eq!(status, status_wanted, "{body}");
        assert_eq!(fields_of(&body), ["product_id"], "{body}");
    }

    // A used product is kept: not deleted (409 naming the job), its contents fixed, its
    // name free to change.
    let mass_field = field(&server, "Mass", "kg/ha", 200.0).await;
    let (job_id, _, _) = job(&server, "Spreading CAN", mass_field, implement_id, Some(id)).await;
    let (status, body) =
        send(server.admin(Method::DELETE, &format!("/api/v1/products/{id}"))).await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    assert!(
        body["error"]["message"]
            .as_str()
            .unwrap_or("")
            .contains(&format!("job {job_id}")),
        "{body}"
    );
    let (status, body) = send(server.admin(Method::PUT, &format!("/api/v1/products/{id}")).json(
        &json!({"name": "CAN 27", "n_percent": 26, "p2o5_percent": 0, "k2o_percent": 0, "s_percent": 4}),
    ))
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    let (status, body) = send(server.admin(Method::PUT, &format!("/api/v1/products/{id}")).json(
        &json!({"name": "KAS 27", "n_percent": 27, "p2o5_percent": 0, "k2o_percent": 0, "s_percent": 4}),
    ))
    .await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(body["jobs"], 1);
    // Solids, then liquids, more of each than the office has connections: on PostgreSQL
    // no statement may keep the type of the solids' NULL density (see `db::products`).
    for form in ["solid", "liquid"] {
        for i in 0..20 {
            let mut body = json!({"name": format!("{form} {i}"), "n_percent": 10, "p2o5_percent": 0,
                "k2o_percent": 0, "s_percent": 0, "form": form});
            if form == "liquid" {
                body["density_kg_l"] = json!(1.2);
            }
            let made = post(&server, "/api/v1/products", body.clone()).await;
            body["name"] = json!(format!("{form} {i} renamed"));
            let (status, changed) = send(
                server
                    .admin(Method::PUT, &format!("/api/v1/products/{}", made["id"]))
                    .json(&body),
            )
            .await;
            assert_eq!(status, StatusCode::OK, "{changed}");
        }
    }
    // An unused one goes.
    let spare = post(
        &server,
        "/api/v1/products",
        json!({"name": "UAN 28", "n_percent": 28, "p2o5_percent": 0, "k2o_percent": 0, "s_percent": 0,
            "form": "liquid", "density_kg_l": 1.28}),
    )
    .await;
    let (status, _) =
        send(server.admin(Method::DELETE, &format!("/api/v1/products/{}", spare["id"]))).await;
    assert_eq!(status, StatusCode::NO_CONTENT);
}

#[tokio::test]
async fn a_job_with_a_product_gives_its_nutrients_in_every_record_commanded_and_measured() {
    let server = Server::start().await;
    let can = post(
        &server,
        "/api/v1/products",
        json!({"name": "CAN 27", "n_percent": 27, "p2o5_percent": 0, "k2o_percent": 0, "s_percent": 4}),
    )
    .await;
    let can_id = can["id"].as_i64().expect("id");
    let uan = post(
        &server,
        "/api/v1/products",
        json!({"name": "UAN 28", "n_percent": 28, "p2o5_percent": 0, "k2o_percent": 0, "s_percent": 0,
            "form": "liquid", "density_kg_l": 1.28}),
    )
    .await;

    // Commanded: 200 kg/ha of CAN 27 everywhere is 54 kg N and 8 kg S a hectare.
    let north = field(&server, "North", "kg/ha", 200.0).await;
    let spreader = implement(&server, "Spreader", false).await;
    let (job_id, device_id, token) =
        job(&server, "CAN on North", north, spreader, Some(can_id)).await;
    let running = get(&server, &format!("/api/v1/jobs/{job_id}")).await;
    assert_eq!(running["product_id"], can_id);
    assert_eq!(running["product"]["name"], "CAN 27");
    assert_eq!(running["notes"], Value::Null);
    drive_and_finish(&server, job_id, device_id, &token, false).await;
    let view = get(&server, &format!("/api/v1/jobs/{job_id}")).await;
    let n = &view["nutrients"];
    assert_eq!(n["from"], "commanded", "{view}");
    assert!(close(n["n_kg_ha"].as_f64().unwrap(), 54.0), "{n}");
    assert!(close(n["s_kg_ha"].as_f64().unwrap(), 8.0), "{n}");
    assert_eq!(n["p2o5_kg"], 0.0);
    let area = view["area_ha"].as_f64().unwrap();
    assert!(area > 0.01, "{view}");
    assert!(
        close(n["n_kg"].as_f64().unwrap(), 54.0 * area),
        "{n} over {area} ha"
    );
    assert_eq!(view["product"]["n_percent"], 27.0);

    // The report page says the same.
    let (client, _) = server.signed_in("rita", "viewer").await;
    let page = |path: String| {
        let client = client.clone();
        async move {
            let response = client.get(path).send().await.expect("a page");
            (response.status(), response.text().await.expect("html"))
        }
    };
    let (status, report) = page(format!("{}/jobs/{job_id}/report", server.base)).await;
    assert_eq!(status, StatusCode::OK);
    let n_line = format!(
        r#"<dd id="nutrient-n">54.0 kg/ha ({:.1} kg)</dd>"#,
        54.0 * area
    );
    assert!(report.contains(&n_line), "{n_line} in the report");
    assert!(report.contains(r#"<dd id="nutrient-s">8.0 kg/ha"#));
    assert!(report.contains(r#"<dd id="nutrients-from">as commanded</dd>"#));
    assert!(report.contains("CAN 27 — 27 N · 0 P₂O₅ · 0 K₂O · 4 S (%)"));

    // Every stay of the JSON record, and the same in CSV, GeoJSON and the Shapefile.
    let stays = get(&server, &format!("/api/v1/jobs/{job_id}/as-applied")).await;
    let stays = stays.as_array().expect("stays");
    assert!(stays.len() >= 4, "{stays:?}");
    for s in stays {
        let kg = s["amount_kg"].as_f64().unwrap();
        assert!(
            close(s["nutrients"]["n_kg"].as_f64().unwrap(), 0.27 * kg),
            "{s}"
        );
        assert!(
            close(s["nutrients"]["n_kg_ha"].as_f64().unwrap(), 54.0),
            "{s}"
        );
        assert_eq!(s["nutrients"]["from"], "commanded");
    }
    let csv = text(
        &server,
        &format!("/api/v1/jobs/{job_id}/as-applied?format=csv"),
    )
    .await;
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    assert_eq!(
        &header[header.len() - 9..],
        [
            "n_kg",
            "n_kg_ha",
            "p2o5_kg",
            "p2o5_kg_ha",
            "k2o_kg",
            "k2o_kg_ha",
            "s_kg",
            "s_kg_ha",
            "nutrients_from"
        ]
    );
    let first: Vec<&str> = lines.next().expect("a stay").split(',').collect();
    assert_eq!(first[header.len() - 8], "54.000");
    assert_eq!(first[header.len() - 1], "commanded");
    let geojson: Value = serde_json::from_str(
        &text(
            &server,
            &format!("/api/v1/jobs/{job_id}/as-applied?format=geojson"),
        )
        .await,
    )
    .expect("GeoJSON");
    let props = &geojson["features"][0]["properties"];
    assert!(
        close(props["nutrients"]["n_kg_ha"].as_f64().unwrap(), 54.0),
        "{props}"
    );
    let zip = server
        .admin(
            Method::GET,
            &format!("/api/v1/jobs/{job_id}/as-applied?format=shapefile"),
        )
        .send()
        .await
        .expect("zip")
        .bytes()
        .await
        .expect("bytes");
    let entries = wheelgrid_core::archive::unzip(&zip).expect("a zip");
    let dbf_file = entries
        .iter()
        .find(|e| e.extension() == "dbf")
        .expect("a .dbf");
    let (names, values) = dbf(&dbf_file.bytes);
    let at = |name: &str| {
        names
            .iter()
            .position(|n| n == name)
            .unwrap_or_else(|| panic!("{name} in {names:?}"))
    };
    assert_eq!(values[at("n_kg_ha")], "54.000");
    assert_eq!(values[at("s_kg_ha")], "8.000");
    assert_eq!(values[at("nutr_from")], "commanded");

    // Measured: the meter's amount, which is not the commanded one, says "measured".
    let south = field(&server, "South", "kg/ha", 200.0).await;
    let metered = implement(&server, "Metered spreader", true).await;
    let (metered_job, device_id, token) =
        job(&server, "CAN on South", south, metered, Some(can_id)).await;
    drive_and_finish(&server, metered_job, device_id, &token, true).await;
    let stays = get(&server, &format!("/api/v1/jobs/{metered_job}/as-applied")).await;
    let stays = stays.as_array().expect("stays");
    let (mut measured, mut commanded, mut area) = (0.0, 0.0, 0.0);
    for s in stays {
        let kg = s["measured_kg"].as_f64().expect("measured");
        assert!(
            close(s["nutrients"]["n_kg"].as_f64().unwrap(), 0.27 * kg),
            "{s}"
        );
        assert_eq!(s["nutrients"]["from"], "measured");
        measured += kg;
        commanded += s["amount_kg"].as_f64().unwrap();
        area += s["area_ha"].as_f64().unwrap();
    }
    assert!(
        (measured - commanded).abs() > 0.01 * commanded,
        "{measured} vs {commanded}"
    );
    let view = get(&server, &format!("/api/v1/jobs/{metered_job}")).await;
    assert_eq!(view["nutrients"]["from"], "measured", "{view}");
    assert!(close(
        view["nutrients"]["n_kg"].as_f64().unwrap(),
        0.27 * measured
    ));
    assert!(close(
        view["nutrients"]["n_kg_ha"].as_f64().unwrap(),
        0.27 * measured / area
    ));

    // Litres of a liquid: 100 L/ha of UAN 28 at 1.28 kg/L is 35.84 kg N a hectare.
    let east = field(&server, "East", "L/ha", 100.0).await;
    let (uan_job, device_id, token) =
        job(&server, "UAN on East", east, spreader, uan["id"].as_i64()).await;
    drive_and_finish(&server, uan_job, device_id, &token, false).await;
    let view = get(&server, &format!("/api/v1/jobs/{uan_job}")).await;
    assert!(
        close(view["nutrients"]["n_kg_ha"].as_f64().unwrap(), 35.84),
        "{view}"
    );

    // The application record: each job, with the same figures, in JSON and CSV.
    let (from, to) = (today(), today());
    let record = get(&server, &format!("/api/v1/records?from={from}&to={to}")).await;
    let entries = record.as_array().expect("entries");
    assert_eq!(entries.len(), 3, "{record}");
    let can_entry = entries
        .iter()
        .find(|e| e["job_id"] == job_id)
        .expect("the CAN job");
    assert_eq!(can_entry["day"], today());
    assert_eq!(can_entry["field_id"], north);
    assert_eq!(can_entry["field"], "North");
    assert_eq!(can_entry["product"]["name"], "CAN 27");
    assert_eq!(can_entry["unit"], "kg");
    let area = can_entry["area_ha"].as_f64().unwrap();
    assert!(
        close(can_entry["amount_kg"].as_f64().unwrap(), 200.0 * area),
        "{can_entry}"
    );
    assert!(close(
        can_entry["nutrients"]["n_kg_ha"].as_f64().unwrap(),
        54.0
    ));
    assert_eq!(can_entry["nutrients"]["from"], "commanded");
    assert_eq!(can_entry["notes"], Value::Null);
    // Each entry names the job's sealed record, as its view does.
    let (_, can_view) =
        wheelgrid_tests::send(server.admin(Method::GET, &format!("/api/v1/jobs/{job_id}"))).await;
    assert_eq!(
        can_entry["chain_head"], can_view["seal"]["head"],
        "{can_entry}"
    );
    assert_eq!(can_entry["record_version"], 1);
    let uan_entry = entries
        .iter()
        .find(|e| e["job_id"] == uan_job)
        .expect("the UAN job");
    assert_eq!(uan_entry["unit"], "L");
    let area = uan_entry["area_ha"].as_f64().unwrap();
    assert!(close(uan_entry["amount"].as_f64().unwrap(), 100.0 * area));
    assert!(
        close(uan_entry["amount_kg"].as_f64().unwrap(), 128.0 * area),
        "{uan_entry}"
    );
    let metered_entry = entries
        .iter()
        .find(|e| e["job_id"] == metered_job)
        .expect("metered");
    assert_eq!(metered_entry["nutrients"]["from"], "measured");
    assert!(close(
        metered_entry["amount_kg"].as_f64().unwrap(),
        measured
    ));

    let csv = text(
        &server,
        &format!("/api/v1/records?from={from}&to={to}&format=csv"),
    )
    .await;
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 4, "{csv}");
    assert!(
        lines[0].starts_with(
            "job_id,day,field_id,field,area_ha,product,amount,unit,amount_kg,from,n_kg,n_kg_ha"
        ),
        "{csv}"
    );
    let can_line = lines
        .iter()
        .find(|l| l.starts_with(&format!("{job_id},")))
        .expect("CAN line");
    assert!(
        can_line.contains(",CAN 27,") && can_line.contains(",54.000,"),
        "{can_line}"
    );
    let by_accept = server
        .admin(Method::GET, &format!("/api/v1/records?from={from}&to={to}"))
        .header("accept", "text/csv")
        .send()
        .await
        .expect("csv");
    assert!(
        by_accept.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/csv")
    );

    // A recompute with another coefficient changes the area worked, and the record's
    // totals, kept since the first read, follow it.
    let (status, body) = send(
        server
            .admin(Method::POST, &format!("/api/v1/jobs/{job_id}/recompute"))
            .json(&json!({"coefficient": 0.05})),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{body}");
    // The recomputed record is sealed after the answer, as version 2: until then the
    // entry's chain head is null (docs/api.md), so wait before taking the record the later
    // reads are compared with.
    wheelgrid_tests::sealed(&server, job_id, 2).await;
    let recomputed = get(
        &server,
        &format!("/api/v1/records?from={from}&to={to}&field_id={north}"),
    )
    .await;
    let (before, after) = (
        can_entry["area_ha"].as_f64().unwrap(),
        recomputed[0]["area_ha"].as_f64().unwrap(),
    );
    // The pass counted 42 m over a 40 m field: 5 % less is about 39.9 m worked (the
    // encoder's whole pulses make it a few millimetres less).
    assert!(
        after < before && (after / before - 39.9 / 40.0).abs() < 1e-3,
        "the recompute shortened the record: {before} ha, then {after} ha"
    );
    assert!(close(
        recomputed[0]["nutrients"]["n_kg"].as_f64().unwrap(),
        54.0 * after
    ));
    let record = get(&server, &format!("/api/v1/records?from={from}&to={to}")).await;

    // The printable record, and a bad span refused on the page too.
    let (status, printable) = page(format!("{}/records?from={from}&to={to}", server.base)).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(
        printable.matches(r#"<article class="application""#).count(),
        3
    );
    assert!(printable.contains(r#"<p class="farm" id="farm-name">wheelgrid</p>"#));
    assert!(
        printable.contains(r#"<dd class="n">35.8 kg/ha"#),
        "the UAN job's nitrogen"
    );
    let (status, _) = page(format!(
        "{}/records?from=2026-12-31&to=2026-01-01",
        server.base
    ))
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);

    // Filtered by field and by day; archived jobs stay in the record.
    let (status, _) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/jobs/{job_id}/archived"))
            .json(&json!({"archived": true})),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let only_north = get(
        &server,
        &format!("/api/v1/records?from={from}&to={to}&field_id={north}"),
    )
    .await;
    assert_eq!(only_north.as_array().map(Vec::len), Some(1), "{only_north}");
    assert_eq!(only_north[0]["job_id"], job_id);
    assert_eq!(only_north[0]["archived"], true);
    let later = get(
        &server,
        &format!("/api/v1/records?from={}&to={}", tomorrow(), tomorrow()),
    )
    .await;
    assert_eq!(later, json!([]));
    // A second read adds up nothing again: the totals are kept.
    let again = get(&server, &format!("/api/v1/records?from={from}&to={to}")).await;
    assert_eq!(again, record_with_archived(&record, job_id));

    // The jobs list filters by field and by the days the jobs started.
    let listed = get(&server, &format!("/api/v1/jobs?field_id={north}")).await;
    assert_eq!(listed.as_array().map(Vec::len), Some(1), "{listed}");
    assert_eq!(listed[0]["id"], job_id);
    let listed = get(&server, &format!("/api/v1/jobs?from={from}&to={to}")).await;
    assert_eq!(listed.as_array().map(Vec::len), Some(3), "{listed}");
    let listed = get(&server, "/api/v1/jobs?from=2000-01-01&to=2000-12-31").await;
    assert_eq!(listed, json!([]));
    let (status, body) =
        send(server.admin(Method::GET, "/api/v1/jobs?from=yesterday&field_id=x")).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(fields_of(&body), ["from", "field_id"]);

    // Bad queries are refused naming the parameter.
    for (query, field) in [
        ("to=2026-12-31".to_string(), "from"),
        ("from=2026-01-01".to_string(), "to"),
        ("from=2026-13-01&to=2026-12-31".to_string(), "from"),
        ("from=2026-12-31&to=2026-01-01".to_string(), "to"),
        ("from=2000-01-01&to=2026-01-01".to_string(), "to"),
        (
            "from=2026-01-01&to=2026-12-31&field_id=north".to_string(),
            "field_id",
        ),
        (
            "from=2026-01-01&to=2026-12-31&format=pdf".to_string(),
            "format",
        ),
    ] {
        let (status, body) =
            send(server.admin(Method::GET, &format!("/api/v1/records?{query}"))).await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{query}: {body}");
        assert_eq!(fields_of(&body), [field], "{query}");
    }
}

/// The record as it reads once job `job_id` is archived.
fn record_with_archived(record: &Value, job_id: i64) -> Value {
    let mut record = record.clone();
    for entry in record.as_array_mut().into_iter().flatten() {
        if entry["job_id"] == job_id {
            entry["archived"] = json!(true);
        }
    }
    record
}

#[tokio::test]
async fn notes_are_kept_version_by_version_and_the_latest_is_shown() {
    let server = Server::start().await;
    let north = field(&server, "North", "kg/ha", 200.0).await;
    let spreader = implement(&server, "Spreader", false).await;
    let (job_id, _, _) = job(&server, "Notes", north, spreader, None).await;
    let path = format!("/api/v1/jobs/{job_id}/notes");
    let operator = server.user_token("olga", "operator").await;
    let viewer = server.user_token("vera", "viewer").await;
    for (i, text) in [
        "Dry, 12 °C",
        "Dry, 12 °C\nwind W 3 m/s",
        "Dry, 12 °C\nwind W 3 m/s\ndriver: Olga",
    ]
    .iter()
    .enumerate()
    {
        let token = if i == 1 { operator.as_str() } else { "" };
        let request = if token.is_empty() {
            server.admin(Method::PUT, &path)
        } else {
            server.as_token(Method::PUT, &path, token)
        };
        let (status, body) = send(request.json(&json!({"text": text}))).await;
        assert_eq!(status, StatusCode::OK, "{body}");
        assert_eq!(body["text"], *text);
    }
    let versions = get(&server, &path).await;
    let versions = versions.as_array().expect("versions");
    assert_eq!(versions.len(), 3);
    assert!(
        versions[0]["text"]
            .as_str()
            .unwrap()
            .ends_with("driver: Olga")
    );
    assert_eq!(versions[1]["user_name"], "olga");
    assert_eq!(versions[2]["text"], "Dry, 12 °C");
    assert!(versions[0]["at_ms"].as_i64() >= versions[2]["at_ms"].as_i64());
    let view = get(&server, &format!("/api/v1/jobs/{job_id}")).await;
    assert_eq!(view["notes"]["text"], versions[0]["text"]);

    // A viewer reads and does not write; bad text is refused naming `text`.
    let (status, _) = send(server.as_token(Method::GET, &path, &viewer)).await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = send(
        server
            .as_token(Method::PUT, &path, &viewer)
            .json(&json!({"text": "x"})),
    )
    .await;
    assert_eq!(status, StatusCode::FORBIDDEN);
    for text in ["bell\u{7}".to_string(), "x".repeat(4001)] {
        let (status, body) = send(
            server
                .admin(Method::PUT, &path)
                .json(&json!({"text": text})),
        )
        .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        assert_eq!(fields_of(&body), ["text"]);
    }
    let (status, _) = send(
        server
            .admin(Method::PUT, &path)
            .json(&json!({"text": "麦".repeat(4000)})),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = send(
        server
            .admin(Method::PUT, "/api/v1/jobs/999/notes")
            .json(&json!({"text": "x"})),
    )
    .await;
    assert_eq!(status, StatusCode::NOT_FOUND);

    // After the finish, and archived, notes still change; the report page shows the latest.
    let (status, _) =
        send(server.admin(Method::POST, &format!("/api/v1/jobs/{job_id}/finish"))).await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/jobs/{job_id}/archived"))
            .json(&json!({"archived": true})),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = send(
        server
            .admin(Method::PUT, &path)
            .json(&json!({"text": "Rain after 16:00 <b>"})),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let versions = get(&server, &path).await;
    assert_eq!(versions.as_array().map(Vec::len), Some(5));
    let (client, _) = server.signed_in("paula", "viewer").await;
    let page = client
        .get(format!("{}/jobs/{job_id}/report", server.base))
        .send()
        .await
        .expect("the report")
        .text()
        .await
        .expect("html");
    assert!(
        page.contains("Rain after 16:00 &lt;b&gt;")
            || page.contains("Rain after 16:00 &#60;b&#62;"),
        "the latest note, escaped"
    );
    assert!(!page.contains("driver: Olga"), "only the latest version");
    let record = get(
        &server,
        &format!("/api/v1/records?from={}&to={}", today(), today()),
    )
    .await;
    assert_eq!(record[0]["notes"], "Rain after 16:00 <b>");
    assert_eq!(record[0]["product"], Value::Null);
    assert_eq!(record[0]["nutrients"], Value::Null);
}
