//! The REST API, version 1: one table of every route, from which both the router and the
//! OpenAPI document are built.
//!
//! Keeping the routes in [`ROUTES`] makes the two facts a reviewer must check visible in
//! one place: who may call each route (its [`Access`]), and that the published OpenAPI
//! document lists exactly the routes that exist.

pub(crate) mod bridge;
pub(crate) mod calibrations;
pub(crate) mod devices;
pub(crate) mod fields;
pub(crate) mod implements;
pub(crate) mod jobs;
pub(crate) mod prescriptions;
pub(crate) mod products;
pub(crate) mod records;
pub(crate) mod users;

use crate::auth::{Access, Role, authorize_layer};
use crate::error::AppError;
use crate::state::AppState;
use axum::Router;
use axum::middleware::from_fn_with_state;
use axum::routing::{MethodFilter, MethodRouter, on};

/// One route of the API.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Route {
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
    /// The handler, for this method.
    pub handler: fn() -> MethodRouter<AppState>,
    /// The schema of its query parameters, if it takes any.
    pub query: Option<fn(&mut schemars::SchemaGenerator) -> schemars::Schema>,
}

/// The HTTP methods the API uses, spelled as a request line spells them, so the route
/// table reads like one.
#[allow(clippy::upper_case_acronyms)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Verb {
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
    pub(crate) fn as_str(self) -> &'static str {
        match self {
            Verb::GET => "GET",
            Verb::POST => "POST",
            Verb::PUT => "PUT",
            Verb::DELETE => "DELETE",
        }
    }

    /// The method as axum's router filters it.
    pub(crate) const fn filter(self) -> MethodFilter {
        match self {
            Verb::GET => MethodFilter::GET,
            Verb::POST => MethodFilter::POST,
            Verb::PUT => MethodFilter::PUT,
            Verb::DELETE => MethodFilter::DELETE,
        }
    }
}

const VIEW: Access = Access::Role(Role::Viewer);
const WORK: Access = Access::Role(Role::Operator);
const ADMIN: Access = Access::Role(Role::Admin);

macro_rules! route {
    ($method:ident $path:literal => $handler:path, $access:expr, $tag:literal, $summary:literal, $body:expr, $status:literal, $answer:expr $(, query $query:ty)?) => {
        Route {
            method: Verb::$method,
            path: $path,
            access: $access,
            summary: $summary,
            tag: $tag,
            body: $body,
            answer: ($status, $answer),
            handler: || on(Verb::$method.filter(), $handler),
            query: route!(@query $($query)?),
        }
    };
    (@query) => { None };
    (@query $query:ty) => { Some(<$query as schemars::JsonSchema>::json_schema) };
}

