//! `wheelgrid-bridge simulate`: every line it prints is a valid protocol frame.

use wheelgrid_core::wire::{BridgeMessage, parse_bridge_frame};
use wheelgrid_tests::{run, stderr, stdout};

#[test]
fn the_simulator_prints_a_valid_stream_of_frames() {
    let out = run(
        "wheelgrid-bridge",
        &[
            "simulate",
            "--print",
            "--passes",
            "2",
            "--pass-length",
            "50",
            "--poles",
            "25",
            "--seed",
            "3",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let frames: Vec<BridgeMessage> = stdout(&out)
        .lines()
        .map(|line| parse_bridge_frame(line).unwrap_or_else(|e| panic!("{line}: {e}")))
        .collect();
    assert!(
        matches!(frames[0], BridgeMessage::Hello(ref h) if h.protocol == 1 && h.sensors == ["encoder", "proximity"])
    );
    let seqs: Vec<u64> = frames.iter().filter_map(BridgeMessage::seq).collect();
    assert_eq!(
        seqs,
        (1..=seqs.len() as u64).collect::<Vec<_>>(),
        "seq counts every message from 1"
    );
    let keys: Vec<String> = frames
        .iter()
        .filter_map(|f| match f {
            BridgeMessage::Key(k) => Some(k.key.to_string()),
            _ => None,
        })
        .collect();
    assert_eq!(
        keys,
        [
            "pass_start",
            "marker",
            "marker",
            "pass_end",
            "pass_start",
            "marker",
            "marker",
            "pass_end"
        ]
    );
}

#[test]
fn bad_flags_are_refused_with_the_flag_named() {
    let out = run(
        "wheelgrid-bridge",
        &["simulate", "--print", "--sensors", "encoder=360"],
    );
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("--sensors"), "{}", stderr(&out));
}

/// A bridge whose token the server does not know stops at once and says so, rather than
/// retrying for ever.
#[tokio::test]
async fn a_bridge_with_a_token_the_server_refuses_stops_and_names_the_token() {
    let server = wheelgrid_tests::Server::start().await;
    let spool = tempfile::tempdir().expect("spool");
    let args = wheelgrid_tests::strip_bridge_args(&server.base, spool.path(), 3, 40.0);
    let bridge = wheelgrid_tests::bridge_command("wgd_not_a_token_of_this_server", &args)
        .spawn()
        .expect("the bridge starts");
    let out = tokio::time::timeout(
        std::time::Duration::from_secs(30),
        bridge.wait_with_output(),
    )
    .await
    .expect("the bridge stops within 30 s")
    .expect("its output");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("the server refused the device token (401): check --token"),
        "{stderr}"
    );
}
