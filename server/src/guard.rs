//! Bounds on the work a stranger can make the server do for a password.
//!
//! Hashing a password with argon2id takes 19 MiB and tens of milliseconds on purpose, so a
//! flood of sign-ins must not run them all at once: [`Passwords`] runs a few at a time, and
//! one that cannot start within [`HASHING_WAIT`] is answered 503 (`busy`, `Retry-After`).
//! One more turn is kept for sign-ins with a valid device cookie, so a flood of strangers'
//! sign-ins does not turn the farmer's browser away.
//!
//! And wrong guesses slow the next ones down: [`Throttle`] counts failures per address and
//! per account, in the database that every server on it shares, and, past a few, makes
//! each further try wait a doubling delay (429, `Retry-After`). An address may guess 10
//! times, then waits up to a quarter of an hour between guesses; an account from one
//! address 5 times, and from every address together 20 times, then waits up to a minute.
//! A browser its user signed in from before carries a device cookie ([`Signer`], the
//! OWASP "device cookies" scheme): its sign-ins are counted against that cookie alone (5
//! free, then up to a quarter of an hour), never against the address or the account, so a
//! stranger guessing at the farmer's name cannot keep the farmer out at all
//! (docs/security.md, V6).

use crate::auth;
use crate::error::{AppError, AppResult};
use crate::offload::Offload;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::Semaphore;

/// How many password hashes run at once (each holds 19 MiB while it runs).
pub(crate) const HASHING_AT_ONCE: usize = 2;
/// How long a sign-in waits for a turn to hash before it is answered 503.
pub(crate) const HASHING_WAIT: Duration = Duration::from_secs(3);

/// Password hashing, a few at a time, on threads of its own: a fixed few threads, so the
/// memory each hash takes is reused, not kept once per blocking thread a flood started.
#[derive(Debug, Clone)]
pub(crate) struct Passwords {
    turns: Arc<Semaphore>,
    /// The turn kept for sign-ins with a valid device cookie, so a flood of strangers'
    /// sign-ins cannot keep the farmer's browser waiting for a turn.
    trusted_turn: Arc<Semaphore>,
    threads: Offload,
    /// The hashes' working memory, one buffer a turn, reused: 19 MiB each, kept.
    memory: Arc<Mutex<Vec<Vec<argon2::Block>>>>,
}

impl Passwords {
    /// Hashing on `threads`.
    pub(crate) fn new(threads: Offload) -> Passwords {
        Passwords {
            turns: Arc::new(Semaphore::new(HASHING_AT_ONCE)),
            trusted_turn: Arc::new(Semaphore::new(1)),
            threads,
            memory: Arc::new(Mutex::new(Vec::new())),
        }
    }

    /// Runs `f` with a working buffer on a hashing thread, when a turn comes.
    async fn with_memory<T: Send + 'static>(
        &self,
        trusted: bool,
        f: impl FnOnce(&mut Vec<argon2::Block>) -> anyhow::Result<T> + Send + 'static,
    ) -> AppResult<T> {
        let _turn = self.turn(trusted).await?;
        let pool = self.memory.clone();
        Ok(self
            .threads
            .run(move || {
                let mut memory = pool
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .pop()
                    .unwrap_or_default();
                let answer = f(&mut memory);
                pool.lock().unwrap_or_else(|e| e.into_inner()).push(memory);
                answer
            })
            .await??)
    }

    async fn turn(&self, trusted: bool) -> AppResult<tokio::sync::OwnedSemaphorePermit> {
        let turns = match trusted {
            true => &self.trusted_turn,
            false => &self.turns,
        };
        match tokio::time::timeout(HASHING_WAIT, turns.clone().acquire_owned()).await {
            Ok(Ok(permit)) => Ok(permit),
            _ => {
                tracing::warn!("password hashing is at its limit: a sign-in was turned away");
                Err(AppError::Busy(
                    "too many sign-ins at once; try again in a moment".into(),
                ))
            }
        }
    }

    /// Hashes a new password when its turn comes.
    pub(crate) async fn hash(&self, password: String) -> AppResult<String> {
        self.with_memory(false, move |memory| {
            auth::hash_password_with(memory, &password)
        })
        .await
    }

    /// Checks a password against its stored hash when its turn comes; `trusted` (a
    /// sign-in with a valid device cookie) takes the turn kept for those.
    pub(crate) async fn verify(
        &self,
        password: String,
        stored: String,
        trusted: bool,
    ) -> AppResult<bool> {
        self.with_memory(trusted, move |memory| {
            auth::verify_password_with(memory, &password, &stored)
        })
        .await
    }
}

