//! Bounds on the work a stranger can make the server do for a password.
//!
//! Hashing a password with argon2id takes 19 MiB and tens of milliseconds on purpose, so a
//! flood of sign-ins must not run them all at once: [`Passwords`] runs a few at a time, and
//! one that cannot start within [`HASHING_WAIT`] is answered 503 (`busy`, `Retry-After`).
//! And wrong guesses slow the next ones down: [`Throttle`] counts failures per address and
//! per account and, past a few, makes each further try wait a doubling delay (429,
//! `Retry-After`). An address may guess 10 times, then waits up to a quarter of an hour
//! between guesses; an account from one address 5 times, and from every address together
//! 20 times, then waits up to a minute: a stranger guessing at the farmer's name delays
//! the farmer's own sign-in by a minute at most, and only after many guesses.

use crate::auth;
use crate::error::{AppError, AppResult};
use crate::offload::Offload;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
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
    threads: Offload,
    /// The hashes' working memory, one buffer a turn, reused: 19 MiB each, kept.
    memory: Arc<Mutex<Vec<Vec<argon2::Block>>>>,
}

impl Passwords {
    /// Hashing on `threads`.
    pub(crate) fn new(threads: Offload) -> Passwords {
        Passwords {
            turns: Arc::new(Semaphore::new(HASHING_AT_ONCE)),
            threads,
            memory: Arc::new(Mutex::new(Vec::new())),
        }
    }

