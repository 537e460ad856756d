//! Helpers for the end-to-end tests in `tests/tests/`: they run the real binaries the
//! workspace builds and talk to them only as a user or a client would — over HTTP on
//! 127.0.0.1, with a fresh SQLite file in a temporary folder, or, when
//! `WHEELGRID_TEST_POSTGRES` names a PostgreSQL server ([`POSTGRES_ENV`]), a fresh
//! database on it.
#![warn(missing_docs)]

pub mod contract;
pub mod relay;
pub mod tractor;

use reqwest::{Method, StatusCode};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};
use tokio::io::{AsyncBufReadExt, BufReader};

/// The bootstrap token every test server accepts as an administrator.
pub const BOOTSTRAP: &str = "test-bootstrap-token-0123456789abcdef";

/// The environment variable naming the PostgreSQL server the end-to-end tests run on
/// instead of SQLite (`postgres://user@host:port`, no database: each server a test starts
/// gets a new database of its own). `.ci/test` sets it for its second run of the suite,
/// on a throwaway server of `tests/postgres/throwaway.sh`.
pub const POSTGRES_ENV: &str = "WHEELGRID_TEST_POSTGRES";

/// The PostgreSQL server the tests run on, when they do.
pub fn postgres_server() -> Option<String> {
    std::env::var(POSTGRES_ENV)
        .ok()
        .filter(|v| !v.is_empty())
        .map(|v| v.trim_end_matches('/').to_string())
}

/// A new, empty PostgreSQL database on `server`; answers its URL.
pub async fn new_postgres_database(server: &str) -> String {
    use sqlx::Connection as _;
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let name = format!(
        "wg_{}_{}_{}",
        std::process::id(),
        NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(0)
    );
    let mut admin = sqlx::PgConnection::connect(&format!("{server}/postgres"))
        .await
        .expect("the test PostgreSQL server answers");
    sqlx::Executor::execute(&mut admin, format!("CREATE DATABASE {name}").as_str())
        .await
        .expect("CREATE DATABASE");
    format!("{server}/{name}")
}

/// The database of a server on `dir`: SQLite's `dir/wheelgrid.db`, or on PostgreSQL a
/// database made for the folder the first time (its URL kept in `dir/database-url`, so a
/// restart on the folder finds the same one).
pub async fn database_for(dir: &Path) -> String {
    let kept = dir.join("database-url");
    if let Ok(url) = std::fs::read_to_string(&kept) {
        return url;
    }
    let Some(server) = postgres_server() else {
        return format!("sqlite://{}", dir.join("wheelgrid.db").display());
    };
    let url = new_postgres_database(&server).await;
    std::fs::write(&kept, &url).expect("keeping the database's URL");
    url
}

/// A PostgreSQL server for a test that needs one whatever the suite runs on: the one
/// [`POSTGRES_ENV`] names, or else a throwaway cluster of its own
/// (`tests/postgres/throwaway.sh`), stopped and removed when this is dropped.
pub struct Postgres {
    /// `postgres://user@127.0.0.1:port`, no database.
    pub url: String,
    own: Option<tempfile::TempDir>,
}

impl Postgres {
    /// The server, started if need be.
    pub fn start() -> Postgres {
        if let Some(url) = postgres_server() {
            return Postgres { url, own: None };
        }
        let dir = tempfile::tempdir().expect("temp dir");
        let out = Command::new("bash")
            .arg(workspace_root().join("tests/postgres/throwaway.sh"))
            .arg("start")
            .arg(dir.path())
            .output()
            .expect("bash runs");
        assert!(
            out.status.success(),
            "starting a throwaway PostgreSQL (Debian's postgresql package; .ci/test installs it): {}",
            stderr(&out)
        );
        Postgres {
            url: stdout(&out).trim().to_string(),
            own: Some(dir),
        }
    }

    /// A new, empty database on it; answers its URL.
    pub async fn database(&self) -> String {
        new_postgres_database(&self.url).await
    }
}

impl Drop for Postgres {
    fn drop(&mut self) {
        if let Some(dir) = &self.own {
            let _ = Command::new("bash")
                .arg(workspace_root().join("tests/postgres/throwaway.sh"))
                .arg("stop")
                .arg(dir.path())
                .status();
        }
    }
}

/// `dir`, set so that a server started on it uses the SQLite file `dir/wheelgrid.db`
/// whatever the suite runs on.
pub fn sqlite_dir(dir: tempfile::TempDir) -> tempfile::TempDir {
    let url = format!("sqlite://{}", dir.path().join("wheelgrid.db").display());
    std::fs::write(dir.path().join("database-url"), url).expect("keeping the database's URL");
    dir
}

/// Whether the tests run on PostgreSQL.
pub fn on_postgres() -> bool {
    postgres_server().is_some()
}

/// The workspace's root folder.
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace")
        .to_path_buf()
}

