//! The pages: the farm office's browser and the driver's phone.
//!
//! Server-rendered with askama (templates in `web/templates`), with small scripts from
//! `web/static` for what must change without a reload: the live map, the grid drawing as
//! one types, uploads and forms, which go through the same REST API as every other
//! client (the session cookie plus the CSRF token from the page's `<meta name="csrf">`).
//! Every page needs a signed-in session; a viewer sees everything and the pages offer
//! them no control that would change anything. `require_session` finds the session for
//! every signed-in route, and each of their handlers starts from a [`Page`]: the state
//! and who is signed in.

mod assets;
mod help;
mod implement;
mod records;
mod report;
mod slip;
mod views;

use crate::auth::{self, Principal, Role, SESSION_LIFETIME_MS, cookie, new_secret};
use crate::db::{self, jobs::JobStatus};
use crate::error::AppError;
use crate::extract::ClientAddr;
use crate::i18n::{t, t1, t2};
use crate::plot::{COLOURS, Level, Series, line_plot};
use crate::service::users::{
    DEVICE_COOKIE, PasswordBody, SignIn, change_password, device_cookie, session_cookie, sign_in,
    sign_out,
};
use crate::state::AppState;
use askama::Template;
use axum::Router;
use axum::extract::{Form, FromRequestParts, Path, Query, Request, State};
use axum::http::request::Parts;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::middleware::{Next, from_fn_with_state};
use axum::response::{Html, IntoResponse, Redirect, Response};
use axum::routing::{get, post};
use report::{AgronomyView, OffRateRow, Totals, correction_words, slip_reference};
use serde::Deserialize;
use views::*;
use wheelgrid_core::calibration::{CapacityQuery, Statistic};
use wheelgrid_core::units::Units;

/// The cookie that carries the sign-in form's CSRF token (double submit: the form holds
/// the same value).
const LOGIN_CSRF_COOKIE: &str = "wheelgrid_login_csrf";

/// A page that failed: answered as an HTML page, the cause logged for server faults.
#[derive(Debug)]
pub(crate) struct PageError(AppError);

impl From<AppError> for PageError {
    fn from(e: AppError) -> PageError {
        PageError(e)
    }
}

impl From<sqlx::Error> for PageError {
    fn from(e: sqlx::Error) -> PageError {
        PageError(e.into())
    }
}

impl From<crate::db::Corrupt> for PageError {
    fn from(e: crate::db::Corrupt) -> PageError {
        PageError(e.into())
    }
}

impl From<askama::Error> for PageError {
    fn from(e: askama::Error) -> PageError {
        PageError(AppError::Internal(anyhow::anyhow!("rendering a page: {e}")))
    }
}

impl IntoResponse for PageError {
    fn into_response(self) -> Response {
        let (status, message) = match &self.0 {
            AppError::NotFound(m) => (StatusCode::NOT_FOUND, m.clone()),
            AppError::Forbidden(m) => (StatusCode::FORBIDDEN, m.clone()),
            AppError::BadRequest(m) => (StatusCode::BAD_REQUEST, m.clone()),
            AppError::Conflict(m) => (StatusCode::CONFLICT, m.clone()),
            AppError::Invalid { message, .. } => {
                (StatusCode::UNPROCESSABLE_ENTITY, message.clone())
            }
            AppError::Unauthorized(_) => return Redirect::to("/login").into_response(),
            AppError::Internal(e) => {
                tracing::error!(error = format!("{e:#}"), "page failed");
                (StatusCode::INTERNAL_SERVER_ERROR, t("srv-error-internal"))
            }
            other => (StatusCode::BAD_REQUEST, other.to_string()),
        };
        let page = ErrorPage {
            status: status.as_u16(),
            message,
        };
        match page.render() {
            Ok(html) => (status, Html(html)).into_response(),
            Err(_) => (status, page.message).into_response(),
        }
    }
}

type PageResult = Result<Response, PageError>;

/// The error page for a path nothing serves, when a browser asks it for HTML outside the
/// API; `None` for everything else (the API's error shape answers it).
pub(crate) fn missing_page(uri: &axum::http::Uri, headers: &HeaderMap) -> Option<Response> {
    let browser = !uri.path().starts_with("/api/")
        && headers
            .get(header::ACCEPT)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|accept| accept.contains("text/html"));
    browser.then(|| {
        PageError(AppError::NotFound(t1("srv-no-page", "path", uri.path()))).into_response()
    })
}

