//! The chain (docs/method.md, "The chain"): every log row and every sealed entry of a
//! finished job hashed with the one before it. `wheelgrid verify` passes on the
//! database a real server and bridge made, and names each change made directly in the
//! database: a count, a key, a time, a rate (the prescription's and a sealed stay's) and
//! a stay's amount. On SQLite in the suite's first run, on PostgreSQL in its second.

use reqwest::Method;
use serde_json::Value;
use wheelgrid_tests::{Server, run, sealed, send, simulate_passes, stderr, stdout};

/// `wheelgrid verify` on `server`'s database: whether it passed, and what it printed.
fn verify(server: &Server) -> (bool, String) {
    let out = run(
        "wheelgrid",
        &["verify", "--database-url", &server.database_url()],
    );
    let printed = format!("{}{}", stdout(&out), stderr(&out));
    let passed = out.status.success();
    // Exit 1 for breaks, never another failure.
    assert!(
        passed || out.status.code() == Some(1),
        "verify failed: {printed}"
    );
    (passed, printed)
}

/// The break lines `verify` printed.
fn breaks(printed: &str) -> Vec<&str> {
    printed
        .lines()
        .filter(|l| l.starts_with("break: "))
        .collect()
}

/// Runs `sql` on `server`'s database, as someone with the file (or the password) could.
async fn tamper(server: &Server, sql: &str) {
    sqlx::any::install_default_drivers();
    let db = sqlx::AnyPool::connect(&server.database_url())
        .await
        .expect("open");
    let changed = sqlx::query(sql).execute(&db).await.expect(sql);
    assert_eq!(changed.rows_affected(), 1, "{sql}");
    db.close().await;
}

/// One integer a query answers.
async fn scalar(server: &Server, sql: &str) -> i64 {
    sqlx::any::install_default_drivers();
    let db = sqlx::AnyPool::connect(&server.database_url())
        .await
        .expect("open");
    let v: i64 = sqlx::query_scalar(sql).fetch_one(&db).await.expect(sql);
    db.close().await;
    v
}