/// The path of one of the workspace's binaries (`wheelgrid`, `wheelgrid-bridge`,
/// `wheelgrid-demo`, `wheelgrid-load`), up to date: the first call for each binary in a
/// test process runs `cargo build` for it (a no-op after `cargo test --workspace`, which
/// built it), so running one test package alone never tests a stale binary.
pub fn binary(name: &str) -> PathBuf {
    static BUILT: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());
    let exe = std::env::current_exe().expect("the test's own path");
    // target/<profile>/deps/<test> -> target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("the test runs from target/<profile>/deps");
    let path = dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    let mut built = BUILT.lock().unwrap_or_else(|e| e.into_inner());
    if !built.iter().any(|b| b == name) {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut command = Command::new(cargo);
        command
            .args(["build", "--quiet", "--bin", name])
            .current_dir(workspace_root());
        // What cargo set for this test (its package's name, version, manifest folder):
        // build scripts that watch those (ring's does) would see them changed between
        // this build and the `cargo test` around it, run again, and have each rebuild
        // ring and everything over it (rustls, reqwest, the server).
        for (key, _) in std::env::vars_os() {
            let key = key.to_string_lossy();
            if key.starts_with("CARGO_PKG_")
                || key.starts_with("CARGO_BIN_")
                || [
                    "CARGO_MANIFEST_DIR",
                    "CARGO_MANIFEST_PATH",
                    "CARGO_MANIFEST_LINKS",
                    "CARGO_CRATE_NAME",
                    "CARGO_PRIMARY_PACKAGE",
                    "CARGO_TARGET_TMPDIR",
                    "OUT_DIR",
                ]
                .contains(&&*key)
            {
                command.env_remove(&*key);
            }
        }
        if dir.file_name().is_some_and(|p| p == "release") {
            command.arg("--release");
        }
        let status = command.status().expect("cargo runs");
        assert!(status.success(), "building {name} failed");
        built.push(name.to_string());
    }
    path
}

/// Runs a binary with arguments from the workspace root and answers its output.
pub fn run(name: &str, args: &[&str]) -> Output {
    Command::new(binary(name))
        .args(args)
        .current_dir(workspace_root())
        .output()
        .expect("the binary starts")
}

