//! `wheelgrid-load` in short form: every part runs and reports every figure. The real
//! measurements are in docs/benchmarks.md, made with release builds by bench/load.sh.
//! And the server's threads at the priorities those measurements rely on.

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

/// Each thread of process `pid` named `name`: its scheduling policy and real-time
/// priority, as the kernel reports them (`/proc/PID/task/TID/stat`, fields 41 and 40).
fn threads_named(pid: u32, name: &str) -> Vec<(u32, u32)> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).expect("the server's threads");
    tasks
        .filter_map(|t| {
            let dir = t.ok()?.path();
            let comm = std::fs::read_to_string(dir.join("comm")).ok()?;
            (comm.trim_end() == name).then_some(())?;
            let stat = std::fs::read_to_string(dir.join("stat")).ok()?;
            let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
            Some((fields[38].parse().ok()?, fields[37].parse().ok()?))
        })
        .collect()
}

#[tokio::test]
async fn the_log_writer_runs_real_time_where_allowed_and_the_office_at_the_idle_policy() {
    let server = Server::start().await;
    // A page served and a bridge's welcome heard: both worlds' threads have run.
    let (status, _) =
        wheelgrid_tests::send(server.admin(reqwest::Method::GET, "/api/v1/fields")).await;
    assert_eq!(status, 200);
    let seeded = server.seed_job(0.03).await;
    let mut ws = server
        .ws(Some(&seeded.device_token))
        .await
        .expect("connects");
    wheelgrid_tests::ws::say(&mut ws, wheelgrid_tests::ws::hello("b1")).await;
    wheelgrid_tests::ws::hear_type(&mut ws, "welcome").await;
    let pid = server.pid().expect("a process");
    // Whether this machine lets a process take a real-time policy (CI runs as root).
    let allowed = std::thread::spawn(|| wheelgrid_server::realtime(1).is_ok())
        .join()
        .expect("joins");
    let (fifo, other, idle) = (1, 0, 5);
    let writer = threads_named(pid, "log-writer");
    let live = threads_named(pid, "live");
    let office = threads_named(pid, "office-http");
    // Its workers, and any blocking thread its runtime started (they share the name).
    assert!(!office.is_empty(), "no office threads");
    assert!(office.iter().all(|&t| t == (idle, 0)), "{office:?}");
    // The runtime's workers stay at normal priority: raised too, they cost the ingest
    // ceiling (docs/benchmarks.md).
    assert!(live.iter().all(|&t| t == (other, 0)), "{live:?}");
    if allowed {
        assert_eq!(writer, vec![(fifo, 1)], "the log writer");
    } else {
        assert_eq!(writer, vec![(other, 0)], "the log writer, refused");
    }
    // And set to normal, nothing is raised.
    let normal = Server::start_with_env(&[("WHEELGRID_LIVE_PRIORITY", "normal")]).await;
    let (status, _) =
        wheelgrid_tests::send(normal.admin(reqwest::Method::GET, "/api/v1/fields")).await;
    assert_eq!(status, 200);
    let pid = normal.pid().expect("a process");
    assert_eq!(threads_named(pid, "log-writer"), vec![(other, 0)]);
}
