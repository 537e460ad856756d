//! `wheelgrid-load` in short form: every part runs and reports every figure. The real
//! measurements are in docs/benchmarks.md, made with release builds by bench/load.sh.

use std::process::Output;
use wheelgrid_tests::{BOOTSTRAP, Server, binary};

/// The sent and acked counts of a figures line that starts with `name`, checked: all
/// acked, no error frames, and at least `least` sent (a bridge's first send waits a
/// fraction of a period, so the last may miss the end).
fn all_acked(text: &str, name: &str, least: u64) {
    let line = text
        .lines()
        .find(|l| l.starts_with(name))
        .unwrap_or_else(|| panic!("no line for {name}: {text}"));
    let numbers: Vec<u64> = line[name.len()..]
        .split_whitespace()
        .take(4)
        .filter_map(|w| w.trim_end_matches(',').parse().ok())
        .collect();
    assert!(
        numbers.len() == 2 && numbers[0] == numbers[1] && numbers[0] >= least,
        "{line}"
    );
    assert!(line.ends_with(" 0 error frames"), "{line}");
}

async fn load(server: Option<&Server>, args: &[&str]) -> String {
    let mut command = tokio::process::Command::new(binary("wheelgrid-load"));
    if let Some(server) = server {
        command
            .args(["--server", server.base.as_str()])
            .env("WHEELGRID_TOKEN", BOOTSTRAP);
        if let Some(pid) = server.pid() {
            command.args(["--server-pid", &pid.to_string()]);
        }
    }
    let out: Output = command.args(args).output().await.expect("runs");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
    text
}

#[tokio::test]
async fn the_fleet_run_reports_every_figure_with_its_baselines() {
    let server = Server::start().await;
    let text = load(
        Some(&server),
        &[
            "fleet",
            "--devices",
            "5",
            "--hz",
            "20",
            "--duration",
            "2",
            "--baselines",
        ],
    )
    .await;
    // 5 bridges x 20 Hz x 2 s, all acked, none refused.
    all_acked(&text, "wheelgrid:", 190);
    assert!(text.contains("kept up with"), "{text}");
    assert!(
        text.contains("server memory per idle bridge connection"),
        "{text}"
    );
    all_acked(&text, "echo baseline:", 190);
    assert!(
        text.contains("raw prepared inserts") && text.contains("stored rows ratio"),
        "{text}"
    );
}

#[tokio::test]
async fn the_office_run_compares_acks_with_and_without_office_work() {
    let server = Server::start().await;
    let text = load(
        Some(&server),
        &["office", "--bridges", "2", "--duration", "2"],
    )
    .await;
    assert!(text.contains("12000-vertex GeoJSON polygon"), "{text}");
    assert!(text.contains("1000000 cells"), "{text}");
    all_acked(&text, "2 bridges at 10 Hz, alone:", 38);
    all_acked(&text, "2 bridges at 10 Hz, with office work:", 38);
    assert!(
        text.contains("ack p99 with office work / without"),
        "{text}"
    );
    assert!(text.contains("live map pages"), "{text}");
}

#[tokio::test]
async fn the_recompute_run_times_a_job_through_the_api() {
    let text = load(None, &["recompute", "--samples", "3000", "--repeats", "3"]).await;
    assert!(text.contains("recompute of a 3000-sample job"), "{text}");
    assert!(
        text.contains("the server's start with the job replayed"),
        "{text}"
    );
}
