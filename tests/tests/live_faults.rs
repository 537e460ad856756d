//! Faults: the server killed mid-stream, the bridge restarted from its spool, the link
//! cut mid-pass. Every time, every acked message is stored exactly once and the job's
//! record is exactly what the method gives for the drive.

use reqwest::{Method, StatusCode};
use serde_json::Value;
use std::time::Duration;
use tokio::net::{TcpListener, TcpStream};
use tokio::task::JoinSet;
use wheelgrid_tests::{
    Seeded, Server, assert_drive_recorded, assert_same_stays, bridge_command, expected_stays,
    expected_stays_commanded, message_count, send, strip_bridge_args, strip_drive,
};

async fn finish_and_record(server: &Server, seeded: &Seeded) -> Value {
    let (status, job) = send(server.admin(
        Method::POST,
        &format!("/api/v1/jobs/{}/finish", seeded.job_id),
    ))
    .await;
    assert!(status.is_success(), "{job}");
    let (_, stays) = send(server.admin(
        Method::GET,
        &format!("/api/v1/jobs/{}/as-applied", seeded.job_id),
    ))
    .await;
    stays
}

async fn messages(server: &Server, device: i64) -> i64 {
    let (_, view) = send(server.admin(Method::GET, &format!("/api/v1/devices/{device}"))).await;
    view["messages"].as_i64().expect("messages")
}

#[tokio::test]
async fn kill_9_the_server_while_a_bridge_streams_and_nothing_is_lost_or_doubled() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.038).await;
    let spool = tempfile::tempdir().expect("spool");
    let args = strip_bridge_args(&server.base, spool.path(), 7, 40.0);
    let mut bridge = bridge_command(&seeded.device_token, &args)
        .spawn()
        .expect("the bridge starts");
    // Twice, mid-stream: kill -9 and start again on the same database and port.
    let mut server = server;
    for _ in 0..2 {
        tokio::time::sleep(Duration::from_millis(1500)).await;
        server = server.restart_same_port().await;
    }
    let status = tokio::time::timeout(Duration::from_secs(120), bridge.wait())
        .await
        .expect("the bridge finishes")
        .expect("exit");
    let mut err = String::new();
    if let Some(mut e) = bridge.stderr.take() {
        use tokio::io::AsyncReadExt;
        let _ = e.read_to_string(&mut err).await;
    }
    assert!(status.success(), "the bridge drained its spool: {err}");
    assert_drive_recorded(&server, &seeded, 7, 0.038).await;
}

#[tokio::test]
async fn a_bridge_restarted_from_its_spool_sends_what_was_never_acked() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.038).await;
    let spool = tempfile::tempdir().expect("spool");
    let spool_dir = spool.path().to_str().expect("path").to_string();
    // The server is unreachable (nothing listens on port 9): the bridge spools all of
    // one short drive and gives up waiting for acks.
    let offline = [
        "--server",
        "http://127.0.0.1:9",
        "--spool",
        spool_dir.as_str(),
        "--drain-timeout",
        "1",
        "--max-backoff",
        "1",
        "simulate",
        "--passes",
        "1",
        "--pass-length",
        "50",
        "--speedup",
        "0",
    ];
    let out = bridge_command(&seeded.device_token, &offline)
        .output()
        .await
        .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(
        err.contains("not acknowledged") && err.contains("stay in the spool"),
        "{err}"
    );
    let expected = message_count(wheelgrid_core::simulate::Drive {
        passes: 1,
        pass_length_m: 50.0,
        ..Default::default()
    });
    assert!(err.contains(&format!("{expected} messages")), "{err}");
    // Started again with nothing new to send (stdin at its end), it drains the spool.
    let online = [
        "--server",
        server.base.as_str(),
        "--spool",
        spool_dir.as_str(),
        "stdin",
    ];
    let mut command = bridge_command(&seeded.device_token, &online);
    command.stdin(std::process::Stdio::null());
    let out = command.output().await.expect("run");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(messages(&server, seeded.device_id).await as usize, expected);
    let (_, job) =
        send(server.admin(Method::GET, &format!("/api/v1/jobs/{}", seeded.job_id))).await;
    assert_eq!(job["pass"], 1, "the spooled pass was worked: {job}");
    // A third start finds nothing pending.
    let again = bridge_command(&seeded.device_token, &online)
        .stdin(std::process::Stdio::null())
        .output()
        .await
        .expect("run");
    assert!(again.status.success());
    assert_eq!(messages(&server, seeded.device_id).await as usize, expected);
}

/// A loopback TCP proxy whose connections can be cut at any moment.
struct Proxy {
    url: String,
    cut: tokio::sync::watch::Sender<u32>,
}

async fn proxy(target: &str) -> Proxy {
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let url = format!("http://{}", listener.local_addr().expect("addr"));
    let target = target.trim_start_matches("http://").to_string();
    let (cut, cuts) = tokio::sync::watch::channel(0u32);
    tokio::spawn(async move {
        let mut tasks = JoinSet::new();
        loop {
            let Ok((client, _)) = listener.accept().await else {
                break;
            };
            let target = target.clone();
            let mut cuts = cuts.clone();
            // Only cuts after this connection opened end it.
            cuts.borrow_and_update();
            tasks.spawn(async move {
                let Ok(server) = TcpStream::connect(&target).await else {
                    return;
                };
                let (mut cr, mut cw) = client.into_split();
                let (mut sr, mut sw) = server.into_split();
                tokio::select! {
                    _ = tokio::io::copy(&mut cr, &mut sw) => {},
                    _ = tokio::io::copy(&mut sr, &mut cw) => {},
                    _ = cuts.changed() => {},
                }
            });
        }
    });
    Proxy { url, cut }
}