/// Wrong guesses an address may make before each further one waits.
pub(crate) const FREE_GUESSES_PER_ADDRESS: u32 = 10;
/// Wrong guesses at one account before each further one waits.
pub(crate) const FREE_GUESSES_PER_ACCOUNT: u32 = 5;
/// Wrong guesses through one device cookie before each further one waits.
pub(crate) const FREE_GUESSES_PER_DEVICE: u32 = 5;
/// The longest an address waits between guesses.
pub(crate) const MAX_ADDRESS_DELAY: Duration = Duration::from_secs(15 * 60);
/// The longest an account's sign-in waits without a device cookie.
pub(crate) const MAX_ACCOUNT_DELAY: Duration = Duration::from_secs(60);
/// The longest a device cookie that guessed wrong too often waits: it is then as locked
/// as an address.
pub(crate) const MAX_DEVICE_DELAY: Duration = Duration::from_secs(15 * 60);
/// Counts not added to for this long are forgotten.
const FORGET_AFTER: Duration = Duration::from_secs(3600);

/// Wrong passwords per subject (an address, an account, a device cookie) and the delay
/// they earn, counted in the database so that every server on it counts together.
#[derive(Debug, Clone)]
pub(crate) struct Throttle {
    db: crate::db::Db,
}

/// What a subject is: how many guesses it has free, and its longest delay.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Limit {
    /// Wrong guesses before any delay.
    pub free: u32,
    /// The longest delay.
    pub cap: Duration,
}

/// An address's limit.
pub(crate) const ADDRESS: Limit = Limit {
    free: FREE_GUESSES_PER_ADDRESS,
    cap: MAX_ADDRESS_DELAY,
};
/// An account's limit, from one address.
pub(crate) const ACCOUNT: Limit = Limit {
    free: FREE_GUESSES_PER_ACCOUNT,
    cap: MAX_ACCOUNT_DELAY,
};
/// An account's limit from every address together: enough free guesses that a stranger
/// elsewhere does not delay the farmer's own sign-in until they have guessed a lot.
pub(crate) const ACCOUNT_ANYWHERE: Limit = Limit {
    free: 4 * FREE_GUESSES_PER_ACCOUNT,
    cap: MAX_ACCOUNT_DELAY,
};
/// A device cookie's limit: the sign-ins of a browser its user signed in from before are
/// counted here alone, not against the account (docs/security.md, V6).
pub(crate) const DEVICE: Limit = Limit {
    free: FREE_GUESSES_PER_DEVICE,
    cap: MAX_DEVICE_DELAY,
};

/// The delay the `failures`-th wrong guess earns under `limit`: none for the free ones,
/// then 1 s, 2, 4, ... up to the cap.
pub(crate) fn delay_after(failures: i64, limit: Limit) -> Option<Duration> {
    let past = failures - i64::from(limit.free);
    (past > 0).then(|| Duration::from_secs(1u64 << (past - 1).min(20)).min(limit.cap))
}

impl Throttle {
    /// Counting in `db`.
    pub(crate) fn new(db: crate::db::Db) -> Throttle {
        Throttle { db }
    }

