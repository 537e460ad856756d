//! Where readings come from: the simulator, a recorded file, or a real counter on a
//! serial port or standard input.
//!
//! The simulator can carry a metering drive ([`SimMeter`]): the controller's commands
//! reach it through a [`MeterTap`] on the sink, and its meter's count goes into each
//! simulated sample under the meter sensor's name, as a real meter's count comes in a
//! line stream's `S` lines beside the wheel's.

use crate::client::CommandSink;
use crate::edge::{Read, ToEdge};
use crate::line::{LineReader, Reading};
use std::time::{Duration, Instant};
use tokio::sync::watch;
use wheelgrid_core::odometry::Implement;
use wheelgrid_core::simulate::{Drive, Emitted, Flow, MeterDrive, Simulator, commanded_flow};
use wheelgrid_core::units::PulseCount;
use wheelgrid_core::wire::{BridgeMessage, Command, parse_bridge_frame};

/// Where a source's readings go: the edge. Answers false once nobody listens.
pub type Out = crate::edge::Inlet;

fn put(out: &Out, reading: Reading, at: Instant) -> bool {
    out.send(ToEdge::Reading(Read { reading, at }))
}

/// The controller's sink with the simulated drive listening in: every command the
/// controller gets (the edge's own, or with protocol 1 the server's, all of which pass
/// through the one sink) goes to the controller first, then its flow is left for the
/// drive in a watch channel. Leaving it costs the rate path a store, never a wait on the
/// simulator, which picks the latest up when it makes its next step.
pub struct MeterTap {
    controller: Box<dyn CommandSink>,
    flow: watch::Sender<Flow>,
}

impl MeterTap {
    /// The tap on `controller`, and the drive's end of it.
    pub fn new(controller: Box<dyn CommandSink>) -> (MeterTap, watch::Receiver<Flow>) {
        let (flow, heard) = watch::channel(Flow::ZERO);
        (MeterTap { controller, flow }, heard)
    }
}

impl CommandSink for MeterTap {
    fn command(&mut self, command: &Command) {
        self.controller.command(command);
        self.flow.send_replace(commanded_flow(command));
    }
}

/// The simulated metering drive, its meter sensor's name, and the commands it hears.
pub struct SimMeter {
    /// The meter sensor's name, as the implement and hello name it.
    pub name: String,
    /// The drive.
    pub drive: MeterDrive,
    /// The flow the controller was last commanded ([`MeterTap`]).
    pub commands: watch::Receiver<Flow>,
}

impl SimMeter {
    /// The drive hears the latest command, if there is a new one, at `t_ms`: the
    /// simulation's moment of the step being made when it is picked up, from which its
    /// dead time runs.
    fn hear(&mut self, t_ms: u64) {
        if self.commands.has_changed().unwrap_or(false) {
            let flow = *self.commands.borrow_and_update();
            self.drive.command(t_ms, flow);
        }
    }

    /// The meter's count at `t_ms`.
    fn count(&mut self, t_ms: u64) -> PulseCount {
        self.drive.advance(t_ms)
    }
}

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
    simulate_metered(implement, drive, speedup, out, None).await
}

/// [`simulate`], with the meter's count in each sample when there is a `meter`. A
/// command the controller got while a step was waiting its turn takes effect in the
/// drive at that step's moment: the dead time and lag run in the drive's clock, however
/// fast it is played.
pub async fn simulate_metered(
    implement: Implement,
    drive: Drive,
    speedup: f64,
    out: Out,
    mut meter: Option<SimMeter>,
) -> anyhow::Result<()> {
    let start = tokio::time::Instant::now();
    for step in Simulator::new(&implement, drive) {
        if speedup > 0.0 {
            let at = start + Duration::from_secs_f64(step.t_ms as f64 / 1000.0 / speedup);
            tokio::time::sleep_until(at).await;
        }
        if let Some(meter) = &mut meter {
            meter.hear(step.t_ms);
        }
        let reading = match step.emitted {
            Emitted::Sample(counts) => {
                let mut counts: std::collections::BTreeMap<String, u32> = implement
                    .sensor_ids()
                    .filter_map(|id| {
                        counts
                            .get(id)
                            .map(|c| (implement.sensor(id).name.clone(), c.0))
                    })
                    .collect();
                if let Some(meter) = &mut meter {
                    counts.insert(meter.name.clone(), meter.count(step.t_ms).0);
                }
                Reading::Sample {
                    t_ms: step.t_ms,
                    counts,
                }
            }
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};
    use wheelgrid_core::simulate::MeterSpec;

    /// A controller that keeps the flow of each command it is given.
    struct Controller(Arc<Mutex<Vec<f64>>>);

    impl CommandSink for Controller {
        fn command(&mut self, command: &Command) {
            self.0.lock().expect("lock").push(command.flow_kg_min);
        }
    }

    fn command(applying: bool, flow_kg_min: f64) -> Command {
        Command {
            seq: 1,
            job_id: 1,
            applying,
            m: Some(1),
            n: Some(1),
            rate: 180.0,
            unit: "kg/ha".into(),
            speed_m_s: 2.5,
            flow_kg_min,
            sections: Vec::new(),
        }
    }

    #[test]
    fn the_controller_gets_each_command_and_the_drive_its_flow() {
        let got = Arc::new(Mutex::new(Vec::new()));
        let (mut tap, mut flows) = MeterTap::new(Box::new(Controller(got.clone())));
        tap.command(&command(true, 12.0));
        assert!(flows.has_changed().expect("open"));
        assert_eq!(*flows.borrow_and_update(), Flow::kg_per_s(0.2));
        // Not applying: the drive is told to stop, whatever the flow says.
        tap.command(&command(false, 12.0));
        assert_eq!(*flows.borrow_and_update(), Flow::ZERO);
        assert_eq!(
            *got.lock().expect("lock"),
            [12.0, 12.0],
            "the controller's as given"
        );
    }

    #[test]
    fn the_drive_takes_a_command_from_the_step_it_is_picked_up_at() {
        let (mut tap, commands) = MeterTap::new(Box::new(crate::client::StdoutJson));
        let drive = MeterDrive::new(MeterSpec {
            kg_per_pulse: 0.01,
            delay_s: 1.5,
            lag_s: 0.0,
            noise: 0.0,
            hopper_kg: None,
            seed: 1,
        })
        .expect("valid");
        let mut meter = SimMeter {
            name: "meter".into(),
            drive,
            commands,
        };
        meter.hear(0);
        assert_eq!(meter.count(1_000).0, 0, "no command, no pulses");
        // Given while the step of 1 s was waiting its turn: 1 kg/s from 2.5 s on.
        tap.command(&command(true, 60.0));
        meter.hear(1_000);
        assert_eq!(meter.count(2_500).0, 0);
        let at_3500 = meter.count(3_500).0;
        assert!((99..=100).contains(&at_3500), "{at_3500}");
        // Heard once: the same command picked up again later changes nothing.
        meter.hear(3_500);
        let at_4500 = meter.count(4_500).0;
        assert!((199..=200).contains(&at_4500), "{at_4500}");
    }
}
