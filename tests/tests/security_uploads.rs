//! What a client's input may cost the office, and what text it may carry: each attack
//! of issue 24 on uploads, the office's budget and names, reproduced against the real
//! server. The server's peak memory (VmHWM, from `/proc`) grows by what the field's
//! cells need, not by what the file's shape multiplies; a file that would hold an office
//! thread for hours is read at once, refused, or stopped at its budget with the thread
//! given back; and the right password gets in meanwhile.
//!
//! The database only stores what these produce, so the PostgreSQL pass skips them.

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use std::path::Path;
use std::time::{Duration, Instant};
use wheelgrid_core::grid::{LocalPoint, Origin};
use wheelgrid_tests::{Server, memory_kb, north_12, on_postgres, pyshp, send};

/// The most a costly upload may grow the server's peak memory, MiB. The field's million
/// cells take a few tens of MiB through the placer and the prescription; the review saw
/// 875 MiB to 3 GiB for these files.
const BOUND_MB: u64 = 256;

/// A field of 1,000 x 1,000 cells of 1 m, due north from north_12's corner.
async fn big_field(server: &Server) -> (i64, Origin) {
    let mut body = north_12();
    body["cell_length_m"] = json!(1);
    body["cell_width_m"] = json!(1);
    body["cells_along"] = json!(1000);
    body["cells_across"] = json!(1000);
    body["origin"]["bearing_deg"] = json!(0);
    let (status, field) = send(server.admin(Method::POST, "/api/v1/fields").json(&body)).await;
    assert_eq!(status, StatusCode::CREATED, "{field}");
    let origin = serde_json::from_value(body["origin"].clone()).expect("origin");
    (field["id"].as_i64().expect("id"), origin)
}

/// A ring of `vertices` points zig-zagging across the whole field and up it: every edge
/// spans all 1,000 columns, as `[lon, lat]`.
fn zig_zag(origin: &Origin, vertices: usize) -> Vec<[f64; 2]> {
    let mut ring: Vec<[f64; 2]> = (0..vertices)
        .map(|i| {
            let x = if i % 2 == 0 { -1.0 } else { 1001.0 };
            let q = origin.to_lat_lon(LocalPoint {
                x,
                y: 0.5 + i as f64 * 990.0 / vertices as f64,
            });
            [q.lon, q.lat]
        })
        .collect();
    ring.push(ring[0]);
    ring
}

async fn put(
    server: &Server,
    field: i64,
    query: &str,
    kind: &str,
    body: Vec<u8>,
) -> (StatusCode, Value) {
    send(
        server
            .admin(
                Method::PUT,
                &format!("/api/v1/fields/{field}/prescription{query}"),
            )
            .header("content-type", kind)
            .body(body),
    )
    .await
}

/// How much `f`'s uploads grew the server's peak memory, MiB.
fn grown_mb(server: &Server, before_kb: u64) -> u64 {
    memory_kb(server.pid().expect("pid"))
        .1
        .saturating_sub(before_kb)
        / 1024
}

#[tokio::test]
async fn a_zig_zag_polygon_costs_memory_by_cells_not_by_edges_times_columns() {
    if on_postgres() {
        return;
    }
    let server = Server::start().await;
    let (field, origin) = big_field(&server).await;
    let geojson = json!({"type": "FeatureCollection", "features": [{"type": "Feature",
        "properties": {"rate": 120},
        "geometry": {"type": "Polygon", "coordinates": [zig_zag(&origin, 20_000)]}}]})
    .to_string();
    let before = memory_kb(server.pid().expect("pid")).1;
    // The field page's preview, then the upload itself.
    for query in ["?dry_run=true", ""] {
        let (status, answer) = put(
            &server,
            field,
            query,
            "application/geo+json",
            geojson.clone().into_bytes(),
        )
        .await;
        assert_eq!(status, StatusCode::OK, "{query}: {answer}");
        assert!(
            answer["summary"]["explicit_cells"].as_u64().unwrap_or(0) > 0,
            "{answer}"
        );
    }
    let grown = grown_mb(&server, before);
    println!(
        "a {} byte GeoJSON zig-zag of 20,000 vertices over 1,000 columns: peak grew {grown} MiB",
        geojson.len()
    );
    assert!(grown < BOUND_MB, "grew {grown} MiB");
}

#[tokio::test]
async fn a_zig_zag_shapefile_costs_memory_by_cells_not_by_edges_times_columns() {
    if on_postgres() {
        return;
    }
    let server = Server::start().await;
    let (field, origin) = big_field(&server).await;
    let zip = pyshp(
        server.dir.path(),
        "zigzag",
        json!({"prj": null, "fields": [["RATE", "N", 10, 2]],
            "records": [{"rings": [zig_zag(&origin, 20_000)], "values": [120.0]}]}),
    );
    let before = memory_kb(server.pid().expect("pid")).1;
    let (status, answer) = put(&server, field, "", "application/zip", zip.clone()).await;
    assert_eq!(status, StatusCode::OK, "{answer}");
    let grown = grown_mb(&server, before);
    println!(
        "a {} byte Shapefile zip of a 20,000-vertex zig-zag: peak grew {grown} MiB",
        zip.len()
    );
    assert!(grown < BOUND_MB, "grew {grown} MiB");
}

