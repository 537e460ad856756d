//! What only PostgreSQL has: its schema beside SQLite's, and several servers on one
//! database. (Everything else, the whole end-to-end suite, runs on both databases:
//! `.ci/test` runs it a second time with `WHEELGRID_TEST_POSTGRES` set.)
//!
//! These tests start a throwaway PostgreSQL of their own when `WHEELGRID_TEST_POSTGRES`
//! names none (`tests/postgres/throwaway.sh`, which needs Debian's `postgresql` package;
//! `.ci/test` installs it).

use reqwest::Method;
use sqlx::Connection as _;
use std::collections::BTreeSet;
use wheelgrid_tests::{Postgres, Server, send};

/// Every `(table, column)` of a SQLite database, but sqlx's own table.
async fn sqlite_columns(url: &str) -> BTreeSet<(String, String)> {
    let mut conn = sqlx::SqliteConnection::connect(&format!("{url}?mode=ro"))
        .await
        .expect("open SQLite");
    sqlx::query_as(
        "SELECT m.name, p.name FROM sqlite_master m, pragma_table_info(m.name) p \
         WHERE m.type = 'table' AND m.name NOT LIKE 'sqlite_%' AND m.name <> '_sqlx_migrations'",
    )
    .fetch_all(&mut conn)
    .await
    .expect("SQLite's columns")
    .into_iter()
    .collect()
}

/// Every `(table, column)` of a PostgreSQL database, but sqlx's own table and what only
/// several servers need (`fleet_`).
async fn postgres_columns(url: &str) -> BTreeSet<(String, String)> {
    let mut conn = sqlx::PgConnection::connect(url)
        .await
        .expect("open PostgreSQL");
    sqlx::query_as(
        "SELECT table_name::text, column_name::text FROM information_schema.columns \
         WHERE table_schema = 'public' AND table_name <> '_sqlx_migrations' \
         AND table_name NOT LIKE 'fleet_%'",
    )
    .fetch_all(&mut conn)
    .await
    .expect("PostgreSQL's columns")
    .into_iter()
    .collect()
}

#[tokio::test]
async fn both_databases_migrate_to_the_same_tables_and_columns() {
    let postgres = Postgres::start();
    let on_postgres = Server::start_on_database(&postgres.database().await).await;
    let on_sqlite = Server::start_sqlite().await;
    let pg = postgres_columns(&on_postgres.database_url()).await;
    let lite = sqlite_columns(&on_sqlite.database_url()).await;
    assert!(pg.len() > 100, "{} columns", pg.len());
    let only_pg: Vec<_> = pg.difference(&lite).collect();
    let only_lite: Vec<_> = lite.difference(&pg).collect();
    assert!(
        only_pg.is_empty() && only_lite.is_empty(),
        "only on PostgreSQL: {only_pg:?}; only on SQLite: {only_lite:?}"
    );
}

