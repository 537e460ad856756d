//! The wheelgrid server: the imperative shell around `wheelgrid-core`.
//!
//! [`router`] builds the whole HTTP surface from an [`AppState`]; [`serve`] runs it on a
//! listener the caller has already bound (tests bind port 0) until a shutdown signal. The
//! binary `wheelgrid` only parses its command line ([`cli`]) and calls in here;
//! `wheelgrid-demo`, a package above the server and the bridge, runs the server in its
//! own process through [`start_on`], [`create_administrator`] and [`serve`].
#![warn(missing_docs, unreachable_pub)]

pub(crate) mod api;
pub(crate) mod auth;
pub(crate) mod cache;
pub(crate) mod calibrate;
pub mod cli;
pub mod conn;
pub mod db;
pub mod edge;
pub(crate) mod error;
pub(crate) mod extract;
pub(crate) mod guard;
pub mod i18n;
pub(crate) mod live;
pub(crate) mod metrics;
pub(crate) mod office;
pub(crate) mod offload;
pub(crate) mod openapi;
pub(crate) mod pages;
pub(crate) mod plot;
#[cfg(test)]
mod router_tests;
pub(crate) mod service;
pub(crate) mod state;
pub mod tls;
pub mod verify;
pub(crate) mod worlds;
pub use worlds::{LivePriority, REALTIME_PRIORITY, realtime};

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;

pub use state::{AppState, ServerConfig};

/// How long one request may take before it is answered 408.
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(60);

/// The whole HTTP surface.
pub fn router(state: AppState) -> Router {
    let hosts = state.config.allowed_hosts.clone();
    let tls = state.config.https();
    Router::new()
        .merge(api::router(&state))
        .merge(pages::router(&state))
        .fallback(not_found)
        .method_not_allowed_fallback(api::method_not_allowed)
        .layer(axum::extract::DefaultBodyLimit::disable())
        .layer(axum::middleware::from_fn(edge::check_origin))
        .layer(axum::middleware::from_fn(i18n::choose))
        .layer(TimeoutLayer::with_status_code(
            StatusCode::REQUEST_TIMEOUT,
            REQUEST_TIMEOUT,
        ))
        .layer(axum::middleware::from_fn_with_state(
            tls,
            edge::security_headers,
        ))
        .layer(axum::middleware::from_fn_with_state(
            hosts,
            edge::check_host,
        ))
        .layer(TraceLayer::new_for_http())
        .with_state(state)
}

/// The answer to a path nothing serves: a page for a browser, the API's error shape for
/// everything else.
async fn not_found(uri: axum::http::Uri, headers: axum::http::HeaderMap) -> Response {
    match pages::missing_page(&uri, &headers) {
        Some(page) => page,
        None => api::not_found().await.into_response(),
    }
}

/// The shortest bootstrap token the server takes: it is an administrator's key.
pub const MIN_BOOTSTRAP_CHARS: usize = 32;

/// The fewest different characters a bootstrap token may hold. `aaaa...` holds one; 32
/// random hex digits hold fewer than 8 about once in 30 million draws.
pub const MIN_BOOTSTRAP_DISTINCT: usize = 8;

/// `GET /healthz`: 200 once the database answers; `storage_full` says whether bridge
/// messages are being refused for want of disk space.
pub(crate) async fn health(State(state): State<AppState>) -> Result<Json<Health>, error::AppError> {
    state.db.ping().await?;
    Ok(Json(Health {
        status: "ok",
        storage_full: state.hub.storage_full(),
    }))
}

/// What `GET /healthz` answers.
#[derive(Debug, Clone, serde::Serialize, schemars::JsonSchema)]
pub(crate) struct Health {
    /// `ok`.
    status: &'static str,
    /// Whether bridge messages are refused for want of disk space.
    storage_full: bool,
}

/// Opens the database (claiming it for this server), rebuilds every running job from the
/// log and starts the log writer. On a first start with no users and no bootstrap token,
/// also creates an administrator and answers its one-time password.
pub async fn start(
    database_url: &str,
    config: ServerConfig,
) -> anyhow::Result<(AppState, Option<String>)> {
    let opening = db::Opening::Server {
        standby: config.standby,
    };
    start_on(db::Db::open_as(database_url, opening).await?, config).await
}

