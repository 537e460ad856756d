//! Who is asking, and whether they may.
//!
//! Three kinds of credential reach the server:
//!
//! - an **API token** (`Authorization: Bearer wgu_...`) acts for its user with the user's
//!   role; `WHEELGRID_BOOTSTRAP_TOKEN`, when set, acts as an administrator;
//! - a **session cookie** (`wheelgrid_session`, HttpOnly, SameSite=Strict) from signing
//!   in; every request of a session that changes something must also carry the session's
//!   CSRF token in `X-CSRF-Token`;
//! - a **device token** (`wgd_...`) opens the bridge endpoint and nothing else.
//!
//! Tokens are 32 random bytes from the operating system; only their SHA-256 is stored,
//! which is enough for secrets of that strength and lets a lookup be one indexed query.
//! Passwords, which people choose, are hashed with argon2id.

use crate::db::{self, devices::DeviceRow, users::UserRow};
use crate::error::{AppError, AppResult};
use crate::state::AppState;
use argon2::Block;
use argon2::password_hash::{Output, PasswordHash, SaltString, rand_core::OsRng};
use axum::extract::{Request, State};
use axum::http::{HeaderMap, Method, header};
use axum::middleware::Next;
use axum::response::Response;
use base64::Engine as _;
use rand::TryRngCore as _;
use serde::Serialize;
use sha2::{Digest, Sha256};
use wheelgrid_core::units::Units;

/// The cookie that carries a browser session.
pub(crate) const SESSION_COOKIE: &str = "wheelgrid_session";
/// The header that carries a session's CSRF token.
pub(crate) const CSRF_HEADER: &str = "x-csrf-token";
/// How long a session lasts.
pub(crate) const SESSION_LIFETIME_MS: i64 = 12 * 60 * 60 * 1000;
/// The shortest password accepted.
pub(crate) const MIN_PASSWORD_CHARS: usize = 10;

pub(crate) use crate::db::users::Role;

/// Who a route is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Access {
    /// Anyone: `/healthz`, signing in.
    Public,
    /// A signed-in user or API token of at least this role.
    Role(Role),
    /// Any signed-in user, even one who must still change a one-time password.
    Anyone,
    /// A device token (the bridge endpoint).
    Device,
}

/// The authenticated caller of a request, put in its extensions by [`authorize`].
#[derive(Debug, Clone, Serialize)]
pub(crate) struct Principal {
    /// The user; `None` for the bootstrap token, which belongs to no user.
    pub user_id: Option<i64>,
    /// The user's name (`bootstrap` for the bootstrap token).
    pub username: String,
    /// What they may do.
    pub role: Role,
    /// Whether they signed in with a one-time password not yet changed.
    pub must_change_password: bool,
    /// The units they read the pages' figures in.
    pub units: Units,
    /// The session, when the credential was the session cookie.
    #[serde(skip)]
    pub session: Option<BrowserSession>,
}

/// A browser session behind a request.
#[derive(Debug, Clone)]
pub(crate) struct BrowserSession {
    /// Its id.
    pub id: i64,
    /// Its CSRF token.
    pub csrf_token: String,
    /// When it ends unless used again, ms since the epoch.
    pub idle_until_ms: i64,
}

/// Counts a request as the user's own use of their session (a page opened, a change
/// sent): it then lasts the office's idle time after now, or the cab's for the cab page
/// and its keys. Written at most every [`KEEP_ALIVE_STEP_MS`] (or a quarter of the idle
/// time), so use costs no write per request. Tokens have no idle time.
///
/// An administrator's session keeps the office's idle time even on a cab page: the cab's
/// hours are for a phone left in its holder, and a phone left with a session that can
/// make users and devices is not to be left signed in that long (docs/security.md, V7).
pub(crate) async fn keep_alive(state: &AppState, me: &Principal, cab: bool) -> AppResult<()> {
    let Some(session) = &me.session else {
        return Ok(());
    };
    let idle = crate::state::duration_ms(match cab && me.role < Role::Admin {
        true => state.config.cab_idle,
        false => state.config.office_idle,
    });
    let until = db::now_ms().saturating_add(idle);
    if session.idle_until_ms < until - KEEP_ALIVE_STEP_MS.min(idle / 4) {
        db::sessions::keep_until(&state.db.write, session.id, until).await?;
    }
    Ok(())
}

/// The most a session's idle end may lag behind its last use.
const KEEP_ALIVE_STEP_MS: i64 = 60_000;

