//! What every handler shares.

use crate::db::Db;
use crate::live::Hub;
use std::sync::Arc;

/// Settings fixed at start.
#[derive(Debug, Clone, Default)]
pub struct ServerConfig {
    /// `WHEELGRID_BOOTSTRAP_TOKEN`: accepted as an administrator's API token.
    pub bootstrap_token: Option<String>,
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
}
