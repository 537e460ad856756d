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

#[test]
fn the_meter_is_named_in_hello_and_its_flags_are_checked() {
    // Printed, nothing commands the drive: the meter is in every sample, and still.
    let out = run(
        "wheelgrid-bridge",
        &[
            "simulate",
            "--print",
            "--passes",
            "1",
            "--pass-length",
            "30",
            "--meter",
            "meter",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let frames: Vec<BridgeMessage> = stdout(&out)
        .lines()
        .map(|line| parse_bridge_frame(line).unwrap_or_else(|e| panic!("{line}: {e}")))
        .collect();
    assert!(
        matches!(frames[0], BridgeMessage::Hello(ref h) if h.sensors == ["encoder", "proximity", "meter"])
    );
    for frame in &frames {
        if let BridgeMessage::Sample(s) = frame {
            assert_eq!(s.counts.get("meter"), Some(&0), "{s:?}");
        }
    }
    for (args, flag) in [
        (
            &["--meter", "meter", "--meter-noise", "0.9"][..],
            "--meter-noise",
        ),
        (&["--meter", "meter", "--hopper-kg", "0"][..], "--hopper-kg"),
        (&["--meter", "encoder"][..], "--meter"),
        (&["--hopper-kg", "5"][..], "--meter"),
    ] {
        let out = run(
            "wheelgrid-bridge",
            &[&["simulate", "--print"][..], args].concat(),
        );
        assert!(!out.status.success(), "{args:?}");
        assert!(stderr(&out).contains(flag), "{args:?}: {}", stderr(&out));
    }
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

/// The simulated metering drive's true product per pulse and its response, as the bridge
/// is told them below.
const KG_PER_PULSE: f64 = 0.01;
const METER_DELAY_S: f64 = 1.5;
const METER_LAG_S: f64 = 0.8;

/// Drives the strip job of a metered implement with `bridge simulate --meter meter` and
/// `extra` flags at 40 times real time, and answers the device's log (with the meter's
/// counts) and the commands the controller got.
async fn metered_drive(
    extra: &[&str],
) -> (
    Vec<wheelgrid_tests::Logged>,
    Vec<wheelgrid_core::wire::Command>,
) {
    let server = wheelgrid_tests::Server::start().await;
    let seeded = server.seed_metered_job(0.0).await;
    let spool = tempfile::tempdir().expect("spool");
    let mut args = wheelgrid_tests::strip_bridge_args(&server.base, spool.path(), 5, 40.0);
    let (delay, lag) = (METER_DELAY_S.to_string(), METER_LAG_S.to_string());
    args.extend(
        [
            "--meter",
            "meter",
            "--meter-kg-per-pulse",
            &KG_PER_PULSE.to_string(),
            "--meter-delay",
            &delay,
            "--meter-lag",
            &lag,
        ]
        .iter()
        .chain(extra)
        .map(|s| s.to_string()),
    );
    let out = wheelgrid_tests::bridge_ran(&seeded.device_token, &args).await;
    let log = server.logged(seeded.device_id, "meter").await;
    (log, wheelgrid_tests::commands_of(&out))
}

/// When each pass started and ended, in the bridge's clock.
fn passes(log: &[wheelgrid_tests::Logged]) -> Vec<(u64, u64)> {
    let at = |key: &str| -> Vec<u64> {
        log.iter()
            .filter(|m| m.key.as_deref() == Some(key))
            .map(|m| m.t_ms)
            .collect()
    };
    at("pass_start").into_iter().zip(at("pass_end")).collect()
}

/// The meter's count at the last sample at or before `t_ms`.
fn count_at(log: &[wheelgrid_tests::Logged], t_ms: u64) -> u32 {
    log.iter()
        .filter(|m| m.t_ms <= t_ms)
        .filter_map(|m| m.count)
        .next_back()
        .expect("a count")
}

/// The product the controller was commanded from the start to `t_ms`, kg: each command
/// in force from the message it answers until the next.
fn commanded_kg(
    log: &[wheelgrid_tests::Logged],
    commands: &[wheelgrid_core::wire::Command],
    t_ms: f64,
) -> f64 {
    let t_of = |seq: u64| log.iter().find(|m| m.seq >= seq).map_or(0, |m| m.t_ms) as f64;
    let flow = |c: &wheelgrid_core::wire::Command| {
        if c.applying {
            c.flow_kg_min / 60.0
        } else {
            0.0
        }
    };
    commands
        .iter()
        .zip(commands.iter().skip(1).map(Some).chain([None]))
        .map(|(c, next)| {
            let from = t_of(c.seq).min(t_ms);
            let to = next.map_or(t_ms, |n| t_of(n.seq).min(t_ms));
            flow(c) * (to - from).max(0.0) / 1000.0
        })
        .sum()
}

/// `bridge simulate --meter`: the server's log holds the meter's counts in every sample;
/// they stay at 0 until the first command to apply has waited out the drive's dead
/// time, grow all through each pass, and come to the product the controller was
/// commanded, a dead time and a lag later.
#[tokio::test]
async fn a_simulated_meter_follows_the_commands_into_the_servers_log() {
    let (log, commands) = metered_drive(&[]).await;
    let samples: Vec<_> = log.iter().filter(|m| m.key.is_none()).collect();
    assert!(samples.len() > 2_000, "{} samples", samples.len());
    assert!(
        samples.iter().all(|m| m.count.is_some()),
        "every sample carries the meter's count"
    );
    let passes = passes(&log);
    assert_eq!(passes.len(), 2, "{passes:?}");
    let (first_start, _) = passes[0];
    // Nothing before the first command to apply is 1.5 s old.
    assert_eq!(count_at(&log, first_start + 1_400), 0);
    for &(start, end) in &passes {
        // Every second of a pass, once the drive has started, the meter turns.
        let mut t = start + 3_000;
        while t + 1_000 <= end {
            let (a, b) = (count_at(&log, t), count_at(&log, t + 1_000));
            assert!(b > a, "the meter stood still from {t} ms: {a} to {b}");
            t += 1_000;
        }
        // At the pass's end the meter has put out what the controller was commanded up
        // to a dead time and a lag before (the drive's mean delay), within its 2 % wander.
        let shift_ms = (METER_DELAY_S + METER_LAG_S) * 1000.0;
        let metered = f64::from(count_at(&log, end)) * KG_PER_PULSE;
        let commanded = commanded_kg(&log, &commands, end as f64 - shift_ms);
        assert!(commanded > 30.0, "{commanded} kg commanded by {end} ms");
        assert!(
            (metered - commanded).abs() < 0.02 * commanded,
            "{metered} kg metered of {commanded} kg commanded by {end} ms"
        );
    }
}

/// `--hopper-kg`: once that much has gone out the meter's count stops growing, though
/// the controller goes on being told to apply. With protocol 1 here, so the commands the
/// drive follows are the server's; they reach it as late as the link and the server
/// make them, times the speedup, which is why nothing here hangs on when it empties.
#[tokio::test]
async fn a_hopper_that_runs_empty_stops_the_meter() {
    let (log, commands) = metered_drive(&["--hopper-kg", "5", "--protocol", "1"]).await;
    let last = log.iter().filter_map(|m| m.count).max().expect("counts");
    // 5 kg at 0.01 kg a pulse.
    assert!((499..=500).contains(&last), "{last}");
    let emptied = log
        .iter()
        .find(|m| m.count == Some(last))
        .expect("the last count")
        .t_ms;
    // The first pass is commanded about 40 kg: 5 kg go out well within it.
    let (_, first_end) = passes(&log)[0];
    assert!(emptied < first_end, "emptied at {emptied} ms");
    assert!(
        log.iter()
            .filter(|m| m.t_ms >= emptied)
            .all(|m| m.count.is_none_or(|c| c == last)),
        "not a pulse after the hopper emptied"
    );
    let end = log.last().expect("messages").t_ms as f64;
    let told_after =
        commanded_kg(&log, &commands, end) - commanded_kg(&log, &commands, emptied as f64);
    assert!(
        told_after > 30.0,
        "{told_after} kg commanded after the hopper emptied"
    );
}
