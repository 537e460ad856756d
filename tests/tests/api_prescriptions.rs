//! Prescription uploads: CSV, JSON and GeoJSON; bad uploads list their lines and store
//! nothing.

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use wheelgrid_core::grid::{LocalPoint, Origin};
use wheelgrid_tests::{Server, north_12, send};

async fn field(server: &Server, body: &Value) -> i64 {
    let (status, field) = send(server.admin(Method::POST, "/api/v1/fields").json(body)).await;
    assert_eq!(status, StatusCode::CREATED, "{field}");
    field["id"].as_i64().expect("id")
}

async fn upload(
    server: &Server,
    id: i64,
    content_type: &str,
    query: &str,
    body: &str,
) -> (StatusCode, Value) {
    send(
        server
            .admin(
                Method::PUT,
                &format!("/api/v1/fields/{id}/prescription{query}"),
            )
            .header("content-type", content_type)
            .body(body.to_string()),
    )
    .await
}

#[tokio::test]
async fn a_bad_upload_lists_its_bad_lines_and_leaves_the_stored_one_unchanged() {
    let server = Server::start().await;
    let id = field(&server, &north_12()).await;
    let (status, answer) = upload(
        &server,
        id,
        "text/csv",
        "?default_rate=150",
        "m,n,rate\n1,1,180\n2,1,175\n",
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{answer}");
    assert_eq!(answer["summary"]["explicit_cells"], 2);
    let (_, before) =
        send(server.admin(Method::GET, &format!("/api/v1/fields/{id}/prescription"))).await;

    let bad = "m,n,rate\n1,1,180\n8,1,100\n1,1,120\n2,2,-5\n3,x,100\n4,4,NaN\n";
    let (status, answer) = upload(&server, id, "text/csv", "", bad).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
    let lines: Vec<i64> = answer["error"]["details"]
        .as_array()
        .expect("details")
        .iter()
        .map(|d| d["line"].as_i64().unwrap_or(0))
        .collect();
    assert_eq!(lines, [3, 4, 5, 6, 7], "{answer}");
    let messages = answer["error"]["details"].to_string();
    assert!(
        messages.contains("outside") && messages.contains("line 2"),
        "{messages}"
    );
    let (_, after) =
        send(server.admin(Method::GET, &format!("/api/v1/fields/{id}/prescription"))).await;
    assert_eq!(before, after, "the stored prescription is unchanged");
    assert_eq!(after["default_rate"], 150.0);
}

#[tokio::test]
async fn a_dry_run_answers_the_preview_and_stores_nothing() {
    let server = Server::start().await;
    let id = field(&server, &north_12()).await;
    let (status, first) = upload(&server, id, "text/csv", "", "m,n,rate\n1,1,180\n").await;
    assert_eq!(status, StatusCode::OK, "{first}");
    assert_eq!(first["stored"], true);
    assert!(first.get("rate_runs").is_none(), "{first}");
    let current = format!("/api/v1/fields/{id}/prescription");
    let (_, before) = send(server.admin(Method::GET, &current)).await;

    let (status, preview) = upload(
        &server,
        id,
        "text/csv",
        "?default_rate=150&dry_run=true",
        "m,n,rate\n1,1,180\n1,2,200\n",
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{preview}");
    assert_eq!(preview["stored"], false);
    assert_eq!(preview["summary"]["explicit_cells"], 2);
    assert_eq!(preview["summary"]["default_rate"], 150.0);
    // Every cell's rate, row-major: (1,1) 180, (1,2) 200, then the default for the rest.
    let runs = preview["rate_runs"].as_array().expect("rate_runs");
    assert_eq!(runs[0], json!([1, 180.0]));
    assert_eq!(runs[1], json!([1, 200.0]));
    let cells: u64 = runs.iter().map(|r| r[0].as_u64().expect("count")).sum();
    assert_eq!(json!(cells), preview["summary"]["cells"]);
    let (_, after) = send(server.admin(Method::GET, &current)).await;
    assert_eq!(
        after, before,
        "a dry run leaves the stored prescription as it was"
    );

    // A bad file is refused as without the dry run, line by line.
    let (status, bad) = upload(
        &server,
        id,
        "text/csv",
        "?dry_run=true",
        "m,n,rate\n1,1,-3\n",
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{bad}");
    assert_eq!(bad["error"]["details"][0]["line"], 2);
}

#[tokio::test]
async fn csv_and_json_give_the_same_prescription_and_a_summary() {
    let server = Server::start().await;
    let small = json!({"name":"Small","cell_length_m":40,"cell_width_m":20,"cells_along":2,"cells_across":3});
    let a = field(&server, &small).await;
    let mut twin = small.clone();
    twin["name"] = json!("Small, too");
    let b = field(&server, &twin).await;
    let (status, csv) = upload(
        &server,
        a,
        "text/csv",
        "?unit=kg/ha&default_rate=100",
        "m,n,rate\n1,1,180\n2,3,60\n",
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{csv}");
    let json_body = json!({"unit":"kg/ha","default_rate":100,"cells":[{"m":1,"n":1,"rate":180},{"m":2,"n":3,"rate":60}]});
    let (status, js) = upload(&server, b, "application/json", "", &json_body.to_string()).await;
    assert_eq!(status, StatusCode::OK, "{js}");
    assert_eq!(csv["summary"], js["summary"]);
    // The same cells as a European spreadsheet saves them.
    let (status, european) = upload(
        &server,
        a,
        "text/csv",
        "?unit=kg/ha&default_rate=100",
        "m;n;rate\r\n1;1;180,0\r\n2;3;60\r\n",
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{european}");
    assert_eq!(european["summary"], js["summary"]);
    let s = &js["summary"];
    // Six cells of 0.08 ha: 180 + 60 + 4 x 100 = 640 kg/ha of cells, 51.2 kg in all.
    assert_eq!(
        (
            s["cells"].as_i64(),
            s["min_rate"].as_f64(),
            s["max_rate"].as_f64()
        ),
        (Some(6), Some(60.0), Some(180.0))
    );
    assert!((s["mean_rate"].as_f64().expect("mean") - 640.0 / 6.0).abs() < 1e-9);
    assert!((s["total_product"].as_f64().expect("total") - 51.2).abs() < 1e-9);
    let (_, got_a) =
        send(server.admin(Method::GET, &format!("/api/v1/fields/{a}/prescription"))).await;
    let (_, got_b) =
        send(server.admin(Method::GET, &format!("/api/v1/fields/{b}/prescription"))).await;
    assert_eq!(got_a, got_b);
    // What GET answers, PUT takes back unchanged.
    let (status, _) = upload(&server, a, "application/json", "", &got_a.to_string()).await;
    assert_eq!(status, StatusCode::OK);
    let response = server
        .admin(
            Method::GET,
            &format!("/api/v1/fields/{a}/prescription?format=csv"),
        )
        .send()
        .await
        .expect("csv");
    assert_eq!(
        response.headers()["content-type"],
        "text/csv; charset=utf-8"
    );
    assert_eq!(
        response.text().await.expect("text"),
        "m,n,rate\n1,1,180\n2,3,60\n"
    );
    let (status, summary) = send(server.admin(
        Method::GET,
        &format!("/api/v1/fields/{a}/prescription/summary"),
    ))
    .await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(summary, csv["summary"]);
}

#[tokio::test]
async fn the_rates_for_drawing_are_every_cells_rate_in_few_bytes() {
    use base64::Engine as _;
    let server = Server::start().await;
    let small = json!({"name":"Small","cell_length_m":40,"cell_width_m":20,"cells_along":2,"cells_across":3});
    let a = field(&server, &small).await;
    let path = format!("/api/v1/fields/{a}/prescription/rates");
    let (status, none) = send(server.admin(Method::GET, &path)).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{none}");
    let (status, _) = upload(
        &server,
        a,
        "text/csv",
        "?default_rate=100",
        "m,n,rate\n1,1,180\n2,3,60\n",
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, r) = send(server.admin(Method::GET, &path)).await;
    assert_eq!(status, StatusCode::OK, "{r}");
    assert_eq!(r["values"], json!([60.0, 100.0, 180.0]));
    assert_eq!(
        (
            r["cells_along"].as_u64(),
            r["cells_across"].as_u64(),
            r["bytes"].as_u64()
        ),
        (Some(2), Some(3), Some(1))
    );
    let packed = base64::engine::general_purpose::STANDARD
        .decode(r["index"].as_str().expect("index"))
        .expect("base64");
    // Row-major by m, then n: (1,1) 180, four at the default, (2,3) 60.
    assert_eq!(packed, [2, 1, 1, 1, 1, 0]);

    // A field of a million cells with one zone: a few runs, not megabytes.
    let big = json!({"name":"Big","cell_length_m":2,"cell_width_m":2,"cells_along":1000,"cells_across":1000});
    let b = field(&server, &big).await;
    let mut csv = String::from("m,n,rate\n");
    for n in 1..=1000 {
        csv.push_str(&format!("1,{n},150\n"));
    }
    let (status, _) = upload(&server, b, "text/csv", "?default_rate=90", &csv).await;
    assert_eq!(status, StatusCode::OK);
    let response = server
        .admin(
            Method::GET,
            &format!("/api/v1/fields/{b}/prescription/rates"),
        )
        .send()
        .await
        .expect("rates");
    assert_eq!(response.headers()["content-type"], "application/json");
    let text = response.text().await.expect("text");
    assert!(text.len() < 200, "{} bytes: {text}", text.len());
    let r: Value = serde_json::from_str(&text).expect("json");
    assert_eq!(r["values"], json!([90.0, 150.0]));
    assert_eq!(r["runs"], json!([[1000, 1], [999_000, 0]]));
}

#[tokio::test]
async fn files_that_are_not_what_they_claim_are_rejected() {
    let server = Server::start().await;
    let id = field(&server, &north_12()).await;
    let cases = [
        ("text/csv", r#"{"cells":[]}"#, "looks like JSON"),
        ("application/json", "m,n,rate\n1,1,100\n", "looks like CSV"),
        (
            "application/geo+json",
            "m,n,rate\n1,1,100\n",
            "looks like CSV",
        ),
        (
            "application/json",
            r#"{"cells":[{"m":1,"n":1,"rate":1}],"defualt_rate":5}"#,
            "defualt_rate",
        ),
    ];
    for (content_type, body, fragment) in cases {
        let (status, answer) = upload(&server, id, content_type, "", body).await;
        assert_eq!(
            status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{content_type} {body}: {answer}"
        );
        assert!(
            answer["error"]["details"].to_string().contains(fragment),
            "{content_type} {body}: {answer}"
        );
    }
    // XML is TaskData: other XML is named as not being it.
    let (status, answer) = upload(&server, id, "application/xml", "", "<cells/>").await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        answer
            .to_string()
            .contains("the root element is cells, not ISO11783_TaskData"),
        "{answer}"
    );
    let (status, _) = upload(&server, id, "application/pdf", "", "%PDF-1.7").await;
    assert_eq!(status, StatusCode::UNSUPPORTED_MEDIA_TYPE);
    let (status, _) =
        send(server.admin(Method::GET, &format!("/api/v1/fields/{id}/prescription"))).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "nothing was stored");
    // Uploads of a few MiB are taken; beyond the limit, 413.
    let big = format!("m,n,rate\n{}", "1,1,100\n".repeat(1_200_000));
    let (status, _) = upload(&server, id, "text/csv", "", &big).await;
    assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE);
}

#[tokio::test]
async fn geojson_polygons_give_each_cell_the_rate_holding_its_centre() {
    let server = Server::start().await;
    let id = field(&server, &north_12()).await;
    let origin = Origin {
        lat: 43.83,
        lon: 125.35,
        bearing_deg: 12.5,
    };
    // One polygon over the first two columns' first three cells (x 0..40, y 0..120).
    let ring: Vec<Value> = [
        (0.0, 0.0),
        (40.0, 0.0),
        (40.0, 120.0),
        (0.0, 120.0),
        (0.0, 0.0),
    ]
    .iter()
    .map(|&(x, y)| {
        let p = origin.to_lat_lon(LocalPoint { x, y });
        json!([p.lon, p.lat])
    })
    .collect();
    let doc = json!({"type":"FeatureCollection","features":[
        {"type":"Feature","properties":{"rate":200},"geometry":{"type":"Polygon","coordinates":[ring]}}]});
    let (status, answer) = upload(
        &server,
        id,
        "application/geo+json",
        "?default_rate=140",
        &doc.to_string(),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{answer}");
    assert_eq!(answer["source_format"], "geojson");
    assert_eq!(answer["summary"]["explicit_cells"], 6);
    assert_eq!(answer["summary"]["max_rate"], 200.0);
    // A field without an origin cannot take GeoJSON.
    let mut plain = north_12();
    plain.as_object_mut().expect("object").remove("origin");
    plain["name"] = json!("North 12, unplaced");
    let other = field(&server, &plain).await;
    let (status, answer) =
        upload(&server, other, "application/geo+json", "", &doc.to_string()).await;
    assert_eq!(status, StatusCode::CONFLICT, "{answer}");
}
