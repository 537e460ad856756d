//! Farm-software formats (docs/api.md) against files written by an independent writer:
//! Shapefiles made by Python's pyshp (`tests/formats/write_shapefile.py`; `.ci/test`
//! installs it), uploaded to the real server, the grid checked against the test's own
//! geometry; and the bad inputs of the spec, each refused with where the problem is and
//! nothing stored.

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;
use wheelgrid_core::grid::{FieldGrid, GridSpec, LocalPoint, Origin};
use wheelgrid_core::units::CellIndex;
use wheelgrid_tests::{
    Server, isoxml_read, north_12, paper_implement, prescription, pyshp, pyshp_read, send,
    write_with,
};

/// docs/api.md's example field, [`north_12`] as the server stores it: 7 x 10 cells of 40 m x
/// 20 m, rows bearing 12.5 degrees, at 43.83 N 125.35 E: UTM zone 51N.
fn north_12_grid() -> (FieldGrid, Origin) {
    let field = north_12();
    let spec: GridSpec = serde_json::from_value(field.clone()).expect("a grid");
    let origin = serde_json::from_value(field["origin"].clone()).expect("an origin");
    (FieldGrid::new(spec).expect("grid"), origin)
}

const UTM_51N: &str = r#"PROJCS["WGS_1984_UTM_Zone_51N",GEOGCS["GCS_WGS_1984",DATUM["D_WGS_1984",SPHEROID["WGS_1984",6378137.0,298.257223563]],PRIMEM["Greenwich",0.0],UNIT["Degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],PARAMETER["False_Easting",500000.0],PARAMETER["False_Northing",0.0],PARAMETER["Central_Meridian",123.0],PARAMETER["Scale_Factor",0.9996],PARAMETER["Latitude_Of_Origin",0.0],UNIT["Meter",1.0]]"#;

/// Easting and northing of a point of the field in zone 51N.
fn utm_of(origin: &Origin, p: LocalPoint) -> [f64; 2] {
    let q = origin.to_lat_lon(p);
    let (northing, easting, _) = utm::to_utm_wgs84(q.lat, q.lon, 51);
    [easting, northing]
}

/// A square `half` metres either side of `centre`, in the field's frame, as UTM.
fn square(origin: &Origin, centre: LocalPoint, half: f64) -> Vec<[f64; 2]> {
    [
        (-1.0, -1.0),
        (1.0, -1.0),
        (1.0, 1.0),
        (-1.0, 1.0),
        (-1.0, -1.0),
    ]
    .iter()
    .map(|&(a, b)| {
        utm_of(
            origin,
            LocalPoint {
                x: centre.x + a * half,
                y: centre.y + b * half,
            },
        )
    })
    .collect()
}

/// 65 MiB of zeros deflated into a zip by Python's zipfile (quick, where a debug build
/// of ours is not).
fn python_bomb(dir: &Path) -> Vec<u8> {
    let out = dir.join("bomb.zip");
    let script = "import sys, zipfile\n\
        with zipfile.ZipFile(sys.argv[1], 'w', zipfile.ZIP_DEFLATED) as z:\n\
        \x20   z.writestr('zeros.shp', bytes(65 << 20))\n";
    let status = std::process::Command::new("python3")
        .args(["-c", script, &out.display().to_string()])
        .status()
        .expect("python3 runs");
    assert!(status.success());
    std::fs::read(out).expect("the bomb")
}

async fn upload(server: &Server, field: i64, zip: Vec<u8>, query: &str) -> (StatusCode, Value) {
    send(
        server
            .admin(
                Method::PUT,
                &format!("/api/v1/fields/{field}/prescription{query}"),
            )
            .header("content-type", "application/zip")
            .body(zip),
    )
    .await
}

async fn field_with_origin(server: &Server) -> i64 {
    let (status, field) = send(
        server
            .admin(Method::POST, "/api/v1/fields")
            .json(&north_12()),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{field}");
    field["id"].as_i64().expect("id")
}

fn rate_of(cell: CellIndex) -> f64 {
    f64::from(100 + 10 * cell.m + cell.n)
}

#[tokio::test]
async fn a_utm_shapefile_from_pyshp_lands_every_cell_at_the_rate_at_its_centre() {
    let server = Server::start().await;
    let field = field_with_origin(&server).await;
    let (grid, origin) = north_12_grid();
    // A 6 m square zone round each cell's centre, its rate naming the cell, but for the
    // cells of column 10, which no zone covers; then a zone of 55 over the whole first
    // row, written last: it wins where it overlaps.
    let mut records: Vec<Value> = grid
        .cells()
        .filter(|c| c.n != 10)
        .map(|c| {
            json!({"rings": [square(&origin, grid.cell_centre(c), 3.0)],
                "values": [rate_of(c), c.n]})
        })
        .collect();
    let row_one = [
        (0.0, 0.0),
        (200.0, 0.0),
        (200.0, 40.0),
        (0.0, 40.0),
        (0.0, 0.0),
    ]
    .iter()
    .map(|&(x, y)| utm_of(&origin, LocalPoint { x, y }))
    .collect::<Vec<_>>();
    records.push(json!({"rings": [row_one], "values": [55.0, 0]}));
    let zip = pyshp(
        server.dir.path(),
        "zones",
        json!({"folder": "export/", "prj": UTM_51N,
            "fields": [["Tgt_Rate", "N", 10, 2], ["ZONE", "N", 4, 0]], "records": records}),
    );
    let (status, answer) = upload(&server, field, zip, "?default_rate=99").await;
    assert_eq!(status, StatusCode::OK, "{answer}");
    assert_eq!(answer["source_format"], "shapefile");
    assert_eq!(
        answer["source"],
        json!({"format": "shapefile", "layer": "export/zones.shp", "attribute": "Tgt_Rate",
            "coordinates": "UTM zone 51N", "unit": "kg/ha", "overlapping_cells": 9})
    );
    assert_eq!(
        answer["cells_from_default"], 6,
        "column 10 bar its first-row cell"
    );
    let (_, stored) =
        send(server.admin(Method::GET, &format!("/api/v1/fields/{field}/prescription"))).await;
    let rates: std::collections::HashMap<(u64, u64), f64> = stored["cells"]
        .as_array()
        .expect("cells")
        .iter()
        .map(|c| {
            (
                (c["m"].as_u64().unwrap(), c["n"].as_u64().unwrap()),
                c["rate"].as_f64().unwrap(),
            )
        })
        .collect();
    for cell in grid.cells() {
        let expected = match (cell.m, cell.n) {
            (1, _) => 55.0,
            (_, 10) => 99.0,
            _ => rate_of(cell),
        };
        let got = rates
            .get(&(u64::from(cell.m), u64::from(cell.n)))
            .copied()
            .unwrap_or(stored["default_rate"].as_f64().unwrap());
        assert_eq!(got, expected, "cell ({}, {})", cell.m, cell.n);
    }
}

#[tokio::test]
async fn a_lon_lat_shapefile_with_a_hole_and_the_rate_named_in_the_query() {
    let server = Server::start().await;
    let field = field_with_origin(&server).await;
    let (grid, origin) = north_12_grid();
    let lon_lat = |x: f64, y: f64| {
        let q = origin.to_lat_lon(LocalPoint { x, y });
        [q.lon, q.lat]
    };
    let ring = |x0: f64, y0: f64, x1: f64, y1: f64| {
        vec![
            lon_lat(x0, y0),
            lon_lat(x1, y0),
            lon_lat(x1, y1),
            lon_lat(x0, y1),
            lon_lat(x0, y0),
        ]
    };
    // The whole field at 120, with a hole over cell (4, 5)'s centre.
    let (hole_x, hole_y) = (90.0, 140.0);
    let zip = pyshp(
        server.dir.path(),
        "field",
        json!({"prj": null, "fields": [["KG", "N", 8, 1], ["N_KG", "N", 8, 1]],
            "records": [{"rings": [ring(0.0, 0.0, 200.0, 280.0), ring(hole_x - 5.0, hole_y - 5.0, hole_x + 5.0, hole_y + 5.0)],
                "values": [120.0, 60.0]}]}),
    );
    // Two numeric attributes, neither named like a rate: the upload asks which.
    let (status, answer) = upload(&server, field, zip.clone(), "").await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
    assert!(answer.to_string().contains("KG, N_KG"), "{answer}");
    let (status, answer) = upload(&server, field, zip, "?rate_field=n_kg&default_rate=7").await;
    assert_eq!(status, StatusCode::OK, "{answer}");
    assert_eq!(answer["source"]["attribute"], "N_KG");
    assert_eq!(answer["source"]["coordinates"], "WGS84 longitude/latitude");
    assert_eq!(answer["cells_from_default"], 1);
    assert_eq!(answer["summary"]["min_rate"], 7.0);
    assert_eq!(answer["summary"]["max_rate"], 60.0);
    assert_eq!(grid.cell_count(), 70);
}

/// A field, and a check that nothing was stored on it.
async fn nothing_stored(server: &Server, field: i64) {
    let (status, body) =
        send(server.admin(Method::GET, &format!("/api/v1/fields/{field}/prescription"))).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "stored: {body}");
}

