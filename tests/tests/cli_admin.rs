//! `wheelgrid backup` and `wheelgrid token create`, on a live server's database.

use reqwest::{Method, StatusCode};
use wheelgrid_tests::{Server, north_12, run, send, stderr, stdout};

#[tokio::test]
async fn a_backup_of_a_live_database_opens_with_everything_in_it() {
    // SQLite's own backup, on every run of the suite.
    let server = Server::start_sqlite().await;
    let (status, _) = send(
        server
            .admin(Method::POST, "/api/v1/fields")
            .json(&north_12()),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED);
    let target = server.dir.path().join("copy.db");
    let out = run(
        "wheelgrid",
        &[
            "backup",
            target.to_str().expect("path"),
            "--database-url",
            &server.database_url(),
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("backed up"));
    // A second backup to the same file is refused rather than overwriting it.
    let again = run(
        "wheelgrid",
        &[
            "backup",
            target.to_str().expect("path"),
            "--database-url",
            &server.database_url(),
        ],
    );
    assert!(!again.status.success());
    assert!(
        stderr(&again).contains("already exists"),
        "{}",
        stderr(&again)
    );
    // Serve the copy: the field is there.
    let dir = tempfile::tempdir().expect("dir");
    std::fs::copy(&target, dir.path().join("wheelgrid.db")).expect("copy");
    let copy = Server::start_on_sqlite(dir).await;
    let (_, fields) = send(copy.admin(Method::GET, "/api/v1/fields")).await;
    assert_eq!(fields[0]["name"], "North 12");
}

#[tokio::test]
async fn a_backup_of_a_postgresql_database_says_to_use_pg_dump_and_does_nothing_else() {
    let postgres = wheelgrid_tests::Postgres::start();
    let url = postgres.database().await;
    let dir = tempfile::tempdir().expect("dir");
    let target = dir.path().join("copy.dump");
    let out = run(
        "wheelgrid",
        &[
            "backup",
            target.to_str().expect("path"),
            "--database-url",
            &url,
        ],
    );
    assert!(!out.status.success(), "{}", stdout(&out));
    let said = stderr(&out);
    assert!(said.contains("pg_dump --format=custom"), "{said}");
    assert!(said.contains("pg_restore"), "{said}");
    assert!(!target.exists(), "no file is written");
    // Nothing else: not even the migrations ran on the empty database.
    use sqlx::Connection as _;
    let mut conn = sqlx::PgConnection::connect(&url).await.expect("connects");
    let tables: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM information_schema.tables WHERE table_schema = 'public'",
    )
    .fetch_one(&mut conn)
    .await
    .expect("counts");
    assert_eq!(tables, 0);
}

#[tokio::test]
async fn token_create_prints_a_working_token_for_a_user() {
    let server = Server::start().await;
    let _ = server.user_token("otto", "operator").await;
    let out = run(
        "wheelgrid",
        &[
            "token",
            "create",
            "--user",
            "otto",
            "--name",
            "agronomy",
            "--database-url",
            &server.database_url(),
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let token = stdout(&out).trim().to_string();
    assert!(token.starts_with("wgu_"), "{token}");
    let (status, me) = send(server.as_token(Method::GET, "/api/v1/me", &token)).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(me["username"], "otto");
    assert_eq!(me["role"], "operator");
    let out = run(
        "wheelgrid",
        &[
            "token",
            "create",
            "--user",
            "nobody",
            "--database-url",
            &server.database_url(),
        ],
    );
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("no user named 'nobody'"),
        "{}",
        stderr(&out)
    );
}

#[tokio::test]
async fn user_promote_makes_an_administrator_again() {
    let server = Server::start().await;
    let _ = server.user_token("otto", "viewer").await;
    let out = run(
        "wheelgrid",
        &[
            "user",
            "promote",
            "otto",
            "--database-url",
            &server.database_url(),
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(stdout(&out).trim(), "otto is an administrator");
    let (_, users) = send(server.admin(Method::GET, "/api/v1/users")).await;
    let otto = users
        .as_array()
        .and_then(|u| u.iter().find(|u| u["username"] == "otto"))
        .cloned()
        .expect("otto");
    assert_eq!(otto["role"], "admin");
    let out = run(
        "wheelgrid",
        &[
            "user",
            "promote",
            "nobody",
            "--database-url",
            &server.database_url(),
        ],
    );
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("no user named 'nobody'"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn a_command_on_a_database_that_does_not_exist_changes_nothing() {
    let dir = tempfile::tempdir().expect("temp dir");
    let missing = dir.path().join("wheelgird.db");
    let url = format!("sqlite://{}", missing.display());
    let out = run(
        "wheelgrid",
        &["token", "create", "--user", "admin", "--database-url", &url],
    );
    assert!(!out.status.success(), "{}", stdout(&out));
    assert!(
        stderr(&out).contains("there is no database at"),
        "{}",
        stderr(&out)
    );
    assert!(!missing.exists(), "no empty database was made");
}

#[tokio::test]
async fn a_one_time_password_works_a_month_at_most() {
    let server = Server::start().await;
    let out = run(
        "wheelgrid",
        &[
            "user",
            "reset-password",
            "admin",
            "--hours",
            "100000000",
            "--database-url",
            &server.database_url(),
        ],
    );
    assert!(!out.status.success(), "{}", stdout(&out));
    assert!(
        stderr(&out).contains("must be at most 720 hours"),
        "{}",
        stderr(&out)
    );
}

/// `wheelgrid serve` with `env` on a fresh database: how it ended and what it said.
fn serve_refused(env: &[(&str, &str)]) -> (bool, String) {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = std::process::Command::new(wheelgrid_tests::binary("wheelgrid"))
        .arg("serve")
        .env(
            "WHEELGRID_DATABASE_URL",
            format!("sqlite://{}", dir.path().join("w.db").display()),
        )
        .env("WHEELGRID_LISTEN", "127.0.0.1:0")
        .env_remove("WHEELGRID_BOOTSTRAP_TOKEN")
        .envs(env.iter().copied())
        .stdin(std::process::Stdio::null())
        .output()
        .expect("the server runs");
    (out.status.success(), stderr(&out))
}

#[test]
fn the_server_refuses_a_bootstrap_token_of_one_character_and_a_key_others_can_read() {
    let (ok, said) = serve_refused(&[("WHEELGRID_BOOTSTRAP_TOKEN", &"a".repeat(32))]);
    assert!(!ok);
    assert!(said.contains("has only 1 different characters"), "{said}");

    let dir = tempfile::tempdir().expect("temp dir");
    let made = rcgen::generate_simple_self_signed(vec!["localhost".into()]).expect("cert");
    let (cert, key) = (dir.path().join("cert.pem"), dir.path().join("key.pem"));
    std::fs::write(&cert, made.cert.pem()).expect("write cert");
    std::fs::write(&key, made.key_pair.serialize_pem()).expect("write key");
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).expect("chmod");
    let (cert, key) = (cert.display().to_string(), key.display().to_string());
    let (ok, said) = serve_refused(&[
        ("WHEELGRID_TLS_CERT", cert.as_str()),
        ("WHEELGRID_TLS_KEY", key.as_str()),
    ]);
    assert!(!ok);
    assert!(
        said.contains("may be read by every user of this machine (mode 644)"),
        "{said}"
    );
}