/// Every route of the API.
pub(crate) const ROUTES: &[Route] = &[
    route!(GET "/healthz" => crate::health, Access::Public, "server", "200 once the database is ready", None, 200, Some("Health")),
    route!(GET "/metrics" => crate::metrics::serve, VIEW, "server", "Bridges, acks, ack latency, commits, queues and storage in the Prometheus text format (OpenMetrics 1.0), for a fleet's monitoring (docs/deploy.md)", None, 200, None),
    route!(GET "/api/v1/openapi.json" => crate::openapi::serve, Access::Public, "server", "This document", None, 200, None),
    route!(POST "/api/v1/session" => users::login, Access::Public, "users", "Sign in; sets the session cookie", Some("Login"), 200, Some("Session")),
    route!(DELETE "/api/v1/session" => users::logout, Access::Anyone, "users", "Sign out", None, 204, None),
    route!(POST "/api/v1/session/password" => users::password, Access::Anyone, "users", "Change one's own password", Some("PasswordChange"), 204, None),
    route!(GET "/api/v1/me" => users::me, Access::Anyone, "users", "Who the credential belongs to", None, 200, Some("Me")),
    route!(PUT "/api/v1/me" => users::update_me, Access::Anyone, "users", "Change one's own settings: the units the pages show", Some("MeChange"), 200, Some("Me")),
    route!(GET "/api/v1/users" => users::list, ADMIN, "users", "List users", None, 200, Some("User[]")),
    route!(POST "/api/v1/users" => users::create, ADMIN, "users", "Add a user with a one-time password", Some("NewUser"), 201, Some("User")),
    route!(GET "/api/v1/users/{id}" => users::get, ADMIN, "users", "One user", None, 200, Some("User")),
    route!(PUT "/api/v1/users/{id}" => users::update, ADMIN, "users", "Change a user's role or set a one-time password", Some("UserChange"), 200, Some("User")),
    route!(DELETE "/api/v1/users/{id}" => users::delete, ADMIN, "users", "Remove a user with their tokens and sessions", None, 204, None),
    route!(GET "/api/v1/tokens" => users::list_tokens, VIEW, "users", "The caller's API tokens", None, 200, Some("Token[]")),
    route!(POST "/api/v1/tokens" => users::create_token, VIEW, "users", "A new API token for the caller (shown once)", Some("NewToken"), 201, Some("Token")),
    route!(DELETE "/api/v1/tokens/{id}" => users::revoke_token, VIEW, "users", "Revoke an API token", None, 204, None),
    route!(GET "/api/v1/fields" => fields::list, VIEW, "fields", "List fields", None, 200, Some("Field[]")),
    route!(POST "/api/v1/fields" => fields::create, WORK, "fields", "Add a field", Some("FieldInput"), 201, Some("Field")),
    route!(GET "/api/v1/fields/{id}" => fields::get, VIEW, "fields", "One field", None, 200, Some("Field")),
    route!(PUT "/api/v1/fields/{id}" => fields::update, WORK, "fields", "Replace a field (409 if its grid change would orphan a prescription)", Some("FieldInput"), 200, Some("Field")),
    route!(DELETE "/api/v1/fields/{id}" => fields::delete, WORK, "fields", "Remove a field and its prescription", None, 204, None),
    route!(PUT "/api/v1/fields/{id}/prescription" => prescriptions::put, WORK, "prescriptions", "Upload a prescription: text/csv, application/json, application/geo+json, application/zip (a Shapefile, or ISO 11783-10 TaskData) or application/xml (TASKDATA.XML)", Some("PrescriptionUpload"), 200, Some("PrescriptionAnswer"), query prescriptions::UploadQuery),
    route!(GET "/api/v1/fields/{id}/prescription" => prescriptions::get, VIEW, "prescriptions", "The prescription in its JSON upload form (?format=csv for CSV)", None, 200, Some("Prescription"), query prescriptions::DownloadQuery),
    route!(GET "/api/v1/fields/{id}/prescription/rates" => prescriptions::rates, VIEW, "prescriptions", "Every cell's rate in few bytes, for drawing: the distinct rates and each cell's index into them", None, 200, Some("RateRaster")),
    route!(GET "/api/v1/fields/{id}/prescription/summary" => prescriptions::summary, VIEW, "prescriptions", "Cells, rates and total product of the prescription", None, 200, Some("PrescriptionSummary")),
    route!(DELETE "/api/v1/fields/{id}/prescription" => prescriptions::delete, WORK, "prescriptions", "Remove the prescription", None, 204, None),
    route!(GET "/api/v1/implements" => implements::list, VIEW, "implements", "List implements", None, 200, Some("Implement[]")),
    route!(POST "/api/v1/implements" => implements::create, WORK, "implements", "Add an implement", Some("ImplementInput"), 201, Some("Implement")),
    route!(GET "/api/v1/implements/{id}" => implements::get, VIEW, "implements", "One implement", None, 200, Some("Implement")),
    route!(PUT "/api/v1/implements/{id}" => implements::update, WORK, "implements", "Replace an implement (409 if calibrations were measured with its wheel and sensors)", Some("ImplementInput"), 200, Some("Implement")),
    route!(DELETE "/api/v1/implements/{id}" => implements::delete, WORK, "implements", "Remove an implement", None, 204, None),
    route!(GET "/api/v1/implements/{id}/catch-tests" => implements::catch_tests, VIEW, "implements", "The implement's catch tests, oldest first, each saying whether it counts toward kg_per_pulse", None, 200, Some("CatchTest[]")),
    route!(POST "/api/v1/implements/{id}/catch-tests" => implements::add_catch_test, WORK, "implements", "Record a catch test: the meter's pulses and the product caught (kg or litres)", Some("CatchTestInput"), 201, Some("CatchTest")),
    route!(DELETE "/api/v1/implements/{id}/catch-tests/{test}" => implements::delete_catch_test, WORK, "implements", "Remove a catch test", None, 204, None),
    route!(GET "/api/v1/products" => products::list, VIEW, "products", "List products (fertilisers) with their nutrient contents", None, 200, Some("Product[]")),
    route!(POST "/api/v1/products" => products::create, WORK, "products", "Add a product: its N, P2O5, K2O and S in percent of mass, solid or liquid (with its density)", Some("ProductInput"), 201, Some("Product")),
    route!(GET "/api/v1/products/{id}" => products::get, VIEW, "products", "One product", None, 200, Some("Product")),
    route!(PUT "/api/v1/products/{id}" => products::update, WORK, "products", "Replace a product (409 for other contents once a job used it: its name may change)", Some("ProductInput"), 200, Some("Product")),
    route!(DELETE "/api/v1/products/{id}" => products::delete, WORK, "products", "Remove a product no job used (409 naming the job otherwise)", None, 204, None),
    route!(GET "/api/v1/devices" => devices::list, VIEW, "devices", "List devices (bridges)", None, 200, Some("Device[]")),
    route!(POST "/api/v1/devices" => devices::create, ADMIN, "devices", "Register a device; the answer holds its token, shown once", Some("NewDevice"), 201, Some("Device")),
    route!(GET "/api/v1/devices/{id}" => devices::get, VIEW, "devices", "One device", None, 200, Some("Device")),
    route!(GET "/api/v1/devices/{id}/counts" => devices::counts, VIEW, "devices", "The latest cumulative counts of a connected device's sensors, by name (409 when not connected)", None, 200, Some("DeviceCounts")),
    route!(PUT "/api/v1/devices/{id}" => devices::rename, ADMIN, "devices", "Rename a device", Some("NewDevice"), 200, Some("Device")),
    route!(DELETE "/api/v1/devices/{id}" => devices::revoke, ADMIN, "devices", "Revoke a device's token", None, 204, None),
    route!(GET "/api/v1/calibrations" => calibrations::list, VIEW, "calibrations", "List calibration and validation setups", None, 200, Some("CalibrationListItem[]")),
    route!(POST "/api/v1/calibrations" => calibrations::create, WORK, "calibrations", "Add a calibration or validation setup", Some("CalibrationInput"), 201, Some("Calibration")),
    route!(GET "/api/v1/calibrations/{id}" => calibrations::get, VIEW, "calibrations", "Per-sensor results: every pole, u, least-squares scale, warnings", None, 200, Some("Calibration")),
    route!(PUT "/api/v1/calibrations/{id}" => calibrations::rename, WORK, "calibrations", "Rename a setup", Some("CalibrationChange"), 200, Some("Calibration")),
    route!(DELETE "/api/v1/calibrations/{id}" => calibrations::delete, WORK, "calibrations", "Remove a setup and its runs", None, 204, None),
    route!(POST "/api/v1/calibrations/{id}/runs" => calibrations::add_run, WORK, "calibrations", "Add a run typed in by hand", Some("Run"), 201, Some("Calibration")),
    route!(DELETE "/api/v1/calibrations/{id}/runs/{run}" => calibrations::delete_run, WORK, "calibrations", "Remove one run (a typing error); jobs keep the coefficients they started with", None, 200, Some("Calibration")),
    route!(GET "/api/v1/calibrations/{id}/capacity" => calibrations::capacity, VIEW, "calibrations", "The row length the calibration supports for a cell length and tolerance", None, 200, Some("Capacity"), query calibrations::CapacityParams),
    route!(POST "/api/v1/calibrations/{id}/attach" => calibrations::attach, WORK, "calibrations", "Record a run live: each marker key from the device is the next pole", Some("Attach"), 200, Some("Calibration")),
    route!(POST "/api/v1/calibrations/{id}/detach" => calibrations::detach, WORK, "calibrations", "End the live run and store it", None, 200, Some("Calibration")),
    route!(GET "/api/v1/bridge" => bridge::connect, Access::Device, "bridge", "The bridge's WebSocket (protocols 1 and 2, docs/bridge-protocol.md)", None, 101, None),
    route!(GET "/api/v1/jobs" => jobs::list, VIEW, "jobs", "List jobs, newest first; ?field_id= and ?from=, ?to= (the days they started, UTC) filter them", None, 200, Some("JobListItem[]"), query crate::service::records::JobsQuery),
    route!(POST "/api/v1/jobs" => jobs::create, WORK, "jobs", "Start a job: attaches the device", Some("JobInput"), 201, Some("Job")),
    route!(GET "/api/v1/jobs/{id}" => jobs::get, VIEW, "jobs", "The job's live state", None, 200, Some("Job")),
    route!(POST "/api/v1/jobs/{id}/keys" => jobs::key, WORK, "jobs", "Press a key from the office or a cab page", Some("KeyPress"), 200, Some("Job")),
    route!(POST "/api/v1/jobs/{id}/finish" => jobs::finish, WORK, "jobs", "End the job and detach the device", None, 200, Some("Job")),
    route!(PUT "/api/v1/jobs/{id}/archived" => jobs::archive, WORK, "jobs", "Archive a finished job (true) or bring it back (false); its record stays whole", Some("Archive"), 200, Some("Job")),
    route!(POST "/api/v1/jobs/{id}/recompute" => jobs::recompute, WORK, "jobs", "Recompute the as-applied record from the log with another coefficient or calibration", Some("Recompute"), 200, Some("Job")),
    route!(POST "/api/v1/jobs/{id}/recompute/preview" => jobs::recompute_preview, WORK, "jobs", "What a recompute would change, the record as it is and as it would be; stores nothing", Some("Recompute"), 200, Some("RecomputePreview")),
    route!(GET "/api/v1/jobs/{id}/rates" => jobs::rates, VIEW, "jobs", "Every cell's rate in the prescription version the job runs with, in few bytes, for drawing", None, 200, Some("RateRaster")),
    route!(GET "/api/v1/jobs/{id}/as-applied/cells" => jobs::as_applied_cells, VIEW, "jobs", "The as-applied record cell by cell in few bytes, for drawing: area worked, product applied and measured per area, where the controller held another rate", None, 200, Some("CellRecord"), query jobs::CellsQuery),
    route!(GET "/api/v1/jobs/{id}/as-applied" => jobs::as_applied, VIEW, "jobs", "Each stay in a cell while applying, or one pass's (?pass=); ?format=csv, geojson, shapefile or isoxml", None, 200, Some("Stay[]"), query jobs::FormatQuery),
    route!(GET "/api/v1/jobs/{id}/notes" => records::notes, VIEW, "jobs", "Every version of the job's notes, newest first, with who wrote it and when", None, 200, Some("Notes[]")),
    route!(PUT "/api/v1/jobs/{id}/notes" => records::put_notes, WORK, "jobs", "A new version of the job's notes (up to 4,000 characters), running or finished; every version is kept", Some("NotesInput"), 200, Some("Notes")),
    route!(GET "/api/v1/records" => records::list, VIEW, "records", "The application record: each finished job (archived too) whose finish day is in from..to, with field, area, product, amount, nutrients and notes; ?format=csv or Accept: text/csv for CSV", None, 200, Some("Application[]"), query crate::service::records::RecordsQuery),
    route!(GET "/api/v1/settings" => records::settings, VIEW, "server", "The farm's settings: its name, printed on the application record", None, 200, Some("Settings")),
    route!(PUT "/api/v1/settings" => records::put_settings, ADMIN, "server", "Change the farm's settings", Some("Settings"), 200, Some("Settings")),
    route!(GET "/api/v1/jobs/{id}/live" => jobs::live, VIEW, "jobs", "Server-sent events: the job's state on every change and at least once a second; ends after 10 minutes", None, 200, None),
];

