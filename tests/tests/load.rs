//! `wheelgrid-bridge load` in short form: a few bridges, the baselines, every figure
//! reported. The real measurements are in docs/benchmarks.md, made with release builds.

use wheelgrid_tests::{BOOTSTRAP, Server, bridge_command};

#[tokio::test]
async fn the_load_tool_reports_every_figure_with_its_baselines() {
    let server = Server::start().await;
    let pid = server.pid().expect("pid").to_string();
    let args = [
        "--server",
        server.base.as_str(),
        "load",
        "--devices",
        "5",
        "--hz",
        "20",
        "--duration",
        "2",
        "--server-pid",
        pid.as_str(),
        "--baselines",
        "--recompute",
    ];
    let mut command = bridge_command("", &args);
    command.env("WHEELGRID_TOKEN", BOOTSTRAP);
    let out = command.output().await.expect("run");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
    // 5 bridges x 20 Hz x 2 s, all acked, none refused.
    let line = text
        .lines()
        .find(|l| l.starts_with("wheelgrid:"))
        .expect("the server's figures");
    assert!(line.starts_with("wheelgrid: 200 sent, 200 acked"), "{line}");
    assert!(line.ends_with("0 error frames"), "{line}");
    assert!(
        text.contains("server memory per idle bridge connection"),
        "{text}"
    );
    assert!(
        text.lines()
            .any(|l| l.starts_with("echo baseline: 200 sent, 200 acked")),
        "{text}"
    );
    assert!(
        text.contains("sqlite baseline:") && text.contains("stored rows ratio"),
        "{text}"
    );
    assert!(text.contains("recompute of job 1 (40 messages)"), "{text}");
}