fn message(answer: &Value) -> String {
    answer.to_string()
}

#[tokio::test]
async fn each_bad_shapefile_is_refused_saying_where_and_nothing_is_stored() {
    let server = Server::start().await;
    let field = field_with_origin(&server).await;
    let (grid, origin) = north_12_grid();
    let dir = server.dir.path();
    let good = |name: &str, prj: Value| {
        let records: Vec<Value> = grid
            .cells()
            .take(3)
            .map(|c| json!({"rings": [square(&origin, grid.cell_centre(c), 3.0)], "values": [rate_of(c)]}))
            .collect();
        pyshp(
            dir,
            name,
            json!({"prj": prj, "fields": [["RATE", "N", 10, 2]], "records": records}),
        )
    };
    let zip_of = |files: Vec<(&str, Vec<u8>)>| {
        wheelgrid_core::archive::zip_files(
            &files
                .into_iter()
                .map(|(p, b)| (p.to_string(), b))
                .collect::<Vec<_>>(),
        )
        .expect("zipped")
    };
    let entries = |zip: &[u8]| wheelgrid_core::archive::unzip(zip).expect("entries");

    // A bomb: 65 MiB of zeros in a small zip.
    let bomb = python_bomb(dir);
    let started = Instant::now();
    let (status, answer) = upload(&server, field, bomb.clone(), "").await;
    let took = started.elapsed();
    assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE, "{answer}");
    assert!(message(&answer).contains("more than 64 MiB"), "{answer}");
    println!(
        "a {} KiB zip unpacking to 65 MiB: refused in {} ms",
        bomb.len() >> 10,
        took.as_millis()
    );
    // More than 1,000 entries.
    let many: Vec<(String, Vec<u8>)> = (0..1001).map(|i| (format!("f{i}"), vec![1])).collect();
    let many = wheelgrid_core::archive::zip_files(&many).expect("zipped");
    let (status, answer) = upload(&server, field, many, "").await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(message(&answer).contains("1001 entries"), "{answer}");
    // A path that leaves the archive.
    let escape = zip_of(vec![("../../etc/zones.shp", vec![1])]);
    let (status, answer) = upload(&server, field, escape, "").await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        message(&answer).contains("'../../etc/zones.shp' has a path that leaves"),
        "{answer}"
    );
    // A .shx that disagrees with the .shp on the second record's length.
    let set = entries(&good("mixed", json!(UTM_51N)));
    let mut files: Vec<(&str, Vec<u8>)> = set
        .iter()
        .map(|e| (e.path.as_str(), e.bytes.clone()))
        .collect();
    let shx = files
        .iter_mut()
        .find(|f| f.0.ends_with(".shx"))
        .expect("shx");
    shx.1[100 + 8 + 7] ^= 0x08;
    let (status, answer) = upload(&server, field, zip_of(files), "").await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(message(&answer).contains("record 2"), "{answer}");
    assert!(message(&answer).contains(".shx"), "{answer}");
    // A projection that is neither WGS84 nor UTM is named.
    let lambert = r#"PROJCS["RGF93_Lambert_93",GEOGCS["GCS_RGF_1993",DATUM["D_RGF_1993"]]]"#;
    let (status, answer) = upload(&server, field, good("lambert", json!(lambert)), "").await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(message(&answer).contains("'RGF93_Lambert_93'"), "{answer}");
    // A record whose rate is above the ceiling, and one left blank, each by number.
    let records: Vec<Value> = [json!(150.0), json!(1e9), Value::Null]
        .iter()
        .zip(grid.cells())
        .map(|(v, c)| json!({"rings": [square(&origin, grid.cell_centre(c), 3.0)], "values": [v]}))
        .collect();
    let zip = pyshp(
        dir,
        "rates",
        json!({"prj": UTM_51N, "fields": [["RATE", "N", 12, 2]], "records": records}),
    );
    let (status, answer) = upload(&server, field, zip, "").await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    let fields: Vec<&str> = answer["error"]["details"]
        .as_array()
        .expect("details")
        .iter()
        .filter_map(|d| d["field"].as_str())
        .collect();
    assert_eq!(fields, ["record 2, RATE", "record 3, RATE"], "{answer}");
    // Two layers in one zip.
    let mut two: Vec<(&str, Vec<u8>)> = Vec::new();
    let first = entries(&good("first", json!(UTM_51N)));
    let second = entries(&good("second", json!(UTM_51N)));
    two.extend(first.iter().map(|e| (e.path.as_str(), e.bytes.clone())));
    two.extend(second.iter().map(|e| (e.path.as_str(), e.bytes.clone())));
    let (status, answer) = upload(&server, field, zip_of(two), "").await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        message(&answer).contains("2 layers (first.shp, second.shp)"),
        "{answer}"
    );
    nothing_stored(&server, field).await;
    // A field without an origin cannot place one.
    let mut no_origin = north_12();
    no_origin["name"] = json!("Nowhere");
    no_origin.as_object_mut().expect("object").remove("origin");
    let (_, nowhere) = send(
        server
            .admin(Method::POST, "/api/v1/fields")
            .json(&no_origin),
    )
    .await;
    let (status, answer) = upload(
        &server,
        nowhere["id"].as_i64().expect("id"),
        good("placed", json!(UTM_51N)),
        "",
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT);
    assert!(message(&answer).contains("has no origin"), "{answer}");
}