/// The API's routes, each behind its access rule.
pub(crate) fn router(state: &AppState) -> Router<AppState> {
    ROUTES.iter().fold(Router::new(), |router, route| {
        let endpoint = (route.handler)();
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
pub(crate) async fn not_found() -> AppError {
    AppError::NotFound("no such API route; GET /api/v1/openapi.json lists them".into())
}

/// The answer to a method a path does not take: it names the methods the path takes,
/// in words and in `Allow`.
pub(crate) async fn method_not_allowed(
    method: axum::http::Method,
    uri: axum::http::Uri,
) -> axum::response::Response {
    use axum::response::IntoResponse;
    let takes: Vec<&str> = ROUTES
        .iter()
        .filter(|r| same_path(r.path, uri.path()))
        .map(|r| r.method.as_str())
        .collect();
    let message = match takes.as_slice() {
        [] => format!("this path does not take {method}; GET /api/v1/openapi.json lists them"),
        [one] => format!("{} takes {one}, not {method}", uri.path()),
        many => format!("{} takes {}, not {method}", uri.path(), many.join(" or ")),
    };
    let body = serde_json::json!({"error": {"code": "method_not_allowed", "message": message, "details": []}});
    let mut response =
        (axum::http::StatusCode::METHOD_NOT_ALLOWED, axum::Json(body)).into_response();
    if let Ok(allow) = axum::http::HeaderValue::from_str(&takes.join(", ")) {
        response
            .headers_mut()
            .insert(axum::http::header::ALLOW, allow);
    }
    response
}

/// Whether a request's path is a route's pattern (`/api/v1/fields/{id}`).
fn same_path(pattern: &str, path: &str) -> bool {
    let (mut p, mut q) = (pattern.split('/'), path.split('/'));
    loop {
        match (p.next(), q.next()) {
            (None, None) => return true,
            (Some(a), Some(b)) if a == b || (a.starts_with('{') && !b.is_empty()) => {}
            _ => return false,
        }
    }
}
