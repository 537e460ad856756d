//! Attacks a stranger on the farm network could try, each reproduced against the real
//! server and shown refused (issue 12, OWASP ASVS level 2).

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use std::time::{Duration, Instant};
use wheelgrid_tests::{Server, login_form, memory_kb, send};

/// Adds a user with a one-time password.
async fn user(server: &Server, name: &str, password: &str) {
    let (status, body) = send(
        server
            .admin(Method::POST, "/api/v1/users")
            .json(&json!({"username": name, "password": password, "role": "operator"})),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
}

async fn sign_in(server: &Server, name: &str, password: &str) -> (StatusCode, Value, Option<u64>) {
    let response = server
        .anonymous(Method::POST, "/api/v1/session")
        .json(&json!({"username": name, "password": password}))
        .send()
        .await
        .expect("an answer");
    let retry = response
        .headers()
        .get("retry-after")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse().ok());
    let status = response.status();
    let body = response.json().await.unwrap_or(Value::Null);
    (status, body, retry)
}

#[tokio::test]
async fn wrong_guesses_make_the_next_ones_wait_even_with_the_right_password() {
    let server = Server::start().await;
    user(&server, "farmer", "tractor-oak-river-7").await;
    // Five wrong guesses at one account from one address are free, the sixth earns a wait.
    for guess in 0..6 {
        let (status, body, _) = sign_in(&server, "farmer", &format!("guess-{guess}")).await;
        assert_eq!(status, StatusCode::UNAUTHORIZED, "guess {guess}: {body}");
    }
    let (status, body, retry) = sign_in(&server, "farmer", "tractor-oak-river-7").await;
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS, "{body}");
    assert_eq!(body["error"]["code"], "too_many_tries");
    assert_eq!(retry, Some(1), "a 1 s delay");
    // Another account from the same address is not held up by it.
    user(&server, "driver", "barley-cloud-lantern-3").await;
    let (status, _, _) = sign_in(&server, "driver", "barley-cloud-lantern-3").await;
    assert_eq!(status, StatusCode::OK);
    // Once the wait is over the right password works, and clears the account's count.
    tokio::time::sleep(Duration::from_millis(1100)).await;
    let (status, body, _) = sign_in(&server, "farmer", "tractor-oak-river-7").await;
    assert_eq!(status, StatusCode::OK, "{body}");
    let (status, _, _) = sign_in(&server, "farmer", "wrong-again").await;
    assert_eq!(status, StatusCode::UNAUTHORIZED, "the count started again");
}

#[tokio::test]
async fn a_stolen_session_cannot_guess_the_password_it_lacks() {
    let server = Server::start().await;
    user(&server, "farmer", "tractor-oak-river-7").await;
    let client = reqwest::Client::builder()
        .cookie_store(true)
        .build()
        .expect("client");
    let (status, session) = send(
        client
            .post(format!("{}/api/v1/session", server.base))
            .json(&json!({"username": "farmer", "password": "tractor-oak-river-7"})),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{session}");
    let csrf = session["csrf_token"].as_str().expect("csrf").to_string();
    let change = |current: &str| {
        client
            .post(format!("{}/api/v1/session/password", server.base))
            .header("x-csrf-token", &csrf)
            .json(&json!({"current_password": current, "new_password": "a-new-long-password"}))
    };
    for guess in 0..6 {
        let (status, body) = send(change(&format!("guess-{guess}"))).await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    }
    let (status, body) = send(change("tractor-oak-river-7")).await;
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS, "{body}");
}