    /// 429 with the longest wait any of `subjects` still has, or `Ok` when none must wait.
    pub(crate) async fn check(&self, subjects: &[String]) -> AppResult<()> {
        let now = crate::db::now_ms();
        let waiting = crate::db::sign_in::waiting(&self.db.write, subjects, now).await?;
        match waiting.iter().map(|s| s.until_ms - now).max() {
            Some(wait_ms) => {
                let seconds = u64::try_from(wait_ms / 1000).unwrap_or(0) + 1;
                Err(AppError::TooManyTries {
                    message: format!("too many wrong passwords; wait {seconds} s and try again"),
                    retry_after_s: seconds,
                })
            }
            None => Ok(()),
        }
    }

    /// Counts a wrong guess against `subject`; past its free guesses the next try waits.
    pub(crate) async fn failed(&self, subject: &str, limit: Limit) -> AppResult<()> {
        let now = crate::db::now_ms();
        let forget = now - crate::state::duration_ms(FORGET_AFTER);
        let pool = &self.db.write;
        let failures = crate::db::sign_in::strike(pool, subject, now, forget).await?;
        if let Some(delay) = delay_after(failures, limit) {
            crate::db::sign_in::hold_until(pool, subject, now + crate::state::duration_ms(delay))
                .await?;
            tracing::warn!(
                subject,
                failures,
                delay_s = delay.as_secs(),
                "wrong password: the next try waits"
            );
        }
        if failures == 1 {
            // A new subject: forget the ones long quiet, so strangers' names do not pile up.
            crate::db::sign_in::forget_strikes(pool, forget, now).await?;
        }
        Ok(())
    }

    /// Forgets `subject`'s failures (a right password).
    pub(crate) async fn succeeded(&self, subject: &str) -> AppResult<()> {
        Ok(crate::db::sign_in::clear(&self.db.write, subject).await?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failures_past_the_free_ones_earn_a_doubling_delay_up_to_the_cap() {
        let limit = Limit {
            free: 2,
            cap: Duration::from_secs(4),
        };
        let delays: Vec<_> = (1..=6)
            .map(|n| delay_after(n, limit).map(|d| d.as_secs()))
            .collect();
        assert_eq!(delays, [None, None, Some(1), Some(2), Some(4), Some(4)]);
        assert_eq!(delay_after(10_000, DEVICE), Some(MAX_DEVICE_DELAY));
    }

    #[test]
    fn a_signed_token_is_refused_once_changed_expired_or_of_another_kind() {
        let signer = Signer::with_key([7u8; 32]);
        let now = 1_000_000_000;
        let form = signer.form_token("abc", now);
        assert_eq!(signer.form_nonce(&form, now + 1000).as_deref(), Some("abc"));
        assert_eq!(signer.form_nonce(&form, now + FORM_LIFETIME_MS + 1), None);
        assert_eq!(signer.form_nonce(&form.replace("abc", "abd"), now), None);
        assert_eq!(Signer::with_key([8u8; 32]).form_nonce(&form, now), None);
        let device = signer.device_cookie(42, "xyz", now);
        let seen = signer.device(&device, now + 1000).expect("valid");
        assert_eq!((seen.user_id, seen.nonce.as_str()), (42, "xyz"));
        assert!(
            signer
                .device(&device.replace(".42.", ".43."), now)
                .is_none()
        );
        assert!(
            signer
                .device(&device, now + DEVICE_COOKIE_LIFETIME_MS + 1)
                .is_none()
        );
        // A form token is not a device cookie, nor the other way round.
        assert!(signer.device(&form, now).is_none());
        assert_eq!(signer.form_nonce(&device, now), None);
    }
}

/// How long a sign-in form works after `GET /login`.
pub(crate) const FORM_LIFETIME_MS: i64 = 60 * 60 * 1000;
/// How long a device cookie names its browser's user.
pub(crate) const DEVICE_COOKIE_LIFETIME_MS: i64 = 180 * 24 * 60 * 60 * 1000;
/// The name of the shared signing key in the database.
const SIGNING_KEY: &str = "sign_in_hmac";

/// Signs the sign-in form's tokens and the device cookies with one key all the servers on
/// a database share (made by the first to start), so a form from one server signs in on
/// another, and a token a stranger makes up (a cookie planted from another machine on the
/// LAN) is refused: the double-submit check alone would take any pair that matches.
#[derive(Clone)]
pub(crate) struct Signer {
    key: Arc<[u8; 32]>,
}

impl std::fmt::Debug for Signer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Signer(..)")
    }
}

