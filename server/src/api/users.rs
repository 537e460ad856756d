//! Users, their API tokens, and signing in: `/api/v1/users`, `/api/v1/tokens`,
//! `/api/v1/session`, `/api/v1/me`.

use crate::auth::{self, Principal, Role, SESSION_LIFETIME_MS};
use crate::db::{self, tokens::TokenRow};
use crate::error::{AppError, AppResult};
use crate::extract::{ApiJson, ClientAddr, Id};
use crate::service::check_name;
use crate::service::users::{
    DEVICE_COOKIE, ONE_TIME_EXPIRED, PasswordBody, SignIn, UserView, change_password,
    device_cookie, issue_token, own_user, session_cookie, set_one_time_password, sign_in, sign_out,
};
use crate::state::AppState;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::{Extension, Json};
use serde::{Deserialize, Serialize};
use wheelgrid_core::units::Units;
use wheelgrid_core::validate::Checker;

/// A new user.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "NewUser")]
pub(crate) struct NewUserBody {
    /// Sign-in name.
    #[schemars(regex(pattern = r"^[A-Za-z0-9._@-]{1,64}$"))]
    pub username: String,
    /// First password; the user must change it at first sign-in.
    #[schemars(length(min = crate::auth::MIN_PASSWORD_CHARS))]
    pub password: String,
    /// Role.
    pub role: Role,
}

/// A change to a user.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "UserChange")]
pub(crate) struct UserChangeBody {
    /// A new role.
    #[serde(default)]
    pub role: Option<Role>,
    /// A new one-time password (the user must change it at next sign-in).
    #[serde(default)]
    #[schemars(length(min = crate::auth::MIN_PASSWORD_CHARS))]
    pub password: Option<String>,
}

fn check_username(c: &mut Checker, username: &str) {
    let ok = (1..=64).contains(&username.len())
        && username
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-' | b'@'));
    if !ok {
        c.problem(
            "username",
            "must be 1 to 64 characters of letters, digits, '.', '_', '-' or '@'",
        );
    }
}

/// `GET /api/v1/users`
pub(crate) async fn list(State(state): State<AppState>) -> AppResult<Json<Vec<UserView>>> {
    Ok(Json(
        db::users::list(&state.db.read)
            .await?
            .iter()
            .map(UserView::from)
            .collect(),
    ))
}

/// `POST /api/v1/users`
pub(crate) async fn create(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<NewUserBody>,
) -> AppResult<(StatusCode, Json<UserView>)> {
    let mut c = Checker::new();
    check_username(&mut c, &body.username);
    if let Some(problem) = auth::password_problem(&body.password, &body.username) {
        c.problem("password", problem);
    }
    c.finish(())?;
    let hash = state.passwords.hash(body.password).await?;
    let until = Some(state.config.one_time_until_ms());
    match db::users::insert(&state.db.write, &body.username, &hash, body.role, until).await? {
        Some(user) => Ok((StatusCode::CREATED, Json(UserView::from(&user)))),
        None => Err(AppError::Conflict(format!(
            "there is already a user named '{}'",
            body.username
        ))),
    }
}

/// `GET /api/v1/users/{id}`
pub(crate) async fn get(State(state): State<AppState>, Id(id): Id) -> AppResult<Json<UserView>> {
    let user = db::users::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("user", id))?;
    Ok(Json(UserView::from(&user)))
}

/// `PUT /api/v1/users/{id}`: a new role and/or a new one-time password.
pub(crate) async fn update(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<UserChangeBody>,
) -> AppResult<Json<UserView>> {
    let user = db::users::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("user", id))?;
    if let Some(password) = &body.password {
        auth::check_new_password("password", password, &user.username)?;
    }
    if let Some(role) = body.role
        && !db::users::set_role(&state.db.write, id, role).await?
    {
        return Err(last_admin_or_gone(&state, id).await);
    }
    if let Some(password) = body.password {
        let hash = state.passwords.hash(password).await?;
        let until = state.config.one_time_until_ms();
        set_one_time_password(&state.db, id, &hash, until).await?;
    }
    let user = db::users::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("user", id))?;
    Ok(Json(UserView::from(&user)))
}

