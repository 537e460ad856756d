//! The REST API, version 1: one table of every route, from which both the router and the
//! OpenAPI document are built.
//!
//! Keeping the routes in [`ROUTES`] makes the two facts a reviewer must check visible in
//! one place: who may call each route (its [`Access`]), and that the published OpenAPI
//! document lists exactly the routes that exist.

pub mod bridge;
pub mod calibrations;
pub mod devices;
pub mod fields;
pub mod implements;
pub mod jobs;
pub mod prescriptions;
pub mod users;

use crate::auth::{Access, Role, authorize_layer};
use crate::error::AppError;
use crate::state::AppState;
use axum::Router;
use axum::http::Method;
use axum::middleware::from_fn_with_state;
use axum::routing::{MethodRouter, delete, get, post, put};

/// One route of the API.
#[derive(Debug, Clone, Copy)]
pub struct Route {
    /// HTTP method.
    pub method: Verb,
    /// Path, with `{id}` for the numeric id.
    pub path: &'static str,
    /// Who may call it.
    pub access: Access,
    /// What it does, for the OpenAPI document.
    pub summary: &'static str,
    /// The OpenAPI tag.
    pub tag: &'static str,
    /// The request body's schema, if it takes one.
    pub body: Option<&'static str>,
    /// The success status and the response's schema (`None` for no body).
    pub answer: (u16, Option<&'static str>),
}

/// The HTTP methods the API uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verb {
    /// GET
    GET,
    /// POST
    POST,
    /// PUT
    PUT,
    /// DELETE
    DELETE,
}

impl Verb {
    /// The method's name.
    pub fn as_str(self) -> &'static str {
        match self {
            Verb::GET => "GET",
            Verb::POST => "POST",
            Verb::PUT => "PUT",
            Verb::DELETE => "DELETE",
        }
    }

    /// The method as `http` has it.
    pub fn method(self) -> Method {
        match self {
            Verb::GET => Method::GET,
            Verb::POST => Method::POST,
            Verb::PUT => Method::PUT,
            Verb::DELETE => Method::DELETE,
        }
    }
}

const VIEW: Access = Access::Role(Role::Viewer);
const WORK: Access = Access::Role(Role::Operator);
const ADMIN: Access = Access::Role(Role::Admin);

macro_rules! route {
    ($method:ident $path:literal, $access:expr, $tag:literal, $summary:literal, $body:expr, $status:literal, $answer:expr) => {
        Route {
            method: Verb::$method,
            path: $path,
            access: $access,
            summary: $summary,
            tag: $tag,
            body: $body,
            answer: ($status, $answer),
        }
    };
}