/// A job on the Strip field driven two passes by the real bridge's simulator and
/// finished, with its as-applied record.
async fn finished_job(server: &Server) -> (wheelgrid_tests::Seeded, Vec<Value>) {
    let seeded = server.seed_job(0.038).await;
    wheelgrid_tests::simulate_passes(server, &seeded, 2, 200.0, None).await;
    let stays = finished_record(server, &seeded).await;
    (seeded, stays)
}

/// Finishes a job and answers its as-applied record.
async fn finished_record(server: &Server, seeded: &wheelgrid_tests::Seeded) -> Vec<Value> {
    let (status, _) = send(server.admin(
        Method::POST,
        &format!("/api/v1/jobs/{}/finish", seeded.job_id),
    ))
    .await;
    assert_eq!(status, StatusCode::OK);
    let (_, stays) = send(server.admin(
        Method::GET,
        &format!("/api/v1/jobs/{}/as-applied", seeded.job_id),
    ))
    .await;
    stays.as_array().expect("stays").clone()
}

/// What pyshp reads in a zipped Shapefile (see the script).
#[tokio::test]
async fn the_as_applied_shapefile_opens_in_pyshp_with_the_records_totals() {
    let server = Server::start().await;
    let (seeded, stays) = finished_job(&server).await;
    let path = format!("/api/v1/jobs/{}/as-applied", seeded.job_id);
    assert!(stays.len() > 5, "{stays:?}");
    let sum = |key: &str| stays.iter().map(|s| s[key].as_f64().unwrap()).sum::<f64>();
    let response = server
        .admin(Method::GET, &format!("{path}?format=shapefile"))
        .send()
        .await
        .expect("download");
    assert_eq!(response.status(), StatusCode::OK);
    assert_eq!(response.headers()["content-type"], "application/zip");
    let disposition = response.headers()["content-disposition"]
        .to_str()
        .expect("text")
        .to_string();
    assert!(disposition.ends_with("_as-applied.zip\""), "{disposition}");
    let zip = response.bytes().await.expect("bytes");
    let read = pyshp_read(server.dir.path(), &zip);
    assert_eq!(read["records"], stays.len(), "{read}");
    assert_eq!(read["shape_types"], json!(["POLYGON"]));
    assert_eq!(
        read["fields"],
        json!([
            "pass",
            "m",
            "n",
            "rate",
            "area_ha",
            "amount_kg",
            "from_m",
            "to_m",
            "commanded"
        ])
    );
    assert_eq!(read["not_commanded"], 0, "{read}");
    assert!(
        read["prj"]
            .as_str()
            .unwrap()
            .starts_with("GEOGCS[\"GCS_WGS_1984\"")
    );
    // The totals agree with the JSON record to the .dbf's decimals.
    let (area, amount) = (sum("area_ha"), sum("amount_kg"));
    println!(
        "{} stays: JSON {area:.6} ha {amount:.4} kg; pyshp {} ha {} kg",
        stays.len(),
        read["area_ha"],
        read["amount_kg"]
    );
    assert!((read["area_ha"].as_f64().unwrap() - area).abs() < 1e-6 * stays.len() as f64);
    assert!((read["amount_kg"].as_f64().unwrap() - amount).abs() < 1e-4 * stays.len() as f64);
    // The polygons lie on the field: near its origin at 43.83 N 125.35 E.
    let bbox: Vec<f64> = serde_json::from_value(read["bbox"].clone()).expect("bbox");
    assert!(
        (bbox[0] - 125.35).abs() < 0.01 && (bbox[1] - 43.83).abs() < 0.01,
        "{bbox:?}"
    );
}

/// TaskData written by the npm isoxml package from `spec` (see the script).
fn isoxml_package(dir: &Path, mut spec: Value) -> Vec<u8> {
    let out = dir.join("task.zip");
    spec["out"] = json!(out.display().to_string());
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/browser/write_taskdata.mjs");
    write_with(
        "node",
        script,
        &spec,
        "the npm isoxml package (.ci/test installs it)",
    );
    std::fs::read(out).expect("the zip")
}

#[tokio::test]
async fn taskdata_with_a_type_2_grid_in_ddi_6_from_the_isoxml_package_lands_at_each_centre() {
    let server = Server::start().await;
    let field = field_with_origin(&server).await;
    let (grid, origin) = north_12_grid();
    // One zone a field cell, its polygon the cell's on Earth, its rate naming the cell in
    // DDI 6's mg/m² (100 mg/m² = 1 kg/ha). The package grids them at its own cell size.
    let features: Vec<Value> = grid
        .cells()
        .map(|c| {
            let mut ring: Vec<[f64; 2]> = grid
                .cell_polygon(c)
                .iter()
                .map(|p| {
                    let q = origin.to_lat_lon(*p);
                    [q.lon, q.lat]
                })
                .collect();
            ring.push(ring[0]);
            json!({"type": "Feature", "properties": {"rate": rate_of(c) * 100.0},
                "geometry": {"type": "Polygon", "coordinates": [ring]}})
        })
        .collect();
    let zip = isoxml_package(
        server.dir.path(),
        json!({"ddi": "0006", "outOfField": 4000,
            "zones": {"type": "FeatureCollection", "features": features}}),
    );
    let (status, answer) = upload(&server, field, zip, "").await;
    assert_eq!(status, StatusCode::OK, "{answer}");
    assert_eq!(answer["source_format"], "isoxml");
    assert_eq!(answer["source"]["attribute"], "DDI 6");
    assert_eq!(answer["source"]["unit"], "kg/ha");
    assert_eq!(
        answer["summary"]["default_rate"], 40.0,
        "the out-of-field zone"
    );
    let (_, stored) =
        send(server.admin(Method::GET, &format!("/api/v1/fields/{field}/prescription"))).await;
    let cells = stored["cells"].as_array().expect("cells");
    assert_eq!(cells.len(), 70, "{stored}");
    for c in cells {
        let cell = CellIndex {
            m: c["m"].as_u64().unwrap() as u32,
            n: c["n"].as_u64().unwrap() as u32,
        };
        assert_eq!(
            c["rate"].as_f64().unwrap(),
            rate_of(cell),
            "cell ({}, {})",
            cell.m,
            cell.n
        );
    }
}

