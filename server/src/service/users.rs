//! Users and sessions: signing in, passwords, API tokens, the session cookie — what the
//! API, the pages and the command line share.

use crate::auth::{
    self, Principal, Role, SESSION_COOKIE, SESSION_LIFETIME_MS, new_secret, token_hash,
};
use crate::db::{self, tokens::TokenRow, users::UserRow};
use crate::error::{AppError, AppResult};
use crate::guard::{self, Limit};
use crate::state::AppState;
use serde::{Deserialize, Serialize};
use std::net::IpAddr;

/// A user as the API answers it; never the password hash.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "User")]
pub(crate) struct UserView {
    /// Id.
    pub id: i64,
    /// Sign-in name.
    pub username: String,
    /// `admin`, `operator` or `viewer`.
    pub role: Role,
    /// Whether they must choose a new password at next sign-in.
    pub must_change_password: bool,
    /// When their one-time password stops working, ms since the epoch (absent once they
    /// chose their own).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub one_time_until_ms: Option<i64>,
    /// Created, ms since the epoch.
    pub created_ms: i64,
}

impl From<&UserRow> for UserView {
    fn from(u: &UserRow) -> UserView {
        UserView {
            id: u.id,
            username: u.username.clone(),
            role: u.role,
            must_change_password: u.must_change_password,
            one_time_until_ms: u.one_time_until_ms.filter(|_| u.must_change_password),
            created_ms: u.created_ms,
        }
    }
}

/// The caller's own user id; the bootstrap token has none.
pub(crate) fn own_user(me: &Principal) -> AppResult<i64> {
    me.user_id.ok_or_else(|| {
        AppError::Conflict(
            "the bootstrap token belongs to no user; create a user and sign in as them".into(),
        )
    })
}

/// Makes an API token for a user; answers the row and the secret.
pub(crate) async fn issue_token(
    db: &crate::db::Db,
    user_id: i64,
    name: &str,
) -> anyhow::Result<(TokenRow, String)> {
    let token = new_secret("wgu_")?;
    let row = db::tokens::insert(&db.write, user_id, name, &token_hash(&token)).await?;
    Ok((row, token))
}

/// Gives a user a one-time password working until `until_ms`, ending their sessions and
/// revoking their tokens: whoever held the old one may have made them.
pub(crate) async fn set_one_time_password(
    db: &crate::db::Db,
    user_id: i64,
    password_hash: &str,
    until_ms: i64,
) -> sqlx::Result<()> {
    db::users::set_password(&db.write, user_id, password_hash, Some(until_ms)).await?;
    db::sessions::delete_others(&db.write, user_id, None).await?;
    db::tokens::revoke_all_for(&db.write, user_id).await?;
    Ok(())
}

/// What signing in answers (the cookie comes in `Set-Cookie`).
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "Session")]
pub(crate) struct SessionView {
    /// The user.
    pub user: UserView,
    /// Send this in `X-CSRF-Token` with every request that changes something.
    pub csrf_token: String,
    /// When the session ends, ms since the epoch.
    pub expires_ms: i64,
    /// Whether a new password must be chosen before anything else.
    pub must_change_password: bool,
}

/// The `Set-Cookie` value of a session cookie.
pub(crate) fn session_cookie(state: &AppState, secret: &str, max_age_s: i64) -> String {
    auth::set_cookie(&state.config, SESSION_COOKIE, secret, max_age_s)
}

/// The cookie that names the user who signed in from this browser before (the OWASP
/// "device cookies" scheme, docs/security.md V6).
pub(crate) const DEVICE_COOKIE: &str = "wheelgrid_device";

/// The `Set-Cookie` value of a device cookie.
pub(crate) fn device_cookie(state: &AppState, value: &str) -> String {
    auth::set_cookie(
        &state.config,
        DEVICE_COOKIE,
        value,
        guard::DEVICE_COOKIE_LIFETIME_MS / 1000,
    )
}

/// The throttle's subjects for a sign-in without a device cookie of its user: the
/// address, the account from that address, and the account from anywhere.
fn sign_in_subjects(username: &str, from: Option<IpAddr>) -> Vec<(String, Limit)> {
    let name = username.trim().to_lowercase();
    let addr = from.map_or("unknown".to_string(), |a| a.to_string());
    vec![
        (format!("addr:{addr}"), guard::ADDRESS),
        (format!("user:{name}@{addr}"), guard::ACCOUNT),
        (format!("user:{name}"), guard::ACCOUNT_ANYWHERE),
    ]
}

/// A session started.
#[derive(Debug)]
pub(crate) struct Started {
    /// Its secret, the session cookie's value.
    pub secret: String,
    /// What the API answers.
    pub view: SessionView,
    /// A new device cookie for the browser.
    pub device_cookie: String,
}

/// How a sign-in went.
#[derive(Debug)]
pub(crate) enum SignIn {
    /// A session.
    Started(Started),
    /// A wrong name or password.
    Wrong,
    /// The right one-time password, past its time: an administrator must set a new one.
    OneTimeExpired,
}

/// What the API answers for an expired one-time password.
pub(crate) const ONE_TIME_EXPIRED: &str =
    "this one-time password has expired: ask an administrator to set a new one";