/// Standard output as text.
pub fn stdout(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// Standard error as text.
pub fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// A running `wheelgrid serve` on 127.0.0.1 with its own database; killed when dropped.
pub struct Server {
    child: Option<tokio::process::Child>,
    /// `http://127.0.0.1:PORT`.
    pub base: String,
    /// The temporary folder holding the database (on PostgreSQL, its URL).
    pub dir: tempfile::TempDir,
    /// The database's URL.
    database: String,
    /// The first administrator's one-time password, when the server printed one.
    pub first_password: Option<String>,
    bootstrap: bool,
    /// An HTTP client.
    pub http: reqwest::Client,
}

impl Server {
    /// A fresh server that accepts [`BOOTSTRAP`].
    pub async fn start() -> Server {
        Server::start_in(tempfile::tempdir().expect("temp dir"), true).await
    }

    /// A fresh server without a bootstrap token, which creates the first administrator.
    pub async fn start_without_bootstrap() -> Server {
        Server::start_in(tempfile::tempdir().expect("temp dir"), false).await
    }

    /// A server on the database in `dir` (`dir/wheelgrid.db`), accepting [`BOOTSTRAP`].
    pub async fn start_on(dir: tempfile::TempDir) -> Server {
        Server::start_in(dir, true).await
    }

    /// A fresh server on the database at `url` (a new PostgreSQL database, say).
    pub async fn start_on_database(url: &str) -> Server {
        let dir = tempfile::tempdir().expect("temp dir");
        std::fs::write(dir.path().join("database-url"), url).expect("keeping the database's URL");
        Server::start_in(dir, true).await
    }

    /// A fresh server on SQLite whatever the suite runs on, for what only SQLite has: its
    /// file, its WAL, `wheelgrid backup`.
    pub async fn start_sqlite() -> Server {
        Server::start_on_sqlite(tempfile::tempdir().expect("temp dir")).await
    }

    /// A server on the SQLite file `dir/wheelgrid.db`, whatever the suite runs on.
    pub async fn start_on_sqlite(dir: tempfile::TempDir) -> Server {
        Server::start_in(sqlite_dir(dir), true).await
    }

    /// The database URL of this server.
    pub fn database_url(&self) -> String {
        self.database.clone()
    }

    async fn start_in(dir: tempfile::TempDir, bootstrap: bool) -> Server {
        Server::start_with(dir, bootstrap, "127.0.0.1:0", &[]).await
    }

    /// A fresh server with settings from the environment (`WHEELGRID_MAX_RATE`, ...).
    pub async fn start_with_env(env: &[(&str, &str)]) -> Server {
        Server::start_with(
            tempfile::tempdir().expect("temp dir"),
            true,
            "127.0.0.1:0",
            env,
        )
        .await
    }

    /// A server on the database in `dir` with settings from the environment.
    pub async fn start_on_with_env(dir: tempfile::TempDir, env: &[(&str, &str)]) -> Server {
        Server::start_with(dir, true, "127.0.0.1:0", env).await
    }

    async fn start_with(
        dir: tempfile::TempDir,
        bootstrap: bool,
        listen: &str,
        env: &[(&str, &str)],
    ) -> Server {
        let database = database_for(dir.path()).await;
        let mut command = tokio::process::Command::new(binary("wheelgrid"));
        // Every test client is on 127.0.0.1, one address: the share of connections per
        // address is lifted unless a test sets it (security_slots.rs tests it).
        command.env("WHEELGRID_CONNECTIONS_PER_ADDRESS", "100000");
        command.envs(env.iter().copied());
        command
            .arg("serve")
            .env("WHEELGRID_LISTEN", listen)
            .env("WHEELGRID_DATABASE_URL", &database)
            .env(
                "WHEELGRID_LOG",
                std::env::var("WHEELGRID_TEST_SERVER_LOG").unwrap_or("warn".into()),
            )
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .kill_on_drop(true);
        if bootstrap {
            command.env("WHEELGRID_BOOTSTRAP_TOKEN", BOOTSTRAP);
        } else {
            command.env_remove("WHEELGRID_BOOTSTRAP_TOKEN");
        }
        let mut child = command.spawn().expect("wheelgrid serve starts");
        let stdout = child.stdout.take().expect("stdout is piped");
        let mut lines = BufReader::new(stdout).lines();
        let mut first_password = None;
        let base = tokio::time::timeout(Duration::from_secs(90), async {
            while let Some(line) = lines
                .next_line()
                .await
                .expect("reading the server's output")
            {
                if let Some(p) = line.split("one-time password: ").nth(1) {
                    first_password = Some(p.trim().to_string());
                }
                if let Some(url) = line.strip_prefix("wheelgrid listening on ") {
                    return url.trim().to_string();
                }
            }
            panic!("the server exited before it listened");
        })
        .await
        .expect("the server listens within 90 s");
        // Keep draining stdout so the server never blocks on a full pipe.
        tokio::spawn(async move { while let Ok(Some(_)) = lines.next_line().await {} });
        Server {
            child: Some(child),
            base,
            dir,
            database,
            first_password,
            bootstrap,
            http: reqwest::Client::new(),
        }
    }

    /// Stops the server (SIGKILL) and hands back its folder, to start another on it.
    pub async fn stop(mut self) -> tempfile::TempDir {
        self.kill().await;
        std::mem::replace(&mut self.dir, tempfile::tempdir().expect("temp dir"))
    }

    /// Stops the server (SIGKILL) and starts it again on the same database.
    pub async fn restart(mut self) -> Server {
        self.kill().await;
        let dir = std::mem::replace(&mut self.dir, tempfile::tempdir().expect("temp dir"));
        Server::start_in(dir, self.bootstrap).await
    }

    /// Sends SIGTERM (a graceful stop) and waits for the server to exit; answers whether
    /// it exited successfully.
    pub async fn terminate(&mut self) -> bool {
        let Some(mut child) = self.child.take() else {
            return false;
        };
        if let Some(pid) = child.id() {
            let _ = Command::new("kill")
                .args(["-TERM", &pid.to_string()])
                .status();
        }
        tokio::time::timeout(Duration::from_secs(20), child.wait())
            .await
            .ok()
            .and_then(Result::ok)
            .is_some_and(|s| s.success())
    }

    /// Waits up to `limit` for the server to exit by itself; answers how it exited.
    pub async fn exited(&mut self, limit: Duration) -> Option<std::process::ExitStatus> {
        let child = self.child.as_mut()?;
        tokio::time::timeout(limit, child.wait()).await.ok()?.ok()
    }

    /// The server's process id.
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().and_then(|c| c.id())
    }

    /// Kills the server at once, as a power cut would.
    pub async fn kill(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill().await;
        }
    }

    /// A client request with the bootstrap token.
    pub fn admin(&self, method: Method, path: &str) -> reqwest::RequestBuilder {
        self.as_token(method, path, BOOTSTRAP)
    }

    /// A client request with a token.
    pub fn as_token(&self, method: Method, path: &str, token: &str) -> reqwest::RequestBuilder {
        self.http
            .request(method, format!("{}{path}", self.base))
            .bearer_auth(token)
    }

    /// A request with no credentials.
    pub fn anonymous(&self, method: Method, path: &str) -> reqwest::RequestBuilder {
        self.http.request(method, format!("{}{path}", self.base))
    }

    /// Makes a user with a role and answers an API token for them.
    pub async fn user_token(&self, username: &str, role: &str) -> String {
        let (client, csrf) = self.signed_in(username, role).await;
        let (status, token) = send(
            client
                .post(format!("{}/api/v1/tokens", self.base))
                .header("x-csrf-token", &csrf)
                .json(&serde_json::json!({"name": "tests"})),
        )
        .await;
        assert_eq!(status, StatusCode::CREATED, "{token}");
        token["token"].as_str().expect("token").to_string()
    }

    /// Makes a user with a role, signs them in and changes their one-time password:
    /// answers a client holding the session cookie, and the session's CSRF token.
    pub async fn signed_in(&self, username: &str, role: &str) -> (reqwest::Client, String) {
        let password = "a-long-enough-password";
        let (status, body) =
            send(self.admin(Method::POST, "/api/v1/users").json(
                &serde_json::json!({"username": username, "password": password, "role": role}),
            ))
            .await;
        assert_eq!(status, StatusCode::CREATED, "{body}");
        let client = reqwest::Client::builder()
            .cookie_store(true)
            .build()
            .expect("client");
        let (status, session) = send(
            client
                .post(format!("{}/api/v1/session", self.base))
                .json(&serde_json::json!({"username": username, "password": password})),
        )
        .await;
        assert_eq!(status, StatusCode::OK, "{session}");
        let csrf = session["csrf_token"].as_str().expect("csrf").to_string();
        let (status, body) = send(
            client
                .post(format!("{}/api/v1/session/password", self.base))
                .header("x-csrf-token", &csrf)
                .json(&serde_json::json!({"current_password": password, "new_password": "another-long-password"})),
        )
        .await;
        assert_eq!(status, StatusCode::NO_CONTENT, "{body}");
        (client, csrf)
    }

    /// Registers a device and answers `(id, token)`.
    pub async fn device(&self, name: &str) -> (i64, String) {
        let (status, body) = send(
            self.admin(Method::POST, "/api/v1/devices")
                .json(&serde_json::json!({"name": name})),
        )
        .await;
        assert_eq!(status, StatusCode::CREATED, "{body}");
        (
            body["id"].as_i64().expect("id"),
            body["token"].as_str().expect("token").to_string(),
        )
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Some(child) = self.child.as_mut() {
            let _ = child.start_kill();
        }
    }
}