#[tokio::test]
async fn bad_taskdata_is_refused_saying_where() {
    let server = Server::start().await;
    let field = field_with_origin(&server).await;
    let xml = |body: &str| {
        send(
            server
                .admin(Method::PUT, &format!("/api/v1/fields/{field}/prescription"))
                .header("content-type", "application/xml")
                .body(body.to_string()),
        )
    };
    // Entities (a billion laughs starts so) are refused.
    let (status, answer) = xml(r#"<?xml version="1.0"?><!DOCTYPE x [<!ENTITY a "aaaa">]><ISO11783_TaskData VersionMajor="4">&a;</ISO11783_TaskData>"#).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(message(&answer).contains("DTD"), "{answer}");
    let (status, answer) =
        xml(r#"<ISO11783_TaskData VersionMajor="2"><TSK A="TSK1"/></ISO11783_TaskData>"#).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(message(&answer).contains("VersionMajor 2"), "{answer}");
    // A grid whose file is shorter than its size says.
    let (grid, _) = north_12_grid();
    assert_eq!(grid.cell_count(), 70);
    let task = r#"<ISO11783_TaskData VersionMajor="4"><TSK A="TSK1" G="1"><TZN A="1"><PDV A="0006" B="0"/></TZN><GRD A="43.83" B="125.35" C="0.0001" D="0.0001" E="10" F="10" G="GRD00001" I="2" J="1"/></TSK></ISO11783_TaskData>"#;
    let zip = wheelgrid_core::archive::zip_files(&[
        ("TASKDATA/TASKDATA.XML".into(), task.as_bytes().to_vec()),
        ("TASKDATA/GRD00001.bin".into(), vec![0; 396]),
    ])
    .expect("zipped");
    let (status, answer) = upload(&server, field, zip, "").await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        message(&answer).contains("TSK[TSK1]/GRD: a 10 x 10 grid of type 2 needs 400 bytes, its file TASKDATA/GRD00001.bin has 396"),
        "{answer}"
    );
    // A task the file does not have.
    let zip = wheelgrid_core::archive::zip_files(&[(
        "TASKDATA/TASKDATA.XML".into(),
        task.as_bytes().to_vec(),
    )])
    .expect("zipped");
    let (status, answer) = upload(&server, field, zip, "?task=TSK9").await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        message(&answer).contains("?task=TSK9 names no task; the file has TSK1"),
        "{answer}"
    );
    nothing_stored(&server, field).await;
}

#[tokio::test]
async fn the_as_applied_taskdata_opens_in_the_isoxml_package_with_the_records_totals() {
    let server = Server::start().await;
    let (seeded, stays) = finished_job(&server).await;
    let path = format!("/api/v1/jobs/{}/as-applied", seeded.job_id);
    let sum = |key: &str| stays.iter().map(|s| s[key].as_f64().unwrap()).sum::<f64>();
    let response = server
        .admin(Method::GET, &format!("{path}?format=isoxml"))
        .send()
        .await
        .expect("download");
    assert_eq!(response.status(), StatusCode::OK);
    let zip = response.bytes().await.expect("bytes");
    let read = isoxml_read(server.dir.path(), &zip);
    println!("isoxml read: {read}");
    assert_eq!(read["warnings"], json!([]), "{read}");
    assert_eq!(read["version"], 4);
    assert_eq!(read["partfield"], "Strip");
    assert_eq!(read["boundary_points"], 5);
    assert_eq!(read["grid"]["type"], "2");
    assert_eq!(read["records"], stays.len());
    // The totals are whole kilograms and square metres (the DDIs' resolution).
    let (area_m2, amount_kg) = (sum("area_ha") * 10_000.0, sum("amount_kg"));
    println!("JSON: {amount_kg:.3} kg over {area_m2:.1} m²");
    assert!(
        (read["total_kg"].as_f64().unwrap() - amount_kg).abs() <= 0.5,
        "{read}"
    );
    assert!(
        (read["total_m2"].as_f64().unwrap() - area_m2).abs() <= 0.5,
        "{read}"
    );
    // The setpoint rates are the record's, in mg/m²: the job has no meter, so nothing is
    // logged as an actual rate (a_job_without_a_meter_has_no_measured_figure_in_any_format).
    let mut rates: Vec<i64> = stays
        .iter()
        .map(|s| (s["rate"].as_f64().unwrap() * 100.0).round() as i64)
        .collect();
    rates.sort();
    rates.dedup();
    assert_eq!(read["rates"], json!(rates));
    // Every stay was the job's command (DDI 158, prescription control state, 1).
    let control: Vec<i64> = stays
        .iter()
        .map(|s| i64::from(s["commanded"] == true))
        .collect();
    assert_eq!(read["control_states"], json!(control));
    // And wheelgrid reads its own prescription grid back onto the field.
    let (_, field) =
        send(server.admin(Method::GET, &format!("/api/v1/fields/{}", seeded.field_id))).await;
    assert!(field["origin"].is_object());
    let (status, answer) = upload(&server, seeded.field_id, zip.to_vec(), "?dry_run=true").await;
    assert_eq!(status, StatusCode::OK, "{answer}");
    let (_, current) = send(server.admin(
        Method::GET,
        &format!("/api/v1/fields/{}/prescription", seeded.field_id),
    ))
    .await;
    let runs = answer["rate_runs"].as_array().expect("runs");
    let cells: Vec<f64> = runs
        .iter()
        .flat_map(|r| std::iter::repeat_n(r[1].as_f64().unwrap(), r[0].as_u64().unwrap() as usize))
        .collect();
    let mut expected = vec![current["default_rate"].as_f64().unwrap(); cells.len()];
    for c in current["cells"].as_array().expect("cells") {
        let (m, n) = (
            c["m"].as_u64().unwrap() as usize,
            c["n"].as_u64().unwrap() as usize,
        );
        expected[(m - 1) * 2 + (n - 1)] = c["rate"].as_f64().unwrap();
    }
    assert_eq!(
        cells, expected,
        "the prescription round-trips through TaskData"
    );
}

/// Whether `a` and `b` are the same figure but for float rounding.
fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

