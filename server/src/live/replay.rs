//! From the device log to the inputs of the core's state machines, and a job's setup.
//!
//! This is the one conversion both the live path and every recomputation use, so a job
//! rebuilt from the log after a restart, or recomputed with another correction, is fed
//! exactly what the live job was fed.

use crate::AppState;
pub(crate) use crate::db::jobs::JobSetup;
use crate::db::log::{Boot, Entry, Kind, LogDb, LogResult, SLOTS};
use crate::error::AppResult;
use std::collections::HashMap;
use wheelgrid_core::calibration_live::LiveRun;
use wheelgrid_core::job::{Input, Job, JobConfig, KeyPress, Sample};
use wheelgrid_core::odometry::{Implement, SensorCounts, SensorId};
use wheelgrid_core::units::PulseCount;

/// Turns log entries, in order, into inputs for one implement's sensors.
///
/// Boot epochs come from bridge entries only: the first bridge entry a reader sees sets
/// the epoch without a [`Input::Boot`] (its counts are the reference), and each change
/// afterwards is a new epoch. Keys pressed from the office carry no epoch of their own.
/// A boot's count columns become the implement's sensors by name, once per boot.
#[derive(Debug, Clone, Default)]
pub struct LogReader {
    boot: Option<i64>,
    slots: HashMap<i64, [Option<SensorId>; SLOTS]>,
}

impl LogReader {
    /// A reader at the start of a job or run.
    pub fn new() -> LogReader {
        LogReader::default()
    }

    /// Whether the reader knows which sensor each count of a boot is.
    pub fn knows(&self, boot_id: i64) -> bool {
        self.slots.contains_key(&boot_id)
    }

    /// Learns which of the implement's sensors each count of a boot is.
    pub fn learn(&mut self, boot_id: i64, sensors: &[String], implement: &Implement) {
        let mut slots = [None; SLOTS];
        for (slot, name) in slots.iter_mut().zip(sensors) {
            *slot = implement.sensor_id(name);
        }
        self.slots.insert(boot_id, slots);
    }

    /// Learns every boot of a device.
    pub fn learn_all(&mut self, boots: &[Boot], implement: &Implement) {
        for boot in boots {
            self.learn(boot.id, &boot.sensors, implement);
        }
    }

    /// Gives `f` the inputs of one entry (none for a rejected one): at most a boot and
    /// the entry.
    pub fn read(&mut self, entry: &Entry, mut f: impl FnMut(Input)) {
        if entry.seq.is_some()
            && let Some(boot) = entry.boot_id
        {
            match self.boot {
                Some(current) if current != boot => {
                    f(Input::Boot);
                    self.boot = Some(boot);
                }
                None => self.boot = Some(boot),
                Some(_) => {}
            }
        }
        match entry.kind {
            Kind::Sample => {
                let mut counts = SensorCounts::default();
                if let Some(slots) = entry.boot_id.and_then(|b| self.slots.get(&b)) {
                    for (slot, count) in slots.iter().zip(entry.counts) {
                        if let (Some(id), Some(count)) = (slot, count) {
                            counts.set(*id, PulseCount(count));
                        }
                    }
                }
                f(Input::Sample(Sample {
                    seq: entry.seq.unwrap_or(0),
                    t_ms: entry.t_ms,
                    counts,
                }));
            }
            Kind::Key => {
                if let Some(key) = entry.key {
                    f(Input::Key(KeyPress {
                        seq: entry.seq,
                        t_ms: entry.t_ms,
                        key,
                    }));
                }
            }
            Kind::Rejected => {}
        }
    }
}

/// A job computed from a stretch of a device's log.
#[derive(Debug, Clone)]
pub struct Replayed {
    /// The state machine, fed every entry.
    pub job: Job,
    /// The reader, positioned after them.
    pub reader: LogReader,
    /// The last bridge seq fed.
    pub last_seq: u64,
    /// The position of the last entry fed (`first - 1` when none).
    pub last_id: i64,
    /// The ids of keys pressed from the office, so a retried press is applied once.
    pub press_ids: Vec<String>,
}

/// A job fed every entry of a device's log from `first` to `last` (to the end when
/// `None`), streamed from the database.
pub(crate) fn replay(
    db: &LogDb,
    config: JobConfig,
    device_id: i64,
    first: i64,
    last: Option<i64>,
) -> LogResult<Replayed> {
    let mut replayed = Replayed::new(config, first);
    replayed.feed(db, device_id, last)?;
    Ok(replayed)
}

/// [`replay`] on an office thread, from a read-only connection of its own: a long log
/// never holds an async worker or the log writer.
pub(crate) async fn replay_offloaded(
    state: &AppState,
    config: JobConfig,
    device_id: i64,
    first: i64,
    last: Option<i64>,
) -> AppResult<Replayed> {
    let db = state.db.clone();
    state
        .offload
        .run(move || {
            let db = db.log_reader(Some(crate::offload::BUDGET))?;
            replay(&db, config, device_id, first, last)
        })
        .await?
        .map_err(Into::into)
}

/// A live calibration run fed every entry of its device's log from `first`, and the
/// reader positioned after them.
pub(crate) fn replay_run(
    db: &LogDb,
    device_id: i64,
    implement: &Implement,
    first: i64,
) -> LogResult<(LiveRun, LogReader)> {
    let mut run = LiveRun::new(implement.clone());
    let mut reader = LogReader::new();
    reader.learn_all(&db.boots(device_id)?, implement);
    db.scan(device_id, first, None, |entry| {
        reader.read(entry, |input| {
            run.feed(input);
        });
    })?;
    Ok((run, reader))
}

impl Replayed {
    /// A job about to be fed its device's log from `first`.
    pub fn new(config: JobConfig, first: i64) -> Replayed {
        Replayed {
            job: Job::new(config),
            reader: LogReader::new(),
            last_seq: 0,
            last_id: first - 1,
            press_ids: Vec::new(),
        }
    }

    /// Feeds the job every entry after the last one fed, to `last` (to the end when
    /// `None`); boots opened since are learnt first.
    pub fn feed(&mut self, db: &LogDb, device_id: i64, last: Option<i64>) -> LogResult<()> {
        self.reader
            .learn_all(&db.boots(device_id)?, &self.job.config().implement);
        let Replayed {
            job,
            reader,
            last_seq,
            last_id,
            press_ids,
        } = self;
        db.scan(device_id, *last_id + 1, last, |entry| {
            reader.read(entry, |input| {
                job.feed(input);
            });
            if let Some(seq) = entry.seq {
                *last_seq = seq;
            }
            if let Some(id) = &entry.press_id {
                press_ids.push(id.clone());
            }
            *last_id = entry.id;
        })?;
        Ok(())
    }
}
