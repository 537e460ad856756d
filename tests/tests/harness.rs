//! Fault harnesses: the server killed with SIGKILL at random moments under load, and a
//! loopback proxy that drops, stalls and cuts connections mid-frame. After every run:
//! every message is stored exactly once, the job's record is exactly the method's for
//! the drive, and SQLite's integrity check is ok.
//!
//! CI runs a few cycles. For hundreds:
//!
//!     WHEELGRID_KILL_CYCLES=300 WHEELGRID_FAULTS=500 cargo test --release -p wheelgrid-tests --test harness -- --nocapture
//!
//! `WHEELGRID_FAULT_SEED` repeats a run (each run prints its seed).

use reqwest::Method;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use wheelgrid_tests::{
    Server, assert_drive_recorded, bridge_command, bridge_finished, send, strip_bridge_args,
};

/// A small seeded generator (xorshift), so a failing run can be repeated.
struct Rng(u64);

impl Rng {
    fn from_env() -> Rng {
        let seed = std::env::var("WHEELGRID_FAULT_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| {
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map(|d| d.as_nanos() as u64)
                    .unwrap_or(1)
            });
        println!("fault seed {seed} (WHEELGRID_FAULT_SEED={seed} repeats this run)");
        Rng(seed.max(1))
    }

    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn between(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.next() % (hi - lo).max(1)
    }
}