/// Every route of the API.
pub const ROUTES: &[Route] = &[
    route!(GET "/healthz", Access::Public, "server", "200 once the database is ready", None, 200, Some("Health")),
    route!(GET "/api/v1/openapi.json", Access::Public, "server", "This document", None, 200, None),
    route!(POST "/api/v1/session", Access::Public, "users", "Sign in; sets the session cookie", Some("Login"), 200, Some("Session")),
    route!(DELETE "/api/v1/session", Access::Anyone, "users", "Sign out", None, 204, None),
    route!(POST "/api/v1/session/password", Access::Anyone, "users", "Change one's own password", Some("PasswordChange"), 204, None),
    route!(GET "/api/v1/me", Access::Anyone, "users", "Who the credential belongs to", None, 200, Some("Me")),
    route!(GET "/api/v1/users", ADMIN, "users", "List users", None, 200, Some("User[]")),
    route!(POST "/api/v1/users", ADMIN, "users", "Add a user with a one-time password", Some("NewUser"), 201, Some("User")),
    route!(GET "/api/v1/users/{id}", ADMIN, "users", "One user", None, 200, Some("User")),
    route!(PUT "/api/v1/users/{id}", ADMIN, "users", "Change a user's role or set a one-time password", Some("UserChange"), 200, Some("User")),
    route!(DELETE "/api/v1/users/{id}", ADMIN, "users", "Remove a user with their tokens and sessions", None, 204, None),
    route!(GET "/api/v1/tokens", VIEW, "users", "The caller's API tokens", None, 200, Some("Token[]")),
    route!(POST "/api/v1/tokens", VIEW, "users", "A new API token for the caller (shown once)", Some("NewToken"), 201, Some("Token")),
    route!(DELETE "/api/v1/tokens/{id}", VIEW, "users", "Revoke an API token", None, 204, None),
    route!(GET "/api/v1/fields", VIEW, "fields", "List fields", None, 200, Some("Field[]")),
    route!(POST "/api/v1/fields", WORK, "fields", "Add a field", Some("FieldInput"), 201, Some("Field")),
    route!(GET "/api/v1/fields/{id}", VIEW, "fields", "One field", None, 200, Some("Field")),
    route!(PUT "/api/v1/fields/{id}", WORK, "fields", "Replace a field (409 if its grid change would orphan a prescription)", Some("FieldInput"), 200, Some("Field")),
    route!(DELETE "/api/v1/fields/{id}", WORK, "fields", "Remove a field and its prescription", None, 204, None),
    route!(PUT "/api/v1/fields/{id}/prescription", WORK, "prescriptions", "Upload a prescription: text/csv, application/json or application/geo+json", Some("PrescriptionUpload"), 200, Some("PrescriptionAnswer")),
    route!(GET "/api/v1/fields/{id}/prescription", VIEW, "prescriptions", "The prescription in its JSON upload form (?format=csv for CSV)", None, 200, Some("Prescription")),
    route!(GET "/api/v1/fields/{id}/prescription/summary", VIEW, "prescriptions", "Cells, rates and total product of the prescription", None, 200, Some("PrescriptionSummary")),
    route!(DELETE "/api/v1/fields/{id}/prescription", WORK, "prescriptions", "Remove the prescription", None, 204, None),
    route!(GET "/api/v1/implements", VIEW, "implements", "List implements", None, 200, Some("Implement[]")),
    route!(POST "/api/v1/implements", WORK, "implements", "Add an implement", Some("ImplementInput"), 201, Some("Implement")),
    route!(GET "/api/v1/implements/{id}", VIEW, "implements", "One implement", None, 200, Some("Implement")),
    route!(PUT "/api/v1/implements/{id}", WORK, "implements", "Replace an implement (409 if calibrations were measured with its wheel and sensors)", Some("ImplementInput"), 200, Some("Implement")),
    route!(DELETE "/api/v1/implements/{id}", WORK, "implements", "Remove an implement", None, 204, None),
    route!(GET "/api/v1/devices", VIEW, "devices", "List devices (bridges)", None, 200, Some("Device[]")),
    route!(POST "/api/v1/devices", ADMIN, "devices", "Register a device; the answer holds its token, shown once", Some("NewDevice"), 201, Some("Device")),
    route!(GET "/api/v1/devices/{id}", VIEW, "devices", "One device", None, 200, Some("Device")),
    route!(DELETE "/api/v1/devices/{id}", ADMIN, "devices", "Revoke a device's token", None, 204, None),
    route!(GET "/api/v1/calibrations", VIEW, "calibrations", "List calibration and validation setups", None, 200, Some("CalibrationListItem[]")),
    route!(POST "/api/v1/calibrations", WORK, "calibrations", "Add a calibration or validation setup", Some("CalibrationInput"), 201, Some("Calibration")),
    route!(GET "/api/v1/calibrations/{id}", VIEW, "calibrations", "Per-sensor results: every pole, u, least-squares scale, warnings", None, 200, Some("Calibration")),
    route!(DELETE "/api/v1/calibrations/{id}", WORK, "calibrations", "Remove a setup and its runs", None, 204, None),
    route!(POST "/api/v1/calibrations/{id}/runs", WORK, "calibrations", "Add a run typed in by hand", Some("Run"), 201, Some("Calibration")),
    route!(GET "/api/v1/calibrations/{id}/capacity", VIEW, "calibrations", "The row length the calibration supports for a cell length and tolerance", None, 200, Some("Capacity")),
    route!(POST "/api/v1/calibrations/{id}/attach", WORK, "calibrations", "Record a run live: each marker key from the device is the next pole", Some("Attach"), 200, Some("Calibration")),
    route!(POST "/api/v1/calibrations/{id}/detach", WORK, "calibrations", "End the live run and store it", None, 200, Some("Calibration")),
    route!(GET "/api/v1/bridge", Access::Device, "bridge", "The bridge's WebSocket (protocol 1, docs/bridge-protocol.md)", None, 101, None),
    route!(GET "/api/v1/jobs", VIEW, "jobs", "List jobs", None, 200, Some("JobListItem[]")),
    route!(POST "/api/v1/jobs", WORK, "jobs", "Start a job: attaches the device", Some("JobInput"), 201, Some("Job")),
    route!(GET "/api/v1/jobs/{id}", VIEW, "jobs", "The job's live state", None, 200, Some("Job")),
    route!(POST "/api/v1/jobs/{id}/keys", WORK, "jobs", "Press a key from the office or a cab page", Some("KeyPress"), 200, Some("Job")),
    route!(POST "/api/v1/jobs/{id}/finish", WORK, "jobs", "End the job and detach the device", None, 200, Some("Job")),
    route!(POST "/api/v1/jobs/{id}/recompute", WORK, "jobs", "Recompute the as-applied record from the log with another coefficient or calibration", Some("Recompute"), 200, Some("Job")),
    route!(GET "/api/v1/jobs/{id}/as-applied", VIEW, "jobs", "Each stay in a cell while applying (?format=csv or geojson)", None, 200, Some("Stay[]")),
    route!(GET "/api/v1/jobs/{id}/live", VIEW, "jobs", "Server-sent events: the job's state on every change", None, 200, None),
];

