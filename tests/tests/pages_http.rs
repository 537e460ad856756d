//! The pages over plain HTTP: who may see them, sign-in and its CSRF, and that a viewer
//! is offered nothing that would change anything.

use reqwest::{Method, StatusCode, redirect};
use serde_json::json;
use wheelgrid_tests::{Server, send};

fn browser() -> reqwest::Client {
    reqwest::Client::builder()
        .cookie_store(true)
        .redirect(redirect::Policy::none())
        .build()
        .expect("client")
}

/// Signs in through the sign-in form, as a browser does; answers the client.
async fn sign_in(server: &Server, username: &str, password: &str) -> reqwest::Client {
    let client = browser();
    let form = client
        .get(format!("{}/login", server.base))
        .send()
        .await
        .expect("form")
        .text()
        .await
        .expect("html");
    let csrf = form
        .split("name=\"csrf\" value=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .expect("a csrf field")
        .to_string();
    let response = client
        .post(format!("{}/login", server.base))
        .form(&[
            ("username", username),
            ("password", password),
            ("csrf", &csrf),
            ("next", "/fields"),
        ])
        .send()
        .await
        .expect("sign in");
    assert_eq!(response.status(), StatusCode::SEE_OTHER);
    client
}

#[tokio::test]
async fn every_page_needs_a_session_and_sends_others_to_sign_in() {
    let server = Server::start().await;
    let client = browser();
    for path in [
        "/",
        "/fields",
        "/fields/new",
        "/implements",
        "/devices",
        "/calibrations",
        "/jobs",
        "/jobs/1",
        "/jobs/1/cab",
        "/jobs/1/report",
        "/calibrations/1/errors.svg",
    ] {
        let response = client
            .get(format!("{}{path}", server.base))
            .send()
            .await
            .expect("answer");
        assert_eq!(response.status(), StatusCode::SEE_OTHER, "{path}");
        let location = response.headers()["location"].to_str().expect("location");
        assert!(location.starts_with("/login?next="), "{path} -> {location}");
    }
    // A bearer token is for the API, not the pages.
    let response = server.admin(Method::GET, "/").send().await.expect("answer");
    assert!(
        response.url().path().starts_with("/login") || response.status() == StatusCode::SEE_OTHER
    );
    // Static files and the sign-in page are open.
    let css = client
        .get(format!("{}/static/app.css", server.base))
        .send()
        .await
        .expect("css");
    assert_eq!(css.status(), StatusCode::OK);
    assert_eq!(css.headers()["content-type"], "text/css; charset=utf-8");
}

#[tokio::test]
async fn sign_in_checks_its_csrf_cookie_and_a_stale_form_is_refused() {
    let server = Server::start().await;
    let (status, _) = send(
        server
            .admin(Method::POST, "/api/v1/users")
            .json(&json!({"username": "vera", "password": "a-long-password-1", "role": "viewer"})),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED);
    // A forged form (no matching cookie) does not sign in.
    let response = browser()
        .post(format!("{}/login", server.base))
        .form(&[
            ("username", "vera"),
            ("password", "a-long-password-1"),
            ("csrf", "forged"),
            ("next", "/"),
        ])
        .send()
        .await
        .expect("answer");
    assert!(
        response.headers()["location"]
            .to_str()
            .expect("location")
            .contains("error=expired")
    );
    assert!(
        response.headers().get("set-cookie").is_none(),
        "no session for a forged form"
    );
    // The real form does; the one-time password leads to the password page first.
    let client = sign_in(&server, "vera", "a-long-password-1").await;
    let response = client
        .get(format!("{}/fields", server.base))
        .send()
        .await
        .expect("answer");
    assert_eq!(response.headers()["location"], "/password");
    // Signing out needs the session's CSRF token.
    let response = client
        .post(format!("{}/logout", server.base))
        .form(&[("csrf", "wrong")])
        .send()
        .await
        .expect("answer");
    assert_eq!(response.status(), StatusCode::FORBIDDEN);
}

#[tokio::test]
async fn a_viewer_sees_everything_and_is_offered_no_change() {
    let server = Server::start().await;
    let _ = server.user_token("vera", "viewer").await;
    send(
        server
            .admin(Method::POST, "/api/v1/fields")
            .json(&wheelgrid_tests::north_12()),
    )
    .await;
    send(
        server
            .admin(Method::POST, "/api/v1/implements")
            .json(&wheelgrid_tests::paper_implement()),
    )
    .await;
    let client = sign_in(&server, "vera", "another-long-password").await;
    for (path, must_show, must_not_show) in [
        ("/fields", "North 12", "New field"),
        ("/fields/1", "Prescription", "Upload"),
        ("/implements", "2BFJ-6", "Add implement"),
        ("/devices", "Device", "Register"),
        ("/calibrations", "Run", "Create"),
        ("/jobs", "Job", "Start a job"),
    ] {
        let response = client
            .get(format!("{}{path}", server.base))
            .send()
            .await
            .expect("answer");
        assert_eq!(response.status(), StatusCode::OK, "{path}");
        let html = response.text().await.expect("html");
        assert!(html.contains(must_show), "{path} shows {must_show}");
        assert!(
            !html.contains(must_not_show),
            "{path} offers a viewer '{must_not_show}'"
        );
    }
    let response = client
        .get(format!("{}/fields/new", server.base))
        .send()
        .await
        .expect("answer");
    assert_eq!(response.status(), StatusCode::FORBIDDEN);
    let response = client
        .get(format!("{}/fields/99", server.base))
        .send()
        .await
        .expect("answer");
    assert_eq!(response.status(), StatusCode::NOT_FOUND);
    assert!(
        response
            .text()
            .await
            .expect("html")
            .contains("no field with id 99")
    );
}