/// Sends a request and answers the status and the body as JSON (`null` when empty, a
/// string when not JSON).
///
/// Every answer is also checked against the server's OpenAPI document
/// ([`contract::check`]): a status it does not list, or a JSON body that does not fit its
/// schema, fails the test.
pub async fn send(request: reqwest::RequestBuilder) -> (StatusCode, Value) {
    let (client, request) = request.build_split();
    let request = request.expect("a request");
    let (method, url) = (request.method().clone(), request.url().clone());
    let sent_json = request
        .headers()
        .get(reqwest::header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"application/json"));
    let sent: Option<Value> = request
        .body()
        .and_then(|b| b.as_bytes())
        .filter(|_| sent_json)
        .and_then(|b| serde_json::from_slice(b).ok());
    let response = client.execute(request).await.expect("the server answers");
    let status = response.status();
    let is_json = response
        .headers()
        .get(reqwest::header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"application/json"));
    let text = response.text().await.expect("a body");
    let json = if is_json {
        serde_json::from_str(&text).ok()
    } else {
        None
    };
    contract::check(&method, &url, sent.as_ref(), status, json.as_ref()).await;
    let body = match json {
        Some(json) => json,
        None if text.is_empty() => Value::Null,
        None => serde_json::from_str(&text).unwrap_or(Value::String(text)),
    };
    (status, body)
}