/// PostgreSQL's log has no foreign keys (migrations/postgres/0007): what they promised is
/// kept by refusing to delete a device or a boot at all, with or without its log.
#[tokio::test]
async fn on_postgresql_the_devices_and_boots_the_log_names_are_never_deleted() {
    use wheelgrid_tests::ws::{hear_type, hello, sample, say};
    let postgres = Postgres::start();
    let server = Server::start_on_database(&postgres.database().await).await;
    let (_, token) = server.device("cab-pi").await;
    server.device("never connected").await;
    let mut bridge = server.ws(Some(&token)).await.expect("connect");
    say(&mut bridge, hello("b1")).await;
    hear_type(&mut bridge, "welcome").await;
    say(&mut bridge, sample(1, 100, 0, 0)).await;
    hear_type(&mut bridge, "ack").await;

    let mut conn = sqlx::PgConnection::connect(&server.database_url())
        .await
        .expect("open PostgreSQL");
    for statement in [
        "DELETE FROM device_boots",
        "TRUNCATE device_boots CASCADE",
        "DELETE FROM devices WHERE name = 'never connected'",
        "DELETE FROM devices",
        "TRUNCATE devices CASCADE",
    ] {
        let refused = sqlx::query(statement)
            .execute(&mut conn)
            .await
            .expect_err(statement);
        assert!(
            refused.to_string().contains("the device log names rows of"),
            "{statement}: {refused}"
        );
    }
    let (rows, with_boot, with_device): (i64, i64, i64) = sqlx::query_as(
        "SELECT count(*), count(b.id), count(v.id) FROM device_log l \
         LEFT JOIN device_boots b ON b.id = l.boot_id LEFT JOIN devices v ON v.id = l.device_id",
    )
    .fetch_one(&mut conn)
    .await
    .expect("the log");
    assert!(rows >= 1, "the acked sample is stored");
    assert_eq!((with_boot, with_device), (rows, rows));
    let (devices,): (i64,) = sqlx::query_as("SELECT count(*) FROM devices")
        .fetch_one(&mut conn)
        .await
        .expect("the devices");
    assert_eq!(devices, 2, "both devices are still there");
}

/// Three servers started together on one database.
async fn three_servers(url: &str) -> (Server, Server, Server) {
    tokio::join!(
        Server::start_on_database(url),
        Server::start_on_database(url),
        Server::start_on_database(url)
    )
}

#[tokio::test]
async fn three_servers_start_together_migrate_once_and_each_serves_the_same_database() {
    let postgres = Postgres::start();
    let url = postgres.database().await;
    // Started together: the migrations run once, under their lock, and all three serve.
    let (a, b, c) = three_servers(&url).await;
    let mut conn = sqlx::PgConnection::connect(&url).await.expect("open");
    let applied: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM _sqlx_migrations")
        .fetch_one(&mut conn)
        .await
        .expect("migrations");
    let files = std::fs::read_dir(wheelgrid_tests::workspace_root().join("migrations/postgres"))
        .expect("migrations folder")
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "sql"))
        })
        .count();
    assert_eq!(applied, files as i64, "each migration applied once");
    let (status, _) = send(
        a.admin(Method::POST, "/api/v1/fields")
            .json(&wheelgrid_tests::north_12()),
    )
    .await;
    assert!(status.is_success());
    for server in [&b, &c] {
        let (_, fields) = send(server.admin(Method::GET, "/api/v1/fields")).await;
        assert_eq!(fields[0]["name"], "North 12", "{fields}");
    }
}

#[tokio::test]
async fn a_device_connecting_to_another_server_closes_its_first_connection_with_4000() {
    use wheelgrid_tests::ws::{closed, hear_type, hello, sample, say};
    let postgres = Postgres::start();
    let url = postgres.database().await;
    let (a, b) = tokio::join!(
        Server::start_on_database(&url),
        Server::start_on_database(&url)
    );
    let (_, token) = a.device("cab-pi").await;
    let mut old = a.ws(Some(&token)).await.expect("connect");
    say(&mut old, hello("b1")).await;
    hear_type(&mut old, "welcome").await;
    say(&mut old, sample(1, 100, 0, 0)).await;
    hear_type(&mut old, "ack").await;
    // The same device on the other server: it takes the lease, and the first server
    // closes its connection once what it acked is stored.
    let mut new = b.ws(Some(&token)).await.expect("connect");
    say(&mut new, hello("b1")).await;
    assert_eq!(hear_type(&mut new, "welcome").await["last_seq"], 1);
    assert_eq!(
        closed(&mut old).await,
        Some(4000),
        "the old connection is told it was replaced"
    );
    say(&mut new, sample(2, 200, 0, 0)).await;
    assert_eq!(hear_type(&mut new, "ack").await["seq"], 2);
    // Both servers answer the device's state: connected, on the second.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    loop {
        let (_, on_a) = send(a.admin(Method::GET, "/api/v1/devices")).await;
        if on_a[0]["bridge"]["connected"] == true {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "{on_a}");
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
}