/// [`start`] on a database this server has opened and claimed already
/// (`Db::open_as(url, Opening::Server { .. })`).
pub async fn start_on(
    db: db::Db,
    config: ServerConfig,
) -> anyhow::Result<(AppState, Option<String>)> {
    if let Some(token) = &config.bootstrap_token {
        anyhow::ensure!(
            token.chars().count() >= MIN_BOOTSTRAP_CHARS,
            "WHEELGRID_BOOTSTRAP_TOKEN must be at least {MIN_BOOTSTRAP_CHARS} characters: it is an administrator's key"
        );
        let distinct = token
            .chars()
            .collect::<std::collections::BTreeSet<_>>()
            .len();
        anyhow::ensure!(
            distinct >= MIN_BOOTSTRAP_DISTINCT,
            "WHEELGRID_BOOTSTRAP_TOKEN has only {distinct} different characters: make it \
             random, such as `openssl rand -hex 32` prints (it is an administrator's key)"
        );
        tracing::warn!(
            "WHEELGRID_BOOTSTRAP_TOKEN is set: it acts as an administrator; unset it once users exist"
        );
    }
    db::sessions::delete_expired(&db.write).await?;
    let first_password =
        if config.bootstrap_token.is_none() && db::users::count(&db.read).await? == 0 {
            let password = auth::new_one_time_password()?;
            let hash = auth::hash_password(password.clone()).await?;
            let until = Some(config.one_time_until_ms());
            db::users::insert(&db.write, "admin", &hash, auth::Role::Admin, until).await?;
            Some(password)
        } else {
            None
        };
    let placement = office::Placement::of(&db).await?;
    let (requests, queue) = flume::bounded(live::engine::QUEUE);
    let hub = Arc::new(live::Hub::new(db.clone(), requests));
    let offload = offload::Offload::start()?;
    let state = AppState {
        live: tokio::runtime::Handle::current(),
        office: Arc::new(worlds::Office::start()?),
        db: db.clone(),
        config: Arc::new(config),
        hub: hub.clone(),
        offload,
        placement,
        prescriptions: Arc::new(cache::PrescriptionCache::default()),
        // A thread for each turn: the strangers' and the one kept for device cookies.
        passwords: guard::Passwords::new(offload::Offload::start_named(
            "hashing",
            guard::HASHING_AT_ONCE + 1,
        )?),
        throttle: guard::Throttle::new(db.clone()),
        signer: guard::Signer::shared(&db).await?,
        feeds: Arc::default(),
    };
    // What the running jobs and live runs are computed with, gathered here (it needs the
    // office's reads and the prescription cache) before the writer replays their logs.
    // On a database several servers share, each takes its devices up as it leases them.
    let (jobs, runs) = match state.placement.serves_all() {
        true => service::jobs::running_on(&state, None).await?,
        false => (Vec::new(), Vec::new()),
    };
    let wal = live::engine::WalRestart::default();
    let engine_config = live::engine::EngineConfig {
        db: db.clone(),
        min_free_bytes: state.config.min_free_mb.saturating_mul(1024 * 1024),
        wal: wal.clone(),
        chained: !state.config.unchained_log,
    };
    let engine = tokio::task::spawn_blocking(move || {
        live::engine::Engine::start(hub, engine_config, jobs, runs)
    })
    .await??;
    let priority = state.config.live_priority;
    std::thread::Builder::new()
        .name("log-writer".into())
        .spawn(move || {
            worlds::raise(priority);
            engine.run(queue)
        })?;
    live::engine::checkpoints(&db, state.hub.shutdown().clone(), wal)?;
    state.placement.start(&state);
    service::seal::sweep(&state);
    Ok((state, first_password))
}

/// Creates an administrator `username` with `password` (not a one-time one), and an API
/// token acting for it named `token_name`; answers the token, which is shown this once.
///
/// For a program that runs the server in its own process and drives it through the API,
/// as `wheelgrid-demo` does: a served farm's users come from the first start and the
/// API. Fails when the name is taken.
pub async fn create_administrator(
    db: &db::Db,
    username: &str,
    password: &str,
    token_name: &str,
) -> anyhow::Result<String> {
    use anyhow::Context as _;
    let hash = auth::hash_password(password.to_string()).await?;
    let user = db::users::insert(&db.write, username, &hash, auth::Role::Admin, None)
        .await?
        .with_context(|| format!("creating the administrator {username}: the name is taken"))?;
    let (_, token) = service::users::issue_token(db, user.id, token_name).await?;
    Ok(token)
}