/// Waits until `f` is true, polling, for at most `limit`.
pub async fn eventually(limit: Duration, mut f: impl AsyncFnMut() -> bool) -> bool {
    let start = Instant::now();
    while start.elapsed() < limit {
        if f().await {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    false
}

/// The study's calibration run.
pub fn paper_run() -> Value {
    let rows = [
        (26.12, 26.14),
        (51.96, 52.02),
        (77.66, 77.65),
        (103.80, 103.81),
        (129.26, 129.24),
        (155.50, 155.50),
    ];
    let readings: Vec<Value> = rows
        .iter()
        .enumerate()
        .map(|(i, (e, p))| serde_json::json!({"pole": i + 1, "raw_m": {"encoder": e, "proximity": p}}))
        .collect();
    serde_json::json!({ "readings": readings })
}

/// The study's implement.
pub fn paper_implement() -> Value {
    serde_json::json!({"name":"2BFJ-6","working_width_m":3.6,"wheel_diameter_m":0.62,
        "sensors":[{"name":"encoder","pulses_per_rev":360},{"name":"proximity","pulses_per_rev":30}],
        "primary_sensor":"proximity"})
}

/// docs/api.md's example field.
pub fn north_12() -> Value {
    serde_json::json!({"name":"North 12","cell_length_m":40,"cell_width_m":20,"lean_deg":0,
        "cells_along":7,"cells_across":10,"origin":{"lat":43.83,"lon":125.35,"bearing_deg":12.5}})
}

/// A WebSocket to the server's bridge endpoint.
pub type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

impl Server {
    /// The bridge endpoint's URL.
    pub fn bridge_url(&self) -> String {
        format!(
            "{}/api/v1/bridge",
            self.base.replacen("http://", "ws://", 1)
        )
    }

    /// Opens the bridge WebSocket with a token; `Err(status)` when refused before the
    /// upgrade.
    pub async fn ws(&self, token: Option<&str>) -> Result<Ws, u16> {
        use tokio_tungstenite::tungstenite::client::IntoClientRequest;
        let mut request = self.bridge_url().into_client_request().expect("a request");
        if let Some(token) = token {
            request.headers_mut().insert(
                "authorization",
                format!("Bearer {token}").parse().expect("a header"),
            );
        }
        match tokio_tungstenite::connect_async(request).await {
            Ok((ws, _)) => Ok(ws),
            Err(tokio_tungstenite::tungstenite::Error::Http(response)) => {
                Err(response.status().as_u16())
            }
            Err(e) => panic!("connecting: {e}"),
        }
    }

    /// Stops the server (SIGKILL) and starts it again on the same database and port.
    pub async fn restart_same_port(mut self) -> Server {
        self.kill().await;
        let listen = self.base.trim_start_matches("http://").to_string();
        let dir = std::mem::replace(&mut self.dir, tempfile::tempdir().expect("temp dir"));
        Server::start_with(dir, self.bootstrap, &listen, &[]).await
    }

    /// Sets up a field (7 cells of 40 m along, two columns of the implement's 3.6 m),
    /// a prescription whose rate names the cell (`100 m + n`), the study's implement, a
    /// device and a running job with `coefficient`.
    pub async fn seed_job(&self, coefficient: f64) -> Seeded {
        let field = serde_json::json!({"name": "Strip", "cell_length_m": 40, "cell_width_m": 3.6, "cells_along": 7,
            "cells_across": 2, "origin": {"lat": 43.83, "lon": 125.35, "bearing_deg": 12.5}});
        self.seed_job_on(field, prescription(), paper_implement(), coefficient)
            .await
    }

    /// A running job on a device, with a field, prescription and implement of one's own.
    pub async fn seed_job_on(
        &self,
        field: Value,
        prescription: Value,
        implement: Value,
        coefficient: f64,
    ) -> Seeded {
        self.seed_job_with("cab-pi", field, prescription, implement, coefficient)
            .await
    }

    /// [`Server::seed_job_on`] on a device of this name, so one server can run several.
    pub async fn seed_job_with(
        &self,
        device: &str,
        field: Value,
        prescription: Value,
        implement: Value,
        coefficient: f64,
    ) -> Seeded {
        let (status, field) = send(self.admin(Method::POST, "/api/v1/fields").json(&field)).await;
        assert_eq!(status, StatusCode::CREATED, "{field}");
        let field_id = field["id"].as_i64().expect("field id");
        let (status, body) = send(
            self.admin(
                Method::PUT,
                &format!("/api/v1/fields/{field_id}/prescription"),
            )
            .json(&prescription),
        )
        .await;
        assert_eq!(status, StatusCode::OK, "{body}");
        let (_, implement) = send(
            self.admin(Method::POST, "/api/v1/implements")
                .json(&implement),
        )
        .await;
        let implement_id = implement["id"].as_i64().expect("implement id");
        let (device_id, device_token) = self.device(device).await;
        let job = serde_json::json!({"name": "Strip urea", "field_id": field_id, "implement_id": implement_id,
            "device_id": device_id, "coefficient": coefficient, "start_direction": "forward"});
        let (status, job) = send(self.admin(Method::POST, "/api/v1/jobs").json(&job)).await;
        assert_eq!(status, StatusCode::CREATED, "{job}");
        Seeded {
            field_id,
            implement_id,
            device_id,
            device_token,
            job_id: job["id"].as_i64().expect("job id"),
        }
    }
}

/// Waits (up to a minute) for finished job `job`'s view to show sealed record `version`
/// as its record, which the server seals after the finish has answered; answers the
/// view's `seal`.
pub async fn sealed(server: &Server, job: i64, version: i64) -> Value {
    let mut seal = Value::Null;
    let done = eventually(Duration::from_secs(60), async || {
        let (_, view) = send(server.admin(Method::GET, &format!("/api/v1/jobs/{job}"))).await;
        seal = view["seal"].clone();
        seal["version"] == version && seal["current"] == true
    })
    .await;
    assert!(done, "job {job} sealed as version {version}: {seal}");
    seal
}

/// What [`Server::seed_job`] made.
#[derive(Debug, Clone)]
pub struct Seeded {
    /// The field.
    pub field_id: i64,
    /// The implement.
    pub implement_id: i64,
    /// The device.
    pub device_id: i64,
    /// Its token.
    pub device_token: String,
    /// The running job.
    pub job_id: i64,
}

/// The prescription [`Server::seed_job`] uploads: every cell of 7 x 2, rate `100 m + n`.
pub fn prescription() -> Value {
    let cells: Vec<Value> = (1..=7)
        .flat_map(|m| {
            (1..=2).map(move |n| serde_json::json!({"m": m, "n": n, "rate": 100 * m + n}))
        })
        .collect();
    serde_json::json!({"unit": "kg/ha", "default_rate": 0, "cells": cells})
}

/// The record the core computes for the simulated drive that [`Server::seed_job`]'s job
/// receives, to compare the server's against: the same frames through the same method.
pub fn expected_stays(drive: wheelgrid_core::simulate::Drive, coefficient: f64) -> Vec<Value> {
    expected_stays_commanded(drive, coefficient, None)
}

/// The record of the strip job computed with `coefficient` when the controller was
/// commanded by a job computed with `commanded_with` (a protocol-2 bridge's copy, as
/// it ran, before a recompute): the rates the controller had, placed by `coefficient`,
/// and not commanded where they are not what the job with `coefficient` commands.
/// `None`: the controller followed the job itself.
pub fn expected_stays_commanded(
    drive: wheelgrid_core::simulate::Drive,
    coefficient: f64,
    commanded_with: Option<f64>,
) -> Vec<Value> {
    use wheelgrid_core::job::Job;
    use wheelgrid_core::simulate::Simulator;
    let (config, implement) = strip_job(coefficient);
    let mut job = Job::new(config);
    let mut bridge = commanded_with.map(|c| Job::new(strip_job(c).0));
    for step in Simulator::new(&implement, drive) {
        let control = match &mut bridge {
            Some(bridge) => {
                bridge.feed(step.input());
                wheelgrid_core::job::Control::Reported {
                    commanded: std::sync::Arc::new(bridge.controller().clone()),
                    check: false,
                }
            }
            None => wheelgrid_core::job::Control::Followed,
        };
        job.feed_with(step.input(), &control);
    }
    job.finish();
    job.stays()
        .iter()
        .map(|s| serde_json::to_value(s).expect("json"))
        .collect()
}

/// The core's configuration of the job [`Server::seed_job`] makes (the strip field, its
/// prescription, the study's implement, `coefficient` on both sensors), and the implement.
pub fn strip_job(
    coefficient: f64,
) -> (
    wheelgrid_core::job::JobConfig,
    wheelgrid_core::odometry::Implement,
) {
    use wheelgrid_core::correction::Correction;
    use wheelgrid_core::grid::{FieldGrid, GridSpec};
    use wheelgrid_core::odometry::{Implement, ImplementSpec};
    let grid = FieldGrid::new(GridSpec {
        cell_length_m: 40.0,
        cell_width_m: 3.6,
        lean_deg: 0.0,
        cells_along: 7,
        cells_across: 2,
    })
    .expect("grid");
    let spec: ImplementSpec = serde_json::from_value(paper_implement()).expect("implement");
    let implement = Implement::new(&spec).expect("implement");
    let prescription = wheelgrid_core::prescription::parse_json(
        &grid,
        prescription().to_string().as_bytes(),
        f64::INFINITY,
    )
    .expect("prescription");
    let config = wheelgrid_core::job::JobConfig {
        grid,
        implement: implement.clone(),
        prescription: std::sync::Arc::new(prescription),
        corrections: vec![Correction::Coefficient(coefficient); 2],
        start_direction: wheelgrid_core::units::Direction::Forward,
        max_rate: wheelgrid_core::limits::DEFAULT_MAX_RATE,
        metering: Default::default(),
        accuracy: Default::default(),
    };
    (config, implement)
}

/// How many messages the simulated drive sends.
pub fn message_count(drive: wheelgrid_core::simulate::Drive) -> usize {
    let spec: wheelgrid_core::odometry::ImplementSpec =
        serde_json::from_value(paper_implement()).expect("implement");
    let implement = wheelgrid_core::odometry::Implement::new(&spec).expect("implement");
    wheelgrid_core::simulate::Simulator::new(&implement, drive).count()
}

/// Asserts two as-applied records are the same to 1e-9.
pub fn assert_same_stays(got: &Value, expected: &[Value]) {
    let got = got.as_array().expect("a list of stays");
    assert_eq!(got.len(), expected.len(), "stay count: {got:?}");
    for (i, (g, e)) in got.iter().zip(expected).enumerate() {
        for key in ["pass", "m", "n", "commanded"] {
            assert_eq!(g[key], e[key], "stay {i} {key}: {g} vs {e}");
        }
        for key in ["from_m", "to_m", "area_ha", "rate", "amount_kg"] {
            let (a, b) = (
                g[key].as_f64().expect("a number"),
                e[key].as_f64().expect("a number"),
            );
            assert!((a - b).abs() <= 1e-9, "stay {i} {key}: {a} vs {b}");
        }
    }
}

/// The default drive of the live tests: two passes of the strip field.
pub fn strip_drive(seed: u64) -> wheelgrid_core::simulate::Drive {
    wheelgrid_core::simulate::Drive {
        passes: 2,
        pass_length_m: 279.0,
        seed,
        ..Default::default()
    }
}

/// The bridge's arguments to drive [`strip_drive`]`(seed)` against `server` at `speedup`
/// times real time, spooling in `spool`, reconnecting within a second and draining for
/// up to two minutes before it exits.
pub fn strip_bridge_args(server: &str, spool: &Path, seed: u64, speedup: f64) -> Vec<String> {
    let spool = spool.to_str().expect("a UTF-8 spool path");
    let (seed, speedup) = (seed.to_string(), speedup.to_string());
    [
        "--server",
        server,
        "--spool",
        spool,
        "--max-backoff",
        "1",
        "--drain-timeout",
        "120",
        "simulate",
        "--passes",
        "2",
        "--pass-length",
        "279",
        "--seed",
        &seed,
        "--speedup",
        &speedup,
    ]
    .map(str::to_string)
    .to_vec()
}

/// Runs `wheelgrid-bridge` with arguments to its end (its stdout captured), and checks it
/// exited well.
pub async fn bridge_ran(token: &str, args: &[impl AsRef<std::ffi::OsStr>]) -> Output {
    let out = bridge_command(token, args)
        .output()
        .await
        .expect("the bridge runs");
    assert!(out.status.success(), "{}", stderr(&out));
    out
}

/// Drives a seeded job with the real bridge's simulator: `passes` passes of
/// `pass_length` metres (`--row-length` too, when the field declares one), pressing
/// marker level with each of `marks`, as fast as it can.
pub async fn simulate_passes(
    server: &Server,
    seeded: &Seeded,
    passes: u32,
    pass_length: f64,
    marks: Option<&str>,
) -> Output {
    let (passes, length) = (passes.to_string(), pass_length.to_string());
    let mut args = vec![
        "--server",
        server.base.as_str(),
        "simulate",
        "--passes",
        &passes,
        "--pass-length",
        &length,
    ];
    if let Some(marks) = marks {
        args.extend(["--row-length", &length, "--marks", marks]);
    }
    args.extend(["--speedup", "0"]);
    bridge_ran(&seeded.device_token, &args).await
}

/// Waits (up to 5 minutes) for a bridge spawned with [`bridge_command`] to exit, and
/// checks it exited well.
pub async fn bridge_finished(bridge: tokio::task::JoinHandle<std::io::Result<Output>>) -> Output {
    let out = tokio::time::timeout(Duration::from_secs(300), bridge)
        .await
        .expect("the bridge finishes")
        .expect("joined")
        .expect("exit");
    assert!(out.status.success(), "{}", stderr(&out));
    out
}

/// Checks what a server made of [`strip_drive`]`(seed)` driven over `seeded`'s device
/// with the coefficient `coefficient`: every message stored exactly once, and, once the
/// job is finished, the as-applied record the method makes of the drive.
pub async fn assert_drive_recorded(server: &Server, seeded: &Seeded, seed: u64, coefficient: f64) {
    assert_drive_recorded_with(server, seeded, seed, coefficient, 0).await;
}

/// [`assert_drive_recorded`] with `office` entries (keys pressed from the office that
/// leave the record as it is) beside the drive's messages.
pub async fn assert_drive_recorded_with(
    server: &Server,
    seeded: &Seeded,
    seed: u64,
    coefficient: f64,
    office: u64,
) {
    let (_, view) = send(server.admin(
        Method::GET,
        &format!("/api/v1/devices/{}", seeded.device_id),
    ))
    .await;
    assert_eq!(
        view["messages"].as_u64(),
        Some(message_count(strip_drive(seed)) as u64 + office),
        "every message exactly once"
    );
    let job = format!("/api/v1/jobs/{}", seeded.job_id);
    let (status, body) = send(server.admin(Method::POST, &format!("{job}/finish"))).await;
    assert!(status.is_success(), "{body}");
    let (_, stays) = send(server.admin(Method::GET, &format!("{job}/as-applied"))).await;
    assert_same_stays(&stays, &expected_stays(strip_drive(seed), coefficient));
}

/// The bridge's arguments for one 150 m calibration pass past six poles, 25 m apart, of
/// a tractor slipping exactly 4 %, streamed to `server` as fast as it takes them.
pub fn six_poles_args(server: &str) -> Vec<String> {
    [
        "--server",
        server,
        "simulate",
        "--passes",
        "1",
        "--pass-length",
        "150",
        "--poles",
        "25",
        "--slip",
        "0.04",
        "--slip-variation",
        "0",
        "--speedup",
        "0",
    ]
    .map(String::from)
    .to_vec()
}

/// A process's resident memory now (`VmRSS`) and at its peak so far (`VmHWM`), kB, read
/// from `/proc`: what the security tests measure a server's attacks by.
pub fn memory_kb(pid: u32) -> (u64, u64) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("proc status");
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .expect("a memory figure")
    };
    (field("VmRSS:"), field("VmHWM:"))
}