#[tokio::test]
async fn a_prescription_in_pounds_an_acre_is_in_pounds_an_acre_in_the_record_and_every_export() {
    use wheelgrid_core::units::{HECTARES_PER_ACRE, KG_PER_LB};
    let server = Server::start().await;
    // Rates with a tenth, which binary floating point does not hold exactly.
    let rate = |m: u32, n: u32| f64::from(80 + 10 * m) + f64::from(n) / 10.0;
    let cells: Vec<Value> = (1..=7)
        .flat_map(|m| (1..=2).map(move |n| json!({"m": m, "n": n, "rate": rate(m, n)})))
        .collect();
    let upload = json!({"unit": "lb/ac", "default_rate": 0.0, "cells": cells});
    let field = json!({"name": "Strip", "cell_length_m": 40, "cell_width_m": 3.6, "cells_along": 7,
        "cells_across": 2, "origin": {"lat": 43.83, "lon": 125.35, "bearing_deg": 12.5}});
    let seeded = server
        .seed_job_on(field, upload.clone(), paper_implement(), 0.038)
        .await;
    let at = format!("/api/v1/fields/{}/prescription", seeded.field_id);
    let (_, back) = send(server.admin(Method::GET, &at)).await;
    assert_eq!(back, upload, "the upload form comes back as sent");
    let csv = server
        .admin(Method::GET, &format!("{at}?format=csv"))
        .send()
        .await;
    let csv = csv.expect("csv").text().await.expect("text");
    assert!(
        csv.contains("\n1,1,90.1\n") && csv.contains("\n7,2,150.2\n"),
        "{csv}"
    );
    let (_, summary) = send(server.admin(Method::GET, &format!("{at}/summary"))).await;
    assert_eq!(
        (summary["unit"].as_str(), summary["product_unit"].as_str()),
        (Some("lb/ac"), Some("lb"))
    );
    let acres = 40.0 * 3.6 / 10_000.0 / HECTARES_PER_ACRE;
    let pounds: f64 = (1..=7)
        .flat_map(|m| (1..=2).map(move |n| rate(m, n)))
        .sum::<f64>()
        * acres;
    assert!(
        same(summary["total_product"].as_f64().unwrap(), pounds),
        "{summary} against {pounds}"
    );

    wheelgrid_tests::simulate_passes(&server, &seeded, 2, 200.0, None).await;
    let stays = finished_record(&server, &seeded).await;
    assert!(stays.len() > 5, "{stays:?}");
    let rates: Vec<f64> = stays.iter().map(|s| s["rate"].as_f64().unwrap()).collect();
    for (stay, r) in stays.iter().zip(&rates) {
        let (m, n) = (
            stay["m"].as_u64().unwrap() as u32,
            stay["n"].as_u64().unwrap() as u32,
        );
        assert_eq!(*r, rate(m, n), "the cell's rate, exactly: {stay}");
        let area_ha = stay["area_ha"].as_f64().unwrap();
        let amount = stay["amount_kg"].as_f64().unwrap();
        assert!(
            same(amount, r * area_ha / HECTARES_PER_ACRE),
            "pounds, not kilograms: {stay}"
        );
    }
    let job = seeded.job_id;
    // CSV and GeoJSON carry each rate as the same number; the Shapefile to its 3 decimals.
    let csv = String::from_utf8(download(&server, job, "csv").await).expect("text");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let column = header
        .iter()
        .position(|c| *c == "rate")
        .expect("a rate column");
    let csv_rates: Vec<f64> = lines
        .map(|l| l.split(',').nth(column).unwrap().parse().unwrap())
        .collect();
    assert_eq!(csv_rates, rates);
    let geojson: Value =
        serde_json::from_slice(&download(&server, job, "geojson").await).expect("json");
    let geo_rates: Vec<f64> = geojson["features"]
        .as_array()
        .expect("features")
        .iter()
        .map(|f| f["properties"]["rate"].as_f64().unwrap())
        .collect();
    assert_eq!(geo_rates, rates);
    let shp = pyshp_read(
        server.dir.path(),
        &download(&server, job, "shapefile").await,
    );
    assert_eq!(shp["rates"], json!(rates), "{shp}");
    // TaskData's DDIs are metric by the standard: the setpoints are the mg/m² each rate
    // is, and the total is whole kilograms.
    let read = isoxml_read(server.dir.path(), &download(&server, job, "isoxml").await);
    assert_eq!(read["warnings"], json!([]), "{read}");
    let mut mg: Vec<i64> = rates
        .iter()
        .map(|r| (r * KG_PER_LB / HECTARES_PER_ACRE * 100.0).round() as i64)
        .collect();
    mg.sort();
    mg.dedup();
    assert_eq!(read["rates"], json!(mg));
    let pounds: f64 = stays.iter().map(|s| s["amount_kg"].as_f64().unwrap()).sum();
    assert!(
        (read["total_kg"].as_f64().unwrap() - pounds * KG_PER_LB).abs() <= 0.5,
        "{read}"
    );
    // The record cell by cell is in lb/ac too, to its 0.01.
    let (_, cells) =
        send(server.admin(Method::GET, &format!("/api/v1/jobs/{job}/as-applied/cells"))).await;
    assert_eq!(cells["applied"]["unit"], "lb/ac");
    let values: Vec<f64> = cells["applied"]["values"]
        .as_array()
        .expect("values")
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    for v in &values {
        assert!(
            rates.iter().any(|r| (r - v).abs() <= 0.005),
            "{v} is no rate of {rates:?}"
        );
    }
}