#[tokio::test]
async fn a_sign_in_flood_hashes_a_few_at_a_time_and_health_keeps_answering() {
    let server = Server::start().await;
    let pid = server.pid().expect("server pid");
    let before = memory_kb(pid).1;
    // 200 wrong sign-ins at once, each a different name so that no account throttle
    // steps in: every one would hash a password (19 MiB each) if nothing bounded them.
    // Unbounded, 64 of them took the server past 6 GB.
    let flood: Vec<_> = (0..200)
        .map(|i| {
            let request = server
                .anonymous(Method::POST, "/api/v1/session")
                .json(&json!({"username": format!("nobody-{i}"), "password": "not-a-password"}));
            tokio::spawn(async move { request.send().await.map(|r| r.status()) })
        })
        .collect();
    let mut slowest = Duration::ZERO;
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(3) {
        let asked = Instant::now();
        let health = server
            .anonymous(Method::GET, "/healthz")
            .timeout(Duration::from_secs(5))
            .send()
            .await
            .expect("health answers during the flood");
        assert_eq!(health.status(), StatusCode::OK);
        slowest = slowest.max(asked.elapsed());
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let mut answers = std::collections::BTreeMap::new();
    for request in flood {
        let status = request.await.expect("task").expect("an answer");
        *answers.entry(status.as_u16()).or_insert(0) += 1;
    }
    let grown_mb = memory_kb(pid).1.saturating_sub(before) / 1024;
    println!(
        "flood of 200: answers {answers:?}; peak memory grew {grown_mb} MB; slowest /healthz {slowest:?}"
    );
    // Only wrong passwords (401), a busy server (503) or an address told to wait (429).
    assert!(
        answers.keys().all(|s| [401, 429, 503].contains(s)),
        "{answers:?}"
    );
    assert!(grown_mb < 256, "memory stays bounded: grew {grown_mb} MB");
    assert!(slowest < Duration::from_secs(1), "health took {slowest:?}");
}

#[tokio::test]
async fn a_huge_form_is_refused_without_being_read_whole() {
    let server = Server::start().await;
    let post = |bytes: usize| {
        server
            .anonymous(Method::POST, "/login")
            .header("content-type", "application/x-www-form-urlencoded")
            .body(format!("username=a&password={}", "x".repeat(bytes)))
            .send()
    };
    // 100 KiB of form where a name and a password belong: 413.
    let response = post(100 << 10).await.expect("an answer");
    assert_eq!(response.status(), StatusCode::PAYLOAD_TOO_LARGE);
    // 64 MiB: answered 413 and the connection closed long before the body is sent.
    match post(64 << 20).await {
        Ok(response) => assert_eq!(response.status(), StatusCode::PAYLOAD_TOO_LARGE),
        Err(e) => assert!(e.is_request(), "refused mid-body: {e}"),
    }
}

#[tokio::test]
async fn a_plot_asked_for_an_endless_row_answers_at_once() {
    let server = Server::start().await;
    let (_, implement) = send(
        server
            .admin(Method::POST, "/api/v1/implements")
            .json(&wheelgrid_tests::paper_implement()),
    )
    .await;
    let (_, cal) = send(server.admin(Method::POST, "/api/v1/calibrations").json(
        &json!({"name": "c", "implement_id": implement["id"], "pole_spacing_m": 25, "kind": "calibration"}),
    ))
    .await;
    let id = cal["id"].as_i64().expect("id");
    send(
        server
            .admin(Method::POST, &format!("/api/v1/calibrations/{id}/runs"))
            .json(&wheelgrid_tests::paper_run()),
    )
    .await;
    // A stored reading of 1e308 m is refused, so no page can be made to plot one.
    let (status, body) = send(
        server
            .admin(Method::POST, &format!("/api/v1/calibrations/{id}/runs"))
            .json(
                &json!({"readings": [{"pole": 1, "raw_m": {"encoder": 1e308, "proximity": 26.0}}]}),
            ),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    // The page's plot takes the API's limits: a 1.7e308 m cell is refused, not drawn.
    let (session, _) = server.signed_in("looker", "viewer").await;
    let response = session
        .get(format!(
            "{}/calibrations/{id}/capacity.svg?cell_length_m=1.7e308&tolerance=0.99",
            server.base
        ))
        .timeout(Duration::from_secs(10))
        .send()
        .await
        .expect("an answer within the timeout");
    assert_eq!(response.status(), StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        response
            .text()
            .await
            .expect("text")
            .contains("cell_length_m")
    );
}

#[tokio::test]
async fn two_administrators_demoting_each_other_at_once_leave_one() {
    for attempt in 0..20 {
        let server = Server::start().await;
        let a = server.user_token("ada", "admin").await;
        let b = server.user_token("bob", "admin").await;
        let (_, users) = send(server.admin(Method::GET, "/api/v1/users")).await;
        let id = |name: &str| {
            users
                .as_array()
                .and_then(|u| u.iter().find(|u| u["username"] == name))
                .and_then(|u| u["id"].as_i64())
                .expect("id")
        };
        let demote = |token: &str, whom: i64| {
            server
                .as_token(Method::PUT, &format!("/api/v1/users/{whom}"), token)
                .json(&json!({"role": "viewer"}))
                .send()
        };
        let (one, other) = tokio::join!(demote(&a, id("bob")), demote(&b, id("ada")));
        let mut codes = [
            one.expect("answer").status().as_u16(),
            other.expect("answer").status().as_u16(),
        ];
        codes.sort_unstable();
        let (_, users) = send(server.admin(Method::GET, "/api/v1/users")).await;
        let admins = users
            .as_array()
            .expect("users")
            .iter()
            .filter(|u| u["role"] == "admin")
            .count();
        assert_eq!(
            admins, 1,
            "try {attempt}: {codes:?} left {admins} administrators"
        );
        // One demotion won; the other was the last administrator's, or came from a
        // user who had just stopped being one.
        assert_eq!(codes[0], 200, "try {attempt}: {codes:?}");
        assert!([403, 409].contains(&codes[1]), "try {attempt}: {codes:?}");
    }
}

#[tokio::test]
async fn another_sites_name_is_refused_and_every_answer_carries_the_security_headers() {
    let server = Server::start().await;
    // DNS rebinding: a page on evil.example, its name pointed at the farm PC.
    for path in ["/login", "/api/v1/me", "/healthz"] {
        let response = server
            .anonymous(Method::GET, path)
            .header("host", "evil.example:8080")
            .send()
            .await
            .expect("an answer");
        assert_eq!(response.status(), StatusCode::MISDIRECTED_REQUEST, "{path}");
        let body: Value = response.json().await.expect("json");
        assert_eq!(body["error"]["code"], "misdirected");
    }
    // Its address and localhost are this server.
    for host in ["127.0.0.1", "localhost:1234", "[::1]"] {
        let response = server
            .anonymous(Method::GET, "/login")
            .header("host", host)
            .send()
            .await
            .expect("an answer");
        assert_eq!(response.status(), StatusCode::OK, "{host}");
    }
    for path in ["/login", "/api/v1/me", "/static/app.js"] {
        let response = server
            .anonymous(Method::GET, path)
            .send()
            .await
            .expect("answer");
        let h = response.headers();
        let csp = h["content-security-policy"].to_str().expect("csp");
        assert!(
            csp.contains("script-src 'self'") && csp.contains("frame-ancestors 'none'"),
            "{path}: {csp}"
        );
        assert!(!csp.contains("unsafe-inline"), "{csp}");
        assert_eq!(h["x-content-type-options"], "nosniff", "{path}");
        assert_eq!(h["referrer-policy"], "same-origin", "{path}");
        assert_eq!(h["x-frame-options"], "DENY", "{path}");
    }
    let api = server
        .anonymous(Method::GET, "/api/v1/me")
        .send()
        .await
        .expect("answer");
    assert_eq!(api.headers()["cache-control"], "no-store");
}

#[tokio::test]
async fn a_short_bootstrap_token_stops_the_server_from_starting() {
    let dir = tempfile::tempdir().expect("dir");
    let out = std::process::Command::new(wheelgrid_tests::binary("wheelgrid"))
        .args(["serve", "--listen", "127.0.0.1:0", "--database-url"])
        .arg(format!("sqlite://{}", dir.path().join("w.db").display()))
        .env("WHEELGRID_BOOTSTRAP_TOKEN", "x")
        .output()
        .expect("runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("WHEELGRID_BOOTSTRAP_TOKEN must be at least 32 characters"),
        "{err}"
    );
}

#[tokio::test]
async fn a_new_password_ends_the_old_ones_tokens_and_a_token_is_not_a_session() {
    let server = Server::start().await;
    let (client, csrf) = server.signed_in("farmer", "operator").await;
    let base = server.base.clone();
    let token = |client: reqwest::Client, csrf: String| {
        let base = base.clone();
        async move {
            let (status, t) = send(
                client
                    .post(format!("{base}/api/v1/tokens"))
                    .header("x-csrf-token", csrf)
                    .json(&json!({"name": "script"})),
            )
            .await;
            assert_eq!(status, StatusCode::CREATED, "{t}");
            t["token"].as_str().expect("token").to_string()
        }
    };
    let first = token(client.clone(), csrf.clone()).await;
    let me = |t: String| send(server.as_token(Method::GET, "/api/v1/me", &t));
    assert_eq!(me(first.clone()).await.0, StatusCode::OK);
    // The farmer changes their password: the token made with the old one stops.
    let (status, body) = send(
        client
            .post(format!("{}/api/v1/session/password", server.base))
            .header("x-csrf-token", &csrf)
            .json(&json!({"current_password": "another-long-password", "new_password": "a-third-long-password"})),
    )
    .await;
    assert_eq!(status, StatusCode::NO_CONTENT, "{body}");
    assert_eq!(me(first).await.0, StatusCode::UNAUTHORIZED);
    // An administrator resets it: the next token stops too.
    let second = token(client.clone(), csrf.clone()).await;
    let (_, users) = send(server.admin(Method::GET, "/api/v1/users")).await;
    let id = users[0]["id"].as_i64().expect("id");
    let (status, _) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/users/{id}"))
            .json(&json!({"password": "a-one-time-password"})),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(me(second).await.0, StatusCode::UNAUTHORIZED);
    // Signing out with a token is not signing out: a token has no session (404), and it
    // still works.
    let third = server.user_token("driver", "operator").await;
    let (status, body) = send(server.as_token(Method::DELETE, "/api/v1/session", &third)).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{body}");
    assert_eq!(me(third).await.0, StatusCode::OK);
}

#[tokio::test]
async fn sign_in_pages_send_nobody_elsewhere_and_reflect_no_text() {
    let server = Server::start().await;
    for next in [
        "/%09/evil.example",
        "//evil.example",
        "/\\evil.example",
        "https://evil.example",
        "/%0a/evil.example",
    ] {
        let page = server
            .anonymous(Method::GET, &format!("/login?next={next}"))
            .send()
            .await
            .expect("answer")
            .text()
            .await
            .expect("text");
        assert!(
            page.contains(r#"name="next" value="/""#),
            "{next} was kept: {page}"
        );
    }
    let (client, _) = server.signed_in("farmer", "operator").await;
    let page = client
        .get(format!(
            "{}/password?error=%3Cb%3EYour%20farm%20is%20hacked%3C/b%3E",
            server.base
        ))
        .send()
        .await
        .expect("answer")
        .text()
        .await
        .expect("text");
    assert!(!page.contains("hacked"), "the query's text is not shown");
}

#[cfg(unix)]
#[tokio::test]
async fn the_database_its_wal_and_its_backups_are_its_owners_alone() {
    use std::os::unix::fs::PermissionsExt as _;
    // SQLite's file, on every run of the suite (PostgreSQL keeps its own files).
    let server = Server::start_sqlite().await;
    server.user_token("farmer", "operator").await;
    let mode =
        |p: &std::path::Path| std::fs::metadata(p).expect("exists").permissions().mode() & 0o777;
    let db = server.dir.path().join("wheelgrid.db");
    assert_eq!(mode(&db), 0o600, "the database");
    let wal = server.dir.path().join("wheelgrid.db-wal");
    assert_eq!(mode(&wal), 0o600, "its WAL");
    let backup = server.dir.path().join("copy.db");
    let out = wheelgrid_tests::run(
        "wheelgrid",
        &[
            "backup",
            backup.to_str().expect("path"),
            "--database-url",
            &server.database_url(),
        ],
    );
    assert!(out.status.success(), "{}", wheelgrid_tests::stderr(&out));
    assert_eq!(mode(&backup), 0o600, "a backup");
}

#[tokio::test]
async fn common_passwords_and_the_username_are_refused_as_passwords() {
    let server = Server::start().await;
    for (password, problem) in [
        ("password123", "is too easy to guess"),
        ("qwertyuiop12", "is too easy to guess"),
        ("farmer-north-12", "must not contain the username"),
    ] {
        let (status, body) = send(
            server
                .admin(Method::POST, "/api/v1/users")
                .json(&json!({"username": "farmer", "password": password, "role": "operator"})),
        )
        .await;
        assert_eq!(
            status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{password}: {body}"
        );
        assert_eq!(body["error"]["details"][0]["field"], "password");
        assert!(
            body["error"]["details"][0]["message"]
                .as_str()
                .is_some_and(|m| m.starts_with(problem)),
            "{password}: {body}"
        );
    }
}

#[tokio::test]
async fn half_sent_requests_are_dropped_and_health_answers_meanwhile() {
    use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};
    let server = Server::start().await;
    let address = server.base.trim_start_matches("http://").to_string();
    // 300 requests that never finish their headers, as a slowloris would send them.
    let mut sockets = Vec::new();
    for _ in 0..300 {
        let mut socket = tokio::net::TcpStream::connect(&address)
            .await
            .expect("connect");
        socket
            .write_all(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
            .await
            .expect("write");
        sockets.push(socket);
    }
    let started = Instant::now();
    let health = server
        .anonymous(Method::GET, "/healthz")
        .send()
        .await
        .expect("answer");
    assert_eq!(
        health.status(),
        StatusCode::OK,
        "the server still answers with them open"
    );
    // Each is closed by the server once the header timeout is up.
    let limit = wheelgrid_server::HEADER_READ_TIMEOUT + Duration::from_secs(10);
    for mut socket in sockets {
        let mut buf = [0u8; 512];
        let left = limit.saturating_sub(started.elapsed());
        let read = tokio::time::timeout(left, socket.read(&mut buf))
            .await
            .expect("closed before the limit");
        // Closed outright, or answered 408 and then closed.
        if let Ok(n) = read
            && n > 0
        {
            assert!(
                String::from_utf8_lossy(&buf[..n]).starts_with("HTTP/1.1 408"),
                "{:?}",
                &buf[..n]
            );
        }
    }
    println!(
        "300 half-sent requests dropped within {:?}",
        started.elapsed()
    );
}

/// The sign-in form posted with a CSRF cookie and field.
async fn post_login(
    client: &reqwest::Client,
    server: &Server,
    cookie: &str,
    csrf: &str,
) -> reqwest::Response {
    client
        .post(format!("{}/login", server.base))
        .header("cookie", cookie)
        .form(&[
            ("username", "farmer"),
            ("password", "tractor-oak-river-7"),
            ("csrf", csrf),
            ("next", "/"),
        ])
        .send()
        .await
        .expect("answer")
}

#[tokio::test]
async fn a_planted_sign_in_token_pair_is_refused() {
    let server = Server::start().await;
    user(&server, "farmer", "tractor-oak-river-7").await;
    let client = reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .expect("client");
    // Login CSRF: a stranger plants a cookie and a matching form field of their own, to
    // sign the farmer into the stranger's account. The pair matches but is not signed.
    let response = post_login(
        &client,
        &server,
        "wheelgrid_login_csrf=planted-nonce",
        "planted-nonce",
    )
    .await;
    assert_eq!(response.status(), StatusCode::SEE_OTHER);
    assert!(
        response.headers()["location"]
            .to_str()
            .expect("text")
            .contains("error=expired"),
        "{:?}",
        response.headers()
    );
    assert!(
        !response
            .headers()
            .get_all("set-cookie")
            .iter()
            .any(|c| c.to_str().unwrap_or("").starts_with("wheelgrid_session=")),
        "no session is started"
    );
    // The form the server itself signed works.
    let (cookie, token) = login_form(&client, &server).await;
    assert!(token.contains('.'), "{token}");
    let response = post_login(&client, &server, &cookie, &token).await;
    assert_eq!(response.status(), StatusCode::SEE_OTHER);
    assert_eq!(
        response.headers()["location"],
        "/password",
        "signed in, sent to change the one-time password"
    );
}

/// Signs `farmer` in over HTTPS (the server's own TLS, or a proxy's) and checks what
/// that promises: HSTS, and a session cookie kept only from this host and only over TLS,
/// which then opens the API.
async fn signs_in_over_tls(server: &Server, forwarded_for: &str) {
    let response = server
        .anonymous(Method::POST, "/api/v1/session")
        .header("x-forwarded-for", forwarded_for)
        .json(&json!({"username": "farmer", "password": "tractor-oak-river-7"}))
        .send()
        .await
        .expect("answer");
    assert_eq!(response.status(), StatusCode::OK);
    assert_eq!(
        response.headers()["strict-transport-security"],
        "max-age=31536000"
    );
    let cookie = response.headers()["set-cookie"]
        .to_str()
        .expect("text")
        .to_string();
    assert!(
        cookie.starts_with("__Host-wheelgrid_session=wgs_"),
        "{cookie}"
    );
    assert!(
        cookie.contains("; Path=/") && cookie.ends_with("; Secure"),
        "{cookie}"
    );
    let pair = cookie.split(';').next().expect("pair").to_string();
    let me = server
        .anonymous(Method::GET, "/api/v1/me")
        .header("cookie", pair)
        .send()
        .await
        .expect("answer");
    assert_eq!(
        me.status(),
        StatusCode::OK,
        "the prefixed cookie is the session"
    );
}

#[tokio::test]
async fn behind_a_tls_proxy_cookies_are_secure_host_only_and_the_forwarded_address_is_throttled() {
    let server = Server::start_with_env(&[("WHEELGRID_BEHIND_TLS_PROXY", "1")]).await;
    user(&server, "farmer", "tractor-oak-river-7").await;
    signs_in_over_tls(&server, "10.0.0.9").await;
    // Ten wrong guesses from one forwarded address, each at another name: the eleventh
    // waits; a client at another address does not.
    let guess = |from: &'static str, name: String| {
        server
            .anonymous(Method::POST, "/api/v1/session")
            .header("x-forwarded-for", format!("203.0.113.7, {from}"))
            .json(&json!({"username": name, "password": "not-it-at-all"}))
            .send()
    };
    for i in 0..11 {
        let status = guess("10.0.0.5", format!("name-{i}"))
            .await
            .expect("answer")
            .status();
        assert_eq!(status, StatusCode::UNAUTHORIZED, "guess {i}");
    }
    let status = guess("10.0.0.5", "name-x".into())
        .await
        .expect("answer")
        .status();
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS);
    let status = guess("10.0.0.6", "name-y".into())
        .await
        .expect("answer")
        .status();
    assert_eq!(
        status,
        StatusCode::UNAUTHORIZED,
        "another address is not held up"
    );
}

/// A self-signed certificate for `localhost` and 127.0.0.1: `(folder, cert, key)` paths.
fn self_signed() -> (tempfile::TempDir, String, String) {
    let dir = tempfile::tempdir().expect("temp dir");
    let made = rcgen::generate_simple_self_signed(vec!["localhost".into(), "127.0.0.1".into()])
        .expect("a certificate");
    let cert = dir.path().join("cert.pem");
    let key = dir.path().join("key.pem");
    std::fs::write(&cert, made.cert.pem()).expect("write cert");
    std::fs::write(&key, made.key_pair.serialize_pem()).expect("write key");
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).expect("chmod key");
    let path = |p: &std::path::Path| p.to_str().expect("path").to_string();
    (dir, path(&cert), path(&key))
}

