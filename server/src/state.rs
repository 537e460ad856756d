//! What every handler shares.

use crate::cache::PrescriptionCache;
use crate::db::Db;
use crate::live::Hub;
use crate::offload::Offload;
use std::sync::Arc;
use std::time::Duration;
use wheelgrid_core::limits::DEFAULT_MAX_RATE;

/// The free space below which bridge messages are no longer stored, by default.
pub(crate) const DEFAULT_MIN_FREE_MB: u64 = 256;

/// How long an office session lasts without use, by default.
pub(crate) const DEFAULT_OFFICE_IDLE: Duration = Duration::from_secs(30 * 60);
/// How long a cab page's session lasts without use, by default: a morning's work with
/// the phone in its holder and the keys on the bridge.
pub(crate) const DEFAULT_CAB_IDLE: Duration = Duration::from_secs(4 * 60 * 60);
/// How long a one-time password works, by default.
pub(crate) const DEFAULT_ONE_TIME_PASSWORD: Duration = Duration::from_secs(72 * 60 * 60);

/// Settings fixed at start.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// `WHEELGRID_BOOTSTRAP_TOKEN`: accepted as an administrator's API token.
    pub bootstrap_token: Option<String>,
    /// `WHEELGRID_MAX_RATE`: the highest rate a prescription may give, per hectare.
    pub max_rate: f64,
    /// `WHEELGRID_OFF_RATE`: how far a measured rate may differ from the commanded one
    /// before a job warns `off_rate`, a fraction (docs/method.md section 12).
    pub off_rate: f64,
    /// `WHEELGRID_MIN_FREE_MB`: below this much free space on the database's disk, bridge
    /// messages are refused (`storage_full`) rather than stored.
    pub min_free_mb: u64,
    /// `WHEELGRID_UNCHAINED_LOG`: the log stored without its chain, for the benchmark
    /// that prices it only.
    pub unchained_log: bool,
    /// `WHEELGRID_LIVE_PRIORITY`: how the log writer is scheduled.
    pub live_priority: crate::worlds::LivePriority,
    /// The host names requests may carry besides IP addresses (`WHEELGRID_ALLOWED_HOSTS`,
    /// the listen address's host, the machine's name, `localhost`).
    pub allowed_hosts: crate::edge::AllowedHosts,
    /// `WHEELGRID_BEHIND_TLS_PROXY`: a proxy in front terminates TLS and appends the
    /// client's address to `X-Forwarded-For`. Cookies are then `Secure` with the
    /// `__Host-` prefix, every answer carries HSTS, and throttles count the forwarded
    /// address.
    pub behind_tls_proxy: bool,
    /// `WHEELGRID_TRUSTED_PROXIES`: behind a TLS proxy, the peers whose `X-Forwarded-For`
    /// is believed (loopback when none is given); any other peer is its own client.
    pub trusted_proxies: crate::edge::TrustedProxies,
    /// `--tls-cert`/`--tls-key`: the server itself serves HTTPS and WSS. Cookies and HSTS
    /// are then as behind a TLS proxy; addresses are the peers'.
    pub tls: Option<Arc<rustls::ServerConfig>>,
    /// `WHEELGRID_IDLE_MINUTES`: an office session ends after this long without use.
    pub office_idle: Duration,
    /// `WHEELGRID_CAB_IDLE_MINUTES`: how long a session used on a cab page lasts without use.
    pub cab_idle: Duration,
    /// `WHEELGRID_ONE_TIME_HOURS`: how long a one-time password works.
    pub one_time_password: Duration,
    /// `WHEELGRID_STANDBY`: on a SQLite file, wait for the server serving it to stop (or
    /// die) and then take over, instead of giving up after a few seconds. Refused on
    /// PostgreSQL, where every server serves at once.
    pub standby: bool,
    /// Who may hold connections and for how long (`WHEELGRID_MAX_CONNECTIONS`,
    /// `WHEELGRID_CONNECTIONS_PER_ADDRESS`, `WHEELGRID_CONNECTION_LIFETIME_SECS`,
    /// `WHEELGRID_SEND_DEADLINE_SECS`, `WHEELGRID_FEEDS_PER_USER`).
    pub connections: crate::conn::Limits,
}

impl ServerConfig {
    /// When a one-time password set now stops working, ms since the epoch.
    pub(crate) fn one_time_until_ms(&self) -> i64 {
        crate::db::now_ms().saturating_add(duration_ms(self.one_time_password))
    }

    /// Whether browsers reach the server over HTTPS (its own TLS or a proxy's).
    pub fn https(&self) -> bool {
        self.tls.is_some() || self.behind_tls_proxy
    }
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            bootstrap_token: None,
            max_rate: DEFAULT_MAX_RATE,
            off_rate: wheelgrid_core::job::DEFAULT_OFF_RATE,
            min_free_mb: DEFAULT_MIN_FREE_MB,
            unchained_log: false,
            live_priority: crate::worlds::LivePriority::Realtime,
            allowed_hosts: crate::edge::AllowedHosts::new([]),
            behind_tls_proxy: false,
            trusted_proxies: crate::edge::TrustedProxies::default(),
            tls: None,
            office_idle: DEFAULT_OFFICE_IDLE,
            cab_idle: DEFAULT_CAB_IDLE,
            one_time_password: DEFAULT_ONE_TIME_PASSWORD,
            standby: false,
            connections: crate::conn::Limits::default(),
        }
    }
}

/// The server's shared state: cheap to clone.
#[derive(Debug, Clone)]
pub struct AppState {
    /// The live world's runtime, which the bridges' sessions run on (`worlds`).
    pub(crate) live: tokio::runtime::Handle,
    /// The office world's runtime, which serves every connection's HTTP (`worlds`).
    pub(crate) office: Arc<crate::worlds::Office>,
    /// The database.
    pub db: Db,
    /// Settings.
    pub config: Arc<ServerConfig>,
    /// Everything live: connections, running jobs, the log writer's queue.
    pub hub: Arc<Hub>,
    /// The threads for office work that costs CPU.
    pub offload: Offload,
    /// Where office work on a device is done: here, or on the server holding its lease.
    pub(crate) placement: crate::office::Placement,
    /// Prescription versions, parsed.
    pub prescriptions: Arc<PrescriptionCache>,
    /// Password hashing, a few at a time.
    pub(crate) passwords: crate::guard::Passwords,
    /// Wrong passwords per address, account and device cookie, counted in the database.
    pub(crate) throttle: crate::guard::Throttle,
    /// Signs the sign-in form's tokens and the device cookies with the fleet's key.
    pub(crate) signer: crate::guard::Signer,
    /// Live feeds open, per user.
    pub(crate) feeds: Arc<crate::conn::Feeds>,
}

/// A duration in whole milliseconds, saturating.
pub(crate) fn duration_ms(d: Duration) -> i64 {
    i64::try_from(d.as_millis()).unwrap_or(i64::MAX)
}