fn html(page: impl Template) -> PageResult {
    Ok(Html(page.render()?).into_response())
}

/// Requires a session for every page; sends anyone else to the sign-in page, and a user
/// with a one-time password to the password page.
async fn require_session(
    State(state): State<AppState>,
    mut request: Request,
    next: Next,
) -> Response {
    let path = request.uri().path().to_string();
    let principal = match auth::authenticate(&state, request.headers()).await {
        Ok(p) if p.session.is_some() => p,
        _ => {
            // A cookie that opens nothing was a session: signed out elsewhere, or unused
            // for too long. The sign-in page says so.
            let had = cookie(
                request.headers(),
                &auth::cookie_name(&state.config, auth::SESSION_COOKIE),
            )
            .is_some_and(|c| !c.is_empty());
            let ended = if had { "&error=ended" } else { "" };
            let target = format!("/login?next={}{ended}", urlencode(&path));
            return Redirect::to(&target).into_response();
        }
    };
    // Opening a page is use; the cab page's keeps the session for the cab's idle time.
    if let Err(e) =
        auth::keep_alive(&state, &principal, auth::is_cab(request.method(), &path)).await
    {
        return e.into_response();
    }
    if principal.must_change_password && path != "/password" && path != "/logout" {
        return Redirect::to(&password_then(&path)).into_response();
    }
    request.extensions_mut().insert(principal);
    next.run(request).await
}

/// A duration in words, in the largest whole unit: `72 hours`, `30 minutes`.
fn duration_words(d: std::time::Duration) -> String {
    let s = d.as_secs();
    let (n, unit) = match s {
        _ if s >= 3600 && s.is_multiple_of(3600) => (s / 3600, "hour"),
        _ if s >= 60 && s.is_multiple_of(60) => (s / 60, "minute"),
        _ => (s, "second"),
    };
    format!("{n} {unit}{}", if n == 1 { "" } else { "s" })
}

fn urlencode(text: &str) -> String {
    text.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'/' | b'-' | b'_' | b'.' => {
                (b as char).to_string()
            }
            other => format!("%{other:02X}"),
        })
        .collect()
}

/// Only a path on this site, so a crafted link cannot send a signed-in user elsewhere: it
/// starts with one `/`, and holds only the characters of a URL path and query (a tab or a
/// newline, which browsers drop, could otherwise turn `/<tab>/evil.example` into
/// `//evil.example`; a backslash is a slash to some).
fn safe_next(next: Option<&str>) -> String {
    let fits = |n: &str| {
        n.starts_with('/')
            && !n[1..].starts_with(['/', '\\'])
            && n.len() <= 2048
            && n.bytes().all(|b| b.is_ascii_graphic() && b != b'\\')
    };
    match next {
        Some(n) if fits(n) => n.to_string(),
        _ => "/".to_string(),
    }
}

/// What every signed-in page's handler starts from: the server's state, and who is signed
/// in (the principal [`require_session`] found for the request and put on it).
struct Page {
    state: AppState,
    me: Principal,
}

impl FromRequestParts<AppState> for Page {
    type Rejection = PageError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Page, PageError> {
        // Only a route behind require_session extracts a Page, and it always puts the
        // principal there: missing, the route was mounted outside it.
        let me = parts
            .extensions
            .get::<Principal>()
            .cloned()
            .ok_or_else(|| {
                AppError::Internal(anyhow::anyhow!(
                    "a page outside require_session: {}",
                    parts.uri.path()
                ))
            })?;
        Ok(Page {
            state: state.clone(),
            me,
        })
    }
}

fn chrome(p: &Principal, title: impl Into<String>) -> Chrome {
    Chrome {
        title: title.into(),
        username: p.username.clone(),
        role: p.role.as_str().to_string(),
        role_name: t(&format!("acct-role-{}", p.role.as_str())),
        csrf: p
            .session
            .as_ref()
            .map(|s| s.csrf_token.clone())
            .unwrap_or_default(),
        can_write: p.role >= Role::Operator,
        is_admin: p.role == Role::Admin,
        units: p.units,
    }
}

