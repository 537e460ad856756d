//! From the device log to the inputs of the core's state machines, and a job's setup.
//!
//! This is the one conversion both the live path and every recomputation use, so a job
//! rebuilt from the log after a restart, or recomputed with another correction, is fed
//! exactly what the live job was fed.

use crate::db::jobs::JobRow;
pub(crate) use crate::db::jobs::JobSetup;
use crate::db::log::{Boot, Entry, Kind, LogDb, LogResult, SLOTS};
use crate::error::AppResult;
use std::collections::HashMap;
use std::sync::Arc;
use wheelgrid_core::calibration_live::LiveRun;
use wheelgrid_core::job::{Commanded, Control, Input, Job, JobConfig, KeyPress, Sample};
use wheelgrid_core::odometry::{Implement, SensorCounts, SensorId};
use wheelgrid_core::units::PulseCount;
use wheelgrid_core::wire::Gave;

/// Turns log entries, in order, into inputs for one implement's sensors.
///
/// Boot epochs come from bridge entries only: the first bridge entry a reader sees sets
/// the epoch without a [`Input::Boot`] (its counts are the reference), and each change
/// afterwards is a new epoch. Keys pressed from the office carry no epoch of their own.
/// A boot's count columns become the implement's sensors by name, once per boot.
///
/// Each input comes with what the rate controller got ([`Control`], from the entry's
/// `controller`): a protocol-2 bridge's report of `unchanged` is the last report read,
/// and a report is checked against the job's own command only when the bridge made it
/// with this job's revision.
#[derive(Debug, Clone, Default)]
pub struct LogReader {
    boot: Option<i64>,
    slots: HashMap<i64, [Option<SensorId>; SLOTS]>,
    /// The boot read last and its sensors: a job reads one boot for thousands of
    /// entries, so its sensors are not looked up for each.
    current: Option<(i64, [Option<SensorId>; SLOTS])>,
    /// The job and revision whose reports are checked.
    job: Option<(i64, String)>,
    /// The last report read, and whether it is checked.
    last: Option<(Arc<Commanded>, bool)>,
}

impl LogReader {
    /// A reader at the start of a live calibration run.
    pub fn new() -> LogReader {
        LogReader::default()
    }

    /// A reader at the start of a job, checking the reports made with `revision` of it.
    pub fn for_job(job_id: i64, revision: String) -> LogReader {
        LogReader {
            job: Some((job_id, revision)),
            ..LogReader::default()
        }
    }

    /// The boot whose counts the job reads now.
    pub fn epoch(&self) -> Option<i64> {
        self.boot
    }

    /// What the controller got as a result of `entry`.
    fn control(&mut self, entry: &Entry) -> Control {
        match entry.controller.as_deref() {
            None => Control::Followed,
            Some("held") => Control::Held,
            Some("unchanged") => match &self.last {
                Some((commanded, check)) => Control::Reported {
                    commanded: commanded.clone(),
                    check: *check,
                },
                None => Control::Followed,
            },
            Some(text) => match serde_json::from_str::<Gave>(text) {
                Ok(gave) => {
                    let check = match (&self.job, gave.job_id, &gave.revision) {
                        (Some((id, revision)), Some(job), Some(made)) => {
                            *id == job && revision == made
                        }
                        _ => false,
                    };
                    let commanded = Arc::new(gave.commanded);
                    self.last = Some((commanded.clone(), check));
                    Control::Reported { commanded, check }
                }
                // The session stored only what it read as a report.
                Err(_) => Control::Followed,
            },
        }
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
        self.current = None;
    }

    /// Which of the implement's sensors each count of a boot is, if the reader knows.
    fn sensors(&mut self, boot_id: i64) -> Option<[Option<SensorId>; SLOTS]> {
        if let Some((current, slots)) = self.current
            && current == boot_id
        {
            return Some(slots);
        }
        let slots = *self.slots.get(&boot_id)?;
        self.current = Some((boot_id, slots));
        Some(slots)
    }

    /// Learns every boot of a device.
    pub fn learn_all(&mut self, boots: &[Boot], implement: &Implement) {
        for boot in boots {
            self.learn(boot.id, &boot.sensors, implement);
        }
    }