/// Presses `marker` on a job through a server, with a press id; answers the job's view.
async fn press_marker(server: &Server, job_id: i64, id: &str) -> serde_json::Value {
    let (status, view) = send(
        server
            .admin(Method::POST, &format!("/api/v1/jobs/{job_id}/keys"))
            .json(&serde_json::json!({"key": "marker", "id": id})),
    )
    .await;
    assert!(status.is_success(), "{view}");
    view
}

#[tokio::test]
async fn three_servers_the_bridges_killed_mid_pass_and_the_record_is_a_single_servers() {
    use wheelgrid_tests::{assert_drive_recorded_with, bridge_command, bridge_finished};
    let postgres = Postgres::start();
    let url = postgres.database().await;
    let (mut a, b, c) = three_servers(&url).await;
    let seeded = a.seed_job(0.038).await;
    let job = format!("/api/v1/jobs/{}", seeded.job_id);
    // The bridge knows A, then B: it streams to A, and to B once A is gone.
    let spool = tempfile::tempdir().expect("spool");
    let seed = 23;
    let servers = format!("{},{}", a.base, b.base);
    let args = wheelgrid_tests::strip_bridge_args(&servers, spool.path(), seed, 40.0);
    let bridge = bridge_command(&seeded.device_token, &args)
        .spawn()
        .expect("the bridge starts");
    let bridge = tokio::spawn(bridge.wait_with_output());
    // The live feed through C, and the job's state through B, while A serves the bridge.
    let mut live = c
        .admin(Method::GET, &format!("{job}/live"))
        .send()
        .await
        .expect("the live feed answers");
    assert!(live.status().is_success());
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    loop {
        let (_, view) = send(b.admin(Method::GET, &job)).await;
        if view["raw_distance_m"].as_f64().unwrap_or(0.0) > 60.0 {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the job moves: {view}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    // Office keys through B and C reach the job on A: each press once, a retried one
    // (the same id through another server) not again.
    press_marker(&b, seeded.job_id, "office-b").await;
    press_marker(&c, seeded.job_id, "office-c").await;
    press_marker(&c, seeded.job_id, "office-b").await;
    let mut events = 0;
    let mut text = String::new();
    while events < 3 {
        let chunk = tokio::time::timeout(std::time::Duration::from_secs(20), live.chunk())
            .await
            .expect("an event within 20 s")
            .expect("reads")
            .expect("a chunk");
        text = String::from_utf8_lossy(&chunk).into_owned();
        events += text.matches("event: state").count();
    }
    assert!(text.contains("\"raw_distance_m\""), "{text}");
    // Mid-pass, A dies.
    let device = format!("/api/v1/devices/{}", seeded.device_id);
    let messages = |server: &Server| {
        let request = server.admin(Method::GET, &device);
        async move { send(request).await.1["messages"].as_u64().unwrap_or(0) }
    };
    let killed_at = std::time::Instant::now();
    a.kill().await;
    // The bridge streams to B once the log grows again (A stores nothing any more) and B
    // says the bridge is its own.
    let stored_by_a = messages(&b).await;
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let moved_on = loop {
        let (_, on_b) = send(b.admin(Method::GET, &device)).await;
        if messages(&c).await > stored_by_a && on_b["bridge"]["connected"] == true {
            break killed_at.elapsed();
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the bridge moves to B: {on_b}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    };
    println!(
        "the bridge streamed to B {:.2} s after A was killed",
        moved_on.as_secs_f64()
    );
    // Office keys now reach the job on B.
    press_marker(&c, seeded.job_id, "office-c2").await;
    bridge_finished(bridge).await;
    // Every server answers the same state: B its own, C replayed from the log.
    let (_, on_b) = send(b.admin(Method::GET, &job)).await;
    let (_, on_c) = send(c.admin(Method::GET, &job)).await;
    let applied = format!("{job}/as-applied");
    let (_, stays_b) = send(b.admin(Method::GET, &applied)).await;
    let (_, stays_c) = send(c.admin(Method::GET, &applied)).await;
    // Nothing acknowledged lost, nothing counted twice (the drive and three presses),
    // and the record is the one a single server makes of the drive.
    assert_drive_recorded_with(&c, &seeded, seed, 0.038, 3).await;
    for key in ["raw_distance_m", "distance_m", "seq", "stays", "amount_kg"] {
        assert_eq!(
            on_b[key], on_c[key],
            "{key}: {on_b} / {on_c}; as-applied on B {stays_b}; on C {stays_c}"
        );
    }
}

#[tokio::test]
async fn a_server_that_loses_its_claim_on_the_database_stops_at_once() {
    let postgres = Postgres::start();
    let url = postgres.database().await;
    let mut server = Server::start_on_database(&url).await;
    // PostgreSQL ends the session holding the server's leases (a network cut, an
    // administrator): another server may now serve its devices, so this one must not
    // go on.
    let mut conn = sqlx::PgConnection::connect(&url).await.expect("open");
    let ended: Vec<bool> = sqlx::query_scalar(
        "SELECT pg_terminate_backend(pid) FROM pg_stat_activity \
         WHERE application_name = 'wheelgrid-log' AND datname = current_database()",
    )
    .fetch_all(&mut conn)
    .await
    .expect("terminates");
    assert_eq!(ended, [true], "one session holds the server's leases");
    let status = server
        .exited(std::time::Duration::from_secs(10))
        .await
        .expect("the server stops within seconds");
    assert_eq!(status.code(), Some(3), "{status:?}");
}

#[tokio::test]
async fn a_calibration_run_recorded_on_one_server_is_attached_seen_and_detached_through_others() {
    use serde_json::{Value, json};
    let postgres = Postgres::start();
    let url = postgres.database().await;
    let (a, b, c) = three_servers(&url).await;
    let post = |server: &Server, path: &str, body: Value| {
        send(server.admin(Method::POST, path).json(&body))
    };
    let (_, implement) = post(&a, "/api/v1/implements", wheelgrid_tests::paper_implement()).await;
    let (device, token) = a.device("cab-pi").await;
    let (_, setup) = post(&a, "/api/v1/calibrations", json!({"name": "live", "implement_id": implement["id"], "pole_spacing_m": 25, "kind": "calibration"})).await;
    let id = setup["id"].as_i64().expect("id");
    let calibration = format!("/api/v1/calibrations/{id}");
    // Attached through B (which takes the idle device), recorded by A (where the bridge
    // connects, taking the device and its live run over), seen and detached through C.
    let (status, live) = post(
        &b,
        &format!("{calibration}/attach"),
        json!({"device_id": device}),
    )
    .await;
    assert!(status.is_success(), "{live}");
    assert_eq!(live["live"]["device_id"], device);
    let args = wheelgrid_tests::six_poles_args(&a.base);
    wheelgrid_tests::bridge_ran(&token, &args).await;
    for server in [&a, &c] {
        let (_, during) = send(server.admin(Method::GET, &calibration)).await;
        assert_eq!(
            during["live"]["readings"].as_array().map(Vec::len),
            Some(6),
            "each pole shows on every server: {during}"
        );
    }
    let (status, done) = post(&c, &format!("{calibration}/detach"), json!({})).await;
    assert!(status.is_success(), "{done}");
    assert_eq!(done["live"], Value::Null);
    assert_eq!(done["runs"], 1);
    for sensor in ["encoder", "proximity"] {
        let u = done["sensors"][sensor]["coefficient"].as_f64().expect("u");
        assert!((u - 0.04).abs() < 0.002, "{sensor}: {u}");
    }
}