/// Whether a request is the cab's: the cab page, or a key pressed on it.
pub(crate) fn is_cab(method: &Method, path: &str) -> bool {
    let mut parts = path.trim_end_matches('/').split('/');
    let job = |id: Option<&str>| id.is_some_and(|id| id.parse::<i64>().is_ok());
    match (parts.next(), parts.next(), parts.next()) {
        (Some(""), Some("jobs"), id) if job(id) => {
            *method == Method::GET && parts.next() == Some("cab") && parts.next().is_none()
        }
        (Some(""), Some("api"), Some("v1")) => {
            parts.next() == Some("jobs")
                && job(parts.next())
                && *method == Method::POST
                && parts.next() == Some("keys")
                && parts.next().is_none()
        }
        _ => false,
    }
}

impl Principal {
    fn of_user(user: &UserRow, session: Option<BrowserSession>) -> AppResult<Principal> {
        let role = user.role;
        Ok(Principal {
            user_id: Some(user.id),
            username: user.username.clone(),
            role,
            must_change_password: user.must_change_password,
            units: user.units,
            session,
        })
    }
}

/// A one-time password the server makes up (the first administrator's, a reset from the
/// command line): 16 characters of a random secret, 96 bits.
pub(crate) fn new_one_time_password() -> anyhow::Result<String> {
    Ok(new_secret("")?.chars().take(16).collect())
}

/// A new random secret with a prefix naming its kind (`wgu_`, `wgd_`, `wgs_`).
pub(crate) fn new_secret(prefix: &str) -> anyhow::Result<String> {
    let mut bytes = [0u8; 32];
    rand::rngs::OsRng
        .try_fill_bytes(&mut bytes)
        .map_err(|e| anyhow::anyhow!("no randomness from the OS: {e}"))?;
    Ok(format!(
        "{prefix}{}",
        base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(bytes)
    ))
}

