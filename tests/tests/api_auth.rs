//! Who may do what, route by route, as published in the OpenAPI document.

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use wheelgrid_tests::{Server, send};

/// Every operation of the published document: `(method, path with ids filled, access)`.
async fn operations(server: &Server) -> Vec<(Method, String, String)> {
    let (status, doc) = send(server.anonymous(Method::GET, "/api/v1/openapi.json")).await;
    assert_eq!(status, StatusCode::OK);
    let mut ops = Vec::new();
    for (path, item) in doc["paths"].as_object().expect("paths") {
        for (method, op) in item.as_object().expect("operations") {
            let method =
                Method::from_bytes(method.to_ascii_uppercase().as_bytes()).expect("a method");
            let access = op["x-access"].as_str().expect("x-access").to_string();
            ops.push((method, path.replace("{id}", "999999"), access));
        }
    }
    ops
}

/// A body the route would accept in shape, so a refusal cannot be about the body.
fn body_for(path: &str) -> Value {
    match path {
        "/api/v1/fields" | "/api/v1/fields/999999" => wheelgrid_tests::north_12(),
        "/api/v1/implements" | "/api/v1/implements/999999" => wheelgrid_tests::paper_implement(),
        _ => json!({}),
    }
}

#[tokio::test]
async fn every_route_refuses_a_missing_token_a_device_token_and_a_viewer_writing() {
    let server = Server::start().await;
    let viewer = server.user_token("vera", "viewer").await;
    let operator = server.user_token("otto", "operator").await;
    let (_, device_token) = server.device("cab-pi").await;
    let ops = operations(&server).await;
    assert!(
        ops.len() >= 30,
        "the document lists {} operations",
        ops.len()
    );
    for (method, path, access) in &ops {
        // The bridge endpoint takes only device tokens; live_protocol.rs tests it.
        if access == "public" || access == "device" {
            continue;
        }
        let what = format!("{method} {path}");
        let (status, body) =
            send(server.anonymous(method.clone(), path).json(&body_for(path))).await;
        assert_eq!(
            status,
            StatusCode::UNAUTHORIZED,
            "{what} without a token: {body}"
        );
        assert_eq!(body["error"]["code"], "unauthorized", "{what}");
        let (status, body) = send(
            server
                .as_token(method.clone(), path, &device_token)
                .json(&body_for(path)),
        )
        .await;
        assert_eq!(
            status,
            StatusCode::UNAUTHORIZED,
            "{what} with a device token: {body}"
        );
        // The same words as for no token at all: the answer does not tell a device
        // token from a made-up one.
        assert_eq!(
            body["error"]["message"],
            "not signed in: sign in, or send 'Authorization: Bearer <api token>'",
            "{what}: {body}"
        );
        let (status, _) = send(
            server
                .as_token(method.clone(), path, "wgu_not-a-real-token")
                .json(&body_for(path)),
        )
        .await;
        assert_eq!(
            status,
            StatusCode::UNAUTHORIZED,
            "{what} with an unknown token"
        );
        let viewer_may = access == "viewer" || access == "anyone";
        let (status, body) = send(
            server
                .as_token(method.clone(), path, &viewer)
                .json(&body_for(path)),
        )
        .await;
        if viewer_may {
            assert_ne!(
                status,
                StatusCode::FORBIDDEN,
                "{what} is open to a viewer: {body}"
            );
        } else {
            assert_eq!(status, StatusCode::FORBIDDEN, "{what} as a viewer: {body}");
        }
        if *method != Method::GET {
            assert!(
                access != "viewer" || path.contains("/tokens"),
                "{what}: only one's own tokens are a viewer's to write"
            );
        }
        let (status, body) = send(
            server
                .as_token(method.clone(), path, &operator)
                .json(&body_for(path)),
        )
        .await;
        if access == "admin" {
            assert_eq!(
                status,
                StatusCode::FORBIDDEN,
                "{what} as an operator: {body}"
            );
        } else {
            assert_ne!(
                status,
                StatusCode::FORBIDDEN,
                "{what} is open to an operator: {body}"
            );
        }
    }
}

#[tokio::test]
async fn every_documented_route_exists_and_every_unknown_one_is_a_json_404() {
    let server = Server::start().await;
    for (method, path, _) in operations(&server).await {
        let (status, body) = send(server.admin(method.clone(), &path).json(&body_for(&path))).await;
        assert_ne!(status, StatusCode::METHOD_NOT_ALLOWED, "{method} {path}");
        let route_missing = status == StatusCode::NOT_FOUND
            && body["error"]["message"]
                .as_str()
                .unwrap_or("")
                .contains("no such API route");
        assert!(
            !route_missing,
            "{method} {path} is documented but not served"
        );
    }
    let (status, body) = send(server.admin(Method::GET, "/api/v1/nothing-here")).await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    assert_eq!(body["error"]["code"], "not_found");
    let (status, body) = send(server.admin(Method::PATCH, "/api/v1/fields")).await;
    assert_eq!(status, StatusCode::METHOD_NOT_ALLOWED);
    assert_eq!(body["error"]["code"], "method_not_allowed");
}

#[tokio::test]
async fn health_needs_no_credentials() {
    let server = Server::start().await;
    let (status, body) = send(server.anonymous(Method::GET, "/healthz")).await;
    assert_eq!(
        (status, body),
        (
            StatusCode::OK,
            json!({"status": "ok", "storage_full": false})
        )
    );
}

