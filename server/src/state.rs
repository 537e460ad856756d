//! What every handler shares.

use crate::cache::PrescriptionCache;
use crate::db::Db;
use crate::live::Hub;
use crate::offload::Offload;
use std::sync::Arc;
use wheelgrid_core::limits::DEFAULT_MAX_RATE;

/// The free space below which bridge messages are no longer stored, by default.
pub(crate) const DEFAULT_MIN_FREE_MB: u64 = 256;

/// Settings fixed at start.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// `WHEELGRID_BOOTSTRAP_TOKEN`: accepted as an administrator's API token.
    pub bootstrap_token: Option<String>,
    /// `WHEELGRID_MAX_RATE`: the highest rate a prescription may give, per hectare.
    pub max_rate: f64,
    /// `WHEELGRID_MIN_FREE_MB`: below this much free space on the database's disk, bridge
    /// messages are refused (`storage_full`) rather than stored.
    pub min_free_mb: u64,
    /// The host names requests may carry besides IP addresses (`WHEELGRID_ALLOWED_HOSTS`,
    /// the listen address's host, the machine's name, `localhost`).
    pub allowed_hosts: crate::edge::AllowedHosts,
    /// `WHEELGRID_BEHIND_TLS_PROXY`: a proxy in front terminates TLS and appends the
    /// client's address to `X-Forwarded-For`. Cookies are then `Secure` with the
    /// `__Host-` prefix, every answer carries HSTS, and throttles count the forwarded
    /// address.
    pub behind_tls_proxy: bool,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            bootstrap_token: None,
            max_rate: DEFAULT_MAX_RATE,
            min_free_mb: DEFAULT_MIN_FREE_MB,
            allowed_hosts: crate::edge::AllowedHosts::new([]),
            behind_tls_proxy: false,
        }
    }
}

/// The server's shared state: cheap to clone.
#[derive(Debug, Clone)]
pub struct AppState {
    /// The database.
    pub db: Db,
    /// Settings.
    pub config: Arc<ServerConfig>,
    /// Everything live: connections, running jobs, the log writer's queue.
    pub hub: Arc<Hub>,
    /// The threads for office work that costs CPU.
    pub offload: Offload,
    /// Prescription versions, parsed.
    pub prescriptions: Arc<PrescriptionCache>,
    /// Password hashing, a few at a time.
    pub(crate) passwords: crate::guard::Passwords,
    /// Wrong passwords per address and account.
    pub(crate) throttle: Arc<crate::guard::Throttle>,
    /// Signs the sign-in form's CSRF tokens.
    pub(crate) login_signer: crate::guard::LoginSigner,
}
