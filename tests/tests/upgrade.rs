//! An upgrade keeps what was acked: a database written by the previous schema (its
//! migrations 0001 and 0002, with a running job, its log of JSON counts and an embedded
//! prescription) is carried over by migration 0003 on the new server's first start, and
//! the job, its record and what a reconnecting bridge is told all come out the same.

use reqwest::Method;
use serde_json::{Value, json};
use sha2::Digest;
use wheelgrid_core::simulate::Simulator;
use wheelgrid_core::wire::BridgeMessage;
use wheelgrid_tests::ws::{hear_type, hello, say};
use wheelgrid_tests::{
    Server, assert_same_stays, eventually, expected_stays, paper_implement, prescription, run,
    send, stdout, strip_drive, workspace_root,
};

/// A database with only the migrations before this schema, as the previous release left it.
async fn old_database(dir: &std::path::Path) -> sqlx::SqlitePool {
    let old = tempfile::tempdir().expect("dir");
    for name in ["0001_initial.sql", "0002_device_log_and_jobs.sql"] {
        std::fs::copy(
            workspace_root().join("migrations/sqlite").join(name),
            old.path().join(name),
        )
        .expect("copy");
    }
    let url = format!("sqlite://{}?mode=rwc", dir.join("wheelgrid.db").display());
    let pool = sqlx::SqlitePool::connect(&url).await.expect("open");
    sqlx::migrate::Migrator::new(old.path())
        .await
        .expect("migrations")
        .run(&pool)
        .await
        .expect("migrate");
    pool
}

#[tokio::test]
async fn a_database_of_the_previous_schema_is_carried_over_whole() {
    let dir = tempfile::tempdir().expect("dir");
    let pool = old_database(dir.path()).await;
    let token = "wgd_upgrade-test-device-token";
    let hash: String = sha2::Sha256::digest(token.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    sqlx::query(
        "INSERT INTO devices (id, name, token_hash, created_ms) VALUES (1, 'cab-pi', $1, 0)",
    )
    .bind(&hash)
    .execute(&pool)
    .await
    .expect("device");
    sqlx::query("INSERT INTO fields (id, name, cell_length_m, cell_width_m, lean_deg, cells_along, cells_across, \
          created_ms, updated_ms) VALUES (1, 'Strip', 40, 3.6, 0, 7, 2, 0, 0)")
    .execute(&pool)
    .await
    .expect("field");
    sqlx::query("INSERT INTO prescriptions (field_id, document, source_format, uploaded_ms) VALUES (1, $1, 'json', 0)")
        .bind(prescription().to_string())
        .execute(&pool)
        .await
        .expect("prescription");
    let spec: wheelgrid_core::odometry::ImplementSpec =
        serde_json::from_value(paper_implement()).expect("implement");
    sqlx::query("INSERT INTO implements (id, name, working_width_m, wheel_diameter_m, sensors, primary_sensor, \
          created_ms, updated_ms) VALUES (1, '2BFJ-6', 3.6, 0.62, $1, 'proximity', 0, 0)")
    .bind(serde_json::to_string(&spec.sensors).expect("json"))
    .execute(&pool)
    .await
    .expect("implement");
    let coefficient = 0.038;
    let setup = json!({"grid": {"cell_length_m": 40.0, "cell_width_m": 3.6, "lean_deg": 0.0, "cells_along": 7, "cells_across": 2},
        "origin": null, "implement": spec, "prescription": prescription(),
        "coefficients": {"encoder": coefficient, "proximity": coefficient}, "start_direction": "forward"});
    sqlx::query("INSERT INTO jobs (id, name, field_id, implement_id, device_id, coefficient, start_direction, state, setup, \
          first_log_id, created_ms) VALUES (1, 'Strip urea', 1, 1, 1, $1, 'forward', 'running', $2, 1, 0)")
    .bind(coefficient)
    .bind(setup.to_string())
    .execute(&pool)
    .await
    .expect("job");
    // The drive as the old server logged it: the boot as text, counts as JSON.
    let drive = strip_drive(11);
    let implement = wheelgrid_core::odometry::Implement::new(&spec).expect("implement");
    let mut last_seq = 0;
    for step in Simulator::new(&implement, drive.clone()) {
        let (seq, t_ms, kind, body) = match step.to_frame(&implement) {
            BridgeMessage::Sample(s) => (
                s.seq,
                s.t_ms,
                "sample",
                serde_json::to_string(&s.counts).expect("json"),
            ),
            BridgeMessage::Key(k) => (k.seq, k.t_ms, "key", k.key.as_str().to_string()),
            BridgeMessage::Hello(_) => continue,
        };
        last_seq = seq;
        sqlx::query("INSERT INTO device_log (device_id, boot, seq, t_ms, kind, body, received_ms) VALUES (1, 'old-boot', $1, $2, $3, $4, 0)")
            .bind(seq as i64)
            .bind(t_ms as i64)
            .bind(kind)
            .bind(body)
            .execute(&pool)
            .await
            .expect("log row");
    }
    pool.close().await;

    let server = Server::start_on_sqlite(dir).await;
    let (_, device) = send(server.admin(Method::GET, "/api/v1/devices/1")).await;
    assert_eq!(device["messages"].as_u64(), Some(last_seq), "{device}");
    let (_, job) = send(server.admin(Method::GET, "/api/v1/jobs/1")).await;
    assert_eq!(job["state"], "running", "{job}");
    // The bridge of the old boot is told everything it sent is stored.
    let mut ws = server.ws(Some(token)).await.expect("connect");
    say(&mut ws, hello("old-boot")).await;
    assert_eq!(
        hear_type(&mut ws, "welcome").await["last_seq"].as_u64(),
        Some(last_seq)
    );
    drop(ws);
    let (_, done) = send(server.admin(Method::POST, "/api/v1/jobs/1/finish")).await;
    assert_eq!(done["state"], "finished", "{done}");
    let (_, stays) = send(server.admin(Method::GET, "/api/v1/jobs/1/as-applied")).await;
    assert_same_stays(&stays, &expected_stays(drive, coefficient));
    // The prescription is the field's current version, unchanged.
    let (_, current) = send(server.admin(Method::GET, "/api/v1/fields/1/prescription")).await;
    assert_eq!(current, prescription_as_stored(), "{current}");
    // The old rows were stored before the chain: verify counts them apart; the job's
    // record, finished after the upgrade, is sealed and holds.
    let sealed = eventually(std::time::Duration::from_secs(30), async || {
        let (_, job) = send(server.admin(Method::GET, "/api/v1/jobs/1")).await;
        job["seal"]["current"] == true
    })
    .await;
    assert!(sealed, "the finished job is sealed");
    let out = run(
        "wheelgrid",
        &["verify", "--database-url", &server.database_url()],
    );
    assert!(out.status.success(), "{}", stdout(&out));
    assert!(
        stdout(&out).contains(&format!("({last_seq} stored before the chain began)")),
        "{}",
        stdout(&out)
    );
}

/// The canonical form of the seeded prescription, as GET answers it.
fn prescription_as_stored() -> Value {
    let mut p = prescription();
    for cell in p["cells"].as_array_mut().expect("cells") {
        cell["rate"] = json!(cell["rate"].as_f64().expect("rate"));
    }
    p["default_rate"] = json!(0.0);
    p
}