    /// Gives `f` the inputs of one entry (none for a rejected one), each with what the
    /// controller got: at most a boot and the entry.
    pub fn read(&mut self, entry: &Entry, mut f: impl FnMut(Input, &Control)) {
        let control = self.control(entry);
        if entry.seq.is_some()
            && let Some(boot) = entry.boot_id
        {
            match self.boot {
                Some(current) if current != boot => {
                    f(Input::Boot, &Control::Held);
                    self.boot = Some(boot);
                }
                None => self.boot = Some(boot),
                Some(_) => {}
            }
        }
        match entry.kind {
            Kind::Sample => {
                let mut counts = SensorCounts::default();
                if let Some(slots) = entry.boot_id.and_then(|b| self.sensors(b)) {
                    for (slot, count) in slots.iter().zip(entry.counts) {
                        if let (Some(id), Some(count)) = (slot, count) {
                            counts.set(*id, PulseCount(count));
                        }
                    }
                }
                f(
                    Input::Sample(Sample {
                        seq: entry.seq.unwrap_or(0),
                        t_ms: entry.t_ms,
                        counts,
                    }),
                    &control,
                );
            }
            Kind::Key => {
                if let Some(key) = entry.key {
                    f(
                        Input::Key(KeyPress {
                            seq: entry.seq,
                            t_ms: entry.t_ms,
                            key,
                        }),
                        &control,
                    );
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
    /// Whether the latest bridge message fed carried a report of what the controller got:
    /// the bridge speaks protocol 2, so an office key must go through it, even before it
    /// says hello to a server that has just started.
    pub edge: bool,
}

/// A job fed every entry of its device's log from its first to `last` (to the end when
/// `None`), streamed from the database.
pub(crate) fn replay(
    db: &LogDb,
    config: JobConfig,
    row: &JobRow,
    last: Option<i64>,
) -> LogResult<Replayed> {
    let mut replayed = Replayed::new(config, row);
    replayed.feed(db, row.device_id, last)?;
    Ok(replayed)
}

/// [`replay`] to the end of the log, read ahead from `ahead` on a thread of its own when
/// the machine has a core to spare: the server's start replaying its running jobs.
pub(crate) fn replay_ahead(
    db: &LogDb,
    ahead: impl FnOnce() -> LogResult<LogDb>,
    config: JobConfig,
    row: &JobRow,
) -> LogResult<Replayed> {
    let mut replayed = Replayed::new(config, row);
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    match cores {
        1 => replayed.feed(db, row.device_id, None)?,
        _ => replayed.feed_ahead(db, ahead()?, row.device_id)?,
    }
    Ok(replayed)
}

/// [`replay`] on an office thread, from a read-only connection of its own: a long log
/// never holds an async worker or the log writer.
pub(crate) async fn replay_offloaded(
    db: &crate::db::Db,
    offload: &crate::offload::Offload,
    config: JobConfig,
    row: &JobRow,
    last: Option<i64>,
) -> AppResult<Replayed> {
    let db = db.clone();
    let row = row.clone();
    offload
        .run(move || {
            let db = db.log_reader(Some(crate::offload::BUDGET))?;
            replay(&db, config, &row, last)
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
        reader.read(entry, |input, _| {
            run.feed(input);
        });
    })?;
    Ok((run, reader))
}

impl Replayed {
    /// A job about to be fed its device's log from its first entry.
    pub fn new(config: JobConfig, row: &JobRow) -> Replayed {
        let revision = row.revision(config.max_rate);
        Replayed {
            job: Job::new(config),
            reader: LogReader::for_job(row.id, revision),
            last_seq: 0,
            last_id: row.first_log_id - 1,
            press_ids: Vec::new(),
            edge: false,
        }
    }

    /// Feeds the job every entry after the last one fed, to `last` (to the end when
    /// `None`); boots opened since are learnt first.
    pub fn feed(&mut self, db: &LogDb, device_id: i64, last: Option<i64>) -> LogResult<()> {
        self.feed_from(&db.boots(device_id)?, |first, f| {
            db.scan(device_id, first, last, f)
        })
    }

    /// [`Replayed::feed`] to the end of the log, read ahead on a thread of its own from
    /// `ahead`, another connection to the log ([`LogDb::scan_ahead`]).
    pub fn feed_ahead(&mut self, db: &LogDb, ahead: LogDb, device_id: i64) -> LogResult<()> {
        self.feed_from(&db.boots(device_id)?, |first, f| {
            LogDb::scan_ahead(ahead, device_id, first, None, f)
        })
    }

    /// Feeds the job the entries `scan` reads from a position on, knowing `boots`.
    fn feed_from(
        &mut self,
        boots: &[Boot],
        scan: impl FnOnce(i64, &mut dyn FnMut(&Entry)) -> LogResult<u64>,
    ) -> LogResult<()> {
        self.reader.learn_all(boots, &self.job.config().implement);
        let Replayed {
            job,
            reader,
            last_seq,
            last_id,
            press_ids,
            edge,
        } = self;
        scan(*last_id + 1, &mut |entry| {
            reader.read(entry, |input, control| {
                job.feed_with(input, control);
            });
            if let Some(seq) = entry.seq {
                *last_seq = seq;
                *edge = entry.controller.is_some();
            }
            if let Some(id) = &entry.press_id {
                press_ids.push(id.clone());
            }
            *last_id = entry.id;
        })?;
        Ok(())
    }
}
