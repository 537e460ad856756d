//! The device log's chunks end to end: a job streamed by the real bridge past several
//! chunks reads the same from them after a restart, and recomputes the same, as the
//! method gives for the drive. (The chunks' own rules are the server's unit tests, in
//! `server/src/db/log/chunk_tests.rs`.)

use reqwest::Method;
use serde_json::Value;
use wheelgrid_tests::{
    Server, assert_same_stays, bridge_ran, expected_stays, message_count, send, strip_drive,
};

/// How many chunks a device's log has, and how many entries they hold. Read from the
/// database: no API shows the chunks, a copy of the log kept only to read it faster.
async fn chunks(server: &Server, device_id: i64) -> (i64, i64) {
    sqlx::any::install_default_drivers();
    let db = sqlx::AnyPool::connect(&server.database_url())
        .await
        .expect("open");
    let counted: (i64, i64) = sqlx::query_as(
        "SELECT COUNT(*), CAST(COALESCE(SUM(entries), 0) AS BIGINT) FROM log_chunks \
         WHERE device_id = $1",
    )
    .bind(device_id)
    .fetch_one(&db)
    .await
    .expect("the chunks");
    db.close().await;
    counted
}

/// The job's view, less what is not in the log: when it was read, and the bridge's
/// presence (its last sight, and the warning that it is offline, which carries it).
async fn job_view(server: &Server, job_id: i64) -> Value {
    let (status, mut job) =
        send(server.admin(Method::GET, &format!("/api/v1/jobs/{job_id}"))).await;
    assert!(status.is_success(), "{job}");
    if let Some(view) = job.as_object_mut() {
        view.remove("at_ms");
        view.remove("bridge");
        if let Some(Value::Array(warnings)) = view.get_mut("warnings") {
            warnings.retain(|w| w["code"] != "bridge_offline");
        }
    }
    job
}

#[tokio::test]
async fn a_job_streamed_past_several_chunks_reads_the_same_after_a_restart_and_recomputes_the_same()
{
    let server = Server::start().await;
    let seeded = server.seed_job(0.038).await;
    // Four passes of the strip: some 4,700 messages, four chunks of 1,024 and some rows.
    let drive = wheelgrid_core::simulate::Drive {
        passes: 4,
        ..strip_drive(7)
    };
    let base = server.base.clone();
    let args = [
        "--server",
        &base,
        "simulate",
        "--passes",
        "4",
        "--pass-length",
        "279",
        "--seed",
        "7",
        "--speedup",
        "0",
    ];
    bridge_ran(&seeded.device_token, &args).await;
    let messages = message_count(drive.clone()) as i64;
    let (_, device) = send(server.admin(
        Method::GET,
        &format!("/api/v1/devices/{}", seeded.device_id),
    ))
    .await;
    assert_eq!(device["messages"].as_i64(), Some(messages), "{device}");
    let (count, held) = chunks(&server, seeded.device_id).await;
    assert_eq!(
        (count, held),
        (messages / 1024, count * 1024),
        "{messages} messages"
    );
    assert!(count >= 4, "{count} chunks");

    let job = job_view(&server, seeded.job_id).await;
    let record = format!("/api/v1/jobs/{}/as-applied", seeded.job_id);
    let (_, live) = send(server.admin(Method::GET, &record)).await;
    assert!(live.as_array().is_some_and(|s| s.len() > 10), "{live}");

    // The restart replays the running job from the log, its chunks first.
    let server = server.restart().await;
    assert_eq!(job_view(&server, seeded.job_id).await, job);
    let (_, replayed) = send(server.admin(Method::GET, &record)).await;
    assert_eq!(replayed, live);

    // A recompute with the coefficient it has reads the whole log again: the same.
    let (status, recomputed) = send(
        server
            .admin(
                Method::POST,
                &format!("/api/v1/jobs/{}/recompute", seeded.job_id),
            )
            .json(&serde_json::json!({"coefficient": 0.038})),
    )
    .await;
    assert!(status.is_success(), "{recomputed}");
    let (_, same) = send(server.admin(Method::GET, &record)).await;
    assert_eq!(same, live);

    // Finished, its record is what the method makes of the drive's frames.
    let (status, body) = send(server.admin(
        Method::POST,
        &format!("/api/v1/jobs/{}/finish", seeded.job_id),
    ))
    .await;
    assert!(status.is_success(), "{body}");
    let (_, stays) = send(server.admin(Method::GET, &record)).await;
    assert_same_stays(&stays, &expected_stays(drive, 0.038));
}