#[tokio::test]
async fn a_first_start_prints_a_one_time_password_that_must_be_changed() {
    let server = Server::start_without_bootstrap().await;
    let password = server
        .first_password
        .clone()
        .expect("the first start prints a password");
    let client = reqwest::Client::builder()
        .cookie_store(true)
        .build()
        .expect("client");
    let url = |p: &str| format!("{}{p}", server.base);
    let (status, _) = send(
        client
            .post(url("/api/v1/session"))
            .json(&json!({"username": "admin", "password": "wrong-password"})),
    )
    .await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    let response = client
        .post(url("/api/v1/session"))
        .json(&json!({"username": "admin", "password": password}))
        .send()
        .await
        .expect("sign in");
    let cookie = response
        .headers()
        .get("set-cookie")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    assert!(
        cookie.contains("HttpOnly") && cookie.contains("SameSite=Strict"),
        "{cookie}"
    );
    let session: Value = response.json().await.expect("json");
    assert_eq!(session["must_change_password"], true);
    let csrf = session["csrf_token"].as_str().expect("csrf").to_string();
    // Until the password is changed, only the session routes answer.
    let (status, body) = send(client.get(url("/api/v1/fields"))).await;
    assert_eq!(status, StatusCode::FORBIDDEN, "{body}");
    assert!(
        body["error"]["message"]
            .as_str()
            .unwrap_or("")
            .contains("one-time password")
    );
    // A change without the CSRF token is refused.
    let change = json!({"current_password": password, "new_password": "a-new-password-1"});
    let (status, _) = send(client.post(url("/api/v1/session/password")).json(&change)).await;
    assert_eq!(status, StatusCode::FORBIDDEN);
    let (status, body) = send(
        client
            .post(url("/api/v1/session/password"))
            .header("x-csrf-token", &csrf)
            .json(&json!({"current_password": password, "new_password": "short"})),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(body["error"]["details"][0]["field"], "new_password");
    let (status, body) = send(
        client
            .post(url("/api/v1/session/password"))
            .header("x-csrf-token", &csrf)
            .json(&change),
    )
    .await;
    assert_eq!(status, StatusCode::NO_CONTENT, "{body}");
    let (status, _) = send(client.get(url("/api/v1/fields"))).await;
    assert_eq!(status, StatusCode::OK);
    // Writes in a session need the CSRF token.
    let (status, _) = send(
        client
            .post(url("/api/v1/fields"))
            .json(&wheelgrid_tests::north_12()),
    )
    .await;
    assert_eq!(status, StatusCode::FORBIDDEN);
    let (status, _) = send(
        client
            .post(url("/api/v1/fields"))
            .header("x-csrf-token", &csrf)
            .json(&wheelgrid_tests::north_12()),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED);
    // Sign out: the cookie no longer opens anything.
    let (status, _) = send(
        client
            .delete(url("/api/v1/session"))
            .header("x-csrf-token", &csrf),
    )
    .await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    let (status, _) = send(client.get(url("/api/v1/fields"))).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    // The old password no longer works, the new one does.
    let (status, _) = send(
        client
            .post(url("/api/v1/session"))
            .json(&json!({"username": "admin", "password": password})),
    )
    .await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    let (status, _) = send(
        client
            .post(url("/api/v1/session"))
            .json(&json!({"username": "admin", "password": "a-new-password-1"})),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
}

#[tokio::test]
async fn revoked_tokens_stop_working() {
    let server = Server::start().await;
    let token = server.user_token("otto", "operator").await;
    let (status, tokens) = send(server.as_token(Method::GET, "/api/v1/tokens", &token)).await;
    assert_eq!(status, StatusCode::OK);
    let id = tokens[0]["id"].as_i64().expect("id");
    assert!(
        tokens[0].get("token").is_none(),
        "a listed token never shows its secret"
    );
    let (status, _) =
        send(server.as_token(Method::DELETE, &format!("/api/v1/tokens/{id}"), &token)).await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    let (status, _) = send(server.as_token(Method::GET, "/api/v1/fields", &token)).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    // A revoked device token is refused by the bridge's authentication as well as the API's.
    let (device, device_token) = server.device("cab-pi").await;
    let (status, _) =
        send(server.admin(Method::DELETE, &format!("/api/v1/devices/{device}"))).await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    let (status, devices) = send(server.admin(Method::GET, "/api/v1/devices")).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(devices[0]["revoked"], true);
    assert!(devices[0].get("token").is_none());
    let (status, _) = send(server.as_token(Method::GET, "/api/v1/fields", &device_token)).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
}

#[tokio::test]
async fn the_last_administrator_cannot_be_removed_or_demoted() {
    let server = Server::start_without_bootstrap().await;
    let _ = server.first_password.clone().expect("first admin");
    drop(server);
    let server = Server::start().await;
    let admin_token = server.user_token("ada", "admin").await;
    let (_, users) = send(server.as_token(Method::GET, "/api/v1/users", &admin_token)).await;
    let ada = users
        .as_array()
        .expect("users")
        .iter()
        .find(|u| u["username"] == "ada")
        .expect("ada")["id"]
        .as_i64()
        .expect("id");
    let (status, body) = send(
        server
            .as_token(Method::PUT, &format!("/api/v1/users/{ada}"), &admin_token)
            .json(&json!({"role": "viewer"})),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    let (status, _) = send(server.as_token(
        Method::DELETE,
        &format!("/api/v1/users/{ada}"),
        &admin_token,
    ))
    .await;
    assert_eq!(status, StatusCode::CONFLICT);
    let (status, _) = send(
        server
            .admin(Method::POST, "/api/v1/users")
            .json(&json!({"username": "ada", "password": "long-enough-pw", "role": "viewer"})),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "names are unique");
}
