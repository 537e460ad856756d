//! A tractor's counter for the real bridge program: the simulated drive printed in the
//! line protocol on the bridge's standard input, as a microcontroller would, so a
//! bridge killed and started again reads on from the same counter. What the bridge gives
//! the controller (its standard output) is collected with the moment it came.

use serde_json::Value;
use std::path::Path;
use std::sync::{Arc, Mutex};
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, ChildStdin};
use tokio::time::Instant;
use wheelgrid_core::simulate::{Emitted, Step};

/// A step as the microcontroller prints it; its clock is the drive's plus `t0_ms`.
pub fn line(step: &Step, t0_ms: u64) -> String {
    let t = step.t_ms + t0_ms;
    match step.emitted {
        Emitted::Sample(counts) => {
            let c = |i: usize| counts.0[i].map_or(0, |c| c.0);
            format!("S {t} {} {}\n", c(0), c(1))
        }
        Emitted::Key(key) => format!("K {t} {}\n", key.as_str()),
    }
}

/// The commands a bridge gave its controller, each with when it came.
pub type Commands = Arc<Mutex<Vec<(Instant, Value)>>>;

/// A bridge reading the line protocol (`encoder`, then `proximity`) on its standard input.
pub struct Bridge {
    /// The process.
    pub child: Child,
    /// Its counter.
    pub stdin: Option<ChildStdin>,
}

impl Bridge {
    /// Prints `step` on the bridge's counter, its clock 1 s into the counter's.
    pub async fn feed(&mut self, step: &Step) {
        use tokio::io::AsyncWriteExt as _;
        let stdin = self.stdin.as_mut().expect("the counter is connected");
        stdin
            .write_all(line(step, 1_000).as_bytes())
            .await
            .expect("the bridge reads its counter");
    }

    /// Stops the counter and waits for the bridge to drain its spool and exit, as it
    /// must: within 3 minutes, and successfully.
    pub async fn drain(mut self) {
        drop(self.stdin.take());
        let status = tokio::time::timeout(std::time::Duration::from_secs(180), self.child.wait())
            .await
            .expect("the bridge drains within 3 minutes")
            .expect("exit");
        assert!(status.success(), "the bridge exited with {status}");
    }
}

/// Starts `wheelgrid-bridge ... stdin` with the device token, against `server`, its spool
/// in `spool`, speaking `protocol`; what it gives the controller goes to `commands`, what
/// it says on stderr to this test's output.
pub fn start_bridge(
    token: &str,
    server: &str,
    spool: &Path,
    protocol: &str,
    commands: &Commands,
) -> Bridge {
    let spool = spool.to_str().expect("path");
    let args = [
        "--server",
        server,
        "--spool",
        spool,
        "--max-backoff",
        "1",
        "--drain-timeout",
        "120",
        "--protocol",
        protocol,
        "stdin",
    ];
    let mut command = crate::bridge_command(token, &args);
    command.stdin(std::process::Stdio::piped());
    let mut child = command.spawn().expect("the bridge starts");
    let stdin = child.stdin.take();
    let stdout = child.stdout.take().expect("stdout");
    let commands = commands.clone();
    tokio::spawn(async move {
        let mut lines = BufReader::new(stdout).lines();
        while let Ok(Some(line)) = lines.next_line().await {
            if let Ok(command) = serde_json::from_str::<Value>(&line) {
                commands
                    .lock()
                    .expect("commands")
                    .push((Instant::now(), command));
            }
        }
    });
    let stderr = child.stderr.take().expect("stderr");
    tokio::spawn(async move {
        let mut lines = BufReader::new(stderr).lines();
        while let Ok(Some(line)) = lines.next_line().await {
            eprintln!("bridge: {line}");
        }
    });
    Bridge {
        child,
        stdin: Some(stdin.expect("stdin")),
    }
}

/// Whether the bridge has given its controller a command of job `job_id`: the cab's
/// sign that it holds the job.
pub fn holds(commands: &Commands, job_id: i64) -> bool {
    commands
        .lock()
        .expect("commands")
        .iter()
        .any(|(_, c)| c["job_id"] == job_id)
}