/// The stored form of a token.
pub(crate) fn token_hash(token: &str) -> String {
    let digest = Sha256::digest(token.as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// Compares two secrets in time that does not depend on where they differ.
pub(crate) fn same_secret(a: &str, b: &str) -> bool {
    a.len() == b.len()
        && a.bytes()
            .zip(b.bytes())
            .fold(0u8, |acc, (x, y)| acc | (x ^ y))
            == 0
}

/// Hashes a password with argon2id, here and now (it takes tens of milliseconds and
/// 19 MiB on purpose), in `memory`, which it grows to the size it needs and leaves for
/// the next: a buffer reused, not 19 MiB the allocator may keep once per thread.
pub(crate) fn hash_password_with(
    memory: &mut Vec<Block>,
    password: &str,
) -> anyhow::Result<String> {
    let fail = |e: &dyn std::fmt::Display| anyhow::anyhow!("hashing a password: {e}");
    let argon = argon2::Argon2::default();
    let salt = SaltString::generate(&mut OsRng);
    let mut salt_bytes = [0u8; 64];
    let salt_bytes = salt
        .as_salt()
        .decode_b64(&mut salt_bytes)
        .map_err(|e| fail(&e))?;
    let params = argon.params().clone();
    let output = raw_hash(
        &argon,
        memory,
        password,
        salt_bytes,
        params
            .output_len()
            .unwrap_or(argon2::Params::DEFAULT_OUTPUT_LEN),
    )
    .map_err(|e| fail(&e))?;
    let hash = PasswordHash {
        algorithm: argon2::Algorithm::Argon2id.ident(),
        version: Some(argon2::Version::V0x13.into()),
        params: (&params)
            .try_into()
            .map_err(|e: argon2::password_hash::Error| fail(&e))?,
        salt: Some(salt.as_salt()),
        hash: Some(output),
    };
    Ok(hash.to_string())
}

/// Checks a password against its stored hash, here and now, in `memory` as
/// [`hash_password_with`] does.
pub(crate) fn verify_password_with(
    memory: &mut Vec<Block>,
    password: &str,
    stored: &str,
) -> anyhow::Result<bool> {
    let corrupt = |e: &dyn std::fmt::Display| anyhow::anyhow!("a stored password hash: {e}");
    let parsed = PasswordHash::new(stored).map_err(|e| corrupt(&e))?;
    let Some(expected) = parsed.hash else {
        return Err(corrupt(&"it holds no hash"));
    };
    let algorithm = argon2::Algorithm::try_from(parsed.algorithm).map_err(|e| corrupt(&e))?;
    let version = match parsed.version {
        Some(v) => argon2::Version::try_from(v).map_err(|e| corrupt(&e))?,
        None => argon2::Version::default(),
    };
    let params = argon2::Params::try_from(&parsed).map_err(|e| corrupt(&e))?;
    let Some(salt) = parsed.salt else {
        return Err(corrupt(&"it holds no salt"));
    };
    let mut salt_bytes = [0u8; 64];
    let salt_bytes = salt.decode_b64(&mut salt_bytes).map_err(|e| corrupt(&e))?;
    let argon = argon2::Argon2::new(algorithm, version, params.clone());
    let got =
        raw_hash(&argon, memory, password, salt_bytes, expected.len()).map_err(|e| corrupt(&e))?;
    // `Output`'s comparison takes the same time wherever the outputs differ.
    Ok(got == expected)
}

/// argon2's output of `len` bytes for a password and salt, worked out in `memory` (grown to
/// the size the parameters need, and kept for the next).
fn raw_hash(
    argon: &argon2::Argon2<'_>,
    memory: &mut Vec<Block>,
    password: &str,
    salt: &[u8],
    len: usize,
) -> argon2::password_hash::Result<Output> {
    let blocks = argon.params().block_count();
    memory.resize(memory.len().max(blocks), Block::default());
    Output::init_with(len, |out| {
        argon
            .hash_password_into_with_memory(password.as_bytes(), salt, out, &mut memory[..blocks])
            .map_err(|_| argon2::password_hash::Error::Crypto)
    })
}

/// Hashes a password here and now, in memory of its own.
pub(crate) fn hash_password_now(password: &str) -> anyhow::Result<String> {
    hash_password_with(&mut Vec::new(), password)
}

/// Hashes a password on a blocking thread: for the first start and the command line,
/// where no stranger can call it; requests go through [`crate::guard::Passwords`].
pub(crate) async fn hash_password(password: String) -> anyhow::Result<String> {
    tokio::task::spawn_blocking(move || hash_password_now(&password)).await?
}

/// Checks a new password's strength, naming the field.
pub(crate) fn check_new_password(field: &str, password: &str, username: &str) -> AppResult<()> {
    match password_problem(password, username) {
        Some(problem) => Err(AppError::invalid_field(field, problem)),
        None => Ok(()),
    }
}

/// The fewest guesses a new password may take, as zxcvbn estimates them offline from its
/// bundled lists of common passwords, names and words: below it a password is one of the
/// common ones or close to one (`password123`, `qwertyuiop`, a keyboard walk, a name and a
/// year).
pub(crate) const MIN_PASSWORD_GUESSES_LOG10: f64 = 6.0;

/// What is wrong with a new password for `username`, if anything.
pub(crate) fn password_problem(password: &str, username: &str) -> Option<String> {
    if password.chars().count() < MIN_PASSWORD_CHARS {
        return Some(format!("must be at least {MIN_PASSWORD_CHARS} characters"));
    }
    if password.len() > 1024 {
        return Some("must be at most 1024 bytes".into());
    }
    let name = username.trim().to_lowercase();
    if !name.is_empty() && password.to_lowercase().contains(&name) {
        return Some("must not contain the username".into());
    }
    if zxcvbn::zxcvbn(password, &[username]).guesses_log10() < MIN_PASSWORD_GUESSES_LOG10 {
        return Some(
            "is too easy to guess: it is a common password or close to one; a few unrelated words make a better one"
                .into(),
        );
    }
    None
}

fn bearer(headers: &HeaderMap) -> AppResult<Option<&str>> {
    let Some(value) = headers.get(header::AUTHORIZATION) else {
        return Ok(None);
    };
    let value = value
        .to_str()
        .map_err(|_| AppError::Unauthorized("Authorization header is not text".into()))?;
    match value.split_once(' ') {
        Some((scheme, token))
            if scheme.eq_ignore_ascii_case("bearer") && !token.trim().is_empty() =>
        {
            Ok(Some(token.trim()))
        }
        _ => Err(AppError::Unauthorized(
            "Authorization must be 'Bearer <token>'".into(),
        )),
    }
}

/// A cookie's name as the server sets it: over TLS with the `__Host-` prefix, which a
/// browser keeps only when it came `Secure`, for the path `/`, from this very host.
pub(crate) fn cookie_name(config: &crate::state::ServerConfig, base: &str) -> String {
    if config.https() {
        format!("__Host-{base}")
    } else {
        base.to_string()
    }
}

/// A `Set-Cookie` value: HttpOnly, SameSite=Strict, for the whole site, and `Secure`
/// over TLS.
pub(crate) fn set_cookie(
    config: &crate::state::ServerConfig,
    base: &str,
    value: &str,
    max_age_s: i64,
) -> String {
    let secure = if config.https() { "; Secure" } else { "" };
    format!(
        "{}={value}; Path=/; HttpOnly; SameSite=Strict; Max-Age={max_age_s}{secure}",
        cookie_name(config, base)
    )
}

/// The value of one cookie; `None` when the request carries none of that name, or two.
/// Two are a cookie tossed in beside ours (set for another path, or from a sibling host
/// over plain HTTP), and which a browser sends first is its choice, not ours: picking
/// either could sign the user into a stranger's session (docs/security.md, V7).
pub(crate) fn cookie<'a>(headers: &'a HeaderMap, name: &str) -> Option<&'a str> {
    let mut values = headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|pair| pair.trim().split_once('='))
        .filter(|(k, _)| *k == name)
        .map(|(_, v)| v);
    let first = values.next();
    match values.next() {
        Some(_) => None,
        None => first,
    }
}