#[tokio::test]
async fn with_its_own_certificate_the_server_speaks_only_tls_and_the_bridge_follows() {
    let (_certs, cert, key) = self_signed();
    let mut server = Server::start_with_env(&[
        ("WHEELGRID_TLS_CERT", cert.as_str()),
        ("WHEELGRID_TLS_KEY", key.as_str()),
    ])
    .await;
    assert!(
        server.base.starts_with("https://127.0.0.1:"),
        "{}",
        server.base
    );
    // A client that does not know the certificate is refused: no silent downgrade.
    let stranger = reqwest::Client::new();
    assert!(
        stranger
            .get(format!("{}/healthz", server.base))
            .send()
            .await
            .is_err()
    );
    let root = reqwest::Certificate::from_pem(&std::fs::read(&cert).expect("cert")).expect("pem");
    server.http = reqwest::Client::builder()
        .add_root_certificate(root)
        .build()
        .expect("client");
    // Plain HTTP to the same port gets no answer.
    let plain = server.base.replacen("https://", "http://", 1);
    assert!(
        reqwest::get(format!("{plain}/healthz")).await.is_err(),
        "no plain HTTP beside TLS"
    );
    let health = send(server.anonymous(Method::GET, "/healthz")).await;
    assert_eq!(health.0, StatusCode::OK, "an answer over TLS");
    user(&server, "farmer", "tractor-oak-river-7").await;
    // The peer's own address counts (no proxy): a forwarded one is ignored.
    signs_in_over_tls(&server, "10.0.0.9").await;
    // The real bridge streams a pass over WSS, trusting the certificate with --ca-cert,
    // and hears the rate commands.
    let seeded = server.seed_job(0.038).await;
    let args = [
        "--server",
        server.base.as_str(),
        "--ca-cert",
        cert.as_str(),
        "simulate",
        "--passes",
        "1",
        "--pass-length",
        "279",
        "--speedup",
        "0",
    ];
    let out = wheelgrid_tests::bridge_ran(&seeded.device_token, &args).await;
    let commands = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| l.contains("\"type\":\"command\""))
        .count();
    assert!(commands > 0, "rate commands over WSS");
    // Without --ca-cert the bridge does not trust the certificate and says why.
    let mut refused = wheelgrid_tests::bridge_command(&seeded.device_token, &args[..2])
        .args(["--max-backoff", "1", "--drain-timeout", "2"])
        .args(&args[4..])
        .spawn()
        .expect("the bridge starts");
    let stderr = refused.stderr.take().expect("stderr");
    let mut lines = tokio::io::AsyncBufReadExt::lines(tokio::io::BufReader::new(stderr));
    let said = tokio::time::timeout(Duration::from_secs(20), async {
        while let Ok(Some(line)) = lines.next_line().await {
            if line.contains("cannot connect") {
                return line;
            }
        }
        String::new()
    })
    .await
    .expect("the bridge reports the failed connection");
    assert!(said.to_lowercase().contains("certificate"), "{said}");
    refused.kill().await.expect("kill");
}