fn check_form_csrf(p: &Principal, sent: &str) -> Result<(), PageError> {
    match &p.session {
        Some(s) if auth::same_secret(&s.csrf_token, sent) => Ok(()),
        _ => Err(AppError::Forbidden(
            "the form's CSRF token is missing or stale; reload the page and try again".into(),
        )
        .into()),
    }
}

/// The pages' routes.
pub(crate) fn router(state: &AppState) -> Router<AppState> {
    let signed_in = Router::new()
        .route("/", get(dashboard))
        .route("/logout", post(logout))
        .route("/password", get(password_form).post(password_submit))
        .route("/fields", get(fields_page))
        .route("/fields/new", get(field_new))
        .route("/fields/{id}", get(field_page))
        .route("/fields/{id}/edit", get(field_edit))
        .route("/implements", get(implements_page))
        .route("/products", get(records::products_page))
        .route("/products/{id}", get(records::product_page))
        .route("/records", get(records::records_page))
        .route("/implements/{id}", get(implement::implement_page))
        .route("/devices", get(devices_page))
        .route("/users", get(users_page))
        .route("/tokens", get(tokens_page))
        .route("/help/https", get(help::https_page))
        .route("/calibrations", get(calibrations_page))
        .route("/calibrations/{id}", get(calibration_page))
        .route("/calibrations/{id}/errors.svg", get(errors_svg))
        .route("/calibrations/{id}/capacity.svg", get(capacity_svg))
        .route("/jobs", get(jobs_page))
        .route("/jobs/{id}", get(job_page))
        .route("/jobs/{id}/cab", get(cab_page))
        .route("/jobs/{id}/report", get(report_page))
        .route_layer(from_fn_with_state(state.clone(), require_session));
    Router::new()
        .route("/login", get(login_form).post(login_submit))
        .route("/static/{*file}", get(assets::serve))
        .merge(signed_in)
        // The pages' forms are a name and a password or two: kilobytes, never more.
        .layer(axum::extract::DefaultBodyLimit::max(FORM_LIMIT))
}

/// The largest form a page takes.
pub(crate) const FORM_LIMIT: usize = 16 * 1024;

#[derive(Debug, Deserialize)]
struct NextQuery {
    next: Option<String>,
    error: Option<String>,
}

async fn login_form(State(state): State<AppState>, Query(q): Query<NextQuery>) -> PageResult {
    let csrf = state
        .signer
        .form_token(&new_secret("").map_err(AppError::Internal)?, db::now_ms());
    let page = LoginPage {
        next: safe_next(q.next.as_deref()),
        error: q.error.clone(),
        csrf: csrf.clone(),
    };
    let mut response = html(page)?;
    let cookie = auth::set_cookie(
        &state.config,
        LOGIN_CSRF_COOKIE,
        &csrf,
        crate::guard::FORM_LIFETIME_MS / 1000,
    );
    if let Ok(v) = HeaderValue::from_str(&cookie) {
        response.headers_mut().append(header::SET_COOKIE, v);
    }
    Ok(response)
}

#[derive(Debug, Deserialize)]
struct LoginForm {
    username: String,
    password: String,
    csrf: String,
    next: Option<String>,
}

async fn login_submit(
    State(state): State<AppState>,
    ClientAddr(from): ClientAddr,
    headers: HeaderMap,
    Form(form): Form<LoginForm>,
) -> PageResult {
    let next = safe_next(form.next.as_deref());
    let expired =
        || Redirect::to(&format!("/login?next={}&error=expired", urlencode(&next))).into_response();
    let now = db::now_ms();
    // Signed by this fleet within the hour, and the very token of this browser's cookie:
    // a pair a stranger made up, or one fetched elsewhere and planted, is refused.
    let nonce = state.signer.form_nonce(&form.csrf, now);
    let matches = cookie(
        &headers,
        &auth::cookie_name(&state.config, LOGIN_CSRF_COOKIE),
    )
    .is_some_and(|c| auth::same_secret(c, &form.csrf));
    let Some(nonce) = nonce.filter(|_| matches) else {
        return Ok(expired());
    };
    // Each form signs in once, right password or wrong, on whichever server it reaches.
    let expires = now + crate::guard::FORM_LIFETIME_MS;
    if !db::sign_in::use_form(&state.db.write, &nonce, expires, now).await? {
        return Ok(expired());
    }
    let refused = |code: &str| {
        Redirect::to(&format!("/login?next={}&error={code}", urlencode(&next))).into_response()
    };
    let device = cookie(&headers, &auth::cookie_name(&state.config, DEVICE_COOKIE));
    let started = match sign_in(&state, &form.username, &form.password, from, device).await {
        Ok(SignIn::Started(started)) => started,
        Ok(SignIn::Wrong) => return Ok(refused("wrong")),
        Ok(SignIn::OneTimeExpired) => return Ok(refused("one-time-expired")),
        Err(AppError::TooManyTries { .. }) => return Ok(refused("throttled")),
        Err(AppError::Busy(_)) => return Ok(refused("busy")),
        Err(e) => return Err(e.into()),
    };
    let target = if started.view.must_change_password {
        password_then(&next)
    } else {
        next
    };
    let mut response = redirect_with_cookie(
        &target,
        &session_cookie(&state, &started.secret, SESSION_LIFETIME_MS / 1000),
    );
    if let Ok(v) = HeaderValue::from_str(&device_cookie(&state, &started.device_cookie)) {
        response.headers_mut().append(header::SET_COOKIE, v);
    }
    Ok(response)
}