fn env_count(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// SQLite's integrity check of the database: `ok`, or what is wrong. `None` on
/// PostgreSQL, which is not the process killed and keeps its own database whole.
async fn integrity(database_url: &str) -> Option<String> {
    if database_url.starts_with("postgres") {
        return None;
    }
    Some(integrity_ok(database_url).await)
}

async fn integrity_ok(database_url: &str) -> String {
    use sqlx::ConnectOptions;
    let options: sqlx::sqlite::SqliteConnectOptions = database_url.parse().expect("a database url");
    let mut conn = options
        .read_only(true)
        .connect()
        .await
        .expect("open the database");
    sqlx::query_scalar("PRAGMA integrity_check")
        .fetch_one(&mut conn)
        .await
        .expect("integrity_check")
}

#[tokio::test]
async fn sigkill_at_random_moments_under_load_loses_and_doubles_nothing() {
    let mut rng = Rng::from_env();
    let cycles = env_count("WHEELGRID_KILL_CYCLES", 3);
    let mut server = Server::start().await;
    let seeded = server.seed_job(0.038).await;
    let spool = tempfile::tempdir().expect("spool");
    // Long enough to outlast the kills: about 2 s of streaming per cycle.
    let speedup = (230.0 / (2.0 * cycles as f64 + 4.0)).max(1.0);
    let args = strip_bridge_args(&server.base, spool.path(), 11, speedup);
    let bridge = bridge_command(&seeded.device_token, &args)
        .spawn()
        .expect("the bridge starts");
    let bridge = tokio::spawn(bridge.wait_with_output());
    let mut longest = Duration::ZERO;
    for cycle in 0..cycles {
        tokio::time::sleep(Duration::from_millis(rng.between(200, 1800))).await;
        let url = server.database_url();
        server.kill().await;
        if let Some(check) = integrity(&url).await {
            assert_eq!(check, "ok", "cycle {cycle}: integrity after SIGKILL");
        }
        let started = Instant::now();
        server = server.restart_same_port().await;
        let (status, _) = send(server.anonymous(Method::GET, "/healthz")).await;
        assert!(status.is_success());
        longest = longest.max(started.elapsed());
        if bridge.is_finished() {
            break;
        }
    }
    println!(
        "{cycles} kills; the server was back in at most {:.2} s",
        longest.as_secs_f64()
    );
    assert!(
        longest < Duration::from_secs(20),
        "back within seconds: {longest:?}"
    );
    bridge_finished(bridge).await;
    assert_drive_recorded(&server, &seeded, 11, 0.038).await;
    let url = server.database_url();
    server.kill().await;
    if let Some(check) = integrity(&url).await {
        assert_eq!(check, "ok");
    }
}

/// What the faulty link does to one connection next.
#[derive(Debug, Clone, Copy)]
enum Fault {
    /// Close both sides at once.
    Drop,
    /// Forward nothing for a while, then carry on.
    Stall(u64),
    /// Forward only part of the next chunk, then close: a frame cut in the middle.
    CutMidFrame,
}

/// Copies one direction, applying the faults sent on `faults`.
async fn pump(
    mut from: tokio::net::tcp::OwnedReadHalf,
    mut to: tokio::net::tcp::OwnedWriteHalf,
    mut faults: tokio::sync::watch::Receiver<(u64, Fault)>,
) {
    faults.borrow_and_update();
    let mut buf = vec![0u8; 8192];
    loop {
        tokio::select! {
            read = from.read(&mut buf) => {
                let n = match read { Ok(0) | Err(_) => return, Ok(n) => n };
                if to.write_all(&buf[..n]).await.is_err() { return; }
            }
            changed = faults.changed() => {
                if changed.is_err() { return; }
                let (_, fault) = *faults.borrow_and_update();
                match fault {
                    Fault::Drop => return,
                    Fault::Stall(ms) => tokio::time::sleep(Duration::from_millis(ms)).await,
                    Fault::CutMidFrame => {
                        if let Ok(n) = from.read(&mut buf).await && n > 1 {
                            let _ = to.write_all(&buf[..n / 2]).await;
                        }
                        return;
                    }
                }
            }
        }
    }
}

async fn faulty_link(target: String) -> (String, tokio::sync::watch::Sender<(u64, Fault)>) {
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let url = format!("http://{}", listener.local_addr().expect("addr"));
    let (tx, rx) = tokio::sync::watch::channel((0u64, Fault::Stall(0)));
    tokio::spawn(async move {
        while let Ok((client, _)) = listener.accept().await {
            let Ok(server) = TcpStream::connect(&target).await else {
                continue;
            };
            let (cr, cw) = client.into_split();
            let (sr, sw) = server.into_split();
            tokio::spawn(pump(cr, sw, rx.clone()));
            tokio::spawn(pump(sr, cw, rx.clone()));
        }
    });
    (url, tx)
}

#[tokio::test]
async fn a_link_that_drops_stalls_and_cuts_mid_frame_loses_nothing() {
    let mut rng = Rng::from_env();
    let faults = env_count("WHEELGRID_FAULTS", 8);
    let server = Server::start().await;
    let seeded = server.seed_job(0.038).await;
    let (url, link) = faulty_link(server.base.trim_start_matches("http://").to_string()).await;
    let spool = tempfile::tempdir().expect("spool");
    let speedup = (230.0 / (0.6 * faults as f64 + 3.0)).max(1.0);
    let args = strip_bridge_args(&url, spool.path(), 13, speedup);
    let bridge = bridge_command(&seeded.device_token, &args)
        .spawn()
        .expect("the bridge starts");
    let bridge = tokio::spawn(bridge.wait_with_output());
    let mut counts = [0u32; 3];
    for i in 0..faults {
        tokio::time::sleep(Duration::from_millis(rng.between(150, 900))).await;
        let fault = match rng.next() % 3 {
            0 => Fault::Drop,
            1 => Fault::Stall(rng.between(50, 1500)),
            _ => Fault::CutMidFrame,
        };
        counts[match fault {
            Fault::Drop => 0,
            Fault::Stall(_) => 1,
            Fault::CutMidFrame => 2,
        }] += 1;
        link.send_replace((i + 1, fault));
        if bridge.is_finished() {
            break;
        }
    }
    println!(
        "faults: {} drops, {} stalls, {} cuts mid-frame",
        counts[0], counts[1], counts[2]
    );
    bridge_finished(bridge).await;
    assert_drive_recorded(&server, &seeded, 13, 0.038).await;
}