#[tokio::test]
async fn verify_passes_on_what_the_server_stored_and_names_each_change_made_in_the_database() {
    let server = Server::start().await;
    assert_eq!(
        server.database_url().starts_with("postgres"),
        wheelgrid_tests::on_postgres()
    );
    let seeded = server.seed_job(0.0339).await;
    // One pass, a restart (the writer reads each device's chain head again), another.
    simulate_passes(&server, &seeded, 1, 270.0, None).await;
    let server = server.restart().await;
    simulate_passes(&server, &seeded, 1, 270.0, None).await;
    let job = seeded.job_id;
    let (status, body) =
        send(server.admin(Method::POST, &format!("/api/v1/jobs/{job}/finish"))).await;
    assert!(status.is_success(), "{body}");
    let seal = sealed(&server, job, 1).await;
    let head = seal["head"].as_str().expect("a head").to_string();
    assert_eq!(head.len(), 64, "{seal}");

    let (passed, printed) = verify(&server);
    assert!(passed, "{printed}");
    let rows = scalar(
        &server,
        &format!(
            "SELECT COUNT(*) FROM device_log WHERE device_id = {}",
            seeded.device_id
        ),
    )
    .await;
    let sealed_entries = scalar(
        &server,
        &format!("SELECT COUNT(*) FROM job_seals WHERE job_id = {job}"),
    )
    .await;
    let stays = body["stays"].as_i64().expect("stays");
    assert!(rows > 50 && stays > 5, "{rows} rows, {stays} stays");
    assert_eq!(sealed_entries, stays + 1, "every stay and the close");
    assert!(
        printed.contains(&format!(
            "{} entries checked: {rows} of the log of 1 devices",
            rows + sealed_entries
        )) && printed.contains("every chain holds"),
        "{printed}"
    );

    // Each change, made and then undone: verify names it, and passes again after.
    let device = seeded.device_id;
    let sample = scalar(
        &server,
        &format!(
            "SELECT MAX(id) FROM device_log WHERE device_id = {device} AND kind = 1 AND c0 > 100"
        ),
    )
    .await;
    let key = scalar(&server, &format!("SELECT MIN(id) FROM device_log WHERE device_id = {device} AND kind = 2 AND key = 'pass_end'")).await;
    let seq = scalar(
        &server,
        &format!("SELECT seq FROM device_log WHERE id = {sample}"),
    )
    .await;
    let version = scalar(
        &server,
        &format!("SELECT prescription_version_id FROM jobs WHERE id = {job}"),
    )
    .await;
    let cases: [(&str, String, String, Vec<String>); 6] = [
        (
            "a count",
            format!("UPDATE device_log SET c0 = c0 + 1 WHERE id = {sample}"),
            format!("UPDATE device_log SET c0 = c0 - 1 WHERE id = {sample}"),
            vec![format!(
                "device {device}, log entry {sample} (a sample, seq {seq}): its hash does not match"
            )],
        ),
        (
            "a key",
            format!("UPDATE device_log SET key = 'pause' WHERE id = {key}"),
            format!("UPDATE device_log SET key = 'pass_end' WHERE id = {key}"),
            vec![format!("device {device}, log entry {key} (key pause")],
        ),
        (
            "a time",
            format!("UPDATE device_log SET t_ms = t_ms + 1000 WHERE id = {sample}"),
            format!("UPDATE device_log SET t_ms = t_ms - 1000 WHERE id = {sample}"),
            vec![format!(
                "device {device}, log entry {sample} (a sample, seq {seq})"
            )],
        ),
        (
            "a prescribed rate",
            format!(
                "UPDATE prescription_versions SET document = REPLACE(document, ',302.0]', ',330.0]') WHERE id = {version}"
            ),
            format!(
                "UPDATE prescription_versions SET document = REPLACE(document, ',330.0]', ',302.0]') WHERE id = {version}"
            ),
            vec![format!(
                "job {job}, sealed record version 1, entry {}: prescription version {version} is not the document",
                stays + 1
            )],
        ),
        (
            "a sealed stay's rate",
            format!("UPDATE job_seals SET rate = rate + 5 WHERE job_id = {job} AND entry = 3"),
            format!("UPDATE job_seals SET rate = rate - 5 WHERE job_id = {job} AND entry = 3"),
            vec![format!(
                "job {job}, sealed record version 1, entry 3 (stay 3: pass "
            )],
        ),
        (
            "a stay's amount",
            format!(
                "UPDATE job_seals SET amount_kg = amount_kg + 0.001 WHERE job_id = {job} AND entry = 2"
            ),
            format!(
                "UPDATE job_seals SET amount_kg = amount_kg - 0.001 WHERE job_id = {job} AND entry = 2"
            ),
            vec![format!(
                "job {job}, sealed record version 1, entry 2 (stay 2: pass "
            )],
        ),
    ];
    for (what, change, undo, expected) in cases {
        tamper(&server, &change).await;
        let (passed, printed) = verify(&server);
        assert!(!passed, "{what}: found\n{printed}");
        let found = breaks(&printed);
        assert_eq!(found.len(), expected.len(), "{what}: one break\n{printed}");
        for (line, named) in found.iter().zip(&expected) {
            assert!(
                line.contains(named.as_str()),
                "{what}: {line} names {named}"
            );
        }
        assert!(printed.contains("1 break"), "{printed}");
        tamper(&server, &undo).await;
        let (passed, printed) = verify(&server);
        assert!(passed, "{what} undone: {printed}");
    }

    // A row taken out of the log: the row after it no longer follows.
    let early = scalar(&server, &format!("SELECT id FROM device_log WHERE device_id = {device} AND kind = 1 ORDER BY id LIMIT 1 OFFSET 100")).await;
    let next = scalar(
        &server,
        &format!("SELECT MIN(id) FROM device_log WHERE device_id = {device} AND id > {early}"),
    )
    .await;
    tamper(
        &server,
        &format!("DELETE FROM device_log WHERE id = {early}"),
    )
    .await;
    let (passed, printed) = verify(&server);
    assert!(!passed);
    let found = breaks(&printed);
    assert!(
        found.len() == 1 && found[0].contains(&format!("device {device}, log entry {next} ")),
        "{printed}"
    );
}