#[tokio::test]
async fn the_bridge_will_not_send_its_token_in_clear_off_this_machine() {
    let out = wheelgrid_tests::bridge_command(
        "wgd_not-a-real-token",
        &[
            "--server",
            "http://192.0.2.10:8080",
            "simulate",
            "--passes",
            "1",
        ],
    )
    .output()
    .await
    .expect("the bridge runs");
    assert!(!out.status.success());
    let said = wheelgrid_tests::stderr(&out);
    assert!(
        said.contains("in clear") && said.contains("--trusted-link"),
        "{said}"
    );
}

/// Where a signed-in client's GET of a page ends up (its path and query), redirects
/// followed.
async fn lands_on(client: &reqwest::Client, server: &Server, path: &str) -> String {
    let response = client
        .get(format!("{}{path}", server.base))
        .send()
        .await
        .expect("answer");
    let url = response.url();
    format!(
        "{}{}",
        url.path(),
        url.query().map_or(String::new(), |q| format!("?{q}"))
    )
}

#[tokio::test]
async fn an_unused_office_session_ends_and_the_cab_page_keeps_its_longer() {
    // Two seconds for the office, eight for the cab: the defaults are 30 min and 4 h.
    let server = Server::start_with_env(&[
        ("WHEELGRID_IDLE_MINUTES", "0.0333"),
        ("WHEELGRID_CAB_IDLE_MINUTES", "0.1333"),
    ])
    .await;
    let seeded = server.seed_job(0.038).await;
    let (client, _) = server.signed_in("farmer", "operator").await;
    let me = || async {
        client
            .get(format!("{}/api/v1/me", server.base))
            .send()
            .await
            .expect("answer")
            .status()
    };
    // Opening a page every second keeps the session for four seconds, twice its idle time.
    for _ in 0..4 {
        tokio::time::sleep(Duration::from_secs(1)).await;
        assert_eq!(lands_on(&client, &server, "/").await, "/");
    }
    // Only reading the API (as a live map's feed and polls do) is not use: it ends.
    let started = Instant::now();
    while started.elapsed() < Duration::from_millis(2500) {
        tokio::time::sleep(Duration::from_millis(500)).await;
        if me().await == StatusCode::UNAUTHORIZED {
            break;
        }
    }
    assert_eq!(
        me().await,
        StatusCode::UNAUTHORIZED,
        "ended after 2 s unused"
    );
    assert!(
        started.elapsed() >= Duration::from_millis(400),
        "not at once: {:?}",
        started.elapsed()
    );
    assert_eq!(
        lands_on(&client, &server, "/").await,
        "/login?next=/&error=ended",
        "the sign-in page says the session ended"
    );
    // The cab page's session lasts its own, longer idle time.
    let (status, _) = send(
        client
            .post(format!("{}/api/v1/session", server.base))
            .json(&json!({"username": "farmer", "password": "another-long-password"})),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let cab = format!("/jobs/{}/cab", seeded.job_id);
    assert_eq!(lands_on(&client, &server, &cab).await, cab);
    let opened = Instant::now();
    tokio::time::sleep(Duration::from_secs(4)).await;
    assert_eq!(me().await, StatusCode::OK, "past the office's idle time");
    while me().await == StatusCode::OK {
        assert!(opened.elapsed() < Duration::from_secs(12), "ends at last");
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    assert!(
        opened.elapsed() >= Duration::from_secs(7),
        "about the cab's 8 s: {:?}",
        opened.elapsed()
    );
}

#[tokio::test]
async fn a_one_time_password_stops_working_and_the_command_line_sets_a_new_one() {
    let server = Server::start_with_env(&[("WHEELGRID_ONE_TIME_HOURS", "0.0005")]).await;
    let (status, made) = send(server.admin(Method::POST, "/api/v1/users").json(
        &json!({"username": "farmer", "password": "tractor-oak-river-7", "role": "operator"}),
    ))
    .await;
    assert_eq!(status, StatusCode::CREATED, "{made}");
    let until = made["one_time_until_ms"].as_i64().expect("an end");
    let now = made["created_ms"].as_i64().expect("created");
    assert!(
        (1700..=1900).contains(&(until - now)),
        "1.8 s: {}",
        until - now
    );
    tokio::time::sleep(Duration::from_millis(2000)).await;
    let (status, body, _) = sign_in(&server, "farmer", "tractor-oak-river-7").await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    assert!(
        body["error"]["message"]
            .as_str()
            .is_some_and(|m| m.contains("one-time password has expired")),
        "{body}"
    );
    // A wrong password is still only wrong: the expiry is told to its holder alone.
    let (_, body, _) = sign_in(&server, "farmer", "not-the-password").await;
    assert_eq!(body["error"]["message"], "wrong username or password");
    // The sign-in page says it in words.
    let client = reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .expect("client");
    let (cookie, token) = login_form(&client, &server).await;
    let response = post_login(&client, &server, &cookie, &token).await;
    let location = response.headers()["location"].to_str().expect("text");
    assert!(location.ends_with("&error=one-time-expired"), "{location}");
    let page = client
        .get(format!("{}{location}", server.base))
        .send()
        .await
        .expect("answer")
        .text()
        .await
        .expect("text");
    assert!(
        page.contains("That one-time password has expired"),
        "{page}"
    );
    // An administrator at the farm PC sets a new one from the command line.
    let database = server.database_url();
    let out = wheelgrid_tests::run(
        "wheelgrid",
        &[
            "user",
            "reset-password",
            "farmer",
            "--database-url",
            &database,
        ],
    );
    assert!(out.status.success(), "{}", wheelgrid_tests::stderr(&out));
    let said = wheelgrid_tests::stdout(&out);
    let password = said
        .split("one-time password: ")
        .nth(1)
        .and_then(|rest| rest.lines().next())
        .expect("the new password")
        .trim()
        .to_string();
    let (status, body, _) = sign_in(&server, "farmer", &password).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(body["must_change_password"], true);
}

#[tokio::test]
async fn a_second_server_on_one_sqlite_file_stops_with_a_clear_error() {
    // Two servers writing one file's log would each think they owned its devices.
    let server = Server::start_sqlite().await;
    let out = std::process::Command::new(wheelgrid_tests::binary("wheelgrid"))
        .args(["serve", "--listen", "127.0.0.1:0", "--database-url"])
        .arg(server.database_url())
        .env_remove("WHEELGRID_BOOTSTRAP_TOKEN")
        .output()
        .expect("runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("another wheelgrid server is serving the database"),
        "{err}"
    );
    // The first serves on.
    let (status, _) = send(server.admin(Method::GET, "/api/v1/fields")).await;
    assert_eq!(status, StatusCode::OK);
}
