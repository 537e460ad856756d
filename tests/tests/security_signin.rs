//! Signing in against strangers (issue 24): guesses that must not keep the farmer out,
//! several servers that must act as one, and sign-in forms that must not be replayed or
//! planted. Each finding reproduced against the real server and shown to hold.

use reqwest::{Method, StatusCode};
use serde_json::json;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};
use wheelgrid_tests::{Postgres, Server, login_form, on_postgres, send, set_cookie};

const PASSWORD: &str = "tractor-oak-river-7";

/// Adds a user with a one-time password.
async fn user(server: &Server, name: &str, role: &str) {
    let (status, body) = send(
        server
            .admin(Method::POST, "/api/v1/users")
            .json(&json!({"username": name, "password": PASSWORD, "role": role})),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
}

/// A client that follows no redirects and keeps no cookies: the tests hand them over as
/// a browser would, so that what is sent is seen.
fn bare() -> reqwest::Client {
    reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .expect("client")
}

/// What an API sign-in answered: its status and the device cookie it set, if any.
struct Answer {
    status: StatusCode,
    device: Option<String>,
    session: Option<String>,
}

/// Signs in through the API, sending `cookie` (a device cookie, say) and, behind a proxy,
/// `X-Forwarded-For`.
async fn api_sign_in(
    client: &reqwest::Client,
    server: &Server,
    password: &str,
    cookie: Option<&str>,
    forwarded: Option<&str>,
) -> Answer {
    let mut request = client
        .post(format!("{}/api/v1/session", server.base))
        .json(&json!({"username": "farmer", "password": password}));
    if let Some(cookie) = cookie {
        request = request.header("cookie", cookie);
    }
    if let Some(from) = forwarded {
        request = request.header("x-forwarded-for", from);
    }
    let response = request.send().await.expect("an answer");
    Answer {
        status: response.status(),
        device: set_cookie(&response, "wheelgrid_device"),
        session: set_cookie(&response, "wheelgrid_session"),
    }
}

/// Posts the sign-in form with `cookies` and `csrf`; answers where it sent the browser
/// and the session cookie it set, if any.
async fn post_form(
    client: &reqwest::Client,
    server: &Server,
    cookies: &str,
    csrf: &str,
    password: &str,
    extra: &[(&str, &str)],
) -> (String, Option<String>) {
    let mut request = client
        .post(format!("{}/login", server.base))
        .header("cookie", cookies)
        .form(&[
            ("username", "farmer"),
            ("password", password),
            ("csrf", csrf),
            ("next", "/fields"),
        ]);
    for (name, value) in extra {
        request = request.header(*name, *value);
    }
    let response = request.send().await.expect("answer");
    let location = response
        .headers()
        .get("location")
        .map(|l| l.to_str().expect("text").to_string())
        .unwrap_or_else(|| format!("status {}", response.status()));
    (location, set_cookie(&response, "wheelgrid_session"))
}

/// Whose session a cookie is, by `GET /api/v1/me` (`None`: no session).
async fn whose(server: &Server, cookie: &str) -> Option<String> {
    let response = bare()
        .get(format!("{}/api/v1/me", server.base))
        .header("cookie", cookie)
        .send()
        .await
        .expect("answer");
    match response.status() {
        StatusCode::OK => response.json::<serde_json::Value>().await.expect("json")["username"]
            .as_str()
            .map(str::to_string),
        _ => None,
    }
}

/// How long the stranger guesses: five minutes, the review's attack, with
/// `WHEELGRID_TEST_LOCKOUT_SECONDS=300`; 90 s by default (on SQLite only), which keeps the
/// suite within its time and still runs the lockout's waits past their one-minute cap.
fn lockout_seconds() -> u64 {
    std::env::var("WHEELGRID_TEST_LOCKOUT_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(90)
}

#[tokio::test]
async fn a_stranger_guessing_for_five_minutes_never_keeps_the_user_with_a_device_cookie_out() {
    // Its length is paid once: the counts' rows on PostgreSQL are the two-server test's
    // (and this one's, by hand: docs/security.md).
    if on_postgres() {
        return;
    }
    let seconds = lockout_seconds();
    let server = Server::start().await;
    user(&server, "farmer", "operator").await;
    let client = bare();
    // The farmer signed in from this browser before: it holds a device cookie.
    let first = api_sign_in(&client, &server, PASSWORD, None, None).await;
    assert_eq!(first.status, StatusCode::OK);
    let mut device = first.device.expect("a device cookie");
    assert!(device.starts_with("wheelgrid_device=d."), "{device}");
    // A stranger at the same address guesses wrong without pause for five minutes.
    let stop = Arc::new(AtomicBool::new(false));
    let (wrong, waited) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
    let stranger = {
        let (stop, wrong, waited) = (stop.clone(), wrong.clone(), waited.clone());
        let (client, base) = (bare(), server.base.clone());
        tokio::spawn(async move {
            let mut n = 0;
            while !stop.load(Ordering::Relaxed) {
                n += 1;
                let status = client
                    .post(format!("{base}/api/v1/session"))
                    .json(&json!({"username": "farmer", "password": format!("guess-{n}")}))
                    .send()
                    .await
                    .expect("an answer")
                    .status();
                match status {
                    StatusCode::UNAUTHORIZED => wrong.fetch_add(1, Ordering::Relaxed),
                    StatusCode::TOO_MANY_REQUESTS => waited.fetch_add(1, Ordering::Relaxed),
                    other => panic!("a guess was answered {other}"),
                };
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        })
    };
    // Meanwhile the farmer signs in every 5 s, from the same address, with the cookie.
    let started = Instant::now();
    let mut signed_in = 0;
    let mut tries = 0;
    while started.elapsed() < Duration::from_secs(seconds) {
        tokio::time::sleep(Duration::from_secs(5)).await;
        tries += 1;
        let answer = api_sign_in(&client, &server, PASSWORD, Some(&device), None).await;
        assert_eq!(
            answer.status,
            StatusCode::OK,
            "sign-in {tries} after {:?}, the stranger having guessed {} times",
            started.elapsed(),
            wrong.load(Ordering::Relaxed)
        );
        let session = answer.session.expect("a session cookie");
        assert_eq!(whose(&server, &session).await.as_deref(), Some("farmer"));
        signed_in += 1;
        device = answer.device.expect("a fresh device cookie");
    }
    // Without the cookie, the farmer is held up like the stranger: the finding itself.
    let without = api_sign_in(&client, &server, PASSWORD, None, None).await;
    stop.store(true, Ordering::Relaxed);
    stranger.await.expect("the stranger's task");
    let (wrong, waited) = (
        wrong.load(Ordering::Relaxed),
        waited.load(Ordering::Relaxed),
    );
    println!(
        "{seconds} s: the farmer signed in {signed_in} of {tries} times; the stranger made \
         {wrong} wrong guesses and was told to wait {waited} times"
    );
    assert_eq!(signed_in, tries);
    assert!(tries >= seconds / 6, "{tries}");
    assert!(wrong >= 6 && waited > 0, "the stranger reached the lockout");
    assert_eq!(
        without.status,
        StatusCode::TOO_MANY_REQUESTS,
        "without a device cookie the account waits"
    );
}

#[tokio::test]
async fn a_device_cookie_that_guesses_wrong_too_often_is_locked_and_its_user_is_not() {
    let server = Server::start().await;
    user(&server, "farmer", "operator").await;
    let client = bare();
    let device = api_sign_in(&client, &server, PASSWORD, None, None)
        .await
        .device
        .expect("a device cookie");
    // A stolen or forgotten browser guessing with the cookie gets 5 free guesses, then
    // waits: the right password too is then refused through this cookie.
    for n in 0..5 {
        let guess = format!("guess-{n}");
        let wrong = api_sign_in(&client, &server, &guess, Some(&device), None).await;
        assert_eq!(wrong.status, StatusCode::UNAUTHORIZED, "guess {n}");
    }
    let sixth = api_sign_in(&client, &server, "guess-5", Some(&device), None).await;
    assert_eq!(sixth.status, StatusCode::UNAUTHORIZED);
    let right = api_sign_in(&client, &server, PASSWORD, Some(&device), None).await;
    assert_eq!(
        right.status,
        StatusCode::TOO_MANY_REQUESTS,
        "the cookie is locked"
    );
    // Its guesses were not counted against the account: the user signs in elsewhere.
    let elsewhere = api_sign_in(&bare(), &server, PASSWORD, None, None).await;
    assert_eq!(elsewhere.status, StatusCode::OK);
    // A cookie changed by hand is no device cookie: it buys no budget of its own.
    let forged = format!("{}0", device.trim_end_matches(|c| c != '.'));
    let locked = api_sign_in(&client, &server, "guess-6", Some(&forged), None).await;
    assert_eq!(
        locked.status,
        StatusCode::UNAUTHORIZED,
        "counted as anyone's"
    );
}

#[tokio::test]
async fn every_server_on_one_database_counts_the_same_wrong_guesses_and_takes_the_others_forms() {
    let postgres = Postgres::start();
    let url = postgres.database().await;
    let (a, b) = tokio::join!(
        Server::start_on_database(&url),
        Server::start_on_database(&url)
    );
    user(&a, "farmer", "operator").await;
    let client = bare();
    // The sign-in page from server A, posted to server B (round robin, no stickiness).
    let (cookie, csrf) = login_form(&client, &a).await;
    let (location, session) = post_form(&client, &b, &cookie, &csrf, PASSWORD, &[]).await;
    assert_eq!(
        location, "/password?next=/fields",
        "signed in on B with A's form"
    );
    let session = session.expect("a session cookie");
    assert_eq!(whose(&a, &session).await.as_deref(), Some("farmer"));
    // The form, once used on B, is used on A too.
    let (location, _) = post_form(&client, &a, &cookie, &csrf, PASSWORD, &[]).await;
    assert!(location.contains("error=expired"), "{location}");
    // Six wrong guesses spread over both servers make the next wait on either.
    for n in 0..6 {
        let server = if n % 2 == 0 { &a } else { &b };
        let guess = api_sign_in(&client, server, &format!("guess-{n}"), None, None).await;
        assert_eq!(guess.status, StatusCode::UNAUTHORIZED, "guess {n}");
    }
    for server in [&a, &b] {
        let right = api_sign_in(&client, server, PASSWORD, None, None).await;
        assert_eq!(right.status, StatusCode::TOO_MANY_REQUESTS);
    }
}

#[tokio::test]
async fn a_sign_in_form_works_once_and_only_from_this_sites_own_pages() {
    let server = Server::start().await;
    user(&server, "farmer", "operator").await;
    let client = bare();
    // A wrong password spends the form: the same token then signs in nobody, right
    // password or not — a token fetched once cannot be replayed into a victim's browser.
    let (cookie, csrf) = login_form(&client, &server).await;
    let (location, _) = post_form(&client, &server, &cookie, &csrf, "wrong-one", &[]).await;
    assert!(location.contains("error=wrong"), "{location}");
    let (location, session) = post_form(&client, &server, &cookie, &csrf, PASSWORD, &[]).await;
    assert!(location.contains("error=expired"), "{location}");
    assert!(session.is_none());
    // Another site's page posting a form it fetched itself is refused, whatever it says.
    let evil = [
        [
            ("origin", "http://evil.example"),
            ("sec-fetch-site", "cross-site"),
        ],
        [("origin", "null"), ("sec-fetch-site", "cross-site")],
        [("origin", &server.base), ("sec-fetch-site", "same-site")],
    ];
    for headers in &evil {
        let (cookie, csrf) = login_form(&client, &server).await;
        let (location, session) =
            post_form(&client, &server, &cookie, &csrf, PASSWORD, headers).await;
        assert_eq!(location, "status 403 Forbidden", "{headers:?}");
        assert!(session.is_none());
    }
    let api = client
        .post(format!("{}/api/v1/session", server.base))
        .header("origin", "http://evil.example")
        .json(&json!({"username": "farmer", "password": PASSWORD}))
        .send()
        .await
        .expect("answer");
    assert_eq!(api.status(), StatusCode::FORBIDDEN, "the API's sign-in too");
    // The site's own page, as a browser posts it, signs in.
    let (cookie, csrf) = login_form(&client, &server).await;
    let own = [
        ("origin", server.base.as_str()),
        ("sec-fetch-site", "same-origin"),
    ];
    let (location, session) = post_form(&client, &server, &cookie, &csrf, PASSWORD, &own).await;
    assert_eq!(location, "/password?next=/fields");
    assert_eq!(
        whose(&server, &session.expect("a session"))
            .await
            .as_deref(),
        Some("farmer")
    );
}

#[tokio::test]
async fn two_session_cookies_in_one_request_open_no_session() {
    let server = Server::start().await;
    user(&server, "farmer", "operator").await;
    // A stranger signs in as themself and tosses their session cookie into the farmer's
    // browser beside the farmer's own: which one a browser sends first is its choice.
    let (status, body) = send(
        server
            .admin(Method::POST, "/api/v1/users")
            .json(&json!({"username": "stranger", "password": PASSWORD, "role": "viewer"})),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    let session_of = |name: &'static str| {
        let client = bare();
        let base = server.base.clone();
        async move {
            let response = client
                .post(format!("{base}/api/v1/session"))
                .json(&json!({"username": name, "password": PASSWORD}))
                .send()
                .await
                .expect("answer");
            set_cookie(&response, "wheelgrid_session").expect("a session")
        }
    };
    let farmers = session_of("farmer").await;
    let strangers = session_of("stranger").await;
    assert_eq!(whose(&server, &farmers).await.as_deref(), Some("farmer"));
    assert_eq!(
        whose(&server, &strangers).await.as_deref(),
        Some("stranger")
    );
    for both in [
        format!("{strangers}; {farmers}"),
        format!("{farmers}; {strangers}"),
    ] {
        assert_eq!(whose(&server, &both).await, None, "{both}");
        let page = bare()
            .get(format!("{}/fields", server.base))
            .header("cookie", &both)
            .send()
            .await
            .expect("answer");
        assert_eq!(page.status(), StatusCode::SEE_OTHER);
        assert!(
            page.headers()["location"]
                .to_str()
                .expect("text")
                .starts_with("/login"),
            "the pages ask to sign in"
        );
    }
}

#[tokio::test]
async fn behind_a_proxy_a_peer_that_is_not_the_proxy_is_counted_as_itself() {
    // The proxy is configured at another address: these requests, from 127.0.0.1, do not
    // come through it, and what they put in X-Forwarded-For must not be believed.
    let server = Server::start_with_env(&[
        ("WHEELGRID_BEHIND_TLS_PROXY", "1"),
        ("WHEELGRID_TRUSTED_PROXIES", "192.0.2.10"),
    ])
    .await;
    let client = bare();
    let guess = |i: usize| {
        client
            .post(format!("{}/api/v1/session", server.base))
            .header("x-forwarded-for", format!("198.51.100.{i}"))
            .json(&json!({"username": format!("name-{i}"), "password": "not-it-at-all"}))
            .send()
    };
    // Eleven wrong guesses, each claiming another address: all are 127.0.0.1's, whose
    // eleventh earned a wait.
    for i in 0..11 {
        let status = guess(i).await.expect("answer").status();
        assert_eq!(status, StatusCode::UNAUTHORIZED, "guess {i}");
    }
    let status = guess(11).await.expect("answer").status();
    assert_eq!(
        status,
        StatusCode::TOO_MANY_REQUESTS,
        "a made-up address buys no guesses"
    );
}

#[tokio::test]
async fn a_flood_from_200_addresses_lets_the_user_with_a_device_cookie_in_every_time() {
    let server = Server::start_with_env(&[("WHEELGRID_BEHIND_TLS_PROXY", "1")]).await;
    user(&server, "farmer", "operator").await;
    let client = bare();
    let home = Some("10.1.1.1");
    let first = api_sign_in(&client, &server, PASSWORD, None, home).await;
    assert_eq!(first.status, StatusCode::OK);
    let mut device = first.device.expect("a device cookie");
    assert!(device.starts_with("__Host-wheelgrid_device="), "{device}");
    // 200 addresses guess wrong at the farmer's account as fast as they are answered.
    let stop = Arc::new(AtomicBool::new(false));
    let guesses = Arc::new(AtomicU64::new(0));
    let flood: Vec<_> = (0..200)
        .map(|i| {
            let (stop, guesses) = (stop.clone(), guesses.clone());
            let (client, base) = (bare(), server.base.clone());
            tokio::spawn(async move {
                let from = format!("198.51.{}.{}", 100 + i / 100, i % 100);
                while !stop.load(Ordering::Relaxed) {
                    let _ = client
                        .post(format!("{base}/api/v1/session"))
                        .header("x-forwarded-for", &from)
                        .json(&json!({"username": "farmer", "password": "a-wrong-guess"}))
                        .send()
                        .await;
                    guesses.fetch_add(1, Ordering::Relaxed);
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            })
        })
        .collect();
    tokio::time::sleep(Duration::from_secs(2)).await;
    let (mut with_cookie, mut without) = (0, 0);
    for _ in 0..10 {
        let answer = api_sign_in(&client, &server, PASSWORD, Some(&device), home).await;
        if answer.status == StatusCode::OK {
            with_cookie += 1;
            device = answer.device.expect("a fresh device cookie");
        }
        let plain = api_sign_in(&bare(), &server, PASSWORD, None, Some("10.1.1.2")).await;
        if plain.status == StatusCode::OK {
            without += 1;
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    stop.store(true, Ordering::Relaxed);
    for task in flood {
        task.await.expect("a flood task");
    }
    println!(
        "flood from 200 addresses ({} guesses): with the device cookie {with_cookie} of 10 \
         signed in, without it {without} of 10",
        guesses.load(Ordering::Relaxed)
    );
    assert_eq!(with_cookie, 10);
}

#[tokio::test]
async fn an_administrators_session_keeps_the_office_idle_time_on_a_cab_page() {
    // Six seconds for the office, an hour for the cab.
    let server = Server::start_with_env(&[
        ("WHEELGRID_IDLE_MINUTES", "0.1"),
        ("WHEELGRID_CAB_IDLE_MINUTES", "60"),
    ])
    .await;
    let seeded = server.seed_job(0.038).await;
    let cab = format!("{}/jobs/{}/cab", server.base, seeded.job_id);
    // Each opens the cab page right after signing in (and changing the one-time
    // password), while the session is fresh.
    let mut clients = Vec::new();
    for (name, role) in [("driver", "operator"), ("boss", "admin")] {
        let (client, _) = server.signed_in(name, role).await;
        let page = client.get(&cab).send().await.expect("answer");
        assert!(
            page.url().path().ends_with("/cab"),
            "{name}: {}",
            page.url()
        );
        clients.push(client);
    }
    let (driver, admin) = (&clients[0], &clients[1]);
    let me = |client: &reqwest::Client| {
        let request = client.get(format!("{}/api/v1/me", server.base)).send();
        async move { request.await.expect("answer").status() }
    };
    let opened = Instant::now();
    while me(admin).await == StatusCode::OK {
        assert!(
            opened.elapsed() < Duration::from_secs(60),
            "the administrator's session outlived the office's idle time by far"
        );
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    assert_eq!(
        me(driver).await,
        StatusCode::OK,
        "the driver's keeps the cab's"
    );
}