#[derive(Debug, Deserialize)]
struct CsrfForm {
    csrf: String,
}

async fn logout(Page { state, me }: Page, Form(form): Form<CsrfForm>) -> PageResult {
    check_form_csrf(&me, &form.csrf)?;
    sign_out(&state, &me).await?;
    Ok(redirect_with_cookie(
        "/login",
        &session_cookie(&state, "", 0),
    ))
}

/// A redirect to `target` that sets a cookie.
fn redirect_with_cookie(target: &str, cookie: &str) -> Response {
    let mut response = Redirect::to(target).into_response();
    if let Ok(v) = HeaderValue::from_str(cookie) {
        response.headers_mut().append(header::SET_COOKIE, v);
    }
    response
}

/// The password page, which leads on to `next` (a driver's cab page) once the password
/// is changed.
fn password_then(next: &str) -> String {
    match next {
        "/" => "/password".to_string(),
        next => format!("/password?next={}", urlencode(next)),
    }
}

/// The password page for `me`, leading on to `next`.
fn password_page(me: &Principal, error: Option<String>, done: bool, next: String) -> PageResult {
    html(PasswordPage {
        must: me.must_change_password,
        error,
        done,
        next,
        chrome: chrome(me, t("srv-title-password")),
    })
}

async fn password_form(Page { me, .. }: Page, Query(q): Query<NextQuery>) -> PageResult {
    password_page(&me, None, false, safe_next(q.next.as_deref()))
}

#[derive(Debug, Deserialize)]
struct PasswordForm {
    csrf: String,
    current_password: String,
    new_password: String,
    next: Option<String>,
}

async fn password_submit(Page { state, me }: Page, Form(form): Form<PasswordForm>) -> PageResult {
    check_form_csrf(&me, &form.csrf)?;
    let next = safe_next(form.next.as_deref());
    let body = PasswordBody {
        current_password: form.current_password,
        new_password: form.new_password,
    };
    match change_password(&state, &me, body).await {
        Ok(()) => {
            let me = Principal {
                must_change_password: false,
                ..me
            };
            password_page(&me, None, true, next)
        }
        Err(AppError::Invalid { message, .. }) => password_page(&me, Some(message), false, next),
        Err(e) => Err(e.into()),
    }
}

async fn dashboard(Page { state, me }: Page) -> PageResult {
    let fields = db::fields::list(&state.db.read).await?;
    let implements = db::implements::list(&state.db.read).await?;
    let devices = device_rows(&state).await?;
    let mut jobs = job_rows(&state, true).await?;
    for job in &mut jobs {
        job.progress = progress(&state, job.id, me.units).await?;
    }
    let calibrations = db::calibrations::list(&state.db.read)
        .await?
        .into_iter()
        .take(5)
        .map(CalibrationItem::of)
        .collect();
    html(Dashboard {
        chrome: chrome(&me, t("nav-dashboard")),
        storage_full: state.hub.storage_full(),
        fields: fields.iter().map(|f| FieldItem::of(f, me.units)).collect(),
        implements: implements.iter().map(ImplementItem::of).collect(),
        devices,
        jobs,
        calibrations,
    })
}