/// A zip of a `TASKDATA/TASKDATA.XML` of `elements` empty points inside one task,
/// deflated by Python's zipfile (quick, where a debug build of ours is not).
fn python_taskdata_of_points(dir: &Path, elements: usize) -> Vec<u8> {
    let out = dir.join("points.zip");
    let script = "import sys, zipfile\n\
        n = int(sys.argv[2])\n\
        xml = b'<?xml version=\"1.0\" encoding=\"UTF-8\"?><ISO11783_TaskData VersionMajor=\"4\"><TSK A=\"TSK1\">' + b'<PNT/>' * n + b'</TSK></ISO11783_TaskData>'\n\
        with zipfile.ZipFile(sys.argv[1], 'w', zipfile.ZIP_DEFLATED) as z:\n\
        \x20   z.writestr('TASKDATA/TASKDATA.XML', xml)\n";
    let status = std::process::Command::new("python3")
        .args([
            "-c",
            script,
            &out.display().to_string(),
            &elements.to_string(),
        ])
        .status()
        .expect("python3 runs");
    assert!(status.success());
    std::fs::read(out).expect("the zip")
}

#[tokio::test]
async fn taskdata_of_millions_of_elements_is_refused_within_bounded_memory() {
    if on_postgres() {
        return;
    }
    let server = Server::start().await;
    let (field, _) = big_field(&server).await;
    // 60 MiB of `<PNT/>` (within the 64 MiB a zip may unpack to): ten million elements.
    let zip = python_taskdata_of_points(server.dir.path(), 10_000_000);
    let before = memory_kb(server.pid().expect("pid")).1;
    let (status, answer) = put(&server, field, "", "application/zip", zip.clone()).await;
    let grown = grown_mb(&server, before);
    println!(
        "a {} byte TaskData zip of ten million elements: {status}, peak grew {grown} MiB: {answer}",
        zip.len()
    );
    assert!(
        [
            StatusCode::PAYLOAD_TOO_LARGE,
            StatusCode::UNPROCESSABLE_ENTITY
        ]
        .contains(&status),
        "{answer}"
    );
    assert!(answer.to_string().contains("TASKDATA.XML"), "{answer}");
    assert!(grown < BOUND_MB, "grew {grown} MiB");
}

#[tokio::test]
async fn a_type_1_grid_whose_zone_has_many_variables_is_read_at_once() {
    if on_postgres() {
        return;
    }
    let server = Server::start().await;
    let (field, _) = big_field(&server).await;
    // Zone 1 lists 50,000 variables the reader does not take before its setpoint (DDI 6,
    // 12,000 mg/m² = 120 kg/ha), and every one of the grid's 60,000 cells names zone 1:
    // a reader that looked the setpoint up again for each of the field's million cells
    // would scan 50 billion variables.
    let mut xml = String::from(
        r#"<?xml version="1.0" encoding="UTF-8"?><ISO11783_TaskData VersionMajor="4"><TSK A="TSK1"><TZN A="1">"#,
    );
    for _ in 0..50_000 {
        xml.push_str(r#"<PDV A="0074" B="1"/>"#);
    }
    xml.push_str(r#"<PDV A="0006" B="12000"/></TZN>"#);
    xml.push_str(
        r#"<GRD A="43.829" B="125.349" C="0.0001" D="0.0001" E="300" F="200" G="GRD00001" I="1"/>"#,
    );
    xml.push_str("</TSK></ISO11783_TaskData>");
    let zip = wheelgrid_core::archive::zip_files(&[
        ("TASKDATA/TASKDATA.XML".to_string(), xml.into_bytes()),
        ("TASKDATA/GRD00001.bin".to_string(), vec![1u8; 300 * 200]),
    ])
    .expect("zipped");
    let (status, answer) = put(&server, field, "", "application/zip", zip.clone()).await;
    println!(
        "a {} byte TaskData zip of a type-1 grid: {status}",
        zip.len()
    );
    // Answered, not turned away at the office's 30 s budget (503).
    assert_eq!(status, StatusCode::OK, "{answer}");
    assert_eq!(answer["summary"]["min_rate"], 120.0, "{answer}");
    assert_eq!(answer["summary"]["max_rate"], 120.0, "{answer}");
}

async fn field(server: &Server, body: &Value) -> i64 {
    let (status, field) = send(server.admin(Method::POST, "/api/v1/fields").json(body)).await;
    assert_eq!(status, StatusCode::CREATED, "{field}");
    field["id"].as_i64().expect("id")
}

#[tokio::test]
async fn names_and_units_refuse_control_and_direction_characters() {
    if on_postgres() {
        return;
    }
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
    if on_postgres() {
        return;
    }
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