#[tokio::test]
async fn a_recompute_seals_the_next_version_after_the_first_and_the_report_and_exports_carry_its_head()
 {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0339).await;
    simulate_passes(&server, &seeded, 2, 270.0, None).await;
    let job = seeded.job_id;
    let (status, body) =
        send(server.admin(Method::POST, &format!("/api/v1/jobs/{job}/finish"))).await;
    assert!(status.is_success(), "{body}");
    let first = sealed(&server, job, 1).await;
    let first_stays_at_finish = body["stays"].as_i64().expect("stays");
    let (status, body) = send(
        server
            .admin(Method::POST, &format!("/api/v1/jobs/{job}/recompute"))
            .json(&serde_json::json!({"coefficient": 0.0})),
    )
    .await;
    assert!(status.is_success(), "{body}");
    let second = sealed(&server, job, 2).await;
    assert_ne!(first["head"], second["head"]);
    let head = second["head"].as_str().expect("head");
    // Both versions are kept, one after the other, and the chain holds over both.
    let stays = body["stays"].as_i64().expect("stays");
    let entries = scalar(
        &server,
        &format!("SELECT COUNT(*) FROM job_seals WHERE job_id = {job}"),
    )
    .await;
    let first_stays = scalar(
        &server,
        &format!(
            "SELECT COUNT(*) FROM job_seals WHERE job_id = {job} AND version = 1 AND kind = 'stay'"
        ),
    )
    .await;
    let finished = first_stays_at_finish;
    assert_eq!(first_stays, finished, "version 1 is the record as finished");
    assert_eq!(
        entries,
        first_stays + stays + 2,
        "version 1, then version 2: {stays} stays"
    );
    let (passed, printed) = verify(&server);
    assert!(passed, "{printed}");

    // The report shows the head; every export carries it.
    let (client, _) = server.signed_in("vera", "viewer").await;
    let report = client
        .get(format!("{}/jobs/{job}/report", server.base))
        .send()
        .await
        .expect("report");
    let text = report.text().await.expect("text");
    assert!(text.contains(head), "the report shows the chain head");
    for format in ["json", "csv", "geojson", "shapefile", "isoxml"] {
        let response = server
            .admin(
                Method::GET,
                &format!("/api/v1/jobs/{job}/as-applied?format={format}"),
            )
            .send()
            .await
            .expect("export");
        assert!(response.status().is_success(), "{format}");
        let header = response
            .headers()
            .get("x-wheelgrid-chain-head")
            .map(|v| v.to_str().expect("ascii").to_string());
        assert_eq!(header.as_deref(), Some(head), "{format}: the header");
        let bytes = response.bytes().await.expect("body");
        // The formats with room for it carry it in the file too.
        let inside = match format {
            "geojson" => {
                let collection: Value = serde_json::from_slice(&bytes).expect("GeoJSON");
                collection["chain_head"] == head && collection["record_version"] == 2
            }
            "shapefile" | "isoxml" => wheelgrid_core::archive::unzip(&bytes)
                .expect("a zip")
                .iter()
                .any(|e| {
                    String::from_utf8_lossy(&e.bytes)
                        .contains(&format!("job {job}, version 2, chain head {head}"))
                }),
            _ => true,
        };
        assert!(inside, "{format}: the file carries the chain head");
    }
}

#[tokio::test]
async fn a_sealed_record_names_its_products_contents_and_verify_finds_them_changed() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.0339).await;
    // The seeded job ends unworked; the next on the same device spreads CAN 27.
    let (status, body) = send(server.admin(
        Method::POST,
        &format!("/api/v1/jobs/{}/finish", seeded.job_id),
    ))
    .await;
    assert!(status.is_success(), "{body}");
    let (status, product) = send(server.admin(Method::POST, "/api/v1/products").json(
        &serde_json::json!({"name": "CAN 27", "n_percent": 27, "p2o5_percent": 0,
                "k2o_percent": 0, "s_percent": 4}),
    ))
    .await;
    assert!(status.is_success(), "{product}");
    let product = product["id"].as_i64().expect("product id");
    let (status, job) = send(
        server
            .admin(Method::POST, "/api/v1/jobs")
            .json(&serde_json::json!({
        "name": "Strip CAN", "field_id": seeded.field_id, "implement_id": seeded.implement_id,
        "device_id": seeded.device_id, "coefficient": 0.0339, "product_id": product})),
    )
    .await;
    assert!(status.is_success(), "{job}");
    let job = job["id"].as_i64().expect("job id");
    let seeded = wheelgrid_tests::Seeded {
        job_id: job,
        ..seeded
    };
    simulate_passes(&server, &seeded, 1, 270.0, None).await;
    let (status, body) =
        send(server.admin(Method::POST, &format!("/api/v1/jobs/{job}/finish"))).await;
    assert!(status.is_success(), "{body}");
    assert_eq!(body["product_id"], product, "{body}");
    sealed(&server, job, 1).await;
    let (passed, printed) = verify(&server);
    assert!(passed, "{printed}");

    tamper(
        &server,
        &format!("UPDATE products SET n_percent = 28 WHERE id = {product}"),
    )
    .await;
    let (passed, printed) = verify(&server);
    assert!(!passed, "{printed}");
    let found = breaks(&printed);
    assert!(
        found.len() == 1
            && found[0].contains(&format!("job {job}, sealed record version 1"))
            && found[0].contains(&format!("product {product}'s contents")),
        "{printed}"
    );
    tamper(
        &server,
        &format!("UPDATE products SET n_percent = 27 WHERE id = {product}"),
    )
    .await;
    let (passed, printed) = verify(&server);
    assert!(passed, "{printed}");
}