/// The `name=value` pair of the cookie `response` sets as `name` (or `__Host-name`).
pub fn set_cookie(response: &reqwest::Response, name: &str) -> Option<String> {
    response
        .headers()
        .get_all("set-cookie")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .filter_map(|v| v.split(';').next())
        .find(|pair| {
            pair.split_once('=')
                .is_some_and(|(k, _)| k.trim_start_matches("__Host-") == name)
        })
        .map(str::to_string)
}

/// The sign-in page's CSRF cookie pair and the form's signed token.
pub async fn login_form(client: &reqwest::Client, server: &Server) -> (String, String) {
    let page = client
        .get(format!("{}/login", server.base))
        .send()
        .await
        .expect("answer");
    assert_eq!(page.status(), StatusCode::OK);
    let cookie = set_cookie(&page, "wheelgrid_login_csrf").expect("the form's cookie");
    let html = page.text().await.expect("text");
    let token = html
        .split(r#"name="csrf" value=""#)
        .nth(1)
        .and_then(|rest| rest.split('"').next())
        .expect("the form's token")
        .to_string();
    (cookie, token)
}

/// A zipped Shapefile written by pyshp from `spec` (see the script).
pub fn pyshp(dir: &Path, name: &str, mut spec: Value) -> Vec<u8> {
    let out = dir.join(format!("{name}.zip"));
    spec["out"] = serde_json::json!(out.display().to_string());
    spec["name"] = serde_json::json!(name);
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/formats/write_shapefile.py");
    write_with("python3", script, &spec, "pyshp (.ci/test installs it)");
    std::fs::read(out).expect("the zip")
}

/// Runs `program script` with `spec` as JSON on its standard input: an outside writer.
pub fn write_with(program: &str, script: &str, spec: &Value, what: &str) {
    use std::io::Write;
    let mut child = std::process::Command::new(program)
        .arg(script)
        .stdin(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{program} runs, with {what}: {e}"));
    let mut stdin = child.stdin.take().expect("stdin");
    stdin
        .write_all(spec.to_string().as_bytes())
        .expect("spec written");
    drop(stdin);
    assert!(
        child.wait().expect("it ends").success(),
        "{what} wrote nothing"
    );
}

/// What pyshp, an independent reader, reads of a zipped Shapefile (the format tests'
/// `formats/read_shapefile.py`): its fields, records, totals, records not commanded.
pub fn pyshp_read(dir: &Path, zip: &[u8]) -> Value {
    let path = dir.join("read-back.zip");
    std::fs::write(&path, zip).expect("written");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/formats/read_shapefile.py");
    let out = std::process::Command::new("python3")
        .arg(script)
        .arg(&path)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "pyshp could not read it: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("json")
}

/// What the npm isoxml package, an independent reader, reads of TaskData
/// (`browser/read_taskdata.mjs`): its task, time log, totals and control states.
pub fn isoxml_read(dir: &Path, zip: &[u8]) -> Value {
    let file = dir.join("taskdata.zip");
    std::fs::write(&file, zip).expect("written");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/browser/read_taskdata.mjs");
    let out = std::process::Command::new("node")
        .arg(script)
        .arg(&file)
        .output()
        .expect("node runs");
    assert!(
        out.status.success(),
        "isoxml could not read it: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("json")
}

/// The study's implement with a meter sensor, `meter`, for the whole implement.
pub fn metered_implement() -> Value {
    let mut implement = paper_implement();
    implement["name"] = serde_json::json!("2BFJ-6 metered");
    implement["sensors"]
        .as_array_mut()
        .expect("sensors")
        .push(serde_json::json!({"name": "meter", "kind": "meter"}));
    implement
}

/// One message of a device's log as the server stored it, with one sensor's count.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Logged {
    /// Its seq.
    pub seq: u64,
    /// Its `t_ms`.
    pub t_ms: u64,
    /// The key, for a key.
    pub key: Option<String>,
    /// The sensor's count, for a sample that carried it.
    pub count: Option<u32>,
}

impl Server {
    /// [`Server::seed_job`] on [`metered_implement`].
    pub async fn seed_metered_job(&self, coefficient: f64) -> Seeded {
        let field = serde_json::json!({"name": "Strip", "cell_length_m": 40, "cell_width_m": 3.6, "cells_along": 7,
            "cells_across": 2, "origin": {"lat": 43.83, "lon": 125.35, "bearing_deg": 12.5}});
        self.seed_job_on(field, prescription(), metered_implement(), coefficient)
            .await
    }

    /// The device's log, sample and key rows in order, each with the count it holds for
    /// `sensor`. Read from the database: no API gives a log's raw counts, and the log is
    /// the record jobs are computed from, so it is what the server received.
    pub async fn logged(&self, device_id: i64, sensor: &str) -> Vec<Logged> {
        use sqlx::Row;
        sqlx::any::install_default_drivers();
        let db = sqlx::AnyPool::connect(&self.database).await.expect("open");
        let rows = sqlx::query(
            "SELECT b.sensors, l.seq, l.t_ms, l.key, l.c0, l.c1, l.c2, l.c3, l.c4, l.c5, l.c6, l.c7 \
             FROM device_log l JOIN device_boots b ON b.id = l.boot_id \
             WHERE l.device_id = $1 AND l.kind IN (1, 2) ORDER BY l.id",
        )
        .bind(device_id)
        .fetch_all(&db)
        .await
        .expect("the log");
        db.close().await;
        rows.iter()
            .map(|row| {
                let sensors: Vec<String> =
                    serde_json::from_str(&row.get::<String, _>(0)).expect("a boot's sensors");
                let count = sensors
                    .iter()
                    .position(|s| s == sensor)
                    .and_then(|i| row.get::<Option<i64>, _>(4 + i))
                    .map(|c| u32::try_from(c).expect("a 32-bit count"));
                Logged {
                    seq: row.get::<i64, _>(1) as u64,
                    t_ms: row.get::<i64, _>(2) as u64,
                    key: row.get(3),
                    count,
                }
            })
            .collect()
    }
}

/// The rate commands a bridge wrote to standard output, in order.
pub fn commands_of(out: &Output) -> Vec<wheelgrid_core::wire::Command> {
    stdout(out)
        .lines()
        .filter_map(|line| {
            match serde_json::from_str::<wheelgrid_core::wire::ServerMessage>(line) {
                Ok(wheelgrid_core::wire::ServerMessage::Command(c)) => Some(c),
                _ => None,
            }
        })
        .collect()
}

/// Runs `wheelgrid-bridge` with arguments; the device token in its environment.
pub fn bridge_command(
    token: &str,
    args: &[impl AsRef<std::ffi::OsStr>],
) -> tokio::process::Command {
    let mut command = tokio::process::Command::new(binary("wheelgrid-bridge"));
    command
        .args(args)
        .env("WHEELGRID_DEVICE_TOKEN", token)
        .env("WHEELGRID_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .kill_on_drop(true);
    command
}

/// A raw bridge client's words: frames to send and what to wait for.
pub mod ws {
    use super::Ws;
    use futures_util::{SinkExt, StreamExt};
    use serde_json::{Value, json};
    use std::time::Duration;
    use tokio_tungstenite::tungstenite::Message;

    /// Sends one frame.
    pub async fn say(ws: &mut Ws, frame: Value) {
        ws.send(Message::text(frame.to_string()))
            .await
            .expect("send");
    }

    /// Reads on until the server closes; answers the close frame's code.
    pub async fn closed(ws: &mut Ws) -> Option<u16> {
        loop {
            if let Err(code) = hear(ws).await {
                return code;
            }
        }
    }

    /// The next JSON frame from the server (pings skipped), or the close frame's code.
    pub async fn hear(ws: &mut Ws) -> Result<Value, Option<u16>> {
        loop {
            match tokio::time::timeout(Duration::from_secs(10), ws.next())
                .await
                .expect("an answer within 10 s")
            {
                Some(Ok(Message::Text(t))) => {
                    return Ok(serde_json::from_str(&t).expect("JSON from the server"));
                }
                Some(Ok(Message::Close(frame))) => {
                    return Err(frame.map(|f| u16::from(f.code)));
                }
                Some(Ok(_)) => continue,
                Some(Err(_)) | None => return Err(None),
            }
        }
    }

    /// The next frame of a type, skipping commands and acks (which may come at any time).
    pub async fn hear_type(ws: &mut Ws, kind: &str) -> Value {
        loop {
            let frame = hear(ws)
                .await
                .unwrap_or_else(|code| panic!("closed ({code:?}) while waiting for {kind}"));
            if frame["type"] == kind {
                return frame;
            }
            assert!(
                frame["type"] == "command" || frame["type"] == "ack",
                "expected {kind}, got {frame}"
            );
        }
    }

    /// Frames until the connection closes; answers them and the close code.
    pub async fn until_closed(ws: &mut Ws) -> (Vec<Value>, Option<u16>) {
        let mut frames = Vec::new();
        loop {
            match hear(ws).await {
                Ok(frame) => frames.push(frame),
                Err(code) => return (frames, code),
            }
        }
    }

    /// A hello naming the study's two sensors.
    pub fn hello(boot: &str) -> Value {
        json!({"type": "hello", "protocol": 1, "boot": boot, "sensors": ["encoder", "proximity"]})
    }

    /// A sample of both sensors.
    pub fn sample(seq: u64, t_ms: u64, encoder: u32, proximity: u32) -> Value {
        json!({"type": "sample", "seq": seq, "t_ms": t_ms, "counts": {"encoder": encoder, "proximity": proximity}})
    }

    /// A key.
    pub fn key(seq: u64, t_ms: u64, key: &str) -> Value {
        json!({"type": "key", "seq": seq, "t_ms": t_ms, "key": key})
    }
}