/// How long a client may take to send a request's headers, and how long a connection
/// may go without starting a request (HTTP/1.1 kept alive or HTTP/2, whose PINGs do not
/// count): a half-sent request or an idle socket is closed after it, so a stranger cannot
/// hold the server's sockets.
pub const HEADER_READ_TIMEOUT: Duration = Duration::from_secs(10);
/// Descriptors kept back from connections: the database, its WAL, the log writer, the
/// office threads' files.
const RESERVED_DESCRIPTORS: u64 = 256;
/// How long a graceful shutdown waits for connections to finish.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(20);

/// Raises the soft limit on open files to the hard one, and answers how many connections
/// fit under it: at most `most`.
fn connection_cap(most: usize) -> usize {
    let limit = rlimit::increase_nofile_limit(u64::MAX).unwrap_or(1024);
    let room = limit.saturating_sub(RESERVED_DESCRIPTORS).max(64);
    usize::try_from(room).map_or(most, |r| r.min(most))
}

/// Serves until `shutdown` completes, then shuts down gracefully: bridges are closed
/// with 1001 once their queued messages are stored and acked, live feeds end, the log
/// writer drains its queue, and the database is closed.
///
/// Each connection's request headers must arrive within [`HEADER_READ_TIMEOUT`], and
/// connections are held within the [`conn::Limits`] of the configuration: slots per
/// client address, a reserve only bridges' WebSockets take, a lifetime, an idle limit
/// and a send deadline. A connection past its cap is closed at once.
pub async fn serve(
    listener: TcpListener,
    state: AppState,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let hub = state.hub.clone();
    let placement = state.placement.clone();
    let stopping = hub.shutdown().clone();
    let behind_proxy = state.config.behind_tls_proxy;
    let limits = state.config.connections.clone();
    let cap = connection_cap(limits.max_connections);
    // Behind a TLS proxy every connection is the proxy's: the cap per address is its.
    let per_address = (!behind_proxy).then_some(limits.per_address);
    tracing::info!(connections = cap, per_address, "serving");
    let admission = conn::Admission::new(cap, per_address);
    // Accepted here, in the live world, so every socket is registered with its driver;
    // served in the office world (`worlds`).
    let office = state
        .office
        .handle()
        .ok_or_else(|| anyhow::anyhow!("the office runtime has stopped"))?
        .clone();
    let connections = tokio_util::task::TaskTracker::new();
    let shared = Arc::new(Serving::new(state));
    let shutdown = std::pin::pin!(shutdown);
    let mut shutdown = shutdown;
    loop {
        let (tcp, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(accepted) => accepted,
                Err(e) => {
                    // Out of descriptors or the like: wait a moment rather than spin.
                    tracing::warn!(error = %e, "accepting a connection failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        // Past its address's share or the slots: closed now, so that it does not wait
        // in the backlog ahead of a bridge.
        let Some((ticket, admitted)) = admission.admit(peer.ip()) else {
            tracing::debug!(%peer, "a connection past its cap was closed");
            drop(tcp);
            continue;
        };
        // Acks and commands are small frames a bridge waits for; Nagle would hold them.
        let _ = tcp.set_nodelay(true);
        let shared = shared.clone();
        connections.spawn_on(
            async move {
                let _ticket = ticket;
                shared.connection(tcp, peer, admitted).await;
            },
            &office,
        );
    }
    drop(listener);
    stopping.cancel();
    connections.close();
    if tokio::time::timeout(SHUTDOWN_GRACE, connections.wait())
        .await
        .is_err()
    {
        tracing::warn!("connections still open after the shutdown's grace; closing them");
    }
    hub.stop().await;
    placement.stop();
    Ok(())
}

/// What every connection of a [`serve`] is served with.
struct Serving {
    app: Router,
    /// Behind a TLS proxy, the proxies whose forwarded address is believed.
    proxies: Option<edge::TrustedProxies>,
    tls: Option<tokio_rustls::TlsAcceptor>,
    builder: hyper_util::server::conn::auto::Builder<hyper_util::rt::TokioExecutor>,
    limits: conn::Limits,
    stopping: tokio_util::sync::CancellationToken,
}

impl Serving {
    /// HTTP/1.1 and HTTP/2 with the header and keep-alive limits, for `state`'s router.
    fn new(state: AppState) -> Serving {
        use hyper_util::rt::{TokioExecutor, TokioTimer};
        let mut builder = hyper_util::server::conn::auto::Builder::new(TokioExecutor::new());
        builder
            .http1()
            .timer(TokioTimer::new())
            .header_read_timeout(HEADER_READ_TIMEOUT);
        builder
            .http2()
            .timer(TokioTimer::new())
            .keep_alive_interval(HEADER_READ_TIMEOUT);
        Serving {
            proxies: state
                .config
                .behind_tls_proxy
                .then(|| state.config.trusted_proxies.clone()),
            tls: state
                .config
                .tls
                .clone()
                .map(tokio_rustls::TlsAcceptor::from),
            limits: state.config.connections.clone(),
            stopping: state.hub.shutdown().clone(),
            app: router(state),
            builder,
        }
    }

    /// Serves one admitted connection to its end: its TLS handshake, if any, then its
    /// requests, until it closes, the server stops, or it is spent or idle.
    async fn connection(
        &self,
        tcp: tokio::net::TcpStream,
        peer: std::net::SocketAddr,
        admitted: conn::Admitted,
    ) {
        use hyper_util::rt::TokioIo;
        use tokio_util::either::Either;
        let conn = conn::Conn::new();
        let service = {
            let app = self.app.clone();
            let conn = conn.clone();
            let proxies = self.proxies.clone();
            tower::service_fn(
                move |mut request: axum::extract::Request<hyper::body::Incoming>| {
                    // Behind a TLS proxy the peer is the proxy; the client is what it
                    // forwards.
                    let client = edge::client_addr(peer.ip(), request.headers(), proxies.as_ref());
                    request.extensions_mut().insert(axum::extract::ConnectInfo(
                        std::net::SocketAddr::new(client, peer.port()),
                    ));
                    let served = conn::serve_request(app.clone(), conn.clone(), admitted, request);
                    async move { Ok::<_, std::convert::Infallible>(served.await) }
                },
            )
        };
        // The TLS handshake happens here, off the accept loop, within the time the
        // request headers have: a client that stalls it only holds its own slot.
        let io = match &self.tls {
            None => Either::Right(tcp),
            Some(tls) => match tokio::time::timeout(HEADER_READ_TIMEOUT, tls.accept(tcp)).await {
                Ok(Ok(stream)) => Either::Left(stream),
                Ok(Err(e)) => {
                    tracing::debug!(error = %e, %peer, "a TLS handshake failed");
                    return;
                }
                Err(_) => {
                    tracing::debug!(%peer, "a TLS handshake timed out");
                    return;
                }
            },
        };
        let limits = &self.limits;
        let io = conn::Deadlined::new(io, conn.clone(), limits.send_deadline);
        let connection = self.builder.serve_connection_with_upgrades(
            TokioIo::new(io),
            hyper_util::service::TowerToHyperService::new(service),
        );
        let mut connection = std::pin::pin!(connection);
        let mut closing = false;
        loop {
            let check = conn.next_check(limits);
            tokio::select! {
                ended = connection.as_mut() => {
                    if let Err(e) = ended {
                        tracing::debug!(error = %e, "a connection ended with an error");
                    }
                    break;
                }
                () = self.stopping.cancelled(), if !closing => {
                    connection.as_mut().graceful_shutdown();
                    closing = true;
                }
                () = conn.close.notified(), if !closing => {
                    connection.as_mut().graceful_shutdown();
                    closing = true;
                }
                () = tokio::time::sleep_until(check), if !closing => {
                    // Not one whole request yet: nothing is under way to finish.
                    if !conn.any_requests() {
                        break;
                    }
                    if conn.spent(limits) {
                        connection.as_mut().graceful_shutdown();
                        closing = true;
                    }
                }
            }
        }
    }
}

/// Completes on Ctrl-C or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = term => {},
    }
}