/// `DELETE /api/v1/users/{id}`: with their tokens and sessions.
pub(crate) async fn delete(
    State(state): State<AppState>,
    Extension(me): Extension<Principal>,
    Id(id): Id,
) -> AppResult<StatusCode> {
    db::users::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("user", id))?;
    if me.user_id == Some(id) {
        return Err(AppError::Conflict("you cannot delete yourself".into()));
    }
    if !db::users::delete(&state.db.write, id).await? {
        return Err(last_admin_or_gone(&state, id).await);
    }
    Ok(StatusCode::NO_CONTENT)
}

/// Why a role change or removal did nothing: the user is gone (404), or is the last
/// administrator (409).
async fn last_admin_or_gone(state: &AppState, id: i64) -> AppError {
    match db::users::get(&state.db.write, id).await {
        Ok(Some(_)) => AppError::Conflict(
            "this is the last administrator; make another one first (or, on the server, `wheelgrid user promote NAME`)"
                .into(),
        ),
        Ok(None) => AppError::not_found("user", id),
        Err(e) => e.into(),
    }
}

/// A token as the API answers it; the secret only once, when it is made.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "Token")]
pub(crate) struct TokenView {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// The user it acts for.
    pub user_id: i64,
    /// The token, shown this once.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub token: Option<String>,
    /// Whether it was revoked.
    pub revoked: bool,
    /// Created, ms since the epoch.
    pub created_ms: i64,
}

impl TokenView {
    fn of(row: &TokenRow, token: Option<String>) -> TokenView {
        TokenView {
            id: row.id,
            name: row.name.clone(),
            user_id: row.user_id,
            token,
            revoked: row.revoked_ms.is_some(),
            created_ms: row.created_ms,
        }
    }
}

/// A new API token.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "NewToken")]
pub(crate) struct NewTokenBody {
    /// What it is for (`agronomy export`).
    #[schemars(length(min = 1, max = crate::service::MAX_NAME_CHARS))]
    pub name: String,
}

/// `POST /api/v1/tokens`: a token for the caller, with the caller's role.
pub(crate) async fn create_token(
    State(state): State<AppState>,
    Extension(me): Extension<Principal>,
    ApiJson(body): ApiJson<NewTokenBody>,
) -> AppResult<(StatusCode, Json<TokenView>)> {
    let user_id = own_user(&me)?;
    let mut c = Checker::new();
    check_name(&mut c, "name", &body.name);
    c.finish(())?;
    let (row, token) = issue_token(&state.db, user_id, body.name.trim()).await?;
    Ok((StatusCode::CREATED, Json(TokenView::of(&row, Some(token)))))
}

/// `GET /api/v1/tokens`: the caller's tokens.
pub(crate) async fn list_tokens(
    State(state): State<AppState>,
    Extension(me): Extension<Principal>,
) -> AppResult<Json<Vec<TokenView>>> {
    let user_id = own_user(&me)?;
    let rows = db::tokens::list_for_user(&state.db.read, user_id).await?;
    Ok(Json(rows.iter().map(|r| TokenView::of(r, None)).collect()))
}

/// `DELETE /api/v1/tokens/{id}`: one's own token, or anyone's for an administrator.
pub(crate) async fn revoke_token(
    State(state): State<AppState>,
    Extension(me): Extension<Principal>,
    Id(id): Id,
) -> AppResult<StatusCode> {
    let row = db::tokens::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("token", id))?;
    if me.role != Role::Admin && me.user_id != Some(row.user_id) {
        return Err(AppError::not_found("token", id));
    }
    db::tokens::revoke(&state.db.write, id).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// Signing in.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "Login")]
pub(crate) struct LoginBody {
    /// Sign-in name.
    pub username: String,
    /// Password.
    pub password: String,
}

