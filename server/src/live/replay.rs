//! From the device log to the inputs of the core's state machines, and a job's setup.
//!
//! This is the one conversion both the live path and every recomputation use, so a job
//! rebuilt from the log after a restart, or recomputed with another correction, is fed
//! exactly what the live job was fed.

use crate::db::log::LogEntry;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use wheelgrid_core::correction::Correction;
use wheelgrid_core::grid::{FieldGrid, GridSpec, Origin};
use wheelgrid_core::job::{Input, Job, JobConfig, KeyPress, Sample};
use wheelgrid_core::odometry::{Implement, ImplementSpec, SensorCounts};
use wheelgrid_core::prescription;
use wheelgrid_core::units::{Direction, Key, PulseCount};

/// Turns log entries, in order, into inputs for one implement's sensors.
///
/// Boot epochs come from bridge entries only: the first bridge entry a reader sees sets
/// the epoch without a [`Input::Boot`] (its counts are the reference), and each change
/// afterwards is a new epoch. Keys pressed from the office carry no epoch of their own.
#[derive(Debug, Clone, Default)]
pub struct LogReader {
    boot: Option<String>,
}

impl LogReader {
    /// A reader at the start of a job or run.
    pub fn new() -> LogReader {
        LogReader::default()
    }

    /// The inputs of one entry (none for a rejected one): at most a boot and the entry.
    pub fn inputs(&mut self, entry: &LogEntry, implement: &Implement) -> Vec<Input> {
        let mut inputs = Vec::new();
        if entry.seq.is_some() {
            match &self.boot {
                Some(boot) if *boot != entry.boot => {
                    inputs.push(Input::Boot);
                    self.boot = Some(entry.boot.clone());
                }
                None => self.boot = Some(entry.boot.clone()),
                Some(_) => {}
            }
        }
        let seq = entry.seq.map(|s| s as u64);
        let t_ms = entry.t_ms.max(0) as u64;
        match entry.kind.as_str() {
            "sample" => {
                let counts: BTreeMap<String, u32> =
                    serde_json::from_str(&entry.body).unwrap_or_default();
                let mut sensor_counts = SensorCounts::default();
                for (name, count) in counts {
                    if let Some(id) = implement.sensor_id(&name) {
                        sensor_counts.set(id, PulseCount(count));
                    }
                }
                inputs.push(Input::Sample(Sample {
                    seq: seq.unwrap_or(0),
                    t_ms,
                    counts: sensor_counts,
                }));
            }
            "key" => {
                if let Some(key) = Key::from_name(&entry.body) {
                    inputs.push(Input::Key(KeyPress { seq, t_ms, key }));
                }
            }
            _ => {}
        }
        inputs
    }
}

/// What a job is computed with, frozen when it is created (or recomputed), so that later
/// changes to the field, implement or prescription never change its record.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JobSetup {
    /// The field's grid.
    pub grid: GridSpec,
    /// Where it is on Earth.
    pub origin: Option<Origin>,
    /// The implement.
    pub implement: ImplementSpec,
    /// The prescription's JSON document.
    pub prescription: serde_json::Value,
    /// The coefficient `u` of each sensor (equation 4).
    pub coefficients: BTreeMap<String, f64>,
    /// The first pass's direction.
    pub start_direction: Direction,
}

impl JobSetup {
    /// The checked configuration of the core's job.
    pub fn config(&self) -> anyhow::Result<JobConfig> {
        let grid = FieldGrid::new(self.grid).map_err(|e| anyhow::anyhow!("job grid: {e}"))?;
        let implement =
            Implement::new(&self.implement).map_err(|e| anyhow::anyhow!("job implement: {e}"))?;
        let document = serde_json::to_vec(&self.prescription)?;
        let prescription = prescription::parse_json(&grid, &document)
            .map_err(|e| anyhow::anyhow!("job prescription: {e}"))?;
        let corrections = implement
            .sensors()
            .iter()
            .map(|s| {
                Correction::Coefficient(self.coefficients.get(&s.name).copied().unwrap_or(0.0))
            })
            .collect();
        Ok(JobConfig {
            grid,
            implement,
            prescription,
            corrections,
            start_direction: self.start_direction,
        })
    }
}

/// A job fed every entry of a stretch of log, with the reader positioned after them.
pub fn replay(config: JobConfig, entries: &[LogEntry]) -> (Job, LogReader) {
    let mut reader = LogReader::new();
    let implement = config.implement.clone();
    let mut job = Job::new(config);
    for entry in entries {
        for input in reader.inputs(entry, &implement) {
            job.feed(input);
        }
    }
    (job, reader)
}