/// Checks a user's password and starts a session. Too many wrong guesses are 429 before
/// any hashing: counted against `device` alone when it is a valid device cookie of the
/// user named (the browser they signed in from before), else against the address and
/// the account, so a stranger's guesses never hold up the user's own browser.
pub(crate) async fn sign_in(
    state: &AppState,
    username: &str,
    password: &str,
    from: Option<IpAddr>,
    device: Option<&str>,
) -> AppResult<SignIn> {
    let now = db::now_ms();
    let user = db::users::by_username(&state.db.read, username).await?;
    let device = device
        .and_then(|c| state.signer.device(c, now))
        .filter(|d| user.as_ref().is_some_and(|u| u.id == d.user_id));
    let subjects = match &device {
        Some(d) => vec![(format!("device:{}", d.nonce), guard::DEVICE)],
        None => sign_in_subjects(username, from),
    };
    let names: Vec<String> = subjects.iter().map(|(k, _)| k.clone()).collect();
    state.throttle.check(&names).await?;
    let right = match &user {
        Some(user) => {
            state
                .passwords
                .verify(
                    password.to_string(),
                    user.password_hash.clone(),
                    device.is_some(),
                )
                .await?
        }
        None => {
            // Spend the same time as for a real user, so timing does not tell names apart.
            let _ = state.passwords.hash(password.to_string()).await?;
            false
        }
    };
    let Some(user) = user.filter(|_| right) else {
        tracing::warn!(username, from = ?from, device = device.is_some(), "a wrong username or password");
        for (subject, limit) in &subjects {
            state.throttle.failed(subject, *limit).await?;
        }
        return Ok(SignIn::Wrong);
    };
    // The address keeps its count: a right password for one name must not buy an address
    // more guesses at others.
    let skip = usize::from(device.is_none());
    for (subject, _) in &subjects[skip..] {
        state.throttle.succeeded(subject).await?;
    }
    if user.one_time_expired(db::now_ms()) {
        tracing::warn!(username, "a sign-in with an expired one-time password");
        return Ok(SignIn::OneTimeExpired);
    }
    let secret = new_secret("wgs_")?;
    let csrf = new_secret("")?;
    db::sessions::insert(
        &state.db.write,
        user.id,
        &token_hash(&secret),
        &csrf,
        SESSION_LIFETIME_MS,
        crate::state::duration_ms(state.config.office_idle),
    )
    .await?;
    let view = SessionView {
        user: UserView::from(&user),
        csrf_token: csrf,
        expires_ms: db::now_ms() + SESSION_LIFETIME_MS,
        must_change_password: user.must_change_password,
    };
    let device_cookie = state
        .signer
        .device_cookie(user.id, &new_secret("")?, db::now_ms());
    Ok(SignIn::Started(Started {
        secret,
        view,
        device_cookie,
    }))
}

/// A password change.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "PasswordChange")]
pub(crate) struct PasswordBody {
    /// The password now.
    pub current_password: String,
    /// The new one.
    #[schemars(length(min = crate::auth::MIN_PASSWORD_CHARS))]
    pub new_password: String,
}

/// Changes a user's password after checking the current one; ends their other sessions.
pub(crate) async fn change_password(
    state: &AppState,
    me: &Principal,
    body: PasswordBody,
) -> AppResult<()> {
    let user_id = own_user(me)?;
    let user = db::users::get(&state.db.read, user_id)
        .await?
        .ok_or_else(|| AppError::not_found("user", user_id))?;
    // A stolen session must not be a way to guess the password it lacks.
    let key = format!("change:{user_id}");
    state.throttle.check(std::slice::from_ref(&key)).await?;
    if !state
        .passwords
        .verify(
            body.current_password.clone(),
            user.password_hash.clone(),
            false,
        )
        .await?
    {
        tracing::warn!(user_id, "a wrong current password in a password change");
        state.throttle.failed(&key, guard::ACCOUNT).await?;
        return Err(AppError::invalid_field(
            "current_password",
            "is not your current password",
        ));
    }
    state.throttle.succeeded(&key).await?;
    if user.one_time_expired(db::now_ms()) {
        return Err(AppError::invalid_field(
            "current_password",
            ONE_TIME_EXPIRED,
        ));
    }
    auth::check_new_password("new_password", &body.new_password, &user.username)?;
    if body.new_password == body.current_password {
        return Err(AppError::invalid_field(
            "new_password",
            "must differ from the current password",
        ));
    }
    let hash = state.passwords.hash(body.new_password).await?;
    db::users::set_password(&state.db.write, user_id, &hash, None).await?;
    // Whoever held the old password may have made sessions and tokens with it.
    db::sessions::delete_others(&state.db.write, user_id, me.session.as_ref().map(|s| s.id))
        .await?;
    db::tokens::revoke_all_for(&state.db.write, user_id).await?;
    Ok(())
}

/// Ends the caller's session; a token has none to end (404: revoke the token instead).
pub(crate) async fn sign_out(state: &AppState, me: &Principal) -> AppResult<()> {
    match &me.session {
        Some(session) => Ok(db::sessions::delete(&state.db.write, session.id).await?),
        None => Err(AppError::NotFound(
            "no session: an API token is not one; revoke it with DELETE /api/v1/tokens/{id}".into(),
        )),
    }
}
