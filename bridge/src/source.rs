//! Where readings come from: the simulator, a recorded file, or a real counter on a
//! serial port or standard input.

use crate::edge::{Read, ToEdge};
use crate::line::{LineReader, Reading};
use std::time::{Duration, Instant};

/// Where a source's readings go: the edge. Answers false once nobody listens.
pub type Out = crate::edge::Inlet;

fn put(out: &Out, reading: Reading, at: Instant) -> bool {
    out.send(ToEdge::Reading(Read { reading, at }))
}
use wheelgrid_core::odometry::Implement;
use wheelgrid_core::simulate::{Drive, Emitted, Simulator};
use wheelgrid_core::wire::{BridgeMessage, parse_bridge_frame};

/// Until `known` is set: the simulated tractor waits at the headland until its bridge
/// knows its job (or that it has none), as a driver waits for the cab page.
pub async fn wait_for_job(known: Option<tokio::sync::watch::Receiver<bool>>) {
    if let Some(mut known) = known {
        let _ = known.wait_for(|k| *k).await;
    }
}

/// Sends the simulated tractor's readings, paced by their clock divided by `speedup`
/// (0 for as fast as the server takes them).
pub async fn simulate(
    implement: Implement,
    drive: Drive,
    speedup: f64,
    out: Out,
) -> anyhow::Result<()> {
    let start = tokio::time::Instant::now();
    for step in Simulator::new(&implement, drive) {
        if speedup > 0.0 {
            let at = start + Duration::from_secs_f64(step.t_ms as f64 / 1000.0 / speedup);
            tokio::time::sleep_until(at).await;
        }
        let reading = match step.emitted {
            Emitted::Sample(counts) => Reading::Sample {
                t_ms: step.t_ms,
                counts: implement
                    .sensor_ids()
                    .filter_map(|id| {
                        counts
                            .get(id)
                            .map(|c| (implement.sensor(id).name.clone(), c.0))
                    })
                    .collect(),
            },
            Emitted::Key(key) => Reading::Key {
                t_ms: step.t_ms,
                key,
            },
        };
        if !put(&out, reading, Instant::now()) {
            break;
        }
    }
    Ok(())
}

/// Sends the samples and keys of a file of frames (what `simulate --print` writes),
/// paced like [`simulate`]. A `hello` in the file starts a new boot epoch.
pub async fn replay(text: String, speedup: f64, out: Out) -> anyhow::Result<()> {
    let start = tokio::time::Instant::now();
    let mut base_ms: Option<u64> = None;
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let frame = parse_bridge_frame(line).map_err(|e| anyhow::anyhow!("line {}: {e}", i + 1))?;
        let (t_ms, reading) = match frame {
            BridgeMessage::Hello(_) => {
                if i > 0 && !put(&out, Reading::Reset, Instant::now()) {
                    break;
                }
                base_ms = None;
                continue;
            }
            BridgeMessage::Sample(s) => (
                s.t_ms,
                Reading::Sample {
                    t_ms: s.t_ms,
                    counts: s.counts,
                },
            ),
            BridgeMessage::Key(k) => (
                k.t_ms,
                Reading::Key {
                    t_ms: k.t_ms,
                    key: k.key,
                },
            ),
        };
        if speedup > 0.0 {
            let base = *base_ms.get_or_insert(t_ms);
            let at = start
                + Duration::from_secs_f64(t_ms.saturating_sub(base) as f64 / 1000.0 / speedup);
            tokio::time::sleep_until(at).await;
        }
        if !put(&out, reading, Instant::now()) {
            break;
        }
    }
    Ok(())
}

/// Sends the readings of a line-protocol stream (a serial port or standard input) until
/// it ends. Runs on a thread of its own, blocking on each read: the moment a line is read
/// it is parsed and handed to the edge, and this thread is back waiting on the counter,
/// so the edge has the CPU at once (no async task in between that could hold it). A bad
/// line is reported on stderr and skipped: one garbled line on a noisy serial cable must
/// not stop the tractor. A read that times out (a serial port with no data) is waited
/// out, keeping what was read of the line.
pub fn read_lines(
    mut input: impl std::io::BufRead,
    sensors: Vec<String>,
    out: &Out,
) -> std::io::Result<()> {
    let mut reader = LineReader::new(sensors);
    let mut line = Vec::new();
    loop {
        match input.read_until(b'\n', &mut line) {
            Ok(0) => return Ok(()),
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => continue,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        }
        let at = Instant::now();
        let text = String::from_utf8_lossy(&line);
        match reader.read(text.trim_end_matches(['\n', '\r'])) {
            Ok(readings) => {
                for r in readings {
                    if !put(out, r, at) {
                        return Ok(());
                    }
                }
            }
            Err(e) => tracing::warn!("{e}"),
        }
        line.clear();
    }
}

/// The sensor names of a `--sensors` list with or without pulse counts
/// (`encoder:360,proximity:30` or `encoder,proximity`).
pub fn sensor_names(list: &[String]) -> Vec<String> {
    list.iter()
        .map(|s| s.split(':').next().unwrap_or(s).to_string())
        .collect()
}