/// Who sent these headers: an API token, the bootstrap token, or a session cookie.
pub(crate) async fn authenticate(state: &AppState, headers: &HeaderMap) -> AppResult<Principal> {
    if let Some(token) = bearer(headers)? {
        if let Some(bootstrap) = &state.config.bootstrap_token
            && same_secret(token, bootstrap)
        {
            return Ok(Principal {
                user_id: None,
                username: "bootstrap".into(),
                role: Role::Admin,
                must_change_password: false,
                units: Units::AsGiven,
                session: None,
            });
        }
        let hash = token_hash(token);
        if let Some(user) = db::tokens::user_for(&state.db.read, &hash).await? {
            return Principal::of_user(&user, None);
        }
        if db::devices::by_token(&state.db.read, &hash)
            .await?
            .is_some()
        {
            // Said only in the log: the answer must not tell a device token from none.
            tracing::warn!("a device token was sent to a route other than the bridge's");
        }
        return Err(not_signed_in());
    }
    if let Some(secret) = cookie(headers, &cookie_name(&state.config, SESSION_COOKIE)) {
        return match db::sessions::find(&state.db.read, &token_hash(secret)).await? {
            Some(row) => {
                let session = BrowserSession {
                    id: row.id,
                    csrf_token: row.csrf_token.clone(),
                    idle_until_ms: row.idle_until_ms,
                };
                Principal::of_user(&row.user, Some(session))
            }
            None => Err(not_signed_in()),
        };
    }
    Err(not_signed_in())
}

/// The one answer for every credential missing, unknown, revoked, expired or of the wrong
/// kind: which it was is for the log, not for a guesser.
pub(crate) fn not_signed_in() -> AppError {
    AppError::Unauthorized(
        "not signed in: sign in, or send 'Authorization: Bearer <api token>'".into(),
    )
}

/// The device behind a bridge connection's token; 401 for anything else.
pub(crate) async fn authenticate_device(
    state: &AppState,
    headers: &HeaderMap,
) -> AppResult<DeviceRow> {
    let token = bearer(headers)?.ok_or_else(|| {
        AppError::Unauthorized("send 'Authorization: Bearer <device token>'".into())
    })?;
    match db::devices::by_token(&state.db.read, &token_hash(token)).await? {
        Some(device) if device.revoked_ms.is_none() => Ok(device),
        Some(_) => Err(AppError::Unauthorized(
            "this device's token was revoked".into(),
        )),
        None => Err(AppError::Unauthorized("unknown device token".into())),
    }
}

/// Checks a signed-in caller against a route's access rule: role, one-time password, and
/// the CSRF token of a session's state-changing request.
pub(crate) fn permit(
    principal: &Principal,
    access: Access,
    method: &Method,
    headers: &HeaderMap,
) -> AppResult<()> {
    if let Some(session) = &principal.session
        && !matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS)
    {
        let sent = headers
            .get(CSRF_HEADER)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("");
        if !same_secret(sent, &session.csrf_token) {
            return Err(AppError::Forbidden(format!(
                "a signed-in request that changes something must send the session's CSRF token in {CSRF_HEADER}"
            )));
        }
    }
    match access {
        Access::Public | Access::Anyone => Ok(()),
        Access::Device => Err(AppError::Unauthorized(
            "this endpoint takes a device token".into(),
        )),
        Access::Role(_) if principal.must_change_password => Err(AppError::Forbidden(
            "change your one-time password first: POST /api/v1/session/password".into(),
        )),
        Access::Role(needed) if principal.role < needed => Err(AppError::Forbidden(format!(
            "this needs the {} role; {} is {}",
            needed.as_str(),
            principal.username,
            principal.role.as_str()
        ))),
        Access::Role(_) => Ok(()),
    }
}