/// A running job's progress in a line: its pass and phase, the cells worked of the field's,
/// the area and the product, in the reader's `units`.
async fn progress(state: &AppState, id: i64, units: Units) -> Result<String, PageError> {
    let row = crate::service::jobs::load(state, id).await?;
    let grid = row.setup()?.grid;
    let view = crate::service::job_view::view(state, &row).await?;
    let stays = crate::service::job_view::stays(state, &row).await?;
    let cells: std::collections::BTreeSet<(u32, u32)> = stays.iter().map(|s| (s.m, s.n)).collect();
    let w = &view.work;
    let phase = serde_json::to_value(w.phase)
        .ok()
        .and_then(|v| v.as_str().map(String::from))
        .unwrap_or_default();
    let shown = units.shown(&w.unit);
    Ok(format!(
        "pass {}, {phase} · {} of {} cells · {} · {:.1} {}",
        views::pass_number(w.pass),
        cells.len(),
        u64::from(grid.cells_along) * u64::from(grid.cells_across),
        report::area_words(&shown, w.area_ha),
        shown.amount(w.amount_kg),
        shown.product,
    ))
}

async fn device_rows(state: &AppState) -> Result<Vec<DeviceItem>, PageError> {
    let devices = db::devices::list(&state.db.read).await?;
    Ok(devices
        .iter()
        .map(|d| DeviceItem::of(d, state.hub.device_status(d.id)))
        .collect())
}

async fn job_rows(state: &AppState, running_only: bool) -> Result<Vec<JobItem>, PageError> {
    let jobs = db::jobs::list(&state.db.read).await?;
    let fields = db::fields::list(&state.db.read).await?;
    let devices = db::devices::list(&state.db.read).await?;
    Ok(jobs
        .iter()
        .filter(|j| !running_only || j.state == JobStatus::Running)
        .map(|j| JobItem::of(j).named(&fields, &devices))
        .collect())
}

async fn fields_page(Page { state, me }: Page) -> PageResult {
    let fields = db::fields::list(&state.db.read).await?;
    html(FieldsPage {
        chrome: chrome(&me, t("nav-fields")),
        fields: fields.iter().map(|f| FieldItem::of(f, me.units)).collect(),
    })
}

async fn field_new(Page { me, .. }: Page) -> PageResult {
    if me.role < Role::Operator {
        return Err(AppError::Forbidden("a viewer cannot add fields".into()).into());
    }
    html(FieldNewPage {
        chrome: chrome(&me, t("srv-title-new-field")),
        form: FieldForm::new_field(),
    })
}

async fn field_edit(Page { state, me }: Page, Path(id): Path<i64>) -> PageResult {
    if me.role < Role::Operator {
        return Err(AppError::Forbidden("a viewer cannot change fields".into()).into());
    }
    let field = db::fields::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("field", id))?;
    html(FieldNewPage {
        chrome: chrome(&me, t1("srv-title-edit", "name", &field.name)),
        form: FieldForm::edit(&field),
    })
}

async fn field_page(Page { state, me }: Page, Path(id): Path<i64>) -> PageResult {
    let field = db::fields::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("field", id))?;
    let data = script_json(&serde_json::json!({
        "id": field.id,
        "cell_length_m": field.cell_length_m,
        "cell_width_m": field.cell_width_m,
        "lean_deg": field.lean_deg,
        "cells_along": field.cells_along,
        "cells_across": field.cells_across,
        "has_prescription": field.has_prescription,
        "origin": field.origin(),
        "marks_m": field.marks_m()?,
    }));
    html(FieldPage {
        chrome: chrome(&me, field.name.clone()),
        field: FieldItem::of(&field, me.units),
        data,
    })
}

async fn implements_page(Page { state, me }: Page) -> PageResult {
    let implements = db::implements::list(&state.db.read).await?;
    html(ImplementsPage {
        chrome: chrome(&me, t("nav-implements")),
        implements: implements.iter().map(ImplementItem::of).collect(),
        form: ImplementForm::new_implement(),
    })
}

async fn devices_page(Page { state, me }: Page) -> PageResult {
    let devices = device_rows(&state).await?;
    html(DevicesPage {
        chrome: chrome(&me, t("nav-devices")),
        devices,
    })
}