/// A valid device cookie: the user it names, and its own nonce, which its count is kept
/// under.
#[derive(Debug, Clone)]
pub(crate) struct DeviceCookie {
    /// The user who signed in from this browser.
    pub user_id: i64,
    /// What tells this cookie from the user's others.
    pub nonce: String,
}

impl Signer {
    /// The signer of the fleet's key, made now if no server made it before.
    pub(crate) async fn shared(db: &crate::db::Db) -> anyhow::Result<Signer> {
        let fresh = auth::new_secret("")?;
        let stored =
            crate::db::sign_in::key(&db.write, SIGNING_KEY, &fresh, crate::db::now_ms()).await?;
        let digest = <sha2::Sha256 as sha2::Digest>::digest(stored.as_bytes());
        Ok(Signer::with_key(digest.into()))
    }

    /// A signer of `key`.
    pub(crate) fn with_key(key: [u8; 32]) -> Signer {
        Signer { key: Arc::new(key) }
    }

    /// The signature of `payload` as a token of `kind`: a form token's never passes for a
    /// device cookie's.
    fn mac(&self, kind: &str, payload: &str) -> String {
        use hmac::Mac as _;
        let mut mac = hmac::Hmac::<sha2::Sha256>::new_from_slice(&self.key[..])
            .expect("HMAC takes a key of any length");
        mac.update(kind.as_bytes());
        mac.update(b"\n");
        mac.update(payload.as_bytes());
        mac.finalize()
            .into_bytes()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// `payload.signature` when the signature is `kind`'s, else `None`.
    fn signed<'a>(&self, kind: &str, token: &'a str) -> Option<&'a str> {
        let (payload, mac) = token.rsplit_once('.')?;
        auth::same_secret(mac, &self.mac(kind, payload)).then_some(payload)
    }

    /// A sign-in form's token made at `now_ms`: its nonce, its time, their signature.
    pub(crate) fn form_token(&self, nonce: &str, now_ms: i64) -> String {
        let payload = format!("{nonce}.{now_ms}");
        format!("{payload}.{}", self.mac("form", &payload))
    }

    /// The nonce of a form token this fleet signed within [`FORM_LIFETIME_MS`] of `now_ms`.
    pub(crate) fn form_nonce(&self, token: &str, now_ms: i64) -> Option<String> {
        let (nonce, made) = self.signed("form", token)?.split_once('.')?;
        let made: i64 = made.parse().ok()?;
        let fresh = made <= now_ms + 60_000 && now_ms - made <= FORM_LIFETIME_MS;
        (fresh && !nonce.is_empty()).then(|| nonce.to_string())
    }

    /// A device cookie for `user_id` made at `now_ms`.
    pub(crate) fn device_cookie(&self, user_id: i64, nonce: &str, now_ms: i64) -> String {
        let payload = format!("d.{user_id}.{now_ms}.{nonce}");
        format!("{payload}.{}", self.mac("device", &payload))
    }

    /// What a device cookie this fleet signed within [`DEVICE_COOKIE_LIFETIME_MS`] says.
    pub(crate) fn device(&self, cookie: &str, now_ms: i64) -> Option<DeviceCookie> {
        let payload = self.signed("device", cookie)?;
        let mut parts = payload.splitn(4, '.');
        let (Some("d"), Some(user), Some(made), Some(nonce)) =
            (parts.next(), parts.next(), parts.next(), parts.next())
        else {
            return None;
        };
        let made: i64 = made.parse().ok()?;
        let user_id: i64 = user.parse().ok()?;
        let fresh = made <= now_ms + 60_000 && now_ms - made <= DEVICE_COOKIE_LIFETIME_MS;
        (fresh && !nonce.is_empty()).then(|| DeviceCookie {
            user_id,
            nonce: nonce.to_string(),
        })
    }
}
