//! The router in process: requests through `tower::ServiceExt::oneshot`, no socket.
//!
//! What needs no real connection is checked here, where it is fast: the answers to a
//! path or a method the API lacks, that every route of `api::ROUTES` but the public ones
//! refuses a request without a credential, and that the OpenAPI document lists exactly
//! the table. The end-to-end tests in `tests/` do the rest against the real binary.

use crate::api::ROUTES;
use crate::auth::Access;
use crate::{AppState, ServerConfig};
use axum::Router;
use axum::body::Body;
use axum::http::{Method, Request, StatusCode, header};
use serde_json::{Value, json};
use tower::ServiceExt as _;

/// A server's state on a fresh database in a temporary folder.
struct App {
    state: AppState,
    // Held for the database's lifetime.
    _dir: tempfile::TempDir,
}

impl App {
    async fn start() -> App {
        let dir = tempfile::tempdir().expect("a temporary folder");
        let url = format!("sqlite://{}", dir.path().join("wheelgrid.db").display());
        // A bootstrap token, so no first administrator (and no password hash) is made.
        let config = ServerConfig {
            bootstrap_token: Some("router-test-bootstrap-token-0123456789".into()),
            ..ServerConfig::default()
        };
        let (state, _) = crate::start(&url, config).await.expect("the server starts");
        App { state, _dir: dir }
    }

    fn router(&self) -> Router {
        crate::router(self.state.clone())
    }

    /// Answers a request without a body: its status and its body as JSON.
    async fn send(&self, method: Method, path: &str) -> (StatusCode, Value) {
        let request = Request::builder()
            .method(method)
            .uri(path)
            .header("host", "localhost")
            .body(Body::empty())
            .expect("a request");
        let response = self.router().oneshot(request).await.expect("infallible");
        let status = response.status();
        let is_json = response
            .headers()
            .get(header::CONTENT_TYPE)
            .is_some_and(|v| v.as_bytes().starts_with(b"application/json"));
        let bytes = axum::body::to_bytes(response.into_body(), usize::MAX)
            .await
            .expect("the body");
        assert!(is_json, "{path} answered {status} without JSON: {bytes:?}");
        let body = serde_json::from_slice(&bytes).expect("JSON");
        (status, body)
    }

    /// Stops the log writer and closes the database, as `serve` does on shutdown.
    async fn stop(self) {
        self.state.hub.stop().await;
    }
}

/// Asserts the API's error shape with `code`.
fn assert_error(body: &Value, code: &str, what: &str) {
    let error = &body["error"];
    assert_eq!(error["code"], code, "{what}: {body}");
    assert!(
        error["message"].as_str().is_some_and(|m| !m.is_empty()),
        "{what}: {body}"
    );
    assert!(error["details"].is_array(), "{what}: {body}");
}

#[tokio::test]
async fn an_unknown_api_path_answers_404_in_the_error_shape() {
    let app = App::start().await;
    let (status, body) = app.send(Method::GET, "/api/v1/no-such-thing").await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    assert_error(&body, "not_found", "GET /api/v1/no-such-thing");
    app.stop().await;
}