#[tokio::test]
async fn a_layer_past_a_million_vertices_is_refused_before_it_is_read() {
    let server = Server::start().await;
    let field = field_with_origin(&server).await;
    // One polygon of 1,000,001 points, packed by hand with Python's struct (the points
    // are all one place, so the zip is small); the .dbf is never reached.
    let out = server.dir.path().join("huge.zip");
    let script = r#"
import struct, sys, zipfile
n = 1000001
content = struct.pack('<i4dii', 5, 0, 0, 1, 1, 1, n) + struct.pack('<i', 0) + struct.pack('<dd', 125.35, 43.83) * n
record = struct.pack('>ii', 1, len(content) // 2) + content
shp = struct.pack('>7i', 9994, 0, 0, 0, 0, 0, (100 + len(record)) // 2) + struct.pack('<2i4d4d', 1000, 5, 0, 0, 1, 1, 0, 0, 0, 0) + record
shx = struct.pack('>7i', 9994, 0, 0, 0, 0, 0, 54) + struct.pack('<2i4d4d', 1000, 5, 0, 0, 1, 1, 0, 0, 0, 0) + struct.pack('>ii', 50, len(content) // 2)
with zipfile.ZipFile(sys.argv[1], 'w', zipfile.ZIP_DEFLATED) as z:
    z.writestr('huge.shp', shp)
    z.writestr('huge.shx', shx)
    z.writestr('huge.dbf', b'not read')
"#;
    let status = std::process::Command::new("python3")
        .args(["-c", script, &out.display().to_string()])
        .status()
        .expect("python3 runs");
    assert!(status.success());
    let zip = std::fs::read(out).expect("zip");
    let started = Instant::now();
    let (status, answer) = upload(&server, field, zip.clone(), "").await;
    let took = started.elapsed();
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
    assert!(
        message(&answer).contains("more than 1000000 polygon vertices (passed at record 1)"),
        "{answer}"
    );
    println!(
        "a {} KiB zip of 1,000,001 vertices: refused in {} ms",
        zip.len() >> 10,
        took.as_millis()
    );
    nothing_stored(&server, field).await;
}

/// The study's implement with a meter on its feed roller (docs/method.md section 12).
fn metered_implement() -> Value {
    let mut implement = paper_implement();
    implement["sensors"]
        .as_array_mut()
        .expect("sensors")
        .push(json!({"name": "meter", "kind": "meter"}));
    implement
}

/// The meter's pulses a metre of ground at `distance_m` into `pass`: a rate that changes
/// cell by cell and pass by pass, so a figure written into another stay's record shows.
fn meter_pulses_per_m(pass: u32, distance_m: f64) -> f64 {
    8.0 + 2.0 * (distance_m / 40.0).floor() + 3.0 * f64::from(pass)
}

/// Two passes of 200 m of the strip field as a file of frames for the bridge's `replay`,
/// each sample's counts holding the meter's beside the wheel's: the meter turns with the
/// ground while a pass is driven, and stands while turning.
fn metered_frames(path: &Path) {
    use wheelgrid_core::odometry::{Implement, ImplementSpec};
    use wheelgrid_core::simulate::{Drive, Simulator};
    let spec: ImplementSpec = serde_json::from_value(paper_implement()).expect("spec");
    let implement = Implement::new(&spec).expect("implement");
    let drive = Drive {
        passes: 2,
        pass_length_m: 200.0,
        ..Drive::default()
    };
    let (mut pulses, mut last) = (0.0, (0, 0.0));
    let mut text = String::new();
    for step in Simulator::new(&implement, drive) {
        let mut frame: Value =
            serde_json::from_str(&step.to_frame(&implement).to_json()).expect("a frame");
        if frame["type"] == "sample" {
            if step.pass == last.0 && step.true_distance_m > last.1 {
                pulses += (step.true_distance_m - last.1)
                    * meter_pulses_per_m(step.pass, step.true_distance_m);
            }
            last = (step.pass, step.true_distance_m);
            frame["counts"]["meter"] = json!(pulses as u32);
        }
        text.push_str(&frame.to_string());
        text.push('\n');
    }
    std::fs::write(path, text).expect("frames written");
}

/// A job on the Strip field with a metered implement whose catch test gives 21 kg for
/// 2,500 pulses, driven by the real bridge replaying [`metered_frames`] and finished:
/// its id and its as-applied record.
async fn metered_job(server: &Server) -> (i64, Vec<Value>) {
    let field = json!({"name": "Strip", "cell_length_m": 40, "cell_width_m": 3.6, "cells_along": 7,
        "cells_across": 2, "origin": {"lat": 43.83, "lon": 125.35, "bearing_deg": 12.5}});
    let (status, field) = send(server.admin(Method::POST, "/api/v1/fields").json(&field)).await;
    assert_eq!(status, StatusCode::CREATED, "{field}");
    let field_id = field["id"].as_i64().expect("field id");
    let (status, body) = send(
        server
            .admin(
                Method::PUT,
                &format!("/api/v1/fields/{field_id}/prescription"),
            )
            .json(&prescription()),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{body}");
    let (status, implement) = send(
        server
            .admin(Method::POST, "/api/v1/implements")
            .json(&metered_implement()),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{implement}");
    let implement_id = implement["id"].as_i64().expect("implement id");
    // The catch test before the job: a job takes the product per pulse as it starts.
    let (status, test) = send(
        server
            .admin(
                Method::POST,
                &format!("/api/v1/implements/{implement_id}/catch-tests"),
            )
            .json(&json!({"pulses": 2500, "kg": 21.0})),
    )
    .await;
    assert!(status.is_success(), "the catch test: {status} {test}");
    let (device_id, token) = server.device("cab-pi").await;
    let job = json!({"name": "Strip urea", "field_id": field_id, "implement_id": implement_id,
        "device_id": device_id, "coefficient": 0.038, "start_direction": "forward"});
    let (status, job) = send(server.admin(Method::POST, "/api/v1/jobs").json(&job)).await;
    assert_eq!(status, StatusCode::CREATED, "{job}");
    let job_id = job["id"].as_i64().expect("job id");
    let frames = server.dir.path().join("metered.jsonl");
    metered_frames(&frames);
    let frames = frames.display().to_string();
    let args = [
        "--server",
        server.base.as_str(),
        "replay",
        frames.as_str(),
        "--speedup",
        "0",
        "--sensors",
        "encoder,proximity,meter",
    ];
    wheelgrid_tests::bridge_ran(&token, &args).await;
    let path = format!("/api/v1/jobs/{job_id}/finish");
    let (status, _) = send(server.admin(Method::POST, &path)).await;
    assert_eq!(status, StatusCode::OK);
    let path = format!("/api/v1/jobs/{job_id}/as-applied");
    let (_, stays) = send(server.admin(Method::GET, &path)).await;
    (job_id, stays.as_array().expect("stays").clone())
}

/// Job `job`'s as-applied record in `format`.
async fn download(server: &Server, job: i64, format: &str) -> Vec<u8> {
    let path = format!("/api/v1/jobs/{job}/as-applied?format={format}");
    let response = server
        .admin(Method::GET, &path)
        .send()
        .await
        .expect("download");
    assert_eq!(response.status(), StatusCode::OK, "{format}");
    response.bytes().await.expect("bytes").to_vec()
}

/// Whether `a` and `b` agree to `within`.
fn near(a: f64, b: f64, within: f64) -> bool {
    (a - b).abs() <= within
}

/// A stay's measured figures in the JSON record.
fn measured_of(stay: &Value) -> (f64, f64) {
    (
        stay["measured_kg"].as_f64().expect("measured_kg"),
        stay["measured_rate"].as_f64().expect("measured_rate"),
    )
}

#[tokio::test]
async fn a_metered_job_carries_the_measured_figures_into_every_export() {
    let server = Server::start().await;
    let (job, stays) = metered_job(&server).await;
    assert!(stays.len() > 5, "{stays:?}");
    let measured: Vec<(f64, f64)> = stays.iter().map(measured_of).collect();
    println!(
        "{} stays; commanded and measured kg/ha: {:?}",
        stays.len(),
        stays
            .iter()
            .zip(&measured)
            .map(|(s, m)| (s["rate"].as_f64().unwrap(), (m.1 * 10.0).round() / 10.0))
            .collect::<Vec<_>>()
    );
    // The meter's figures, not the commanded ones under another name.
    let differ = stays
        .iter()
        .zip(&measured)
        .filter(|(s, m)| !near(s["amount_kg"].as_f64().unwrap(), m.0, 1e-3))
        .count();
    assert!(differ > stays.len() / 2, "{stays:?}");

    // CSV: two last columns, to their decimals.
    let csv = String::from_utf8(download(&server, job, "csv").await).expect("UTF-8");
    let lines: Vec<&str> = csv.lines().collect();
    assert!(
        lines[0].ends_with(",commanded,measured_kg,measured_rate"),
        "{}",
        lines[0]
    );
    assert_eq!(lines.len(), stays.len() + 1);
    for (i, (line, (kg, rate))) in lines[1..].iter().zip(&measured).enumerate() {
        let cells: Vec<f64> = line
            .rsplit(',')
            .take(2)
            .map(|c| c.parse().expect("a number"))
            .collect();
        assert!(near(cells[1], *kg, 5e-5), "stay {i}: {line} vs {kg}");
        assert!(near(cells[0], *rate, 5e-4), "stay {i}: {line} vs {rate}");
    }

    // GeoJSON: properties, exactly the JSON's.
    let geo: Value =
        serde_json::from_slice(&download(&server, job, "geojson").await).expect("json");
    let features = geo["features"].as_array().expect("features");
    assert_eq!(features.len(), stays.len());
    for (feature, stay) in features.iter().zip(&stays) {
        for key in ["measured_kg", "measured_rate"] {
            assert_eq!(feature["properties"][key], stay[key], "{feature}");
        }
    }

    // Shapefile, read by pyshp: meas_kg and meas_rate, to the .dbf's decimals.
    let read = pyshp_read(
        server.dir.path(),
        &download(&server, job, "shapefile").await,
    );
    let fields = read["fields"].as_array().expect("fields");
    assert_eq!(
        fields[fields.len() - 3..],
        [json!("commanded"), json!("meas_kg"), json!("meas_rate")],
        "{read}"
    );
    let from_dbf = read["measured"].as_array().expect("measured records");
    assert_eq!(from_dbf.len(), stays.len());
    for (i, (got, (kg, rate))) in from_dbf.iter().zip(&measured).enumerate() {
        let (got_kg, got_rate) = (got[0].as_f64().expect("kg"), got[1].as_f64().expect("rate"));
        assert!(near(got_kg, *kg, 5e-5), "stay {i}: {got} vs {kg}");
        assert!(near(got_rate, *rate, 5e-4), "stay {i}: {got} vs {rate}");
    }

    // TaskData, read by the isoxml package: the actual rate in DDI 7, as its own data
    // dictionary scales it, and the commanded rate still in the setpoint, DDI 6.
    let read = isoxml_read(server.dir.path(), &download(&server, job, "isoxml").await);
    assert_eq!(read["warnings"], json!([]), "{read}");
    let actual = read["logged"]
        .as_array()
        .expect("logged")
        .iter()
        .find(|v| v["ddi"] == "0007")
        .unwrap_or_else(|| panic!("no DDI 7 logged: {read}"));
    assert_eq!(
        actual["name"], "Actual Mass Per Area Application Rate",
        "{actual}"
    );
    assert_eq!(actual["unit"], "mg/m²", "{actual}");
    let mg_per_m2 = actual["scale"].as_f64().expect("scale");
    let records = read["values"].as_array().expect("records");
    assert_eq!(records.len(), stays.len());
    for (i, (record, stay)) in records.iter().zip(&stays).enumerate() {
        // 100 mg/m² = 1 kg/ha, logged in whole mg/m².
        let kg_ha = record["0007"].as_f64().expect("an actual rate") * mg_per_m2 / 100.0;
        assert!(
            near(kg_ha, measured[i].1, 0.005 + 1e-9),
            "stay {i}: {record} vs {stay}"
        );
        let setpoint = record["0006"].as_f64().expect("a setpoint") / 100.0;
        assert_eq!(
            setpoint,
            stay["rate"].as_f64().unwrap(),
            "stay {i}: {record}"
        );
    }
}

#[tokio::test]
async fn a_job_without_a_meter_has_no_measured_figure_in_any_format() {
    let server = Server::start().await;
    let (seeded, stays) = finished_job(&server).await;
    let job = seeded.job_id;
    assert!(stays.len() > 5, "{stays:?}");
    let measured = |v: &Value| {
        v.as_object()
            .expect("an object")
            .keys()
            .any(|k| k.starts_with("measured"))
    };
    assert!(!stays.iter().any(measured), "{stays:?}");
    let csv = String::from_utf8(download(&server, job, "csv").await).expect("UTF-8");
    assert_eq!(
        csv.lines().next(),
        Some("pass,m,n,from_m,to_m,area_ha,rate,amount_kg,commanded")
    );
    let geo: Value =
        serde_json::from_slice(&download(&server, job, "geojson").await).expect("json");
    let features = geo["features"].as_array().expect("features");
    assert_eq!(features.len(), stays.len());
    assert!(
        !features.iter().any(|f| measured(&f["properties"])),
        "{geo}"
    );
    let read = pyshp_read(
        server.dir.path(),
        &download(&server, job, "shapefile").await,
    );
    assert_eq!(read["measured"], Value::Null, "{read}");
    let fields = read["fields"].as_array().expect("fields");
    assert!(
        !fields
            .iter()
            .any(|f| f.as_str().unwrap().starts_with("meas")),
        "{read}"
    );
    // No actual rate logged, neither mass (DDI 7) nor volume (DDI 2); the setpoint is.
    let read = isoxml_read(server.dir.path(), &download(&server, job, "isoxml").await);
    let logged: Vec<&str> = read["logged"]
        .as_array()
        .expect("logged")
        .iter()
        .map(|v| v["ddi"].as_str().expect("a DDI"))
        .collect();
    assert_eq!(logged, ["0006", "0051", "0074", "009E"], "{read}");
    let records = read["values"].as_array().expect("records");
    assert_eq!(records.len(), stays.len());
    assert!(
        records
            .iter()
            .all(|r| r.get("0007").is_none() && r.get("0002").is_none()),
        "{read}"
    );
}

/// A strip of ten 40 m cells whose rows end at 396 m, inside the last cell, with a
/// reference mark halfway: each pass anchors at the mark and at the row's end.
fn anchored_strip() -> Value {
    json!({"name": "Anchored strip", "cell_length_m": 40, "cell_width_m": 3.6,
        "cells_along": 10, "cells_across": 2, "marks_m": [200], "row_length_m": 396,
        "origin": {"lat": 43.83, "lon": 125.35, "bearing_deg": 12.5}})
}

/// A job on [`anchored_strip`], uncorrected (`u = 0`) on a wheel slipping 3.8 %, driven
/// two passes of its 396 m rows by the real bridge's simulator (marker level with the
/// mark, pass_end at the row's end) and finished, with its as-applied record.
async fn anchored_job(server: &Server) -> (wheelgrid_tests::Seeded, Vec<Value>) {
    let cells: Vec<Value> = (1..=10)
        .flat_map(|m| (1..=2).map(move |n| json!({"m": m, "n": n, "rate": 100 * m + n})))
        .collect();
    let prescription = json!({"unit": "kg/ha", "default_rate": 0, "cells": cells});
    let seeded = server
        .seed_job_on(anchored_strip(), prescription, paper_implement(), 0.0)
        .await;
    wheelgrid_tests::simulate_passes(server, &seeded, 2, 396.0, Some("200")).await;
    let stays = finished_record(server, &seeded).await;
    (seeded, stays)
}

/// A stay's placed extent in the JSON record, when it has one.
fn placed_of(stay: &Value) -> Option<(f64, f64)> {
    Some((
        stay["placed_from_m"].as_f64()?,
        stay["placed_to_m"].as_f64()?,
    ))
}

#[tokio::test]
async fn a_placed_record_lands_where_the_anchors_put_it_with_reverse_passes_from_the_row_end() {
    let server = Server::start().await;
    let (seeded, stays) = anchored_job(&server).await;
    let job = seeded.job_id;
    let moved: Vec<(u64, f64)> = stays
        .iter()
        .filter_map(|s| {
            let (from, to) = placed_of(s)?;
            let live = (s["from_m"].as_f64()?, s["to_m"].as_f64()?);
            Some((
                s["pass"].as_u64()?,
                (from - live.0).abs().max((to - live.1).abs()),
            ))
        })
        .collect();
    println!("{} stays, placed (pass, moved m): {moved:?}", stays.len());
    // Both passes were placed, and the first by metres: the uncorrected wheel read
    // 3.8 % long until the mark measured it, so the job had it up to 7.6 m ahead.
    for pass in 0..2 {
        assert!(moved.iter().any(|m| m.0 == pass), "pass {pass}: {stays:?}");
    }
    assert!(moved.iter().any(|m| m.1 > 2.0), "{moved:?}");

    // GeoJSON: each polygon is the swath over the placed extent, a reverse pass counted
    // back from the row's end at 396 m (not the grid's 400 m), on the test's own
    // geometry: pass p's swath is x in [3.6 p, 3.6 (p + 1)], the rows lean not at all.
    let origin: Origin =
        serde_json::from_value(anchored_strip()["origin"].clone()).expect("origin");
    let geo: Value =
        serde_json::from_slice(&download(&server, job, "geojson").await).expect("json");
    let features = geo["features"].as_array().expect("features");
    assert_eq!(features.len(), stays.len());
    let mut reverse_placed = 0;
    for (feature, stay) in features.iter().zip(&stays) {
        for key in ["placed_from_m", "placed_to_m", "from_m", "to_m"] {
            assert_eq!(feature["properties"][key], stay[key], "{feature}");
        }
        let pass = stay["pass"].as_u64().expect("pass") as f64;
        let (from, to) = placed_of(stay).unwrap_or((
            stay["from_m"].as_f64().unwrap(),
            stay["to_m"].as_f64().unwrap(),
        ));
        let (y0, y1) = if pass == 0.0 {
            (from, to)
        } else {
            (396.0 - to, 396.0 - from)
        };
        if pass == 1.0 && placed_of(stay).is_some() {
            reverse_placed += 1;
        }
        let (x0, x1) = (3.6 * pass, 3.6 * (pass + 1.0));
        let expected: Vec<[f64; 2]> = [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)]
            .iter()
            .map(|&(x, y)| {
                let q = origin.to_lat_lon(LocalPoint { x, y });
                [q.lon, q.lat]
            })
            .collect();
        let ring: Vec<[f64; 2]> =
            serde_json::from_value(feature["geometry"]["coordinates"][0].clone()).expect("a ring");
        assert_eq!(ring.len(), 5, "{feature}");
        for (got, want) in ring.iter().zip(&expected) {
            // 1e-9 degrees is a tenth of a millimetre; the old 400 m was 4 m off.
            assert!(
                near(got[0], want[0], 1e-9) && near(got[1], want[1], 1e-9),
                "{feature}: {got:?} vs {want:?}"
            );
        }
    }
    assert!(reverse_placed > 0, "{stays:?}");

    // CSV: the placed extents last, to 3 decimals, empty where no anchor placed a stay.
    let csv = String::from_utf8(download(&server, job, "csv").await).expect("UTF-8");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "pass,m,n,from_m,to_m,area_ha,rate,amount_kg,commanded,placed_from_m,placed_to_m"
    );
    assert_eq!(lines.len(), stays.len() + 1);
    for (line, stay) in lines[1..].iter().zip(&stays) {
        let cells: Vec<&str> = line.split(',').collect();
        match placed_of(stay) {
            Some((from, to)) => {
                let read: Vec<f64> = cells[9..]
                    .iter()
                    .map(|c| c.parse().expect("a number"))
                    .collect();
                assert!(
                    near(read[0], from, 5e-4) && near(read[1], to, 5e-4),
                    "{line} vs {stay}"
                );
            }
            None => assert_eq!(cells[9..], ["", ""], "{line}"),
        }
    }

    // Shapefile, read by pyshp: the placed extents as its last attributes, and its shapes
    // over the same ground as the GeoJSON's.
    let read = pyshp_read(
        server.dir.path(),
        &download(&server, job, "shapefile").await,
    );
    let fields = read["fields"].as_array().expect("fields");
    assert_eq!(
        fields[fields.len() - 3..],
        [json!("commanded"), json!("pl_from_m"), json!("pl_to_m")],
        "{read}"
    );
    let points: Vec<[f64; 2]> = features
        .iter()
        .flat_map(|f| {
            serde_json::from_value::<Vec<[f64; 2]>>(f["geometry"]["coordinates"][0].clone())
                .expect("a ring")
        })
        .collect();
    let fold = |i: usize, pick: fn(f64, f64) -> f64| {
        points.iter().map(|p| p[i]).reduce(pick).expect("points")
    };
    let bbox: Vec<f64> = serde_json::from_value(read["bbox"].clone()).expect("bbox");
    let expected = [
        fold(0, f64::min),
        fold(1, f64::min),
        fold(0, f64::max),
        fold(1, f64::max),
    ];
    for (got, want) in bbox.iter().zip(expected) {
        assert!(near(*got, want, 1e-9), "{bbox:?} vs {expected:?}");
    }
}