/// The handler of a route of [`ROUTES`].
fn handler(route: &Route) -> MethodRouter<AppState> {
    use Verb as M;
    match (route.method, route.path) {
        (M::GET, "/healthz") => get(crate::health),
        (M::GET, "/api/v1/openapi.json") => get(crate::openapi::serve),
        (M::POST, "/api/v1/session") => post(users::login),
        (M::DELETE, "/api/v1/session") => delete(users::logout),
        (M::POST, "/api/v1/session/password") => post(users::password),
        (M::GET, "/api/v1/me") => get(users::me),
        (M::GET, "/api/v1/users") => get(users::list),
        (M::POST, "/api/v1/users") => post(users::create),
        (M::GET, "/api/v1/users/{id}") => get(users::get),
        (M::PUT, "/api/v1/users/{id}") => put(users::update),
        (M::DELETE, "/api/v1/users/{id}") => delete(users::delete),
        (M::GET, "/api/v1/tokens") => get(users::list_tokens),
        (M::POST, "/api/v1/tokens") => post(users::create_token),
        (M::DELETE, "/api/v1/tokens/{id}") => delete(users::revoke_token),
        (M::GET, "/api/v1/fields") => get(fields::list),
        (M::POST, "/api/v1/fields") => post(fields::create),
        (M::GET, "/api/v1/fields/{id}") => get(fields::get),
        (M::PUT, "/api/v1/fields/{id}") => put(fields::update),
        (M::DELETE, "/api/v1/fields/{id}") => delete(fields::delete),
        (M::PUT, "/api/v1/fields/{id}/prescription") => put(prescriptions::put),
        (M::GET, "/api/v1/fields/{id}/prescription") => get(prescriptions::get),
        (M::GET, "/api/v1/fields/{id}/prescription/summary") => get(prescriptions::summary),
        (M::DELETE, "/api/v1/fields/{id}/prescription") => delete(prescriptions::delete),
        (M::GET, "/api/v1/implements") => get(implements::list),
        (M::POST, "/api/v1/implements") => post(implements::create),
        (M::GET, "/api/v1/implements/{id}") => get(implements::get),
        (M::PUT, "/api/v1/implements/{id}") => put(implements::update),
        (M::DELETE, "/api/v1/implements/{id}") => delete(implements::delete),
        (M::GET, "/api/v1/devices") => get(devices::list),
        (M::POST, "/api/v1/devices") => post(devices::create),
        (M::GET, "/api/v1/devices/{id}") => get(devices::get),
        (M::DELETE, "/api/v1/devices/{id}") => delete(devices::revoke),
        (M::GET, "/api/v1/calibrations") => get(calibrations::list),
        (M::POST, "/api/v1/calibrations") => post(calibrations::create),
        (M::GET, "/api/v1/calibrations/{id}") => get(calibrations::get),
        (M::DELETE, "/api/v1/calibrations/{id}") => delete(calibrations::delete),
        (M::POST, "/api/v1/calibrations/{id}/runs") => post(calibrations::add_run),
        (M::GET, "/api/v1/calibrations/{id}/capacity") => get(calibrations::capacity),
        (M::POST, "/api/v1/calibrations/{id}/attach") => post(calibrations::attach),
        (M::POST, "/api/v1/calibrations/{id}/detach") => post(calibrations::detach),
        (M::GET, "/api/v1/bridge") => get(bridge::connect),
        (M::GET, "/api/v1/jobs") => get(jobs::list),
        (M::POST, "/api/v1/jobs") => post(jobs::create),
        (M::GET, "/api/v1/jobs/{id}") => get(jobs::get),
        (M::POST, "/api/v1/jobs/{id}/keys") => post(jobs::key),
        (M::POST, "/api/v1/jobs/{id}/finish") => post(jobs::finish),
        (M::POST, "/api/v1/jobs/{id}/recompute") => post(jobs::recompute),
        (M::GET, "/api/v1/jobs/{id}/as-applied") => get(jobs::as_applied),
        (M::GET, "/api/v1/jobs/{id}/live") => get(jobs::live),
        (method, path) => unreachable!(
            "ROUTES lists {} {path} but no handler is wired for it",
            method.as_str()
        ),
    }
}

/// The API's routes, each behind its access rule.
pub fn router(state: &AppState) -> Router<AppState> {
    ROUTES.iter().fold(Router::new(), |router, route| {
        let endpoint = handler(route);
        let endpoint = match route.access {
            // The bridge endpoint checks its device token itself, before the upgrade.
            Access::Public | Access::Device => endpoint,
            access => {
                endpoint.route_layer(from_fn_with_state((state.clone(), access), authorize_layer))
            }
        };
        router.route(route.path, endpoint)
    })
}

/// The answer to a path the API does not have.
pub async fn not_found() -> AppError {
    AppError::NotFound("no such API route; GET /api/v1/openapi.json lists them".into())
}

/// The answer to a method a path does not take.
pub async fn method_not_allowed() -> (axum::http::StatusCode, axum::Json<serde_json::Value>) {
    (
        axum::http::StatusCode::METHOD_NOT_ALLOWED,
        axum::Json(serde_json::json!({"error": {"code": "method_not_allowed",
            "message": "this path does not take that method; GET /api/v1/openapi.json lists them", "details": []}})),
    )
}