#[tokio::test]
async fn a_browser_asking_for_a_page_that_is_not_there_gets_a_page() {
    let app = App::start().await;
    let request = Request::builder()
        .uri("/nope")
        .header("host", "localhost")
        .header("accept", "text/html,application/xhtml+xml,*/*;q=0.8")
        .body(Body::empty())
        .expect("a request");
    let answer = app.router().oneshot(request).await.expect("infallible");
    assert_eq!(answer.status(), StatusCode::NOT_FOUND);
    assert!(
        answer.headers()[header::CONTENT_TYPE]
            .to_str()
            .is_ok_and(|t| t.starts_with("text/html"))
    );
    let bytes = axum::body::to_bytes(answer.into_body(), usize::MAX)
        .await
        .expect("the body");
    let page = String::from_utf8_lossy(&bytes);
    assert!(page.contains(r#"<html lang="en">"#), "{page}");
    assert!(
        page.contains("<title>Error 404 · wheelgrid</title>"),
        "{page}"
    );
    assert!(page.contains("There is no page at /nope"), "{page}");
    // A script asking the same path, or the API for any path, gets the error shape.
    let (status, body) = app.send(Method::GET, "/nope").await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    assert_error(&body, "not_found", "GET /nope");
    app.stop().await;
}

#[tokio::test]
async fn a_method_a_path_does_not_take_answers_405_in_the_error_shape() {
    let app = App::start().await;
    for (method, path) in [
        (Method::PATCH, "/api/v1/fields"),
        (Method::DELETE, "/healthz"),
    ] {
        let (status, body) = app.send(method.clone(), path).await;
        let what = format!("{method} {path}");
        assert_eq!(status, StatusCode::METHOD_NOT_ALLOWED, "{what}: {body}");
        assert_error(&body, "method_not_allowed", &what);
    }
    // It names the method the path takes: a prescription is PUT, not POST.
    let request = Request::builder()
        .method(Method::POST)
        .uri("/api/v1/fields/7/prescription")
        .header("host", "localhost")
        .body(Body::empty())
        .expect("a request");
    let answer = app.router().oneshot(request).await.expect("infallible");
    assert_eq!(answer.status(), StatusCode::METHOD_NOT_ALLOWED);
    assert_eq!(answer.headers()[header::ALLOW], "PUT, GET, DELETE");
    let bytes = axum::body::to_bytes(answer.into_body(), usize::MAX)
        .await
        .expect("the body");
    let body: Value = serde_json::from_slice(&bytes).expect("JSON");
    assert_eq!(
        body["error"]["message"],
        "/api/v1/fields/7/prescription takes PUT or GET or DELETE, not POST"
    );
    app.stop().await;
}

#[tokio::test]
async fn every_route_but_the_public_ones_refuses_a_request_without_a_credential() {
    let app = App::start().await;
    let guarded: Vec<_> = ROUTES
        .iter()
        .filter(|r| r.access != Access::Public)
        .collect();
    assert!(guarded.len() >= 40, "only {} guarded routes", guarded.len());
    for route in guarded {
        let path = route.path.replace("{id}", "1");
        let what = format!("{} {path}", route.method.as_str());
        let (status, body) = app
            .send(
                Method::from_bytes(route.method.as_str().as_bytes()).expect("a method"),
                &path,
            )
            .await;
        assert_eq!(status, StatusCode::UNAUTHORIZED, "{what}: {body}");
        assert_error(&body, "unauthorized", &what);
    }
    app.stop().await;
}

#[tokio::test]
async fn healthz_answers_ok() {
    let app = App::start().await;
    let (status, body) = app.send(Method::GET, "/healthz").await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(body, json!({"status": "ok", "storage_full": false}));
    app.stop().await;
}

#[tokio::test]
async fn the_openapi_document_lists_exactly_the_route_table() {
    let app = App::start().await;
    let (status, doc) = app.send(Method::GET, "/api/v1/openapi.json").await;
    assert_eq!(status, StatusCode::OK);
    let mut listed = Vec::new();
    for (path, item) in doc["paths"].as_object().expect("paths") {
        for (method, operation) in item.as_object().expect("operations") {
            let access = operation["x-access"].as_str().expect("x-access");
            listed.push((
                method.to_ascii_uppercase(),
                path.clone(),
                access == "public",
            ));
        }
    }
    listed.sort();
    let mut table: Vec<_> = ROUTES
        .iter()
        .map(|r| {
            (
                r.method.as_str().to_string(),
                r.path.to_string(),
                r.access == Access::Public,
            )
        })
        .collect();
    table.sort();
    assert_eq!(listed, table);
    app.stop().await;
}