/// `POST /api/v1/session`: sign in; sets the session cookie.
pub(crate) async fn login(
    State(state): State<AppState>,
    ClientAddr(from): ClientAddr,
    headers: axum::http::HeaderMap,
    ApiJson(body): ApiJson<LoginBody>,
) -> AppResult<Response> {
    let device = auth::cookie(&headers, &auth::cookie_name(&state.config, DEVICE_COOKIE));
    let started = match sign_in(&state, &body.username, &body.password, from, device).await? {
        SignIn::Started(started) => started,
        SignIn::Wrong => return Err(AppError::Unauthorized("wrong username or password".into())),
        SignIn::OneTimeExpired => return Err(AppError::Unauthorized(ONE_TIME_EXPIRED.into())),
    };
    let cookie = |value: String| HeaderValue::from_str(&value).map_err(anyhow::Error::from);
    let session = cookie(session_cookie(
        &state,
        &started.secret,
        SESSION_LIFETIME_MS / 1000,
    ))?;
    let device = cookie(device_cookie(&state, &started.device_cookie))?;
    // Appended, not inserted: a second `Set-Cookie` must not replace the first.
    let cookies = axum::response::AppendHeaders([
        (header::SET_COOKIE, session),
        (header::SET_COOKIE, device),
    ]);
    Ok((cookies, Json(started.view)).into_response())
}

/// `DELETE /api/v1/session`: sign out.
pub(crate) async fn logout(
    State(state): State<AppState>,
    Extension(me): Extension<Principal>,
) -> AppResult<Response> {
    sign_out(&state, &me).await?;
    let cookie =
        HeaderValue::from_str(&session_cookie(&state, "", 0)).map_err(anyhow::Error::from)?;
    Ok(([(header::SET_COOKIE, cookie)], StatusCode::NO_CONTENT).into_response())
}

/// `POST /api/v1/session/password`
pub(crate) async fn password(
    State(state): State<AppState>,
    Extension(me): Extension<Principal>,
    ApiJson(body): ApiJson<PasswordBody>,
) -> AppResult<StatusCode> {
    change_password(&state, &me, body).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// `GET /api/v1/me`: who the credential belongs to.
pub(crate) async fn me(Extension(me): Extension<Principal>) -> Json<MeView> {
    me_view(me)
}

fn me_view(me: Principal) -> Json<MeView> {
    Json(MeView {
        user_id: me.user_id,
        via: if me.session.is_some() {
            Via::Session
        } else {
            Via::Token
        },
        username: me.username,
        role: me.role,
        must_change_password: me.must_change_password,
        units: me.units,
    })
}

/// A change to one's own settings.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "MeChange")]
pub(crate) struct MeChangeBody {
    /// The units the pages show figures in: `as_given` (each prescription's own, as
    /// uploaded), `metric` (kg, L, ha) or `us` (lb, US gal, ac). The API, the record and
    /// the exports keep each prescription's own unit whatever this says.
    pub units: Units,
}

/// `PUT /api/v1/me`: one's own settings (the units the pages show). 409 for the bootstrap
/// token, which belongs to no user.
pub(crate) async fn update_me(
    State(state): State<AppState>,
    Extension(me): Extension<Principal>,
    ApiJson(body): ApiJson<MeChangeBody>,
) -> AppResult<Json<MeView>> {
    let Some(id) = me.user_id else {
        return Err(AppError::Conflict(
            "the bootstrap token belongs to no user, so it has no settings".into(),
        ));
    };
    if !db::users::set_units(&state.db.write, id, body.units).await? {
        return Err(AppError::not_found("user", id));
    }
    Ok(me_view(Principal {
        units: body.units,
        ..me
    }))
}

/// Who a credential belongs to.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "Me")]
pub(crate) struct MeView {
    /// The user; `null` for the bootstrap token.
    user_id: Option<i64>,
    /// Their sign-in name.
    username: String,
    /// What they may do.
    role: Role,
    /// Whether they must choose a new password before anything else.
    must_change_password: bool,
    /// The units the pages show them figures in (`PUT /api/v1/me` changes it).
    units: Units,
    /// `session` (a signed-in browser) or `token` (an API token).
    via: Via,
}

/// How a caller is signed in.
#[derive(Debug, Clone, Copy, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
enum Via {
    /// A signed-in browser.
    Session,
    /// An API token.
    Token,
}
