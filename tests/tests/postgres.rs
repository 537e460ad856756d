//! What only PostgreSQL has: its schema beside SQLite's, and one server at a time on a
//! database. (Everything else, the whole end-to-end suite, runs on both databases:
//! `.ci/test` runs it a second time with `WHEELGRID_TEST_POSTGRES` set.)
//!
//! These tests start a throwaway PostgreSQL of their own when `WHEELGRID_TEST_POSTGRES`
//! names none (`tests/postgres/throwaway.sh`, which needs Debian's `postgresql` package;
//! `.ci/test` installs it).

use reqwest::Method;
use sqlx::Connection as _;
use std::collections::BTreeSet;
use wheelgrid_tests::{BOOTSTRAP, Postgres, Server, binary, send};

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

/// Every `(table, column)` of a PostgreSQL database, but sqlx's own table.
async fn postgres_columns(url: &str) -> BTreeSet<(String, String)> {
    let mut conn = sqlx::PgConnection::connect(url)
        .await
        .expect("open PostgreSQL");
    sqlx::query_as(
        "SELECT table_name::text, column_name::text FROM information_schema.columns \
         WHERE table_schema = 'public' AND table_name <> '_sqlx_migrations'",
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

#[tokio::test]
async fn a_second_server_on_one_postgresql_database_stops_with_a_clear_error_until_the_first_dies()
{
    let postgres = Postgres::start();
    let url = postgres.database().await;
    // Three servers started together: the migrations run once, under their lock, and
    // exactly one server serves.
    let start = || {
        std::process::Command::new(binary("wheelgrid"))
            .args(["serve", "--listen", "127.0.0.1:0"])
            .env("WHEELGRID_DATABASE_URL", &url)
            .env("WHEELGRID_BOOTSTRAP_TOKEN", BOOTSTRAP)
            .env("WHEELGRID_LOG", "warn")
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("wheelgrid starts")
    };
    let mut children: Vec<_> = (0..3).map(|_| start()).collect();
    // The two that lose wait a few seconds for the lock, then exit.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    let mut refused = Vec::new();
    while refused.len() < 2 && std::time::Instant::now() < deadline {
        let mut i = 0;
        while i < children.len() {
            if children[i].try_wait().expect("waits").is_some() {
                refused.push(children.remove(i).wait_with_output().expect("output"));
            } else {
                i += 1;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    assert_eq!(refused.len(), 2, "two servers refused");
    assert_eq!(children.len(), 1, "one serves");
    for out in &refused {
        assert!(!out.status.success());
        let said = String::from_utf8_lossy(&out.stderr);
        assert!(
            said.contains("another wheelgrid server is serving the database"),
            "{said}"
        );
        assert!(!said.contains("migrat"), "no migration failed: {said}");
    }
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
    // Killed, the one serving frees the database at once: the next server starts on it
    // and finds what the first stored.
    let mut first = children.pop().expect("the serving one");
    let stdout = first.stdout.take().expect("piped");
    let base = std::io::BufRead::lines(std::io::BufReader::new(stdout))
        .map_while(Result::ok)
        .find_map(|line| {
            line.strip_prefix("wheelgrid listening on ")
                .map(str::to_string)
        })
        .expect("the serving one says where");
    let (status, _) = send(
        reqwest::Client::new()
            .post(format!("{base}/api/v1/fields"))
            .bearer_auth(BOOTSTRAP)
            .json(&wheelgrid_tests::north_12()),
    )
    .await;
    assert!(status.is_success());
    first.kill().expect("kill -9");
    first.wait().expect("exits");
    let next = Server::start_on_database(&url).await;
    let (_, fields) = send(next.admin(Method::GET, "/api/v1/fields")).await;
    assert_eq!(fields[0]["name"], "North 12", "{fields}");
}

#[tokio::test]
async fn a_standby_takes_over_a_server_killed_mid_pass_and_the_record_is_a_single_servers() {
    use wheelgrid_tests::{assert_drive_recorded, bridge_command, bridge_finished};
    let postgres = Postgres::start();
    let url = postgres.database().await;
    let mut first = Server::start_on_database(&url).await;
    let seeded = first.seed_job(0.038).await;
    // The standby waits for the database on the first one's address, as a supervisor
    // would start it on the same host (or behind the same address).
    let listen = first.base.trim_start_matches("http://").to_string();
    let standby = tokio::spawn({
        let (url, listen) = (url.clone(), listen.clone());
        async move { Server::start_standby(&url, &listen).await }
    });
    let spool = tempfile::tempdir().expect("spool");
    let seed = 23;
    let args = wheelgrid_tests::strip_bridge_args(&first.base, spool.path(), seed, 40.0);
    let bridge = bridge_command(&seeded.device_token, &args)
        .spawn()
        .expect("the bridge starts");
    let bridge = tokio::spawn(bridge.wait_with_output());
    // Mid-pass: some of the drive acknowledged, most of it still to come.
    let job = format!("/api/v1/jobs/{}", seeded.job_id);
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    loop {
        let (_, view) = send(first.admin(Method::GET, &job)).await;
        if view["raw_distance_m"].as_f64().unwrap_or(0.0) > 60.0 {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the job moves: {view}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    let killed_at = std::time::Instant::now();
    first.kill().await;
    let second = tokio::time::timeout(std::time::Duration::from_secs(60), standby)
        .await
        .expect("the standby takes over within a minute")
        .expect("joined");
    let took_over = killed_at.elapsed();
    println!("the standby served after {:.2} s", took_over.as_secs_f64());
    // The office and the live feed work on the new server while the bridge carries on.
    let mut live = second
        .admin(Method::GET, &format!("{job}/live"))
        .send()
        .await
        .expect("the live feed answers");
    assert!(live.status().is_success());
    let event = tokio::time::timeout(std::time::Duration::from_secs(20), live.chunk())
        .await
        .expect("an event within 20 s")
        .expect("reads")
        .expect("a chunk");
    assert!(
        String::from_utf8_lossy(&event).contains("data:"),
        "{event:?}"
    );
    bridge_finished(bridge).await;
    // Nothing acknowledged lost, nothing counted twice, and the record is the one a single
    // server makes of the drive.
    assert_drive_recorded(&second, &seeded, seed, 0.038).await;
}

#[tokio::test]
async fn a_server_that_loses_its_claim_on_the_database_stops_at_once() {
    let postgres = Postgres::start();
    let url = postgres.database().await;
    let mut server = Server::start_on_database(&url).await;
    // PostgreSQL ends the session holding the server's advisory lock (a network cut, an
    // administrator): a standby may now take over, so this server must not go on.
    let mut conn = sqlx::PgConnection::connect(&url).await.expect("open");
    let ended: Vec<bool> = sqlx::query_scalar(
        "SELECT pg_terminate_backend(l.pid) FROM pg_locks l JOIN pg_database d ON d.oid = l.database \
         WHERE l.locktype = 'advisory' AND l.granted AND d.datname = current_database()",
    )
    .fetch_all(&mut conn)
    .await
    .expect("terminates");
    assert_eq!(ended, [true], "one session holds the claim");
    let status = server
        .exited(std::time::Duration::from_secs(10))
        .await
        .expect("the server stops within seconds");
    assert_eq!(status.code(), Some(3), "{status:?}");
}