/// Middleware of every signed-in route: authenticates, checks the route's rule, and puts
/// the [`Principal`] in the request for the handler.
pub(crate) async fn authorize(
    state: AppState,
    access: Access,
    mut request: Request,
    next: Next,
) -> Result<Response, AppError> {
    let principal = authenticate(&state, request.headers()).await?;
    permit(&principal, access, request.method(), request.headers())?;
    // A change is the user's doing; a read may be a page's poll or feed, which is not.
    if !matches!(*request.method(), Method::GET | Method::HEAD) {
        let cab = is_cab(request.method(), request.uri().path());
        keep_alive(&state, &principal, cab).await?;
    }
    request.extensions_mut().insert(principal);
    Ok(next.run(request).await)
}

/// Axum's form of [`authorize`] for one rule.
pub(crate) async fn authorize_layer(
    State((state, access)): State<(AppState, Access)>,
    request: Request,
    next: Next,
) -> Result<Response, AppError> {
    authorize(state, access, request, next).await
}

#[cfg(test)]
mod tests {
    use super::*;
    use argon2::password_hash::{PasswordHasher, PasswordVerifier};

    #[test]
    fn the_cab_is_its_page_and_its_keys() {
        assert!(is_cab(&Method::GET, "/jobs/12/cab"));
        assert!(is_cab(&Method::POST, "/api/v1/jobs/12/keys"));
        for (method, path) in [
            (Method::GET, "/jobs/12"),
            (Method::GET, "/jobs/x/cab"),
            (Method::GET, "/jobs/12/cab/more"),
            (Method::POST, "/api/v1/jobs/12/finish"),
            (Method::GET, "/api/v1/jobs/12/keys"),
            (Method::POST, "/api/v1/calibrations/3/keys"),
            (Method::GET, "/"),
        ] {
            assert!(!is_cab(&method, path), "{method} {path}");
        }
    }

    #[test]
    fn common_passwords_and_the_username_are_refused() {
        for common in [
            "password123",
            "qwertyuiop",
            "1234567890",
            "iloveyou12",
            "Password1!",
            "letmein2024",
        ] {
            assert!(password_problem(common, "farmer").is_some(), "{common}");
        }
        assert_eq!(
            password_problem("farmer-north-field", "farmer").as_deref(),
            Some("must not contain the username")
        );
        assert!(password_problem("short", "x").is_some_and(|p| p.starts_with("must be at least")));
        for good in [
            "another-long-password",
            "one-time-password-1",
            "browser-test-password-1",
            "tractor oak river 42",
        ] {
            assert_eq!(password_problem(good, "farmer"), None, "{good}");
        }
    }

    #[test]
    fn hashes_in_reused_memory_are_argon2ids_own() {
        let mut memory = Vec::new();
        // Ours, checked by argon2's own verifier, and in the same memory again.
        let ours = hash_password_with(&mut memory, "correct horse").expect("hash");
        assert!(
            ours.starts_with("$argon2id$v=19$m=19456,t=2,p=1$"),
            "{ours}"
        );
        let parsed = PasswordHash::new(&ours).expect("parses");
        assert!(
            argon2::Argon2::default()
                .verify_password(b"correct horse", &parsed)
                .is_ok()
        );
        assert!(verify_password_with(&mut memory, "correct horse", &ours).expect("verify"));
        assert!(!verify_password_with(&mut memory, "correct horsf", &ours).expect("verify"));
        // Argon2's own, as stored before, checked by ours.
        let salt = SaltString::generate(&mut OsRng);
        let theirs = argon2::Argon2::default()
            .hash_password(b"battery staple", &salt)
            .expect("hash")
            .to_string();
        assert!(verify_password_with(&mut memory, "battery staple", &theirs).expect("verify"));
        assert!(!verify_password_with(&mut memory, "battery stapler", &theirs).expect("verify"));
        assert!(verify_password_with(&mut memory, "x", "not a hash").is_err());
    }
}
