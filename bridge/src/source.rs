//! Where readings come from: the simulator, a recorded file, or a real counter on a
//! serial port or standard input.

use crate::line::{LineReader, Reading};
use std::time::Duration;
use tokio::io::{AsyncBufRead, AsyncBufReadExt};
use tokio::sync::mpsc;
use wheelgrid_core::odometry::Implement;
use wheelgrid_core::simulate::{Drive, Emitted, Simulator};
use wheelgrid_core::wire::{BridgeMessage, parse_bridge_frame};

/// Sends the simulated tractor's readings, paced by their clock divided by `speedup`
/// (0 for as fast as the server takes them).
pub async fn simulate(
    implement: Implement,
    drive: Drive,
    speedup: f64,
    out: mpsc::Sender<Reading>,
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
        if out.send(reading).await.is_err() {
            break;
        }
    }
    Ok(())
}

/// Sends the samples and keys of a file of frames (what `simulate --print` writes),
/// paced like [`simulate`]. A `hello` in the file starts a new boot epoch.
pub async fn replay(text: String, speedup: f64, out: mpsc::Sender<Reading>) -> anyhow::Result<()> {
    let start = tokio::time::Instant::now();
    let mut base_ms: Option<u64> = None;
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let frame = parse_bridge_frame(line).map_err(|e| anyhow::anyhow!("line {}: {e}", i + 1))?;
        let (t_ms, reading) = match frame {
            BridgeMessage::Hello(_) => {
                if i > 0 {
                    out.send(Reading::Reset).await?;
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
        if out.send(reading).await.is_err() {
            break;
        }
    }
    Ok(())
}

/// Sends the readings of a line-protocol stream (a serial port or standard input, read
/// line by line into `lines`). A bad line is reported on stderr and skipped: one garbled
/// line on a noisy serial cable must not stop the tractor.
pub async fn lines(
    mut lines: mpsc::Receiver<String>,
    sensors: Vec<String>,
    out: mpsc::Sender<Reading>,
) -> anyhow::Result<()> {
    let mut reader = LineReader::new(sensors);
    while let Some(line) = lines.recv().await {
        match reader.read(&line) {
            Ok(readings) => {
                for r in readings {
                    if out.send(r).await.is_err() {
                        return Ok(());
                    }
                }
            }
            Err(e) => tracing::warn!("{e}"),
        }
    }
    Ok(())
}

/// Reads an async stream line by line into a channel for [`lines`].
pub async fn read_lines(
    input: impl AsyncBufRead + Unpin,
    out: mpsc::Sender<String>,
) -> anyhow::Result<()> {
    let mut lines = input.lines();
    while let Some(line) = lines.next_line().await? {
        if out.send(line).await.is_err() {
            break;
        }
    }
    Ok(())
}

/// The sensor names of a `--sensors` list with or without pulse counts
/// (`encoder:360,proximity:30` or `encoder,proximity`).
pub fn sensor_names(list: &[String]) -> Vec<String> {
    list.iter()
        .map(|s| s.split(':').next().unwrap_or(s).to_string())
        .collect()
}