    /// Runs `f` with a working buffer on an office thread, when a turn comes.
    async fn with_memory<T: Send + 'static>(
        &self,
        f: impl FnOnce(&mut Vec<argon2::Block>) -> anyhow::Result<T> + Send + 'static,
    ) -> AppResult<T> {
        let _turn = self.turn().await?;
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

    async fn turn(&self) -> AppResult<tokio::sync::OwnedSemaphorePermit> {
        match tokio::time::timeout(HASHING_WAIT, self.turns.clone().acquire_owned()).await {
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
        self.with_memory(move |memory| auth::hash_password_with(memory, &password))
            .await
    }

    /// Checks a password against its stored hash when its turn comes.
    pub(crate) async fn verify(&self, password: String, stored: String) -> AppResult<bool> {
        self.with_memory(move |memory| auth::verify_password_with(memory, &password, &stored))
            .await
    }
}

/// Wrong guesses an address may make before each further one waits.
pub(crate) const FREE_GUESSES_PER_ADDRESS: u32 = 10;
/// Wrong guesses at one account before each further one waits.
pub(crate) const FREE_GUESSES_PER_ACCOUNT: u32 = 5;
/// The longest an address waits between guesses.
pub(crate) const MAX_ADDRESS_DELAY: Duration = Duration::from_secs(15 * 60);
/// The longest an account's sign-in waits: a stranger cannot lock the farmer out.
pub(crate) const MAX_ACCOUNT_DELAY: Duration = Duration::from_secs(60);
/// Entries not touched for this long are forgotten.
const FORGET_AFTER: Duration = Duration::from_secs(3600);
/// The most entries kept; past it the oldest are forgotten first.
const MAX_ENTRIES: usize = 100_000;

/// What one key (an address, an account) has done.
#[derive(Debug, Clone, Copy)]
struct Strikes {
    failures: u32,
    /// No try before this.
    until: Instant,
    last: Instant,
}

/// Failures per key, and the delay they earn.
#[derive(Debug, Default)]
pub(crate) struct Throttle {
    strikes: Mutex<HashMap<String, Strikes>>,
}

/// What a key is: how many guesses it has free, and its longest delay.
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

impl Throttle {
    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Strikes>> {
        self.strikes.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// 429 with the longest wait any of `keys` still has, or `Ok` when none must wait.
    pub(crate) fn check(&self, keys: &[String]) -> AppResult<()> {
        let now = Instant::now();
        let strikes = self.lock();
        let wait = keys
            .iter()
            .filter_map(|k| strikes.get(k))
            .filter(|s| s.until > now)
            .map(|s| s.until - now)
            .max();
        match wait {
            Some(wait) => {
                let seconds = wait.as_secs() + 1;
                Err(AppError::TooManyTries {
                    message: format!("too many wrong passwords; wait {seconds} s and try again"),
                    retry_after_s: seconds,
                })
            }
            None => Ok(()),
        }
    }

    /// Counts a wrong guess against `key`; past its free guesses the next try waits 1 s,
    /// then 2, 4, ... up to the limit's cap.
    pub(crate) fn failed(&self, key: &str, limit: Limit) {
        let now = Instant::now();
        let mut strikes = self.lock();
        if strikes.len() >= MAX_ENTRIES {
            strikes.retain(|_, s| now.duration_since(s.last) < FORGET_AFTER);
            if strikes.len() >= MAX_ENTRIES
                && let Some(oldest) = strikes
                    .iter()
                    .min_by_key(|(_, s)| s.last)
                    .map(|(k, _)| k.clone())
            {
                strikes.remove(&oldest);
            }
        }
        let entry = strikes.entry(key.to_string()).or_insert(Strikes {
            failures: 0,
            until: now,
            last: now,
        });
        if now.duration_since(entry.last) >= FORGET_AFTER {
            entry.failures = 0;
        }
        entry.failures += 1;
        entry.last = now;
        if entry.failures > limit.free {
            let doublings = (entry.failures - limit.free - 1).min(20);
            let delay = Duration::from_secs(1u64 << doublings).min(limit.cap);
            entry.until = now + delay;
            tracing::warn!(
                key,
                failures = entry.failures,
                delay_s = delay.as_secs(),
                "wrong password: the next try waits"
            );
        }
    }

    /// Forgets `key`'s failures (a right password).
    pub(crate) fn succeeded(&self, key: &str) {
        self.lock().remove(key);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failures_past_the_free_ones_earn_a_doubling_delay_up_to_the_cap() {
        let t = Throttle::default();
        let key = "user:farmer".to_string();
        let limit = Limit {
            free: 2,
            cap: Duration::from_secs(4),
        };
        for _ in 0..2 {
            t.failed(&key, limit);
            assert!(t.check(std::slice::from_ref(&key)).is_ok());
        }
        let wait = |t: &Throttle| match t.check(std::slice::from_ref(&key)) {
            Err(AppError::TooManyTries { retry_after_s, .. }) => retry_after_s,
            other => panic!("{other:?}"),
        };
        t.failed(&key, limit);
        assert_eq!(wait(&t), 1);
        t.failed(&key, limit);
        assert_eq!(wait(&t), 2);
        t.failed(&key, limit);
        assert_eq!(wait(&t), 4);
        t.failed(&key, limit);
        assert_eq!(wait(&t), 4, "capped");
        t.succeeded(&key);
        assert!(t.check(&[key]).is_ok());
    }
}

/// Signs the sign-in form's CSRF tokens with a key only this process knows, so a token a
/// stranger plants in a farmer's browser (a cookie set from another machine on the LAN)
/// is refused: the double-submit check alone would take any pair that matches.
#[derive(Clone)]
pub(crate) struct LoginSigner {
    key: Arc<[u8; 32]>,
}

impl std::fmt::Debug for LoginSigner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LoginSigner(..)")
    }
}

impl LoginSigner {
    /// A signer with a fresh random key (forms from before a restart expire).
    pub(crate) fn new() -> anyhow::Result<LoginSigner> {
        let mut key = [0u8; 32];
        rand::TryRngCore::try_fill_bytes(&mut rand::rngs::OsRng, &mut key)
            .map_err(|e| anyhow::anyhow!("reading random bytes: {e}"))?;
        Ok(LoginSigner { key: Arc::new(key) })
    }

    fn mac(&self, nonce: &str) -> String {
        use hmac::Mac as _;
        let mut mac = hmac::Hmac::<sha2::Sha256>::new_from_slice(&self.key[..])
            .expect("HMAC takes a key of any length");
        mac.update(nonce.as_bytes());
        mac.finalize()
            .into_bytes()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// A token: a nonce and its signature.
    pub(crate) fn token(&self, nonce: &str) -> String {
        format!("{nonce}.{}", self.mac(nonce))
    }

    /// Whether `token` is one this process signed.
    pub(crate) fn verify(&self, token: &str) -> bool {
        token.split_once('.').is_some_and(|(nonce, mac)| {
            !nonce.is_empty() && auth::same_secret(mac, &self.mac(nonce))
        })
    }
}