async fn users_page(Page { state, me }: Page) -> PageResult {
    if me.role < Role::Admin {
        return Err(AppError::Forbidden("only an administrator manages users".into()).into());
    }
    let users = db::users::list(&state.db.read).await?;
    html(UsersPage {
        chrome: chrome(&me, t("nav-users")),
        users: users.iter().map(UserItem::of).collect(),
        one_time_for: duration_words(state.config.one_time_password),
    })
}

async fn tokens_page(Page { state, me }: Page) -> PageResult {
    let tokens = match me.user_id {
        Some(user_id) => db::tokens::list_for_user(&state.db.read, user_id).await?,
        None => Vec::new(),
    };
    html(TokensPage {
        chrome: chrome(&me, t("nav-tokens")),
        tokens: tokens.iter().map(TokenItem::of).collect(),
    })
}

async fn calibrations_page(Page { state, me }: Page) -> PageResult {
    let mut calibrations = Vec::new();
    for row in db::calibrations::list(&state.db.read).await? {
        let view = crate::service::calibrations::view(&state, row.id).await?;
        calibrations.push(CalibrationItem::of(row).with_coefficients(&view));
    }
    let implements = db::implements::list(&state.db.read).await?;
    html(CalibrationsPage {
        chrome: chrome(&me, t("srv-title-calibrations")),
        calibrations,
        implements: implements.iter().map(ImplementItem::of).collect(),
    })
}

async fn calibration_page(Page { state, me }: Page, Path(id): Path<i64>) -> PageResult {
    let view = crate::service::calibrations::view(&state, id).await?;
    let devices = device_rows(&state).await?;
    let data = script_json(&serde_json::json!({
        "id": id,
        "sensors": view.report.sensors.keys().collect::<Vec<_>>(),
        "pole_spacing_m": view.report.pole_spacing_m,
        "live": view.live.is_some(),
        "plausible_deviation": wheelgrid_core::calibration::PLAUSIBLE_DEVIATION,
    }));
    html(CalibrationPage {
        chrome: chrome(&me, view.name.clone()),
        cal: CalibrationDetail::of(&view),
        devices,
        data,
    })
}

async fn calibration_runs(
    state: &AppState,
    id: i64,
) -> Result<
    (
        crate::service::calibrations::CalibrationView,
        Vec<wheelgrid_core::calibration::Run>,
    ),
    PageError,
> {
    let view = crate::service::calibrations::view(state, id).await?;
    let mut runs = crate::service::calibrations::runs(state, id).await?;
    if let Some(live) = &view.live
        && !live.readings.is_empty()
    {
        runs.push(wheelgrid_core::calibration::Run {
            readings: live.readings.clone(),
        });
    }
    Ok((view, runs))
}