#[tokio::test]
async fn cutting_the_link_mid_pass_loses_nothing() {
    let server = Server::start().await;
    let seeded = server.seed_job(0.038).await;
    let link = proxy(&server.base).await;
    let spool = tempfile::tempdir().expect("spool");
    let args = strip_bridge_args(&link.url, spool.path(), 7, 40.0);
    let bridge = bridge_command(&seeded.device_token, &args)
        .spawn()
        .expect("the bridge starts");
    for i in 1..=3 {
        tokio::time::sleep(Duration::from_millis(1200)).await;
        link.cut.send_replace(i);
    }
    let out = tokio::time::timeout(Duration::from_secs(120), bridge.wait_with_output())
        .await
        .expect("finishes")
        .expect("exit");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_drive_recorded(&server, &seeded, 7, 0.038).await;
}

/// Recomputing with the coefficient the job ran with changes nothing; with another, the
/// record places what the controller had where the new coefficient puts it. A
/// protocol-2 bridge reported what it commanded, so where the new coefficient moves a
/// boundary the record says the controller still had the cell before's rate there, not
/// commanded; for a protocol-1 bridge the server knows only that its commands reached
/// the controller, so the recomputed job's own commands are taken as given.
#[tokio::test]
async fn recompute_gives_the_same_record_for_the_same_coefficient_and_another_for_another() {
    for protocol in ["2", "1"] {
        let server = Server::start().await;
        let seeded = server.seed_job(0.038).await;
        let args = [
            "--server",
            server.base.as_str(),
            "--protocol",
            protocol,
            "simulate",
            "--passes",
            "2",
            "--pass-length",
            "279",
            "--seed",
            "7",
            "--speedup",
            "0",
        ];
        wheelgrid_tests::bridge_ran(&seeded.device_token, &args).await;
        let before = finish_and_record(&server, &seeded).await;
        assert_same_stays(&before, &expected_stays(strip_drive(7), 0.038));
        let path = format!("/api/v1/jobs/{}/recompute", seeded.job_id);
        let record = format!("/api/v1/jobs/{}/as-applied", seeded.job_id);
        // The preview shows what would change and replaces nothing.
        let preview = |coefficient: f64| {
            send(
                server
                    .admin(Method::POST, &format!("{path}/preview"))
                    .json(&serde_json::json!({ "coefficient": coefficient })),
            )
        };
        let (status, same) = preview(0.038).await;
        assert_eq!(status, StatusCode::OK, "{same}");
        assert_eq!(same["cells_changed"], 0, "{same}");
        assert_eq!(same["current"], same["recomputed"], "{same}");
        let (_, uncorrected) = preview(0.0).await;
        assert_eq!(
            uncorrected["current"]["coefficient"], 0.038,
            "{uncorrected}"
        );
        assert_eq!(
            uncorrected["recomputed"]["coefficient"], 0.0,
            "{uncorrected}"
        );
        assert!(
            uncorrected["cells_changed"].as_u64() > Some(0),
            "{uncorrected}"
        );
        let (_, still) = send(server.admin(Method::GET, &record)).await;
        assert_eq!(still, before, "a preview replaced the record");
        let (status, _) = send(
            server
                .admin(Method::POST, &path)
                .json(&serde_json::json!({"coefficient": 0.038})),
        )
        .await;
        assert!(status.is_success());
        let (_, same) = send(server.admin(Method::GET, &record)).await;
        assert_eq!(same, before);
        let (status, job) = send(
            server
                .admin(Method::POST, &path)
                .json(&serde_json::json!({"coefficient": 0.0})),
        )
        .await;
        assert!(status.is_success(), "{job}");
        assert_eq!(job["coefficients"]["proximity"], 0.0);
        let (_, other) = send(server.admin(Method::GET, &record)).await;
        assert_ne!(other, before);
        // The preview told what the recompute then did.
        let cells: std::collections::BTreeSet<_> = other
            .as_array()
            .expect("stays")
            .iter()
            .map(|s| (s["m"].as_u64(), s["n"].as_u64()))
            .collect();
        assert_eq!(
            uncorrected["recomputed"]["cells_worked"],
            cells.len(),
            "{uncorrected}"
        );
        let commanded_with = (protocol == "2").then_some(0.038);
        let expected = expected_stays_commanded(strip_drive(7), 0.0, commanded_with);
        assert_same_stays(&other, &expected);
        let not_commanded = expected.iter().filter(|s| s["commanded"] == false).count();
        assert_eq!(not_commanded > 0, protocol == "2", "{other}");
        // Recomputing survives a restart: the job keeps its new coefficient.
        let server = server.restart().await;
        let (_, after) = send(server.admin(Method::GET, &record)).await;
        assert_eq!(after, other);
    }
}