fn svg(body: String) -> Response {
    (
        [
            (header::CONTENT_TYPE, "image/svg+xml"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        body,
    )
        .into_response()
}

/// Relative error `u_i` against distance, per sensor.
async fn errors_svg(State(state): State<AppState>, Path(id): Path<i64>) -> PageResult {
    let (view, _) = calibration_runs(&state, id).await?;
    let series: Vec<Series> = view
        .report
        .sensors
        .iter()
        .zip(COLOURS.iter().cycle())
        .map(|((name, s), colour)| Series {
            name: name.clone(),
            colour,
            points: s
                .poles
                .iter()
                .map(|p| (p.true_m, p.relative_error * 100.0))
                .collect(),
        })
        .collect();
    Ok(svg(line_plot(
        &t("srv-plot-relative-error"),
        &t("srv-plot-true-distance"),
        &t("srv-plot-relative-error-axis"),
        &series,
        &[],
    )))
}

#[derive(Debug, Deserialize)]
struct CapacityForm {
    cell_length_m: Option<f64>,
    tolerance: Option<f64>,
    statistic: Option<Statistic>,
}

/// Remaining error against distance, per sensor, with the tolerance line.
async fn capacity_svg(
    State(state): State<AppState>,
    Path(id): Path<i64>,
    Query(q): Query<CapacityForm>,
) -> PageResult {
    let (_, runs) = calibration_runs(&state, id).await?;
    let row = crate::service::calibrations::load(&state, id).await?;
    let query = CapacityQuery {
        cell_length_m: q.cell_length_m.unwrap_or(40.0),
        tolerance: q.tolerance.unwrap_or(0.06),
        statistic: q.statistic.unwrap_or_default(),
        coefficient: None,
    };
    let setup = row.setup()?;
    let capacity = setup.capacity(&runs, &query).map_err(AppError::from)?;
    let series: Vec<Series> = capacity
        .sensors
        .iter()
        .zip(COLOURS.iter().cycle())
        .map(|((name, s), colour)| Series {
            name: name.clone(),
            colour,
            points: s.errors.iter().map(|e| (e.true_m, e.error_m)).collect(),
        })
        .collect();
    let allowed = query.tolerance * query.cell_length_m;
    let level = Level {
        y: allowed,
        label: format!(
            "allowed {allowed:.2} m ({:.1} % of {} m)",
            query.tolerance * 100.0,
            query.cell_length_m
        ),
    };
    Ok(svg(line_plot(
        &t("srv-plot-remaining-error"),
        &t("srv-plot-true-distance"),
        &t("srv-plot-remaining-error-axis"),
        &series,
        &[level],
    )))
}

async fn jobs_page(
    Page { state, me }: Page,
    Query(q): Query<crate::service::records::JobsQuery>,
) -> PageResult {
    let (jobs, filter) = records::filtered_jobs(&state, &q).await?;
    let products = records::product_choices(&state).await?;
    let fields = db::fields::list(&state.db.read).await?;
    let implements = db::implements::list(&state.db.read).await?;
    let devices = device_rows(&state).await?;
    let calibrations = db::calibrations::list(&state.db.read).await?;
    let data = rows_data(&state, &fields, &calibrations).await?;
    html(JobsPage {
        chrome: chrome(&me, t("nav-jobs")),
        archived: jobs.iter().filter(|j| j.archived).count(),
        jobs,
        fields: fields.iter().map(|f| FieldItem::of(f, me.units)).collect(),
        implements: implements.iter().map(ImplementItem::of).collect(),
        devices,
        calibrations: calibrations.into_iter().map(CalibrationItem::of).collect(),
        products,
        filter,
        data,
    })
}

/// What the job form warns from: each field's rows and cells, and how long a row each
/// calibration supports for that field's cells.
async fn rows_data(
    state: &AppState,
    fields: &[db::fields::FieldRow],
    calibrations: &[db::calibrations::CalibrationRow],
) -> Result<String, PageError> {
    let mut rows = serde_json::Map::new();
    let mut cells = Vec::new();
    for f in fields {
        let grid = f.grid()?;
        let cell_m = grid.spec().cell_length_m;
        rows.insert(
            f.id.to_string(),
            serde_json::json!({"row_m": grid.row_length_m(), "cell_m": cell_m}),
        );
        cells.push(cell_m);
    }
    let mut supports = serde_json::Map::new();
    for c in calibrations.iter().filter(|c| c.kind == "calibration") {
        let supported = crate::service::calibrations::supported_rows_m(state, c, &cells).await?;
        let by_field: serde_json::Map<String, serde_json::Value> = fields
            .iter()
            .zip(supported)
            .filter_map(|(f, m)| Some((f.id.to_string(), serde_json::json!(m?))))
            .collect();
        supports.insert(c.id.to_string(), serde_json::Value::Object(by_field));
    }
    Ok(serde_json::json!({"rows": rows, "supports": supports}).to_string())
}

/// What the job pages' scripts draw: the grid and the uncertainty band (they fetch the
/// rates themselves, from `/api/v1/jobs/{id}/rates`).
struct JobData {
    id: i64,
    setup: crate::live::replay::JobSetup,
    prescription: std::sync::Arc<wheelgrid_core::prescription::Prescription>,
    band: Vec<(f64, f64)>,
}

async fn job_data(state: &AppState, row: &db::jobs::JobRow) -> Result<JobData, PageError> {
    let setup = row.setup()?;
    let prescription = crate::cache::job_prescription(state, row, &setup).await?;
    // The along-track uncertainty: the calibration's remaining error at each pole.
    let band = match row.calibration_id {
        Some(cal) => match crate::service::calibrations::view(state, cal).await {
            Ok(view) => view
                .report
                .sensors
                .get(&setup.implement.primary_sensor)
                .map(|s| {
                    s.poles
                        .iter()
                        .map(|p| (p.true_m, p.error_max_m))
                        .collect::<Vec<_>>()
                })
                .unwrap_or_default(),
            Err(_) => Vec::new(),
        },
        None => Vec::new(),
    };
    Ok(JobData {
        id: row.id,
        setup,
        prescription,
        band,
    })
}

/// A job's grid as the map draws it: its spec with the field's reference marks, and its
/// row length when the field gives one (a reverse pass starts there).
fn grid_with_marks(setup: &db::jobs::JobSetup) -> serde_json::Value {
    let mut grid = serde_json::to_value(setup.grid).unwrap_or_default();
    if let Some(object) = grid.as_object_mut() {
        object.insert("marks_m".into(), serde_json::json!(setup.marks_m));
        if let Some(row) = setup.row_length_m {
            object.insert("row_length_m".into(), serde_json::json!(row));
        }
    }
    grid
}

fn job_data_text(d: &JobData) -> String {
    let grid = d.prescription.grid();
    script_json(&serde_json::json!({
        "id": d.id,
        "grid": grid_with_marks(&d.setup),
        "origin": d.setup.origin,
        "column_width_m": grid.column_width_m(),
        "working_width_m": d.setup.implement.working_width_m,
        "sections": d.setup.implement.sections.iter().map(|s| s.width_m).collect::<Vec<_>>(),
        "start_direction": d.setup.start_direction,
        "unit": d.prescription.unit(),
        "band": d.band,
    }))
}

async fn job_page(Page { state, me }: Page, Path(id): Path<i64>) -> PageResult {
    let row = crate::service::jobs::load(&state, id).await?;
    let data = job_data(&state, &row).await?;
    let chrome = chrome(&me, row.name.clone());
    let job = JobItem::of(&row);
    state
        .offload
        .run(move || {
            html(JobPage {
                chrome,
                job,
                data: job_data_text(&data),
            })
        })
        .await?
}

async fn cab_page(Page { state, me }: Page, Path(id): Path<i64>) -> PageResult {
    let row = crate::service::jobs::load(&state, id).await?;
    html(CabPage {
        chrome: chrome(&me, t1("srv-title-cab", "name", &row.name)),
        job: JobItem::of(&row),
    })
}

async fn report_page(Page { state, me }: Page, Path(id): Path<i64>) -> PageResult {
    let row = crate::service::jobs::load(&state, id).await?;
    let data = job_data(&state, &row).await?;
    let view = crate::service::job_view::view(&state, &row).await?;
    let stays = crate::service::job_view::stays(&state, &row).await?;
    let all = db::calibrations::list(&state.db.read).await?;
    let correction = correction_words(&row, &view, &all);
    let reference = slip_reference(&row, &view, &data.setup);
    let calibrations = all
        .into_iter()
        .filter(|c| c.implement_id == row.implement_id)
        .map(CalibrationItem::of)
        .collect();
    let chrome = chrome(&me, t1("srv-title-report", "name", &row.name));
    let job = JobItem::of(&row);
    let recompute = RecomputeStart::of(&row);
    let units = me.units;
    let shown = units.shown(&view.work.unit);
    let off_rates = view
        .work
        .off_rates
        .iter()
        .map(|o| OffRateRow::of(o, &shown))
        .collect();
    let measured_delay = view.work.measured_delay_s.map(|t50| {
        t2(
            "srv-measured-delay",
            "t50",
            format!("{t50:.2}"),
            "changes",
            view.work.measured_delay_changes,
        )
    });
    state
        .offload
        .run(move || {
            let agronomy = wheelgrid_core::agronomy::Agronomy::of(&data.prescription, &stays);
            let slip = slip::SlipView::of(
                view.work.slip_profile.as_deref(),
                &reference,
                wheelgrid_core::as_applied::moved(stays.iter()),
                &slip::Anchors {
                    marks: data.setup.marks_m.len(),
                    row_length_m: data.setup.row_length_m,
                },
            );
            html(ReportPage {
                chrome,
                job,
                totals: Totals::of(&view, units),
                agronomy: AgronomyView::of(&agronomy, units),
                off_rates,
                measured_delay,
                correction,
                slip,
                calibrations,
                recompute,
                seal: view.seal.clone(),
                product: view.product.as_ref().map(records::product_words),
                nutrients: view
                    .nutrients
                    .as_ref()
                    .map(|n| records::NutrientsView::of(n, units)),
                notes: view.notes.as_ref().map(records::NotesLine::of),
                data: job_data_text(&data),
            })
        })
        .await?
}
